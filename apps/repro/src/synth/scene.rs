//! The procedural street scene: a Manhattan grid of streets (road, lane markings, sidewalks), city blocks
//! lined with textured building facades (with gaps), poles, trees and parked cars, over a ground plane.
//!
//! World frame: X east, **Y down**, Z north (the KITTI camera convention, so a level camera has the
//! world's Y axis); the ground is the plane `Y = 0`, objects have negative Y. Streets run along X at
//! `Z = j * BLOCK_PITCH` and along Z at `X = i * BLOCK_PITCH`. Objects are axis-aligned boxes, vertical
//! cylinders and spheres, binned into a uniform 2-D grid over X-Z for ray traversal (Amanatides-Woo).

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::geom::Vec3;
use super::noise::{FastFloor, fbm2, hash2, ifloor, value2, value3};
pub use super::road::GroundField;

/// Distance between parallel street centrelines (m).
pub const BLOCK_PITCH: f32 = 60.0;
/// Half width of the carriageway: two 3.5 m lanes plus a 2 m parking strip each side (m).
pub const ROAD_HALF_WIDTH: f32 = 5.5;
/// Width of each sidewalk (m).
pub const SIDEWALK_WIDTH: f32 = 3.0;
/// Half width of the street corridor, carriageway plus sidewalks (m); buildings start beyond it.
pub const CORRIDOR_HALF_WIDTH: f32 = ROAD_HALF_WIDTH + SIDEWALK_WIDTH;
/// Width of the curb stripe at the road edge (m).
const CURB_WIDTH: f32 = 0.25;
/// Lane markings: line width, dash length and dash period of the centre line (m).
const MARK_WIDTH: f32 = 0.15;
const DASH_LEN: f32 = 3.0;
const DASH_PERIOD: f32 = 9.0;
/// Lateral position of the solid edge lines (m from the centreline), separating lanes from parking.
const EDGE_LINE_OFFSET: f32 = 3.5;
/// Paving tile size on sidewalks (m) and grout width (m).
const TILE: f32 = 0.6;
const GROUT: f32 = 0.04;
/// No object is taller than this (m); rays above it see the sky.
pub const MAX_OBJECT_HEIGHT: f32 = 26.0;
/// Largest tree crown radius (m).
pub const MAX_CROWN_RADIUS: f32 = 2.4;
/// Side of a traversal grid cell (m).
pub const CELL_SIZE: f32 = 4.0;
/// Blocks of scenery generated around the path's bounding box, in each direction.
const REGION_MARGIN_BLOCKS: i32 = 3;
/// Rays stop after this camera depth (m); beyond it is ground or sky.
pub const FAR_DEPTH: f32 = 600.0;
/// Smallest accepted ray parameter (avoids self-hits).
const T_EPS: f32 = 1e-3;
/// Lambert shading: ambient term and sun direction (unit, pointing to the sun; Y down so up is -Y).
const AMBIENT: f32 = 0.55;
const DIFFUSE: f32 = 0.45;
const SUN: Vec3 = Vec3::new(0.3841, -0.7682, 0.5121);

/// Facade texture family.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FacadeStyle {
    /// Plaster: low-frequency mottling.
    Plaster,
    /// Brick courses with mortar joints.
    Brick,
    /// Large cladding panels with joints.
    Panels,
}

/// Surface appearance of a primitive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Material {
    /// A building: wall colour, window colour, storey height, window pitch and relative window size.
    Facade {
        wall: [f32; 3],
        window: [f32; 3],
        /// `1 / storey height` (1/m).
        inv_storey: f32,
        /// `1 / window pitch` (1/m).
        inv_pitch: f32,
        win_w: f32,
        win_h: f32,
        style: FacadeStyle,
        seed: u32,
    },
    /// Painted car body.
    CarBody { paint: [f32; 3], seed: u32 },
    /// Car cabin: glass band over the body colour.
    CarCabin { paint: [f32; 3], seed: u32 },
    /// Tyres and underbody.
    Tyre,
    /// Metal pole.
    Pole,
    /// Tree trunk bark.
    Bark { seed: u32 },
    /// Tree crown.
    Foliage { tint: [f32; 3], seed: u32 },
}

/// Geometry of a primitive (world frame, metres; Y down, so `y_top < y_bottom`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// Axis-aligned box.
    Cuboid { min: Vec3, max: Vec3 },
    /// Vertical cylinder around (cx, cz) between heights `y_top < y_bottom` (no caps).
    Cylinder {
        cx: f32,
        cz: f32,
        r: f32,
        y_top: f32,
        y_bottom: f32,
    },
    /// Sphere.
    Sphere { c: Vec3, r: f32 },
    /// Box with vertical sides turned about the Y axis: centre `(cx, cz)`, unit local x axis `(ax, az)`
    /// in X-Z (local z is `(-az, ax)`), half extents `hx, hz`, between heights `y_top < y_bottom`.
    OBox {
        cx: f32,
        cz: f32,
        ax: f32,
        az: f32,
        hx: f32,
        hz: f32,
        y_top: f32,
        y_bottom: f32,
    },
}

/// A shape with its material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prim {
    pub shape: Shape,
    pub material: Material,
    /// World Y of the ground under the object (heights in its texture are measured from here).
    pub base: f32,
}

/// What a ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Surface {
    /// Nothing within [`FAR_DEPTH`] below the horizon or above the objects: the sky.
    Sky,
    /// The ground (road, sidewalk or block interior): the plane `Y = 0` of the grid world (cell 0) or
    /// the height-field patch of traversal cell `c` of a world built along a path.
    Ground(u32),
    /// Primitive number `i` of [`Scene::prims`].
    Object(u32),
}

/// A ray hit: the ray parameter `t` (camera z-depth for rays `d = R (x_n, y_n, 1)`), point and normal.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub t: f32,
    pub surface: Surface,
    pub point: Vec3,
    pub normal: Vec3,
}

/// The scene: primitives and their 2-D traversal grid (compressed rows: `cells[c].start..cells[c].end`
/// index `cell_items`).
#[derive(Debug, Clone)]
pub struct Scene {
    pub prims: Vec<Prim>,
    /// The shapes of `prims`, apart (the traversal touches only these: cache-friendlier).
    shapes: Vec<Shape>,
    origin_x: f32,
    origin_z: f32,
    nx: i32,
    nz: i32,
    cells: Vec<Cell>,
    /// Per cell, the Y above which a ray meets nothing in it: the smaller of the cell's object top and,
    /// over a height field, its highest ground vertex (the traversal's one-load early-out).
    skip_y: Vec<f32>,
    cell_items: Vec<u32>,
    /// The top Y ([`shape_top`]) of each `cell_items` entry's primitive, beside it.
    item_top: Vec<f32>,
    ground_seed: u32,
    /// The ground of a world built along a driven path (`None`: the grid world's plane `Y = 0`); its
    /// vertex grid is this scene's traversal grid.
    field: Option<Box<GroundField>>,
}

