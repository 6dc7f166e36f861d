//! The road network and ground of a world built along a driven path (`--trajectory kitti`).
//!
//! [`RoadNet`]: the street centreline, a polyline [`LANE_OFFSET`] to the left of the camera path (the
//! camera keeps to the middle of the right-hand lane), simplified to 5 cm and extended straight ahead
//! of the last frame and behind the first, with the road height (camera Y + [`CAMERA_HEIGHT`], Y down)
//! at every vertex and its arc length. A uniform spatial hash lists, for every 4 m cell, the centreline
//! segments within [`HASH_RADIUS`] of it, so that the nearest segment of the *whole* path is found
//! wherever the path crosses or revisits a street.
//!
//! [`GroundField`]: the ground as a continuous height field, bilinear over the scene's 4 m traversal
//! grid. A vertex takes the road height of the nearest camera line (a centreline segment moved back
//! under the camera), the lowest of the passes that coincide there ([`RoadNet::height_near`]); the
//! four vertices under every camera are then lowered to its road where another pass raised them. Far
//! from the path (50 m to the margin) it fades to a constant `far_y`, the height of the plane beyond
//! the grid, so the surface is continuous everywhere. Rays meet a cell's patch
//! `Y = g(u, w) = h00 + b u + c w + e u w` in closed form (a quadratic in `t`), so a ground hit lies
//! on the surface and its ray parameter is its depth.

use super::geom::Vec3;
use super::noise::ifloor;
use super::path::{CAMERA_HEIGHT, LANE_OFFSET};
use super::scene::{CELL_SIZE, CORRIDOR_HALF_WIDTH, Hit, ROAD_HALF_WIDTH, Surface};

/// Segments within this distance of a hash cell are listed in it (m): beyond every clearance and the
/// sidewalk's outer edge.
pub const HASH_RADIUS: f32 = 10.0;
/// Camera lines of the path within this distance (m) of the nearest one all count for a ground
/// vertex's height, which is then the lowest of their roads (passes that coincide, up to GT drift).
const HEIGHT_BAND: f32 = 2.0;
/// The ground under a camera may be this much above its road (m) before it is lowered.
const CAMERA_CLEARANCE_TOL: f32 = 0.05;
/// Side of a spatial-hash cell (m).
const HASH_CELL: f32 = 4.0;
/// Centreline simplification tolerance (m) and longest simplified segment (m).
const SIMPLIFY_TOL: f32 = 0.05;
const MAX_SEGMENT: f32 = 20.0;
/// Camera positions closer than this to the last kept one are skipped (the car standing still), m.
const MIN_STEP: f32 = 0.5;
/// The road continues this far behind the first and ahead of the last frame (m).
const EXTEND_BACK: f32 = 40.0;
const EXTEND_AHEAD: f32 = 120.0;
/// Two parts of the path whose carriageways overlap meet at a crossing (no lane markings there) when
/// their arc lengths differ by more than this (m) and their directions by more than ~32 degrees.
const CROSS_ARC: f32 = 30.0;
const CROSS_COS: f32 = 0.85;
/// The ground grid extends this far beyond the centreline's bounding box (m).
pub const FIELD_MARGIN: f32 = 160.0;
/// The ground height fades from the road's to `far_y` between these distances from the path (m).
const FADE_START: f32 = 50.0;
const FADE_END: f32 = FIELD_MARGIN - 10.0;
/// Spacing of the coarse centreline samples used for the height of vertices far from the path (m).
const COARSE_STEP: f32 = 10.0;

/// The street centreline with its heights and a spatial hash of its segments.
#[derive(Clone, Debug)]
pub struct RoadNet {
    /// Vertices (x, z).
    pts: Vec<[f32; 2]>,
    /// Road surface Y at each vertex.
    ys: Vec<f32>,
    /// Arc length at each vertex (m).
    arc: Vec<f32>,
    origin: (f32, f32),
    nx: i32,
    nz: i32,
    /// `cells[c]..cells[c + 1]` index `items` (segment numbers).
    cells: Vec<u32>,
    items: Vec<u32>,
    /// The lists of [`RoadNet::street_coords`]: per hash cell the segments of `items` that can matter
    /// for a point in the cell (see [`RoadNet::build_street_lists`]), in the same order.
    street_cells: Vec<u32>,
    street_items: Vec<u32>,
    /// Per hash cell whether a crossing can be found at any of its points (else its list holds only
    /// the candidates for the nearest segment and the crossing test is skipped).
    street_cross: Vec<bool>,
    /// Per segment its start and its vector `(ax, az, ex, ez, ex^2 + ez^2)`, as [`seg_project`]
    /// computes them.
    seg_geom: Vec<[f32; 5]>,
    /// Every camera's ground point `(x, z, road Y)`: [`CAMERA_HEIGHT`] below it.
    cams: Vec<[f32; 3]>,
}

/// Nearest point of the centreline: segment, parameter in [0, 1] and squared distance.
#[derive(Clone, Copy, Debug)]
struct Nearest {
    seg: usize,
    s: f32,
    d2: f32,
}

impl RoadNet {
    /// The centreline of a camera path: per frame the camera centre and its right axis (world frame).
    pub fn from_cameras(cams: &[(Vec3, Vec3, Vec3)]) -> Self {
        // (position, right, forward) -> centreline point (x, z, road Y).
        let mut raw: Vec<[f32; 3]> = Vec::with_capacity(cams.len() + 2);
        let feet = cams
            .iter()
            .map(|&(p, _, _)| [p.x, p.z, p.y + CAMERA_HEIGHT])
            .collect();
        let flat = |v: Vec3| {
            let n = (v.x * v.x + v.z * v.z).sqrt().max(1e-6);
            (v.x / n, v.z / n)
        };
        for &(p, right, _) in cams {
            let (rx, rz) = flat(right);
            let c = [
                p.x - LANE_OFFSET * rx,
                p.z - LANE_OFFSET * rz,
                p.y + CAMERA_HEIGHT,
            ];
            if raw.last().is_none_or(|l: &[f32; 3]| {
                (l[0] - c[0]).powi(2) + (l[1] - c[1]).powi(2) >= MIN_STEP * MIN_STEP
            }) {
                raw.push(c);
            }
        }
        // Straight extensions along the first and last headings.
        let (f0x, f0z) = match cams.first() {
            Some(&(_, _, f)) => flat(f),
            None => (0.0, 1.0),
        };
        let (f1x, f1z) = match cams.last() {
            Some(&(_, _, f)) => flat(f),
            None => (0.0, 1.0),
        };
        let first = raw.first().copied().unwrap_or([0.0, 0.0, CAMERA_HEIGHT]);
        let last = raw.last().copied().unwrap_or(first);
        let mut full = Vec::with_capacity(raw.len() + 2);
        full.push([
            first[0] - EXTEND_BACK * f0x,
            first[1] - EXTEND_BACK * f0z,
            first[2],
        ]);
        full.extend_from_slice(&raw);
        full.push([
            last[0] + EXTEND_AHEAD * f1x,
            last[1] + EXTEND_AHEAD * f1z,
            last[2],
        ]);
        let simple = simplify(&full);
        let pts: Vec<[f32; 2]> = simple.iter().map(|p| [p[0], p[1]]).collect();
        let ys: Vec<f32> = simple.iter().map(|p| p[2]).collect();
        let mut arc = Vec::with_capacity(pts.len());
        let mut s = 0.0;
        for (i, p) in pts.iter().enumerate() {
            if i > 0 {
                s += dist(pts[i - 1], *p);
            }
            arc.push(s);
        }
        let mut net = Self {
            pts,
            ys,
            arc,
            origin: (0.0, 0.0),
            nx: 1,
            nz: 1,
            cells: vec![0, 0],
            items: Vec::new(),
            street_cells: vec![0, 0],
            street_items: Vec::new(),
            street_cross: vec![false],
            seg_geom: Vec::new(),
            cams: feet,
        };
        net.build_hash();
        net.build_street_lists();
        net
    }