/// One traversal grid cell: the Y of the highest point of its objects (most negative Y; 0 for empty
/// cells) and its range `start..end` of `Scene::cell_items` (together, so a cell visit reads one line).
#[derive(Debug, Clone, Copy)]
struct Cell {
    top: f32,
    start: u32,
    end: u32,
}

pub(crate) fn rand_colour(rng: &mut ChaCha8Rng, lo: [f32; 3], hi: [f32; 3]) -> [f32; 3] {
    [
        rng.gen_range(lo[0]..hi[0]),
        rng.gen_range(lo[1]..hi[1]),
        rng.gen_range(lo[2]..hi[2]),
    ]
}

/// The wall palette: earthy, grey and pastel facade colours.
const WALL_PALETTE: [[f32; 3]; 8] = [
    [0.72, 0.62, 0.50],
    [0.62, 0.36, 0.28],
    [0.80, 0.78, 0.70],
    [0.55, 0.56, 0.58],
    [0.78, 0.70, 0.52],
    [0.50, 0.42, 0.36],
    [0.70, 0.74, 0.78],
    [0.84, 0.66, 0.56],
];

impl Scene {
    /// Builds the scenery around the street-grid intersections `(i, j)` the path visits.
    ///
    /// Every block within [`REGION_MARGIN_BLOCKS`] of the visited intersections' bounding box gets
    /// buildings along its four sides; every street segment there gets trees, poles and parked cars.
    /// Deterministic for a given RNG state.
    pub fn generate(visited: &[(i32, i32)], rng: &mut ChaCha8Rng) -> Self {
        let (mut i0, mut i1, mut j0, mut j1) = (0, 0, 0, 0);
        for &(i, j) in visited {
            i0 = i0.min(i);
            i1 = i1.max(i);
            j0 = j0.min(j);
            j1 = j1.max(j);
        }
        let (i0, i1) = (i0 - REGION_MARGIN_BLOCKS, i1 + REGION_MARGIN_BLOCKS);
        let (j0, j1) = (j0 - REGION_MARGIN_BLOCKS, j1 + REGION_MARGIN_BLOCKS);
        let mut prims = Vec::new();
        for bi in i0..i1 {
            for bj in j0..j1 {
                add_block(&mut prims, bi, bj, rng);
            }
        }
        // Street furniture along street segments: along X at z = j P (x in [iP, (i+1)P]) and along Z.
        for i in i0..i1 {
            for j in j0..=j1 {
                add_street_furniture(&mut prims, i, j, true, rng);
            }
        }
        for i in i0..=i1 {
            for j in j0..j1 {
                add_street_furniture(&mut prims, i, j, false, rng);
            }
        }
        let ground_seed = rng.r#gen::<u32>();
        Self::from_prims(prims, ground_seed)
    }

    /// Bins primitives into the traversal grid (the grid world: flat ground `Y = 0`).
    pub fn from_prims(prims: Vec<Prim>, ground_seed: u32) -> Self {
        let mut lo = (f32::INFINITY, f32::INFINITY);
        let mut hi = (f32::NEG_INFINITY, f32::NEG_INFINITY);
        for p in &prims {
            let (x0, z0, x1, z1) = xz_bounds(&p.shape);
            lo = (lo.0.min(x0), lo.1.min(z0));
            hi = (hi.0.max(x1), hi.1.max(z1));
        }
        if prims.is_empty() {
            lo = (0.0, 0.0);
            hi = (CELL_SIZE, CELL_SIZE);
        }
        let nx = (((hi.0 - lo.0) / CELL_SIZE).ceil() as i32).max(1);
        let nz = (((hi.1 - lo.1) / CELL_SIZE).ceil() as i32).max(1);
        Self::build(prims, ground_seed, lo, nx, nz, None)
    }

    /// A scene over a height-field ground: the traversal grid is the field's vertex grid (cells of
    /// [`CELL_SIZE`] from `field.origin`); objects outside it are binned into its border cells.
    pub fn with_field(prims: Vec<Prim>, ground_seed: u32, field: GroundField) -> Self {
        let (lo, nx, nz) = (field.origin, field.nx, field.nz);
        Self::build(prims, ground_seed, lo, nx, nz, Some(Box::new(field)))
    }

    fn build(
        prims: Vec<Prim>,
        ground_seed: u32,
        lo: (f32, f32),
        nx: i32,
        nz: i32,
        field: Option<Box<GroundField>>,
    ) -> Self {
        let bounds: Vec<(f32, f32, f32, f32)> = prims.iter().map(|p| xz_bounds(&p.shape)).collect();
        let cell_of = |x: f32, z: f32| -> (i32, i32) {
            (
                ifloor((x - lo.0) / CELL_SIZE).clamp(0, nx - 1),
                ifloor((z - lo.1) / CELL_SIZE).clamp(0, nz - 1),
            )
        };
        let ncell = (nx * nz) as usize;
        let mut counts = vec![0u32; ncell + 1];
        let ranges: Vec<(i32, i32, i32, i32)> = bounds
            .iter()
            .map(|&(x0, z0, x1, z1)| {
                let (a, b) = cell_of(x0, z0);
                let (c, d) = cell_of(x1, z1);
                (a, b, c, d)
            })
            .collect();
        // An oriented box is listed only in the cells its rectangle (grown by a margin) overlaps, not in
        // every cell of its axis-aligned bounds; the grid's border cells keep whatever is clamped into
        // them.
        let covers = |p: usize, ix: i32, iz: i32| -> bool {
            if ix == 0 || iz == 0 || ix == nx - 1 || iz == nz - 1 {
                return true;
            }
            let x0 = lo.0 + ix as f32 * CELL_SIZE;
            let z0 = lo.1 + iz as f32 * CELL_SIZE;
            obox_meets_square(&prims[p].shape, x0, z0)
        };
        for (p, &(a, b, c, d)) in ranges.iter().enumerate() {
            for iz in b..=d {
                for ix in a..=c {
                    if covers(p, ix, iz) {
                        counts[(iz * nx + ix) as usize + 1] += 1;
                    }
                }
            }
        }
        for k in 1..=ncell {
            counts[k] += counts[k - 1];
        }
        let mut fill = counts.clone();
        let mut items = vec![0u32; counts[ncell] as usize];
        for (p, &(a, b, c, d)) in ranges.iter().enumerate() {
            for iz in b..=d {
                for ix in a..=c {
                    if covers(p, ix, iz) {
                        let cell = (iz * nx + ix) as usize;
                        items[fill[cell] as usize] = p as u32;
                        fill[cell] += 1;
                    }
                }
            }
        }
        let shapes: Vec<Shape> = prims.iter().map(|p| p.shape).collect();
        let mut cell_top = vec![
            if field.is_some() {
                f32::INFINITY
            } else {
                0.0f32
            };
            ncell
        ];
        for (c, top) in cell_top.iter_mut().enumerate() {
            for &p in &items[counts[c] as usize..counts[c + 1] as usize] {
                *top = top.min(shape_top(&shapes[p as usize]));
            }
        }
        let item_top = items
            .iter()
            .map(|&p| shape_top(&shapes[p as usize]))
            .collect();
        let skip_y = match &field {
            Some(f) => cell_top
                .iter()
                .zip(&f.cell_min)
                .map(|(&t, &g)| t.min(g))
                .collect(),
            None => cell_top.clone(),
        };
        Self {
            prims,
            shapes,
            skip_y,
            origin_x: lo.0,
            origin_z: lo.1,
            nx,
            nz,
            cells: (0..ncell)
                .map(|c| Cell {
                    top: cell_top[c],
                    start: counts[c],
                    end: counts[c + 1],
                })
                .collect(),
            cell_items: items,
            item_top,
            ground_seed,
            field,
        }
    }

    /// Ground Y at `(x, z)` (`0` for the grid world's plane).
    #[cfg_attr(not(test), allow(dead_code))]
    pub fn ground_height(&self, x: f32, z: f32) -> f32 {
        self.field.as_ref().map_or(0.0, |f| f.height(x, z))
    }

    /// Nearest hit of the ray `o + t d`, `t > 0` (`d` need not be unit; `t` is in units of `d`).
    ///
    /// Ground: `t = -o_y / d_y` for `d_y > 0`. Objects: 2-D grid traversal in X-Z, stopping at the first
    /// cell whose exit lies beyond the nearest hit so far, or at the ground / object-ceiling / far limit.
    pub fn trace(&self, o: Vec3, d: Vec3) -> Hit {
        if let Some(field) = &self.field {
            return self.trace_field(field, o, d);
        }
        let mut t_end = FAR_DEPTH;
        let mut ground = false;
        if d.y > 1e-9 {
            let tg = -o.y / d.y;
            if tg < t_end {
                t_end = tg;
                ground = true;
            }
        } else if d.y < -1e-9 {
            t_end = t_end.min((-MAX_OBJECT_HEIGHT - o.y) / d.y);
        }
        let mut best_t = t_end;
        let mut best: Option<u32> = None;

        let safe = |v: f32| {
            if v.abs() < 1e-12 {
                1e-12f32.copysign(v)
            } else {
                v
            }
        };
        let inv = Vec3::new(1.0 / safe(d.x), 1.0 / safe(d.y), 1.0 / safe(d.z));
        let gx = (o.x - self.origin_x) / CELL_SIZE;
        let gz = (o.z - self.origin_z) / CELL_SIZE;
        let mut ix = ifloor(gx);
        let mut iz = ifloor(gz);
        if ix >= 0 && iz >= 0 && ix < self.nx && iz < self.nz {
            let step_x = if d.x >= 0.0 { 1 } else { -1 };
            let step_z = if d.z >= 0.0 { 1 } else { -1 };
            let dtx = (CELL_SIZE * inv.x).abs();
            let dtz = (CELL_SIZE * inv.z).abs();
            let bx = self.origin_x + (ix + i32::from(step_x > 0)) as f32 * CELL_SIZE;
            let bz = self.origin_z + (iz + i32::from(step_z > 0)) as f32 * CELL_SIZE;
            let mut tnx = (bx - o.x) * inv.x;
            let mut tnz = (bz - o.z) * inv.z;
            let mut t_enter = 0.0f32;
            let down = d.y > 0.0;
            loop {
                let cell = (iz * self.nx + ix) as usize;
                let t_exit = fmin(tnx, tnz);
                // Skip the cell's objects when the ray passes above all of them: its lowest point in
                // the cell (at exit going down, at entry going up) is higher than the cell's top.
                let y_low = o.y + if down { t_exit } else { t_enter } * d.y;
                let c = self.cells[cell];
                if y_low >= c.top {
                    for &p in &self.cell_items[c.start as usize..c.end as usize] {
                        if let Some(t) = hit_t(&self.shapes[p as usize], o, d, inv, best_t) {
                            best_t = t;
                            best = Some(p);
                        }
                    }
                }
                if best.is_some() && best_t <= t_exit || t_exit >= t_end {
                    break;
                }
                t_enter = t_exit;
                if tnx < tnz {
                    ix += step_x;
                    tnx += dtx;
                    if ix < 0 || ix >= self.nx {
                        break;
                    }
                } else {
                    iz += step_z;
                    tnz += dtz;
                    if iz < 0 || iz >= self.nz {
                        break;
                    }
                }
            }
        }
        // The normal of the nearest hit only (the same arithmetic as in the loop, so the same `t`).
        let best = best.and_then(|p| {
            intersect(&self.shapes[p as usize], o, d, inv, f32::INFINITY).map(|(_, n)| (p, n))
        });
        match best {
            Some((p, n)) => Hit {
                t: best_t,
                surface: Surface::Object(p),
                point: o + d * best_t,
                normal: n,
            },
            None if ground => Hit {
                t: t_end,
                surface: Surface::Ground(0),
                point: o + d * t_end,
                normal: Vec3::new(0.0, -1.0, 0.0),
            },
            None => Hit {
                t: f32::INFINITY,
                surface: Surface::Sky,
                point: o,
                normal: Vec3::default(),
            },
        }
    }