    fn build_hash(&mut self) {
        let (lo, hi) = self.bbox();
        let origin = (lo.0 - HASH_RADIUS, lo.1 - HASH_RADIUS);
        let nx = (((hi.0 - lo.0 + 2.0 * HASH_RADIUS) / HASH_CELL).ceil() as i32).max(1);
        let nz = (((hi.1 - lo.1 + 2.0 * HASH_RADIUS) / HASH_CELL).ceil() as i32).max(1);
        let ncell = (nx * nz) as usize;
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); ncell];
        let half = HASH_CELL * 0.5;
        // A segment is listed in every cell whose centre lies within HASH_RADIUS + half diagonal.
        let reach = HASH_RADIUS + half * std::f32::consts::SQRT_2;
        for seg in 0..self.pts.len().saturating_sub(1) {
            let (a, b) = (self.pts[seg], self.pts[seg + 1]);
            let cell =
                |v: f32, o: f32, n: i32| (((v - o) / HASH_CELL).floor() as i32).clamp(0, n - 1);
            let (x0, x1) = (a[0].min(b[0]) - reach, a[0].max(b[0]) + reach);
            let (z0, z1) = (a[1].min(b[1]) - reach, a[1].max(b[1]) + reach);
            for iz in cell(z0, origin.1, nz)..=cell(z1, origin.1, nz) {
                for ix in cell(x0, origin.0, nx)..=cell(x1, origin.0, nx) {
                    let c = [
                        origin.0 + (ix as f32 + 0.5) * HASH_CELL,
                        origin.1 + (iz as f32 + 0.5) * HASH_CELL,
                    ];
                    let (_, d2) = seg_project(a, b, c);
                    if d2 <= reach * reach {
                        lists[(iz * nx + ix) as usize].push(seg as u32);
                    }
                }
            }
        }
        let mut cells = Vec::with_capacity(ncell + 1);
        let mut items = Vec::new();
        cells.push(0);
        for l in &lists {
            items.extend_from_slice(l);
            cells.push(items.len() as u32);
        }
        self.origin = origin;
        self.nx = nx;
        self.nz = nz;
        self.cells = cells;
        self.items = items;
    }

    /// The lists of [`RoadNet::street_coords`]. For a point of a hash cell the answer depends only on
    /// the nearest segment (when nearer than [`CORRIDOR_HALF_WIDTH`]) and on the segments nearer than
    /// [`ROAD_HALF_WIDTH`] (the crossing test). A segment whose distance to the cell's square exceeds
    /// both `ROAD_HALF_WIDTH` and `min(D, CORRIDOR_HALF_WIDTH)`, `D` the smallest over the listed
    /// segments of their largest distance to the square (at a corner), is neither for any point of the
    /// cell, and is dropped (with a 5 cm margin for rounding). The kept segments keep their order, so
    /// ties are broken as before. Where no pair of a nearest candidate and a carriageway segment can
    /// meet the crossing condition anywhere in the cell (their arc lengths over the cell differ by at
    /// most [`CROSS_ARC`] less 0.5 m, or their directions are parallel within [`CROSS_COS`] plus
    /// 0.001), `crossing` is false at every point of the cell: the cell lists only the nearest
    /// candidates and is marked so.
    fn build_street_lists(&mut self) {
        const MARGIN: f64 = 0.05;
        self.seg_geom = (0..self.pts.len().saturating_sub(1))
            .map(|k| {
                let (a, b) = (self.pts[k], self.pts[k + 1]);
                let (ex, ez) = (b[0] - a[0], b[1] - a[1]);
                [a[0], a[1], ex, ez, ex * ex + ez * ez]
            })
            .collect();
        let ncell = (self.nx * self.nz) as usize;
        let mut cells = Vec::with_capacity(ncell + 1);
        let mut items = Vec::new();
        cells.push(0);
        let mut near: Vec<(u32, f64, f64, f64)> = Vec::new();
        let mut cross = Vec::with_capacity(ncell);
        for c in 0..ncell {
            let list = &self.items[self.cells[c] as usize..self.cells[c + 1] as usize];
            let (ix, iz) = (c as i32 % self.nx, c as i32 / self.nx);
            let x0 = f64::from(self.origin.0) + f64::from(ix) * f64::from(HASH_CELL);
            let z0 = f64::from(self.origin.1) + f64::from(iz) * f64::from(HASH_CELL);
            let sq = (x0, z0, x0 + f64::from(HASH_CELL), z0 + f64::from(HASH_CELL));
            near.clear();
            let mut d_max = f64::INFINITY;
            for &seg in list {
                let (a, b) = (self.pts[seg as usize], self.pts[seg as usize + 1]);
                let a = (f64::from(a[0]), f64::from(a[1]));
                let b = (f64::from(b[0]), f64::from(b[1]));
                let (lo, hi) = seg_square_distances(a, b, sq);
                d_max = d_max.min(hi);
                // The arc lengths of the projections of the square's points on the segment.
                let (ex, ez) = (b.0 - a.0, b.1 - a.1);
                let l2 = ex * ex + ez * ez;
                let (mut s0, mut s1) = (1.0f64, 0.0f64);
                for c in [(sq.0, sq.1), (sq.2, sq.1), (sq.0, sq.3), (sq.2, sq.3)] {
                    let s = if l2 > 0.0 {
                        (((c.0 - a.0) * ex + (c.1 - a.1) * ez) / l2).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    s0 = s0.min(s);
                    s1 = s1.max(s);
                }
                let (arc0, len) = (
                    f64::from(self.arc[seg as usize]),
                    f64::from(self.arc[seg as usize + 1] - self.arc[seg as usize]),
                );
                near.push((seg, lo, arc0 + s0 * len, arc0 + s1 * len));
            }
            let nearest_bound = d_max.min(f64::from(CORRIDOR_HALF_WIDTH)) + MARGIN;
            let road_bound = f64::from(ROAD_HALF_WIDTH) + MARGIN;
            let dir = |seg: u32| {
                let (a, b) = (self.pts[seg as usize], self.pts[seg as usize + 1]);
                let (ex, ez) = (f64::from(b[0] - a[0]), f64::from(b[1] - a[1]));
                let n = ex.hypot(ez).max(1e-9);
                (ex / n, ez / n)
            };
            let can_cross = near.iter().filter(|n| n.1 <= nearest_bound).any(|n| {
                near.iter().filter(|m| m.1 <= road_bound).any(|m| {
                    let arc_gap = (m.3 - n.2).max(n.3 - m.2);
                    let (dn, dm) = (dir(n.0), dir(m.0));
                    let cos = (dn.0 * dm.0 + dn.1 * dm.1).abs();
                    arc_gap > f64::from(CROSS_ARC) - 0.5 && cos < f64::from(CROSS_COS) + 1e-3
                })
            });
            let bound = if can_cross {
                nearest_bound.max(road_bound)
            } else {
                nearest_bound
            };
            items.extend(near.iter().filter(|n| n.1 <= bound).map(|n| n.0));
            cells.push(items.len() as u32);
            cross.push(can_cross);
        }
        self.street_cells = cells;
        self.street_items = items;
        self.street_cross = cross;
    }

    /// Bounding box of the centreline `((x0, z0), (x1, z1))`.
    pub fn bbox(&self) -> ((f32, f32), (f32, f32)) {
        let mut lo = (f32::INFINITY, f32::INFINITY);
        let mut hi = (f32::NEG_INFINITY, f32::NEG_INFINITY);
        for p in &self.pts {
            lo = (lo.0.min(p[0]), lo.1.min(p[1]));
            hi = (hi.0.max(p[0]), hi.1.max(p[1]));
        }
        (lo, hi)
    }

    /// Total centreline length (m).
    pub fn length(&self) -> f32 {
        self.arc.last().copied().unwrap_or(0.0)
    }

    /// Whether segment `seg` lies wholly on the straight extension behind the first or ahead of the
    /// last frame ([`EXTEND_BACK`], [`EXTEND_AHEAD`]).
    fn is_extension(&self, seg: usize) -> bool {
        const EPS: f32 = 1e-3;
        self.arc[seg + 1] <= EXTEND_BACK + EPS
            || self.arc[seg] >= self.length() - EXTEND_AHEAD - EPS
    }

    /// Point `(x, z)`, unit direction `(dx, dz)` and road Y at arc length `s` (clamped to the line).
    pub fn at(&self, s: f32) -> ([f32; 2], [f32; 2], f32) {
        let n = self.pts.len();
        if n < 2 {
            let p = self.pts.first().copied().unwrap_or([0.0, 0.0]);
            return (
                p,
                [0.0, 1.0],
                self.ys.first().copied().unwrap_or(CAMERA_HEIGHT),
            );
        }
        let s = s.clamp(0.0, self.length());
        let i = match self.arc.binary_search_by(|a| a.total_cmp(&s)) {
            Ok(i) => i.min(n - 2),
            Err(i) => i.saturating_sub(1).min(n - 2),
        };
        let (a, b) = (self.pts[i], self.pts[i + 1]);
        let len = (self.arc[i + 1] - self.arc[i]).max(1e-6);
        let f = ((s - self.arc[i]) / len).clamp(0.0, 1.0);
        let dir = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
        (
            [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])],
            dir,
            self.ys[i] + f * (self.ys[i + 1] - self.ys[i]),
        )
    }

    fn cell_items(&self, x: f32, z: f32) -> &[u32] {
        let ix = ((x - self.origin.0) / HASH_CELL).floor() as i32;
        let iz = ((z - self.origin.1) / HASH_CELL).floor() as i32;
        if ix < 0 || iz < 0 || ix >= self.nx || iz >= self.nz {
            return &[];
        }
        let c = (iz * self.nx + ix) as usize;
        &self.items[self.cells[c] as usize..self.cells[c + 1] as usize]
    }

    fn nearest(&self, x: f32, z: f32) -> Option<Nearest> {
        let mut best: Option<Nearest> = None;
        for &seg in self.cell_items(x, z) {
            let seg = seg as usize;
            let (s, d2) = seg_project(self.pts[seg], self.pts[seg + 1], [x, z]);
            if best.is_none_or(|b| d2 < b.d2) {
                best = Some(Nearest { seg, s, d2 });
            }
        }
        best
    }

    /// Distance (m) from `(x, z)` to the nearest centreline segment of the whole path, or
    /// [`HASH_RADIUS`] when none is that close.
    pub fn clearance(&self, x: f32, z: f32) -> f32 {
        self.nearest(x, z)
            .map_or(HASH_RADIUS, |n| n.d2.sqrt().min(HASH_RADIUS))
    }

    /// Road Y near `(x, z)` when a centreline segment lies within [`HASH_RADIUS`]. Each segment stands
    /// for a piece of the camera's path, [`LANE_OFFSET`] to its right: the ground takes the road
    /// height of the nearest such camera line, or the lowest road (the largest Y, Y is down) of it and
    /// the other passes' lines (over [`CROSS_ARC`] of arc length away) within [`HEIGHT_BAND`] of the
    /// nearest one's distance: `y = max(y_0, max {y_s : d_s <= d_0 + HEIGHT_BAND, |a_s - a_0| >
    /// CROSS_ARC})` (Y is down; `d` distance to the camera line, `a` arc length, `0` the nearest). So
    /// where two passes of the path run side by side at different heights (a loop whose GT drifts by
    /// metres, a parallel street, a ramp) each keeps its own road and the ground between them is a
    /// ramp, and where they coincide the lower road wins (the upper camera then rides higher: a GT
    /// drift of metres cannot be undone here).
    /// The straight extensions count only where no driven part of the path is listed.
    /// [`GroundField::new`] then lowers the ground under every camera to its own road.
    pub fn height_near(&self, x: f32, z: f32) -> Option<f32> {
        // (distance to the camera line, road Y there, on an extension, arc length there)
        let lines: Vec<(f32, f32, bool, f32)> = self
            .cell_items(x, z)
            .iter()
            .map(|&seg| {
                let seg = seg as usize;
                let [ax, az, ex, ez, l2] = self.seg_geom[seg];
                // The camera line: the centreline segment moved LANE_OFFSET along its right,
                // (ez, -ex) / |e|.
                let k = LANE_OFFSET / l2.sqrt().max(1e-6);
                let (s, d2) = seg_project_pre(ax + k * ez, az - k * ex, ex, ez, l2, x, z);
                let y = self.ys[seg] + s * (self.ys[seg + 1] - self.ys[seg]);
                let arc = self.arc[seg] + s * (self.arc[seg + 1] - self.arc[seg]);
                (d2.sqrt(), y, self.is_extension(seg), arc)
            })
            .collect();
        // The straight extensions beyond the first and last frame are no drive: where a driven part
        // of the path is listed too (a loop whose end runs on over its start), they do not count.
        let driven = lines.iter().any(|l| !l.2);
        let counted = || lines.iter().filter(move |l| !(driven && l.2));
        let nearest = counted().reduce(|a, b| if b.0 < a.0 { b } else { a })?;
        // Other passes only: the same pass's neighbouring segments (on a slope, lower ones) do not
        // lower it.
        Some(
            counted()
                .filter(|l| l.0 <= nearest.0 + HEIGHT_BAND && (l.3 - nearest.3).abs() > CROSS_ARC)
                .map(|l| l.1)
                .fold(nearest.1, f32::max),
        )
    }

    /// Street coordinates of a ground point within the street corridor: `(along, lateral, crossing)`
    /// (arc length and signed distance from the nearest centreline; `crossing` where the carriageway
    /// of another, non-parallel part of the path overlaps), `None` beyond the sidewalks.
    pub fn street_coords(&self, x: f32, z: f32) -> Option<(f32, f32, bool)> {
        const R2: f32 = ROAD_HALF_WIDTH * ROAD_HALF_WIDTH;
        let mut best: Option<Nearest> = None;
        // Segments whose carriageway covers the point (for the crossing test), a few suffice.
        let mut on_road = [(0usize, 0.0f32); 8];
        let mut n_on = 0;
        let gx = (x - self.origin.0) / HASH_CELL;
        let gz = (z - self.origin.1) / HASH_CELL;
        // `ifloor` is exact below 2^22; anything that far lies outside the hash anyway.
        if !(gx.abs() < 4e6 && gz.abs() < 4e6) {
            return None;
        }
        let (ix, iz) = (ifloor(gx), ifloor(gz));
        if ix < 0 || iz < 0 || ix >= self.nx || iz >= self.nz {
            return None;
        }
        let c = (iz * self.nx + ix) as usize;
        let list =
            &self.street_items[self.street_cells[c] as usize..self.street_cells[c + 1] as usize];
        let can_cross = self.street_cross[c];
        for &seg in list {
            let seg = seg as usize;
            let [ax, az, ex, ez, l2] = self.seg_geom[seg];
            let (s, d2) = seg_project_pre(ax, az, ex, ez, l2, x, z);
            if can_cross && d2 < R2 && n_on < on_road.len() {
                on_road[n_on] = (seg, s);
                n_on += 1;
            }
            if best.is_none_or(|b| d2 < b.d2) {
                best = Some(Nearest { seg, s, d2 });
            }
        }
        let n = best?;
        if n.d2 >= CORRIDOR_HALF_WIDTH * CORRIDOR_HALF_WIDTH {
            return None;
        }
        let (a, b) = (self.pts[n.seg], self.pts[n.seg + 1]);
        let len = (self.arc[n.seg + 1] - self.arc[n.seg]).max(1e-6);
        let dir = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
        let along = self.arc[n.seg] + n.s * len;
        let lat_sign = (x - a[0]) * dir[1] - (z - a[1]) * dir[0];
        let lat = n.d2.sqrt().copysign(lat_sign);
        let crossing = on_road[..n_on].iter().any(|&(seg, s)| {
            let l2 = (self.arc[seg + 1] - self.arc[seg]).max(1e-6);
            let arc2 = self.arc[seg] + s * l2;
            let (p, q) = (self.pts[seg], self.pts[seg + 1]);
            let cos = ((q[0] - p[0]) * dir[0] + (q[1] - p[1]) * dir[1]) / l2;
            (arc2 - along).abs() > CROSS_ARC && cos.abs() < CROSS_COS
        });
        Some((along, lat, crossing))
    }

    /// Road Y of the centreline near `(x, z)` at any distance: exact within [`HASH_RADIUS`], else from
    /// the coarse samples `coarse` (every [`COARSE_STEP`] m): the nearest one's two chords. Also the
    /// distance to the nearest coarse sample.
    fn height_anywhere(&self, coarse: &[[f32; 3]], x: f32, z: f32) -> (f32, f32) {
        let mut k = 0;
        let mut best = f32::INFINITY;
        for (i, c) in coarse.iter().enumerate() {
            let d2 = (c[0] - x).powi(2) + (c[1] - z).powi(2);
            if d2 < best {
                best = d2;
                k = i;
            }
        }
        let far = best.sqrt();
        if let Some(y) = self.height_near(x, z) {
            return (y, far);
        }
        let mut y = coarse.get(k).map_or(CAMERA_HEIGHT, |c| c[2]);
        let mut best_d = f32::INFINITY;
        for (i, j) in [(k.wrapping_sub(1), k), (k, k + 1)] {
            if i >= coarse.len() || j >= coarse.len() {
                continue;
            }
            let (a, b) = (coarse[i], coarse[j]);
            let (s, d2) = seg_project([a[0], a[1]], [b[0], b[1]], [x, z]);
            if d2 < best_d {
                best_d = d2;
                y = a[2] + s * (b[2] - a[2]);
            }
        }
        (y, far)
    }
}

fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// [`seg_project`] with the segment's start `(ax, az)`, vector `(ex, ez)` and `l2 = ex^2 + ez^2` given
/// (the same arithmetic, so the same values).
#[inline(always)]
fn seg_project_pre(ax: f32, az: f32, ex: f32, ez: f32, l2: f32, x: f32, z: f32) -> (f32, f32) {
    let (px, pz) = (x - ax, z - az);
    let s = if l2 > 0.0 {
        ((px * ex + pz * ez) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (dx, dz) = (px - s * ex, pz - s * ez);
    (s, dx * dx + dz * dz)
}

/// Distance from `p` to segment `ab` (f64).
fn point_seg_distance(a: (f64, f64), b: (f64, f64), p: (f64, f64)) -> f64 {
    let (ex, ez) = (b.0 - a.0, b.1 - a.1);
    let (px, pz) = (p.0 - a.0, p.1 - a.1);
    let l2 = ex * ex + ez * ez;
    let s = if l2 > 0.0 {
        ((px * ex + pz * ez) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (px - s * ex).hypot(pz - s * ez)
}

/// The smallest and the largest distance between segment `ab` and the points of the axis-aligned
/// square `(x0, z0, x1, z1)` (f64). The largest is at a corner (the distance to a segment is convex);
/// the smallest is 0 where they meet (Liang-Barsky clipping), else at an end point or a corner.
fn seg_square_distances(a: (f64, f64), b: (f64, f64), sq: (f64, f64, f64, f64)) -> (f64, f64) {
    let (x0, z0, x1, z1) = sq;
    let corners = [(x0, z0), (x1, z0), (x0, z1), (x1, z1)];
    let d_max = corners
        .iter()
        .map(|&c| point_seg_distance(a, b, c))
        .fold(0.0, f64::max);
    let (dx, dz) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    let mut meets = true;
    for (p, q) in [
        (-dx, a.0 - x0),
        (dx, x1 - a.0),
        (-dz, a.1 - z0),
        (dz, z1 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                meets = false;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if meets && t0 <= t1 {
        return (0.0, d_max);
    }
    let to_square = |p: (f64, f64)| {
        let ex = (x0 - p.0).max(p.0 - x1).max(0.0);
        let ez = (z0 - p.1).max(p.1 - z1).max(0.0);
        ex.hypot(ez)
    };
    let d_min = corners
        .iter()
        .map(|&c| point_seg_distance(a, b, c))
        .fold(to_square(a).min(to_square(b)), f64::min);
    (d_min, d_max)
}

/// Projection of `p` on segment `ab`: parameter in [0, 1] and squared distance.
#[inline]
fn seg_project(a: [f32; 2], b: [f32; 2], p: [f32; 2]) -> (f32, f32) {
    let (ex, ez) = (b[0] - a[0], b[1] - a[1]);
    seg_project_pre(a[0], a[1], ex, ez, ex * ex + ez * ez, p[0], p[1])
}

/// Greedy polyline simplification: a vertex is dropped while every skipped point (and its height) stays
/// within [`SIMPLIFY_TOL`] of the chord and the chord is at most [`MAX_SEGMENT`] long.
fn simplify(p: &[[f32; 3]]) -> Vec<[f32; 3]> {
    if p.len() <= 2 {
        return p.to_vec();
    }
    let mut out = vec![p[0]];
    let mut i = 0;
    while i < p.len() - 1 {
        let mut j = i + 1;
        while j + 1 < p.len() {
            let cand = j + 1;
            let (a, b) = (p[i], p[cand]);
            if dist([a[0], a[1]], [b[0], b[1]]) > MAX_SEGMENT {
                break;
            }
            let ok = (i + 1..cand).all(|k| {
                let (s, d2) = seg_project([a[0], a[1]], [b[0], b[1]], [p[k][0], p[k][1]]);
                let y = a[2] + s * (b[2] - a[2]);
                d2 <= SIMPLIFY_TOL * SIMPLIFY_TOL && (y - p[k][2]).abs() <= SIMPLIFY_TOL
            });
            if !ok {
                break;
            }
            j = cand;
        }
        out.push(p[j]);
        i = j;
    }
    out
}

/// The ground of a world built along a path: a continuous height field, bilinear on a grid of
/// [`CELL_SIZE`] cells, and the plane `Y = far_y` beyond it.
#[derive(Clone, Debug)]
pub struct GroundField {
    /// World (x, z) of vertex (0, 0).
    pub origin: (f32, f32),
    /// Cells along X.
    pub nx: i32,
    /// Cells along Z.
    pub nz: i32,
    /// Vertex Y, `(nx + 1) * (nz + 1)`, row `iz`, column `ix`.
    vy: Vec<f32>,
    /// Per cell the smallest vertex Y (the highest ground point: Y is down).
    pub(crate) cell_min: Vec<f32>,
    /// Ground Y beyond the grid (and on its border).
    pub far_y: f32,
    /// Rays going up stop at this Y (above every object).
    pub ceiling: f32,
    /// The street centreline.
    pub roads: RoadNet,
}

/// The bilinear patch `h00 + (h10 - h00) u + (h01 - h00) w + (h00 - h10 - h01 + h11) u w` of a cell's
/// vertex heights at local coordinates `(u, w)`.
#[inline]
fn bilinear((h00, h10, h01, h11): (f32, f32, f32, f32), u: f32, w: f32) -> f32 {
    h00 + (h10 - h00) * u + (h01 - h00) * w + (h00 - h10 - h01 + h11) * u * w
}

impl GroundField {
    /// The field around `roads` ([`FIELD_MARGIN`] beyond its bounding box).
    pub fn new(roads: RoadNet) -> Self {
        let (lo, hi) = roads.bbox();
        let origin = (lo.0 - FIELD_MARGIN, lo.1 - FIELD_MARGIN);
        let nx = (((hi.0 - lo.0 + 2.0 * FIELD_MARGIN) / CELL_SIZE).ceil() as i32).max(1);
        let nz = (((hi.1 - lo.1 + 2.0 * FIELD_MARGIN) / CELL_SIZE).ceil() as i32).max(1);
        let far_y = if roads.ys.is_empty() {
            CAMERA_HEIGHT
        } else {
            roads.ys.iter().sum::<f32>() / roads.ys.len() as f32
        };
        let mut coarse = Vec::new();
        let mut s = 0.0;
        while s <= roads.length() {
            let (p, _, y) = roads.at(s);
            coarse.push([p[0], p[1], y]);
            s += COARSE_STEP;
        }
        let (vx, vz) = ((nx + 1) as usize, (nz + 1) as usize);
        let mut vy = vec![far_y; vx * vz];
        for iz in 0..vz {
            for ix in 0..vx {
                let x = origin.0 + ix as f32 * CELL_SIZE;
                let z = origin.1 + iz as f32 * CELL_SIZE;
                let (y, far) = roads.height_anywhere(&coarse, x, z);
                let f = ((far - FADE_START) / (FADE_END - FADE_START)).clamp(0.0, 1.0);
                let f = f * f * (3.0 - 2.0 * f);
                vy[iz * vx + ix] = y + f * (far_y - y);
            }
        }
        let mut field = Self {
            origin,
            nx,
            nz,
            vy,
            cell_min: Vec::new(),
            far_y,
            ceiling: far_y - 40.0,
            roads,
        };
        field.lower_under_cameras();
        let vy = &field.vy;
        field.cell_min = (0..(nx * nz) as usize)
            .map(|c| {
                let (ix, iz) = (c % nx as usize, c / nx as usize);
                let v = |a: usize, b: usize| vy[(iz + b) * vx + ix + a];
                v(0, 0).min(v(1, 0)).min(v(0, 1)).min(v(1, 1))
            })
            .collect();
        field
    }

    /// Under every camera the ground is at most [`CAMERA_CLEARANCE_TOL`] above its road: where another
    /// pass of the path raised it, the four vertices of the camera's cell are lowered by the excess
    /// (bilinear weights sum to one, so [`GroundField::height`] there falls by exactly that). Lowering
    /// never raises the ground anywhere, so a camera once settled stays settled; the second round only
    /// absorbs the first one's rounding.
    fn lower_under_cameras(&mut self) {
        for _ in 0..2 {
            for k in 0..self.roads.cams.len() {
                let [x, z, y] = self.roads.cams[k];
                let Some((ix, iz, u, w)) = self.locate(x, z) else {
                    continue;
                };
                let excess = (y - CAMERA_CLEARANCE_TOL) - bilinear(self.corners(ix, iz), u, w);
                if excess > 0.0 {
                    for v in self.corner_indices(ix, iz) {
                        self.vy[v] += excess;
                    }
                }
            }
        }
    }

    /// Indices in `vy` of the vertices `(h00, h10, h01, h11)` of cell `(ix, iz)`.
    #[inline]
    fn corner_indices(&self, ix: i32, iz: i32) -> [usize; 4] {
        let vx = (self.nx + 1) as usize;
        let i = iz as usize * vx + ix as usize;
        [i, i + 1, i + vx, i + vx + 1]
    }

    /// The cell `(ix, iz)` holding `(x, z)` and the point's coordinates `(u, w)` in it, in `[0, 1)`;
    /// `None` outside the grid.
    #[inline]
    fn locate(&self, x: f32, z: f32) -> Option<(i32, i32, f32, f32)> {
        let gx = (x - self.origin.0) / CELL_SIZE;
        let gz = (z - self.origin.1) / CELL_SIZE;
        let (ix, iz) = (gx.floor() as i32, gz.floor() as i32);
        if ix < 0 || iz < 0 || ix >= self.nx || iz >= self.nz {
            return None;
        }
        Some((ix, iz, gx - ix as f32, gz - iz as f32))
    }

    /// The four vertex heights `(h00, h10, h01, h11)` of cell `(ix, iz)`.
    #[inline]
    fn corners(&self, ix: i32, iz: i32) -> (f32, f32, f32, f32) {
        let [a, b, c, d] = self.corner_indices(ix, iz);
        (self.vy[a], self.vy[b], self.vy[c], self.vy[d])
    }

    /// Ground Y at `(x, z)` (bilinear inside the grid, `far_y` outside).
    pub fn height(&self, x: f32, z: f32) -> f32 {
        self.locate(x, z).map_or(self.far_y, |(ix, iz, u, w)| {
            bilinear(self.corners(ix, iz), u, w)
        })
    }

    /// First intersection in `(t0, t1]` of the ray `o + t d` with cell `(ix, iz)`'s bilinear patch.
    ///
    /// With local coordinates `u = u0 + t du`, `w = w0 + t dw` the ray's height above the patch is
    /// `f(t) = o_y + t d_y - g(u, w) = A t^2 + B t + C`, `A = -e du dw`,
    /// `B = d_y - (b du + c dw + e (u0 dw + w0 du))`, `C = o_y - (h00 + b u0 + c w0 + e u0 w0)`, solved in
    /// f64 (the stable form of the quadratic formula). `f(t0) >= 0` (the ray already at or below the
    /// patch where it enters the cell, by rounding) gives `t0`.
    #[inline]
    pub fn patch_hit(&self, ix: i32, iz: i32, o: Vec3, d: Vec3, t0: f32, t1: f32) -> Option<f32> {
        let (h00, h10, h01, h11) = self.corners(ix, iz);
        let (h00, h10, h01, h11) = (
            f64::from(h00),
            f64::from(h10),
            f64::from(h01),
            f64::from(h11),
        );
        let (b, c, e) = (h10 - h00, h01 - h00, h00 - h10 - h01 + h11);
        let cs = f64::from(CELL_SIZE);
        let x0 = f64::from(self.origin.0) + f64::from(ix) * cs;
        let z0 = f64::from(self.origin.1) + f64::from(iz) * cs;
        let (u0, w0) = ((f64::from(o.x) - x0) / cs, (f64::from(o.z) - z0) / cs);
        let (du, dw) = (f64::from(d.x) / cs, f64::from(d.z) / cs);
        let qa = -e * du * dw;
        let qb = f64::from(d.y) - (b * du + c * dw + e * (u0 * dw + w0 * du));
        let qc = f64::from(o.y) - (h00 + b * u0 + c * w0 + e * u0 * w0);
        let (t0, t1) = (f64::from(t0), f64::from(t1));
        let f0 = (qa * t0 + qb) * t0 + qc;
        if f0 >= 0.0 {
            return (t0 > 1e-3).then_some(t0 as f32);
        }
        let root = if qa.abs() <= 1e-12 * (qb.abs() + 1e-12) {
            if qb <= 0.0 {
                return None;
            }
            -qc / qb
        } else {
            let disc = qb * qb - 4.0 * qa * qc;
            if disc < 0.0 {
                return None;
            }
            let q = -0.5 * (qb + disc.sqrt().copysign(qb));
            let (r1, r2) = (q / qa, if q != 0.0 { qc / q } else { f64::INFINITY });
            let (lo, hi) = if r1 < r2 { (r1, r2) } else { (r2, r1) };
            if lo > t0 { lo } else { hi }
        };
        (root > t0 && root <= t1).then_some(root as f32)
    }

    /// The hit of ray `o + t d` on the patch of cell `c` alone (`u32::MAX`: the plane beyond the grid),
    /// `None` when the ray meets it outside the cell.
    pub fn hit_cell(&self, c: u32, o: Vec3, d: Vec3) -> Option<Hit> {
        let t = if c == u32::MAX {
            if d.y <= 1e-9 {
                return None;
            }
            let t = (self.far_y - o.y) / d.y;
            let p = o + d * t;
            let gx = (p.x - self.origin.0) / CELL_SIZE;
            let gz = (p.z - self.origin.1) / CELL_SIZE;
            let inside = gx >= 0.0 && gz >= 0.0 && gx < self.nx as f32 && gz < self.nz as f32;
            if inside || t <= 0.0 {
                return None;
            }
            t
        } else {
            // Start at cell `c` and walk to the cell where the patch hit falls (neighbouring pixel
            // centres saw the ground in nearby cells), at most three steps.
            let (mut ix, mut iz) = ((c % self.nx as u32) as i32, (c / self.nx as u32) as i32);
            let mut found = None;
            for _ in 0..3 {
                let t = self.patch_hit(ix, iz, o, d, 0.0, super::scene::FAR_DEPTH)?;
                let p = o + d * t;
                let gx = (p.x - self.origin.0) / CELL_SIZE - ix as f32;
                let gz = (p.z - self.origin.1) / CELL_SIZE - iz as f32;
                let eps = 1e-4;
                if (-eps..=1.0 + eps).contains(&gx) && (-eps..=1.0 + eps).contains(&gz) {
                    found = Some((t, (iz * self.nx + ix) as u32));
                    break;
                }
                ix += gx.floor() as i32;
                iz += gz.floor() as i32;
                if ix < 0 || iz < 0 || ix >= self.nx || iz >= self.nz {
                    return None;
                }
            }
            let (t, cell) = found?;
            let point = o + d * t;
            return Some(Hit {
                t,
                surface: Surface::Ground(cell),
                point,
                normal: self.normal(cell, point),
            });
        };
        let point = o + d * t;
        Some(Hit {
            t,
            surface: Surface::Ground(c),
            point,
            normal: self.normal(c, point),
        })
    }

    /// Upward unit normal of the ground at `p` on cell `c`'s patch: `(g_x, -1, g_z)` normalised.
    pub fn normal(&self, c: u32, p: Vec3) -> Vec3 {
        if c == u32::MAX {
            return Vec3::new(0.0, -1.0, 0.0);
        }
        let (ix, iz) = ((c % self.nx as u32) as i32, (c / self.nx as u32) as i32);
        let (h00, h10, h01, h11) = self.corners(ix, iz);
        let u = ((p.x - self.origin.0) / CELL_SIZE - ix as f32).clamp(0.0, 1.0);
        let w = ((p.z - self.origin.1) / CELL_SIZE - iz as f32).clamp(0.0, 1.0);
        let e = h00 - h10 - h01 + h11;
        let gx = (h10 - h00 + e * w) / CELL_SIZE;
        let gz = (h01 - h00 + e * u) / CELL_SIZE;
        let n = Vec3::new(gx, -1.0, gz);
        n * (1.0 / n.norm())
    }
}