    /// [`Scene::trace`] over a height-field ground: one 2-D traversal of the grid tests, cell by cell,
    /// the cell's objects and its bilinear ground patch (solved exactly, [`GroundField::patch_hit`]);
    /// beyond the grid the ground is the plane `Y = field.far_y` (the field's border height).
    fn trace_field(&self, field: &GroundField, o: Vec3, d: Vec3) -> Hit {
        let mut t_end = FAR_DEPTH;
        if d.y < -1e-9 {
            t_end = t_end.min((field.ceiling - o.y) / d.y);
        }
        let mut best_t = t_end;
        let mut best: Option<Surface> = None;
        let safe = |v: f32| {
            if v.abs() < 1e-12 {
                1e-12f32.copysign(v)
            } else {
                v
            }
        };
        let inv = Vec3::new(1.0 / safe(d.x), 1.0 / safe(d.y), 1.0 / safe(d.z));
        let gx = (o.x - self.origin_x) / CELL_SIZE;
        let gz = (o.z - self.origin_z) / CELL_SIZE;
        let mut ix = ifloor(gx);
        let mut iz = ifloor(gz);
        let mut t_enter = 0.0f32;
        if ix >= 0 && iz >= 0 && ix < self.nx && iz < self.nz {
            let step_x = if d.x >= 0.0 { 1 } else { -1 };
            let step_z = if d.z >= 0.0 { 1 } else { -1 };
            let dtx = (CELL_SIZE * inv.x).abs();
            let dtz = (CELL_SIZE * inv.z).abs();
            let bx = self.origin_x + (ix + i32::from(step_x > 0)) as f32 * CELL_SIZE;
            let bz = self.origin_z + (iz + i32::from(step_z > 0)) as f32 * CELL_SIZE;
            let mut tnx = (bx - o.x) * inv.x;
            let mut tnz = (bz - o.z) * inv.z;
            let down = d.y > 0.0;
            // The last primitives tested along this ray: one spanning several cells is tested once (a
            // repeated test cannot change the result: `t_max` only falls).
            let mut tested = [u32::MAX; 8];
            let mut n_tested = 0usize;
            let (nx_u, nz_u) = (self.nx as u32, self.nz as u32);
            let mut cell = (iz * self.nx + ix) as usize;
            let (cell_dx, cell_dz) = (step_x as isize, (step_z * self.nx) as isize);
            loop {
                let t_exit = fmin(tnx, tnz);
                let y_low = o.y + if down { t_exit } else { t_enter } * d.y;
                // `y_max <= y_low` below, so a ray above both the objects and the ground of the cell
                // meets nothing there.
                if y_low >= self.skip_y[cell] {
                    let c = self.cells[cell];
                    if y_low >= c.top {
                        let (s0, s1) = (c.start as usize, c.end as usize);
                        for (&p, &top) in self.cell_items[s0..s1].iter().zip(&self.item_top[s0..s1])
                        {
                            // Above this object all through the cell: no hit of it in this cell,
                            // and a hit elsewhere lies in a cell that lists it too (and is not
                            // skipped there), so the object is not marked as tested.
                            if y_low < top - ITEM_Y_MARGIN {
                                continue;
                            }
                            if tested.contains(&p) {
                                continue;
                            }
                            tested[n_tested % tested.len()] = p;
                            n_tested += 1;
                            let shape = &self.shapes[p as usize];
                            if line_misses_obox(shape, o, d) {
                                continue;
                            }
                            if let Some(t) = hit_t(shape, o, d, inv, best_t) {
                                best_t = t;
                                best = Some(Surface::Object(p));
                            }
                        }
                    }
                    let t_hi = fmin(t_exit, best_t);
                    let y_max = o.y + if down { t_hi } else { t_enter } * d.y;
                    if y_max >= field.cell_min[cell]
                        && let Some(t) = field.patch_hit(ix, iz, o, d, t_enter, t_hi)
                    {
                        best_t = t;
                        best = Some(Surface::Ground(cell as u32));
                    }
                }
                // `best_t <= t_end`, and `best_t == t_end` while nothing is hit, so this is
                // "a hit within this cell, or the end reached".
                if t_exit >= best_t {
                    break;
                }
                t_enter = t_exit;
                // The next cell, without a branch (the step's direction is hard to predict): the
                // same additions as a branching step, selected.
                let step_along_x = tnx < tnz;
                tnx = if step_along_x { tnx + dtx } else { tnx };
                tnz = if step_along_x { tnz } else { tnz + dtz };
                ix += if step_along_x { step_x } else { 0 };
                iz += if step_along_x { 0 } else { step_z };
                cell = cell.wrapping_add_signed(if step_along_x { cell_dx } else { cell_dz });
                if ix as u32 >= nx_u || iz as u32 >= nz_u {
                    break;
                }
            }
        }
        if best.is_none() && d.y > 1e-9 {
            // Beyond the grid: the plane at the border height.
            let t = (field.far_y - o.y) / d.y;
            if t >= t_enter && t < best_t {
                best_t = t;
                best = Some(Surface::Ground(u32::MAX));
            }
        }
        match best {
            Some(Surface::Object(p)) => {
                let n = intersect(&self.shapes[p as usize], o, d, inv, f32::INFINITY)
                    .map_or(Vec3::new(0.0, -1.0, 0.0), |(_, n)| n);
                Hit {
                    t: best_t,
                    surface: Surface::Object(p),
                    point: o + d * best_t,
                    normal: n,
                }
            }
            Some(Surface::Ground(c)) => {
                let point = o + d * best_t;
                Hit {
                    t: best_t,
                    surface: Surface::Ground(c),
                    point,
                    normal: field.normal(c, point),
                }
            }
            _ => Hit {
                t: f32::INFINITY,
                surface: Surface::Sky,
                point: o,
                normal: Vec3::default(),
            },
        }
    }

    /// The hit of ray `o + t d` on one given surface only (no traversal): the ground plane, the sky, or
    /// one primitive; `None` when the ray misses it. Used for samples whose neighbouring pixel centres
    /// all see that surface (see `render`).
    pub fn trace_surface(&self, o: Vec3, d: Vec3, surface: Surface) -> Option<Hit> {
        match surface {
            Surface::Sky => Some(Hit {
                t: f32::INFINITY,
                surface,
                point: o,
                normal: Vec3::default(),
            }),
            Surface::Ground(c) => {
                if let Some(field) = &self.field {
                    return field.hit_cell(c, o, d);
                }
                (d.y > 1e-9).then(|| {
                    let t = -o.y / d.y;
                    Hit {
                        t,
                        surface,
                        point: o + d * t,
                        normal: Vec3::new(0.0, -1.0, 0.0),
                    }
                })
            }
            Surface::Object(p) => {
                let safe = |v: f32| {
                    if v.abs() < 1e-12 {
                        1e-12f32.copysign(v)
                    } else {
                        v
                    }
                };
                let shape = &self.shapes[p as usize];
                // Only boxes use the reciprocals of `d.x` and `d.z` (oriented boxes and cylinders
                // their own, spheres none): the divisions that are needed, with the same values.
                let inv = match shape {
                    Shape::Cuboid { .. } => {
                        Vec3::new(1.0 / safe(d.x), 1.0 / safe(d.y), 1.0 / safe(d.z))
                    }
                    Shape::OBox { .. } => Vec3::new(0.0, 1.0 / safe(d.y), 0.0),
                    Shape::Cylinder { .. } | Shape::Sphere { .. } => Vec3::default(),
                };
                intersect(shape, o, d, inv, FAR_DEPTH).map(|(t, n)| Hit {
                    t,
                    surface,
                    point: o + d * t,
                    normal: n,
                })
            }
        }
    }

    /// Linear RGB of a hit seen along direction `d` (Lambertian, so view-independent), sky for misses.
    pub fn colour(&self, hit: &Hit, d: Vec3) -> [f32; 3] {
        let albedo = match hit.surface {
            Surface::Sky => return sky(d),
            Surface::Ground(_) => match &self.field {
                None => {
                    let (along, lat, crossing) = street_coords(hit.point.x, hit.point.z);
                    ground_albedo(
                        along,
                        lat,
                        crossing,
                        hit.point.x,
                        hit.point.z,
                        self.ground_seed,
                    )
                }
                Some(f) => match f.roads.street_coords(hit.point.x, hit.point.z) {
                    Some((along, lat, crossing)) => ground_albedo(
                        along,
                        lat,
                        crossing,
                        hit.point.x,
                        hit.point.z,
                        self.ground_seed,
                    ),
                    None => block_albedo(hit.point.x, hit.point.z, self.ground_seed),
                },
            },
            Surface::Object(p) => {
                let prim = &self.prims[p as usize];
                object_albedo(prim, hit.point, hit.normal)
            }
        };
        let lambert = AMBIENT + DIFFUSE * hit.normal.dot(SUN).max(0.0);
        [
            albedo[0] * lambert,
            albedo[1] * lambert,
            albedo[2] * lambert,
        ]
    }
}

/// `max` without NaN handling (compiles to one `maxss`).
#[inline(always)]
fn fmax(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// `min` without NaN handling.
#[inline(always)]
fn fmin(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// Y of the highest point of a shape (most negative).
fn shape_top(s: &Shape) -> f32 {
    match *s {
        Shape::Cuboid { min, .. } => min.y,
        Shape::Cylinder { y_top, .. } => y_top,
        Shape::Sphere { c, r } => c.y - r,
        Shape::OBox { y_top, .. } => y_top,
    }
}

/// Margin (m) of the traversal's per-object height test (rounding of the ray's height is far below).
const ITEM_Y_MARGIN: f32 = 1e-3;

/// Whether the ray's line in X-Z passes an oriented box's rectangle by more than about 1 cm (then
/// [`hit_t`] cannot hit it: its slabs do not overlap); `false` for every other shape. Separating axis:
/// the line's normal `n = (-d_z, d_x)`, distance `|n . (c - o)|` against the rectangle's reach
/// `h_x |n . a| + h_z |n . b|` (both scaled by `|n|`).
#[inline(always)]
fn line_misses_obox(s: &Shape, o: Vec3, d: Vec3) -> bool {
    let Shape::OBox {
        cx,
        cz,
        ax,
        az,
        hx,
        hz,
        ..
    } = *s
    else {
        return false;
    };
    let (nx, nz) = (-d.z, d.x);
    let dist = (nx * (cx - o.x) + nz * (cz - o.z)).abs();
    let reach = hx * (nx * ax + nz * az).abs() + hz * (nz * ax - nx * az).abs();
    dist > reach * 1.0001 + 1e-2 * (nx.abs() + nz.abs())
}

/// Whether a shape may touch the traversal cell with corner `(x0, z0)`: for an oriented box, whether
/// its rectangle grown by 5 cm overlaps the cell's square (separating axes; the square's own axes are
/// those of the box's axis-aligned bounds, already overlapping); `true` for every other shape.
fn obox_meets_square(s: &Shape, x0: f32, z0: f32) -> bool {
    const MARGIN: f32 = 0.05;
    let Shape::OBox {
        cx,
        cz,
        ax,
        az,
        hx,
        hz,
        ..
    } = *s
    else {
        return true;
    };
    let corners = [
        (x0 - cx, z0 - cz),
        (x0 + CELL_SIZE - cx, z0 - cz),
        (x0 - cx, z0 + CELL_SIZE - cz),
        (x0 + CELL_SIZE - cx, z0 + CELL_SIZE - cz),
    ];
    for (ux, uz, h) in [(ax, az, hx), (-az, ax, hz)] {
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for &(px, pz) in &corners {
            let v = px * ux + pz * uz;
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if lo > h + MARGIN || hi < -h - MARGIN {
            return false;
        }
    }
    true
}

/// X-Z footprint `(x0, z0, x1, z1)` of a shape.
fn xz_bounds(s: &Shape) -> (f32, f32, f32, f32) {
    match *s {
        Shape::Cuboid { min, max } => (min.x, min.z, max.x, max.z),
        Shape::Cylinder { cx, cz, r, .. } => (cx - r, cz - r, cx + r, cz + r),
        Shape::Sphere { c, r } => (c.x - r, c.z - r, c.x + r, c.z + r),
        Shape::OBox {
            cx,
            cz,
            ax,
            az,
            hx,
            hz,
            ..
        } => {
            let ex = hx * ax.abs() + hz * az.abs();
            let ez = hx * az.abs() + hz * ax.abs();
            (cx - ex, cz - ez, cx + ex, cz + ez)
        }
    }
}

/// Ray parameter of the ray-shape intersection nearer than `t_max` (no normal: the traversal's inner
/// loop; [`intersect`] gives the normal of the winner with the same arithmetic, so the same `t`).
#[inline(always)]
fn hit_t(s: &Shape, o: Vec3, d: Vec3, inv: Vec3, t_max: f32) -> Option<f32> {
    match *s {
        Shape::Cuboid { min, max } => {
            let (t0x, t1x) = ((min.x - o.x) * inv.x, (max.x - o.x) * inv.x);
            let (t0y, t1y) = ((min.y - o.y) * inv.y, (max.y - o.y) * inv.y);
            let (t0z, t1z) = ((min.z - o.z) * inv.z, (max.z - o.z) * inv.z);
            let tn = fmax(fmax(fmin(t0x, t1x), fmin(t0y, t1y)), fmin(t0z, t1z));
            let tf = fmin(fmin(fmax(t0x, t1x), fmax(t0y, t1y)), fmax(t0z, t1z));
            (tn <= tf && tn > T_EPS && tn < t_max).then_some(tn)
        }
        Shape::Cylinder {
            cx,
            cz,
            r,
            y_top,
            y_bottom,
        } => {
            let (ox, oz) = (o.x - cx, o.z - cz);
            let a = d.x * d.x + d.z * d.z;
            if a < 1e-12 {
                return None;
            }
            let b = ox * d.x + oz * d.z;
            let c = ox * ox + oz * oz - r * r;
            let disc = b * b - a * c;
            if disc < 0.0 {
                return None;
            }
            let t = (-b - disc.sqrt()) / a;
            if t <= T_EPS || t >= t_max {
                return None;
            }
            let y = o.y + t * d.y;
            (y >= y_top && y <= y_bottom).then_some(t)
        }
        Shape::OBox {
            cx,
            cz,
            ax,
            az,
            hx,
            hz,
            y_top,
            y_bottom,
        } => {
            let (t0x, t1x, t0z, t1z, _, _) = obox_slabs(cx, cz, ax, az, hx, hz, o, d);
            let (t0y, t1y) = ((y_top - o.y) * inv.y, (y_bottom - o.y) * inv.y);
            let tn = fmax(fmax(fmin(t0x, t1x), fmin(t0y, t1y)), fmin(t0z, t1z));
            let tf = fmin(fmin(fmax(t0x, t1x), fmax(t0y, t1y)), fmax(t0z, t1z));
            (tn <= tf && tn > T_EPS && tn < t_max).then_some(tn)
        }
        Shape::Sphere { c, r } => {
            let oc = o - c;
            let a = d.dot(d);
            let b = oc.dot(d);
            let cc = oc.dot(oc) - r * r;
            let disc = b * b - a * cc;
            if disc < 0.0 {
                return None;
            }
            let t = (-b - disc.sqrt()) / a;
            (t > T_EPS && t < t_max).then_some(t)
        }
    }
}

/// The local x and z slab entry/exit parameters of an oriented box for the ray `o + t d`, and the
/// ray direction's local x and z components: local `x = (p - c) . a`, `z = (p - c) . (-a_z, a_x)`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn obox_slabs(
    cx: f32,
    cz: f32,
    ax: f32,
    az: f32,
    hx: f32,
    hz: f32,
    o: Vec3,
    d: Vec3,
) -> (f32, f32, f32, f32, f32, f32) {
    let (px, pz) = (o.x - cx, o.z - cz);
    let (ox, oz) = (px * ax + pz * az, pz * ax - px * az);
    let (dx, dz) = (d.x * ax + d.z * az, d.z * ax - d.x * az);
    let safe = |v: f32| {
        if v.abs() < 1e-12 {
            1e-12f32.copysign(v)
        } else {
            v
        }
    };
    let (ix, iz) = (1.0 / safe(dx), 1.0 / safe(dz));
    (
        (-hx - ox) * ix,
        (hx - ox) * ix,
        (-hz - oz) * iz,
        (hz - oz) * iz,
        dx,
        dz,
    )
}

/// Ray-shape intersection nearer than `t_max`: `(t, outward unit normal)`. The ray parameter is
/// [`hit_t`]'s (so the traversal and the shading agree on it); the normal is derived from it.
#[inline(always)]
fn intersect(s: &Shape, o: Vec3, d: Vec3, inv: Vec3, t_max: f32) -> Option<(f32, Vec3)> {
    let t = hit_t(s, o, d, inv, t_max)?;
    let n = match *s {
        Shape::Cuboid { min, max } => {
            // The entry face is the slab whose near plane gives `t`.
            if t == fmin((min.x - o.x) * inv.x, (max.x - o.x) * inv.x) {
                Vec3::new(-d.x.signum(), 0.0, 0.0)
            } else if t == fmin((min.y - o.y) * inv.y, (max.y - o.y) * inv.y) {
                Vec3::new(0.0, -d.y.signum(), 0.0)
            } else {
                Vec3::new(0.0, 0.0, -d.z.signum())
            }
        }
        Shape::Cylinder { cx, cz, r, .. } => {
            let inv_r = 1.0 / r;
            Vec3::new(
                (o.x - cx + t * d.x) * inv_r,
                0.0,
                (o.z - cz + t * d.z) * inv_r,
            )
        }
        Shape::Sphere { c, r } => ((o - c) + d * t) * (1.0 / r),
        Shape::OBox {
            cx,
            cz,
            ax,
            az,
            hx,
            hz,
            y_top,
            y_bottom,
        } => {
            let (t0x, t1x, _, _, dx, dz) = obox_slabs(cx, cz, ax, az, hx, hz, o, d);
            if t == fmin(t0x, t1x) {
                let s = -dx.signum();
                Vec3::new(s * ax, 0.0, s * az)
            } else if t == fmin((y_top - o.y) * inv.y, (y_bottom - o.y) * inv.y) {
                Vec3::new(0.0, -d.y.signum(), 0.0)
            } else {
                let s = -dz.signum();
                Vec3::new(-s * az, 0.0, s * ax)
            }
        }
    };
    Some((t, n))
}

/// Sky radiance: a smooth gradient from a pale horizon to a blue zenith (the only untextured surface).
fn sky(d: Vec3) -> [f32; 3] {
    let e = (-d.y / d.norm()).clamp(0.0, 1.0);
    let horizon = [0.80, 0.84, 0.88];
    let zenith = [0.45, 0.60, 0.82];
    [
        horizon[0] + (zenith[0] - horizon[0]) * e,
        horizon[1] + (zenith[1] - horizon[1]) * e,
        horizon[2] + (zenith[2] - horizon[2]) * e,
    ]
}

/// Street-local coordinates of a ground point: `(along, lateral)` for the nearest street centreline, and
/// whether the point lies where two carriageways cross (no lane markings there).
fn street_coords(x: f32, z: f32) -> (f32, f32, bool) {
    const INV_PITCH: f32 = 1.0 / BLOCK_PITCH;
    let dz = z - (z * INV_PITCH + 0.5).ffloor() * BLOCK_PITCH; // lateral offset from an X-street
    let dx = x - (x * INV_PITCH + 0.5).ffloor() * BLOCK_PITCH; // lateral offset from a Z-street
    let crossing = dz.abs() < ROAD_HALF_WIDTH && dx.abs() < ROAD_HALF_WIDTH;
    if dz.abs() <= dx.abs() {
        (x, dz, crossing)
    } else {
        (z, dx, crossing)
    }
}

/// Albedo of the ground at `(x, z)` with street coordinates `(along, lat)` (m along and across the
/// nearest street centreline; `crossing`: where carriageways cross, no markings): asphalt with lane
/// markings, curbs, paved sidewalks, grass and gravel beyond.
pub(crate) fn ground_albedo(
    along: f32,
    lat: f32,
    crossing: bool,
    x: f32,
    z: f32,
    seed: u32,
) -> [f32; 3] {
    let a = lat.abs();
    if a < ROAD_HALF_WIDTH - CURB_WIDTH {
        // Asphalt: coarse patches and fine grain.
        let g = 0.26
            + 0.10 * value2(x * 0.7, z * 0.7, seed)
            + 0.12 * value2(x * 9.0, z * 9.0, seed ^ 1);
        let mut c = [g, g, g * 1.03];
        if !crossing {
            let centre = a < MARK_WIDTH * 0.5 && along.rem_euclid(DASH_PERIOD) < DASH_LEN;
            let edge = (a - EDGE_LINE_OFFSET).abs() < MARK_WIDTH * 0.5;
            if centre || edge {
                let w = 0.78 + 0.12 * value2(x * 5.0, z * 5.0, seed ^ 2);
                c = [w, w, w * 0.95];
            }
        }
        c
    } else if a < ROAD_HALF_WIDTH {
        let g = 0.62 + 0.15 * value2(x * 6.0, z * 6.0, seed ^ 4);
        [g, g, g * 0.97]
    } else if a < CORRIDOR_HALF_WIDTH {
        // Paving tiles: per-tile tone, grout lines, fine grain.
        const INV_TILE: f32 = 1.0 / TILE;
        let (tu, tv) = (x * INV_TILE, z * INV_TILE);
        let (fu, fv) = (tu - tu.ffloor(), tv - tv.ffloor());
        let grout = fu < GROUT / TILE || fv < GROUT / TILE;
        let tone = hash2(ifloor(tu), ifloor(tv), seed ^ 5);
        let g = if grout {
            0.30
        } else {
            0.48 + 0.14 * tone + 0.08 * value2(x * 8.0, z * 8.0, seed ^ 6)
        };
        [g * 1.02, g, g * 0.94]
    } else {
        block_albedo(x, z, seed)
    }
}

/// Albedo of a block interior: grass with dirt patches.
pub(crate) fn block_albedo(x: f32, z: f32, seed: u32) -> [f32; 3] {
    {
        let n = value2(x * 0.5, z * 0.5, seed ^ 7);
        let f = value2(x * 7.0, z * 7.0, seed ^ 8);
        let grass = [0.22 + 0.12 * f, 0.38 + 0.16 * f, 0.14 + 0.06 * f];
        let dirt = [0.42 + 0.1 * f, 0.34 + 0.08 * f, 0.24 + 0.06 * f];
        let m = ((n - 0.35) * 4.0).clamp(0.0, 1.0);
        [
            grass[0] * m + dirt[0] * (1.0 - m),
            grass[1] * m + dirt[1] * (1.0 - m),
            grass[2] * m + dirt[2] * (1.0 - m),
        ]
    }
}

fn scale3(c: [f32; 3], s: f32) -> [f32; 3] {
    [c[0] * s, c[1] * s, c[2] * s]
}

/// Albedo of an object surface at world point `p` with normal `n`.
fn object_albedo(prim: &Prim, p: Vec3, n: Vec3) -> [f32; 3] {
    let height = prim.base - p.y; // metres above the ground under the object
    // Horizontal surface coordinate: along the face for vertical faces.
    let h = if n.x.abs() > 0.5 { p.z } else { p.x };
    match prim.material {
        Material::Facade {
            wall,
            window,
            inv_storey,
            inv_pitch,
            win_w,
            win_h,
            style,
            seed,
        } => {
            if n.y.abs() > 0.5 {
                // Roof.
                let g = 0.25 + 0.2 * fbm2(p.x * 0.8, p.z * 0.8, seed);
                return [g, g * 0.97, g * 0.95];
            }
            let (cu, cv) = (h * inv_pitch, height * inv_storey);
            let (fu, fv) = (cu - cu.ffloor(), cv - cv.ffloor());
            let floor = ifloor(cv);
            let is_window = (fu - 0.5).abs() < win_w * 0.5 && (fv - 0.55).abs() < win_h * 0.5;
            let frame =
                (fu - 0.5).abs() < win_w * 0.5 + 0.04 && (fv - 0.55).abs() < win_h * 0.5 + 0.04;
            if is_window && floor >= 0 {
                let k = hash2(ifloor(cu), floor, seed);
                let refl = 0.6 + 0.4 * value2(h * 1.5, height * 1.5, seed ^ 9);
                let lit = if k > 0.85 { 1.8 } else { 1.0 };
                return scale3(window, (0.6 + 0.6 * k) * refl * lit);
            }
            if frame {
                return scale3(wall, 1.25);
            }
            // Storey band (cornice) between floors.
            if fv < 0.05 {
                return scale3(wall, 0.75);
            }
            let tex = match style {
                FacadeStyle::Plaster => 0.78 + 0.34 * fbm2(h * 1.3, height * 1.3, seed ^ 10),
                FacadeStyle::Brick => {
                    let irow = ifloor(height * 4.0);
                    let row = irow as f32;
                    let off = if irow & 1 == 0 { 0.0 } else { 0.25 };
                    let bu = (h + off) / 0.5;
                    let mortar = (bu - bu.ffloor()) < 0.08 || (height / 0.25 - row) < 0.15;
                    if mortar {
                        0.65
                    } else {
                        0.85 + 0.3 * hash2(ifloor(bu), irow, seed ^ 11)
                    }
                }
                FacadeStyle::Panels => {
                    let (pu, pv) = (h * (1.0 / 1.5), height);
                    let joint = (pu - pu.ffloor()) < 0.03 || (pv - pv.ffloor()) < 0.04;
                    if joint {
                        0.6
                    } else {
                        0.85 + 0.2 * hash2(ifloor(pu), ifloor(pv), seed ^ 12)
                    }
                }
            };
            let grain = 0.9 + 0.2 * value2(h * 6.0, height * 6.0, seed ^ 13);
            scale3(wall, tex * grain)
        }
        Material::CarBody { paint, seed } => {
            let g = 0.85 + 0.3 * value2(h * 3.0, height * 5.0, seed);
            let trim = (height - 0.55).abs() < 0.04;
            if trim {
                [0.15, 0.15, 0.16]
            } else {
                scale3(paint, g)
            }
        }
        Material::CarCabin { paint, seed } => {
            if n.y.abs() > 0.5 {
                return scale3(paint, 0.9);
            }
            let glass = height > 1.05 && height < 1.4;
            if glass {
                let g = 0.12 + 0.15 * value2(h * 2.0, height * 4.0, seed);
                [g, g * 1.05, g * 1.2]
            } else {
                scale3(paint, 0.9 + 0.2 * value2(h * 3.0, height * 3.0, seed ^ 1))
            }
        }
        Material::Tyre => {
            let g = 0.06 + 0.06 * value2(h * 8.0, height * 8.0, 77);
            [g, g, g]
        }
        Material::Pole => {
            let band = ifloor(height * 2.0) & 1 == 0;
            let g = if band { 0.45 } else { 0.55 } + 0.1 * value2(h * 10.0, height * 4.0, 5);
            [g, g, g * 1.05]
        }
        Material::Bark { seed } => {
            let g = 0.7 + 0.5 * value2((p.x + p.z) * 12.0, height * 2.0, seed);
            [0.30 * g, 0.22 * g, 0.15 * g]
        }
        Material::Foliage { tint, seed } => {
            let f = value3(p.x * 3.0, p.y * 3.0, p.z * 3.0, seed);
            let g = 0.6 + 0.4 * value3(p.x * 9.0, p.y * 9.0, p.z * 9.0, seed ^ 1) + 0.3 * f;
            scale3(tint, g)
        }
    }
}

/// Buildings along the four sides of block `(bi, bj)` (the square between streets `bi`, `bi + 1`,
/// `bj`, `bj + 1`), with random widths, depths, heights, setbacks and gaps.
fn add_block(prims: &mut Vec<Prim>, bi: i32, bj: i32, rng: &mut ChaCha8Rng) {
    let x0 = bi as f32 * BLOCK_PITCH + CORRIDOR_HALF_WIDTH;
    let x1 = (bi + 1) as f32 * BLOCK_PITCH - CORRIDOR_HALF_WIDTH;
    let z0 = bj as f32 * BLOCK_PITCH + CORRIDOR_HALF_WIDTH;
    let z1 = (bj + 1) as f32 * BLOCK_PITCH - CORRIDOR_HALF_WIDTH;
    // A few blocks are open (a park or a car park): only trees, no buildings.
    if rng.gen_bool(0.08) {
        for _ in 0..rng.gen_range(3..8) {
            let cx = rng.gen_range(x0 + 3.0..x1 - 3.0);
            let cz = rng.gen_range(z0 + 3.0..z1 - 3.0);
            add_tree(prims, cx, cz, rng);
        }
        return;
    }
    // side 0: south (z = z0, facing -Z), 1: north, 2: west (x = x0, facing -X), 3: east.
    for side in 0..4 {
        let (lo, hi) = if side < 2 {
            (x0, x1)
        } else {
            (z0 + 12.0, z1 - 12.0)
        };
        let mut s = lo;
        while s < hi - 3.0 {
            if rng.gen_bool(0.22) {
                s += rng.gen_range(2.5..9.0); // gap
                continue;
            }
            let w = rng.gen_range(6.0..16.0f32).min(hi - s);
            let depth = rng.gen_range(8.0..14.0f32);
            let setback = if rng.gen_bool(0.5) {
                0.0
            } else {
                rng.gen_range(0.3..2.0f32)
            };
            let height = rng.gen_range(5.0..(MAX_OBJECT_HEIGHT - 1.0));
            let (min, max) = match side {
                0 => (
                    Vec3::new(s, -height, z0 + setback),
                    Vec3::new(s + w, 0.0, z0 + setback + depth),
                ),
                1 => (
                    Vec3::new(s, -height, z1 - setback - depth),
                    Vec3::new(s + w, 0.0, z1 - setback),
                ),
                2 => (
                    Vec3::new(x0 + setback, -height, s),
                    Vec3::new(x0 + setback + depth, 0.0, s + w),
                ),
                _ => (
                    Vec3::new(x1 - setback - depth, -height, s),
                    Vec3::new(x1 - setback, 0.0, s + w),
                ),
            };
            prims.push(Prim {
                shape: Shape::Cuboid { min, max },
                base: 0.0,
                material: facade_material(rng),
            });
            s += w;
        }
    }
}

/// A random facade material (wall colour and texture, window grid).
pub(crate) fn facade_material(rng: &mut ChaCha8Rng) -> Material {
    let wall = WALL_PALETTE[rng.gen_range(0..WALL_PALETTE.len())];
    let jitter = rng.gen_range(0.85..1.1f32);
    let style = match rng.gen_range(0..3) {
        0 => FacadeStyle::Plaster,
        1 => FacadeStyle::Brick,
        _ => FacadeStyle::Panels,
    };
    Material::Facade {
        wall: scale3(wall, jitter),
        window: rand_colour(rng, [0.12, 0.15, 0.2], [0.25, 0.3, 0.4]),
        inv_storey: 1.0 / rng.gen_range(2.8..3.6f32),
        inv_pitch: 1.0 / rng.gen_range(2.2..3.8f32),
        win_w: rng.gen_range(0.35..0.7),
        win_h: rng.gen_range(0.4..0.65),
        style,
        seed: rng.r#gen(),
    }
}

fn add_tree(prims: &mut Vec<Prim>, cx: f32, cz: f32, rng: &mut ChaCha8Rng) {
    add_tree_at(prims, cx, cz, 0.0, 0.0, rng);
}

/// A tree (bark cylinder and a spherical crown) standing on ground `Y = base` at `(cx, cz)`, its trunk
/// reaching `sink` metres below the ground; crown radius 1.3-2.4 m (the largest, [`MAX_CROWN_RADIUS`]).
pub(crate) fn add_tree_at(
    prims: &mut Vec<Prim>,
    cx: f32,
    cz: f32,
    base: f32,
    sink: f32,
    rng: &mut ChaCha8Rng,
) {
    let trunk_h = rng.gen_range(2.2..3.5f32);
    let crown_r = rng.gen_range(1.3..MAX_CROWN_RADIUS);
    prims.push(Prim {
        shape: Shape::Cylinder {
            cx,
            cz,
            r: rng.gen_range(0.15..0.3),
            y_top: base - (trunk_h + crown_r * 0.5),
            y_bottom: base + sink,
        },
        base,
        material: Material::Bark { seed: rng.r#gen() },
    });
    prims.push(Prim {
        shape: Shape::Sphere {
            c: Vec3::new(cx, base - (trunk_h + crown_r * 0.8), cz),
            r: crown_r,
        },
        base,
        material: Material::Foliage {
            tint: rand_colour(rng, [0.15, 0.32, 0.08], [0.3, 0.5, 0.2]),
            seed: rng.r#gen(),
        },
    });
}

/// Trees, poles and parked cars on both sides of the street segment from intersection `(i, j)` to its
/// neighbour in +X (`along_x`) or +Z.
fn add_street_furniture(
    prims: &mut Vec<Prim>,
    i: i32,
    j: i32,
    along_x: bool,
    rng: &mut ChaCha8Rng,
) {
    let start = if along_x { i } else { j } as f32 * BLOCK_PITCH;
    let centre = if along_x { j } else { i } as f32 * BLOCK_PITCH;
    // (along, lateral) -> world (x, z).
    let world = |a: f32, l: f32| {
        if along_x {
            (a, centre + l)
        } else {
            (centre + l, a)
        }
    };
    let a_lo = start + CORRIDOR_HALF_WIDTH + 2.0;
    let a_hi = start + BLOCK_PITCH - CORRIDOR_HALF_WIDTH - 2.0;
    for side in [-1.0f32, 1.0] {
        // Trees on the sidewalk.
        let mut a = a_lo + rng.gen_range(0.0..6.0);
        while a < a_hi {
            if rng.gen_bool(0.6) {
                let (x, z) = world(a, side * (ROAD_HALF_WIDTH + 1.9));
                add_tree(prims, x, z, rng);
            }
            a += rng.gen_range(8.0..16.0);
        }
        // Poles at the curb.
        let mut a = a_lo + rng.gen_range(0.0..10.0);
        while a < a_hi {
            let (x, z) = world(a, side * (ROAD_HALF_WIDTH + 0.5));
            let h = rng.gen_range(4.5..7.5);
            prims.push(Prim {
                shape: Shape::Cylinder {
                    cx: x,
                    cz: z,
                    r: 0.09,
                    y_top: -h,
                    y_bottom: 0.0,
                },
                base: 0.0,
                material: Material::Pole,
            });
            a += rng.gen_range(18.0..30.0);
        }
        // Parked cars in the parking strip, kept clear of the intersections (turning paths).
        let mut a = start + 16.0 + rng.gen_range(0.0..4.0);
        while a + 4.2 < start + BLOCK_PITCH - 16.0 {
            if rng.gen_bool(0.55) {
                add_car(prims, &world, a, side * (ROAD_HALF_WIDTH - 1.05), rng);
            }
            a += rng.gen_range(5.0..8.0);
        }
    }
}

fn add_car(
    prims: &mut Vec<Prim>,
    world: &dyn Fn(f32, f32) -> (f32, f32),
    a: f32,
    lat: f32,
    rng: &mut ChaCha8Rng,
) {
    let len = rng.gen_range(3.8..4.6f32);
    let half_w = rng.gen_range(0.8..0.92f32);
    let paint = rand_colour(rng, [0.1, 0.1, 0.1], [0.85, 0.85, 0.85]);
    let seed = rng.r#gen();
    let footprint = |a0: f32, a1: f32, l0: f32, l1: f32, y_top: f32, y_bottom: f32| {
        let (xa, za) = world(a0, l0);
        let (xb, zb) = world(a1, l1);
        Shape::Cuboid {
            min: Vec3::new(xa.min(xb), y_top, za.min(zb)),
            max: Vec3::new(xa.max(xb), y_bottom, za.max(zb)),
        }
    };
    prims.push(Prim {
        shape: footprint(
            a + 0.4,
            a + len - 0.4,
            lat - half_w + 0.1,
            lat + half_w - 0.1,
            -0.32,
            0.0,
        ),
        base: 0.0,
        material: Material::Tyre,
    });
    prims.push(Prim {
        shape: footprint(a, a + len, lat - half_w, lat + half_w, -1.0, -0.3),
        base: 0.0,
        material: Material::CarBody { paint, seed },
    });
    let c0 = a + len * 0.25;
    prims.push(Prim {
        shape: footprint(
            c0,
            c0 + len * 0.5,
            lat - half_w + 0.08,
            lat + half_w - 0.08,
            -1.48,
            -1.0,
        ),
        base: 0.0,
        material: Material::CarCabin { paint, seed },
    });
}
