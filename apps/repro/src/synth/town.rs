//! The scene generated around a driven path (`--trajectory kitti`): a street along the whole path
//! ([`RoadNet`], carriageway and sidewalks wherever the path goes, so crossings and revisits meet),
//! the ground following the road's height ([`GroundField`]), and on both sides facades with gaps (a
//! front row at the sidewalk and a back row behind it), trees, poles and parked cars.
//!
//! Every object is an oriented box, cylinder or sphere aligned with the street where it stands, and is
//! rejected when its footprint comes closer to the centreline of ANY part of the path than its class
//! allows (buildings: the sidewalk's outer edge, [`CORRIDOR_HALF_WIDTH`]; trees and poles: the curb;
//! parked cars: the lanes, [`LANE_CLEARANCE`]) or overlaps an object placed before it. The camera, 1.75 m
//! right of its own centreline, is therefore never inside geometry. Deterministic for a given RNG state.

use std::collections::HashMap;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::geom::Vec3;
use super::road::{GroundField, RoadNet};
use super::scene::{
    CORRIDOR_HALF_WIDTH, MAX_CROWN_RADIUS, Material, Prim, ROAD_HALF_WIDTH, Scene, Shape,
    add_tree_at, facade_material, rand_colour,
};

/// Parked cars keep this far from every centreline (m): outside both 3.5 m lanes.
pub const LANE_CLEARANCE: f32 = 3.55;
/// Trees and poles keep their trunks this far from every centreline (m): on the sidewalk.
const CURB_CLEARANCE: f32 = ROAD_HALF_WIDTH + 0.3;
/// Tree crowns keep this far from every centreline (m): above the parking strip at most.
const CROWN_CLEARANCE: f32 = 4.2;
/// Objects sink this far into the ground (m), so none floats where the ground slopes.
const SINK: f32 = 0.5;
/// Side of the occupancy hash cells (m).
const OCC_CELL: f32 = 16.0;
/// Footprint boundary sampling step for the clearance test (m).
const SAMPLE_STEP: f32 = 0.5;

/// An oriented rectangle in X-Z: centre, unit axis (local x) and half extents.
#[derive(Clone, Copy, Debug)]
struct Footprint {
    c: [f32; 2],
    a: [f32; 2],
    h: [f32; 2],
}

impl Footprint {
    fn corners(&self) -> [[f32; 2]; 4] {
        let (a, b) = (self.a, [-self.a[1], self.a[0]]);
        let p = |sx: f32, sz: f32| {
            [
                self.c[0] + sx * self.h[0] * a[0] + sz * self.h[1] * b[0],
                self.c[1] + sx * self.h[0] * a[1] + sz * self.h[1] * b[1],
            ]
        };
        [p(-1.0, -1.0), p(1.0, -1.0), p(1.0, 1.0), p(-1.0, 1.0)]
    }

    fn radius(&self) -> f32 {
        self.h[0].hypot(self.h[1])
    }

    /// Separating-axis overlap test of two oriented rectangles.
    fn overlaps(&self, o: &Footprint) -> bool {
        let (ca, cb) = (self.corners(), o.corners());
        for axis in [self.a, [-self.a[1], self.a[0]], o.a, [-o.a[1], o.a[0]]] {
            let proj = |cs: &[[f32; 2]; 4]| {
                cs.iter()
                    .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
                        let v = p[0] * axis[0] + p[1] * axis[1];
                        (lo.min(v), hi.max(v))
                    })
            };
            let (a0, a1) = proj(&ca);
            let (b0, b1) = proj(&cb);
            if a1 <= b0 || b1 <= a0 {
                return false;
            }
        }
        true
    }
}

/// The placement state: road net, ground, placed footprints.
struct Placer<'a> {
    field: &'a GroundField,
    placed: Vec<Footprint>,
    occ: HashMap<(i32, i32), Vec<u32>>,
}

impl Placer<'_> {
    fn roads(&self) -> &RoadNet {
        &self.field.roads
    }

    /// Whether the footprint keeps `clearance` from every centreline (sampled along its boundary every
    /// [`SAMPLE_STEP`], plus its centre: a centreline crossing the rectangle crosses its boundary).
    fn clear_of_roads(&self, f: &Footprint, clearance: f32) -> bool {
        if self.roads().clearance(f.c[0], f.c[1]) < clearance {
            return false;
        }
        let cs = f.corners();
        for i in 0..4 {
            let (p, q) = (cs[i], cs[(i + 1) % 4]);
            let len = ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt();
            let n = (len / SAMPLE_STEP).ceil().max(1.0) as usize;
            for k in 0..n {
                let s = k as f32 / n as f32;
                let x = p[0] + s * (q[0] - p[0]);
                let z = p[1] + s * (q[1] - p[1]);
                if self.roads().clearance(x, z) < clearance {
                    return false;
                }
            }
        }
        true
    }

    fn cells_of(f: &Footprint) -> impl Iterator<Item = (i32, i32)> {
        let r = f.radius();
        let c = |v: f32| ((v) / OCC_CELL).floor() as i32;
        let (x0, x1) = (c(f.c[0] - r), c(f.c[0] + r));
        let (z0, z1) = (c(f.c[1] - r), c(f.c[1] + r));
        (x0..=x1).flat_map(move |x| (z0..=z1).map(move |z| (x, z)))
    }

    fn free(&self, f: &Footprint) -> bool {
        for cell in Self::cells_of(f) {
            if let Some(list) = self.occ.get(&cell) {
                for &i in list {
                    if self.placed[i as usize].overlaps(f) {
                        return false;
                    }
                }
            }
        }
        true
    }

    /// Places the footprint when it keeps `clearance` from the roads and overlaps nothing.
    fn try_place(&mut self, f: Footprint, clearance: f32) -> bool {
        if !self.clear_of_roads(&f, clearance) || !self.free(&f) {
            return false;
        }
        let id = self.placed.len() as u32;
        self.placed.push(f);
        for cell in Self::cells_of(&f) {
            self.occ.entry(cell).or_default().push(id);
        }
        true
    }

    /// Ground Y under a footprint: at its centre, and the lowest point (largest Y) of its corners.
    fn ground_under(&self, f: &Footprint) -> (f32, f32) {
        let centre = self.field.height(f.c[0], f.c[1]);
        let low = f
            .corners()
            .iter()
            .map(|p| self.field.height(p[0], p[1]))
            .fold(centre, f32::max);
        (centre, low)
    }
}

fn obox(f: &Footprint, y_top: f32, y_bottom: f32) -> Shape {
    Shape::OBox {
        cx: f.c[0],
        cz: f.c[1],
        ax: f.a[0],
        az: f.a[1],
        hx: f.h[0],
        hz: f.h[1],
        y_top,
        y_bottom,
    }
}

/// The centreline point at arc `s`, the street direction there and the right-hand normal.
fn frame_at(roads: &RoadNet, s: f32) -> ([f32; 2], [f32; 2], [f32; 2]) {
    let (p, d, _) = roads.at(s);
    (p, d, [d[1], -d[0]])
}

/// Footprint of an object centred `lat` m to side `side` (+1 right, -1 left) of the centreline at arc
/// `s`, `len` m along the street and `width` m across.
fn street_footprint(
    roads: &RoadNet,
    s: f32,
    side: f32,
    lat: f32,
    len: f32,
    width: f32,
) -> Footprint {
    let (p, d, r) = frame_at(roads, s);
    Footprint {
        c: [p[0] + side * lat * r[0], p[1] + side * lat * r[1]],
        a: d,
        h: [len * 0.5, width * 0.5],
    }
}

/// Builds the scene around the camera path given per frame as (centre, right axis, forward axis).
pub fn generate(cams: &[(Vec3, Vec3, Vec3)], rng: &mut ChaCha8Rng) -> Scene {
    let roads = RoadNet::from_cameras(cams);
    let mut field = GroundField::new(roads);
    let mut prims = Vec::new();
    let length = field.roads.length();
    {
        let mut pl = Placer {
            field: &field,
            placed: Vec::new(),
            occ: HashMap::new(),
        };
        for side in [-1.0f32, 1.0] {
            // Parked cars first (they need the narrowest slots), then street furniture, then buildings.
            let mut s = rng.gen_range(0.0..6.0);
            while s < length {
                let len = rng.gen_range(3.8..4.6f32);
                if rng.gen_bool(0.5) {
                    let half_w = rng.gen_range(0.8..0.92f32);
                    let f = street_footprint(
                        pl.roads(),
                        s + len * 0.5,
                        side,
                        ROAD_HALF_WIDTH - 0.95,
                        len,
                        2.0 * half_w,
                    );
                    if pl.try_place(f, LANE_CLEARANCE) {
                        add_car(&mut prims, &pl, &f, rng);
                    }
                }
                s += len + rng.gen_range(1.0..4.0);
            }
            let mut s = rng.gen_range(0.0..8.0);
            while s < length {
                if rng.gen_bool(0.6) {
                    let f = street_footprint(pl.roads(), s, side, ROAD_HALF_WIDTH + 1.9, 0.6, 0.6);
                    // The crown (radius up to MAX_CROWN_RADIUS) stays above the parking strip at most.
                    if pl.roads().clearance(f.c[0], f.c[1]) >= CROWN_CLEARANCE + MAX_CROWN_RADIUS
                        && pl.try_place(f, CURB_CLEARANCE)
                    {
                        let base = pl.field.height(f.c[0], f.c[1]);
                        add_tree_at(&mut prims, f.c[0], f.c[1], base, SINK, rng);
                    }
                }
                s += rng.gen_range(8.0..16.0);
            }
            let mut s = rng.gen_range(0.0..10.0);
            while s < length {
                let f = street_footprint(pl.roads(), s, side, ROAD_HALF_WIDTH + 0.5, 0.2, 0.2);
                let h = rng.gen_range(4.5..7.5f32);
                if pl.try_place(f, CURB_CLEARANCE) {
                    let base = pl.field.height(f.c[0], f.c[1]);
                    prims.push(Prim {
                        shape: Shape::Cylinder {
                            cx: f.c[0],
                            cz: f.c[1],
                            r: 0.09,
                            y_top: base - h,
                            y_bottom: base + SINK,
                        },
                        base,
                        material: Material::Pole,
                    });
                }
                s += rng.gen_range(18.0..30.0);
            }
            // Front row of facades with gaps, then a back row behind it.
            for row in 0..2 {
                let mut s = rng.gen_range(0.0..4.0);
                while s < length {
                    if rng.gen_bool(if row == 0 { 0.22 } else { 0.35 }) {
                        s += rng.gen_range(2.5..9.0);
                        continue;
                    }
                    let w = rng.gen_range(6.0..16.0f32);
                    let depth = rng.gen_range(8.0..14.0f32);
                    let setback = if row == 0 {
                        if rng.gen_bool(0.5) {
                            0.0
                        } else {
                            rng.gen_range(0.3..2.0f32)
                        }
                    } else {
                        rng.gen_range(16.0..30.0f32)
                    };
                    let height = rng.gen_range(5.0..25.0f32);
                    let material = facade_material(rng);
                    let f = street_footprint(
                        pl.roads(),
                        s + w * 0.5,
                        side,
                        CORRIDOR_HALF_WIDTH + setback + depth * 0.5,
                        w,
                        depth,
                    );
                    // A front-row facade that cannot stand here (a curve's inside, another street)
                    // leaves a gap; the next slot starts after it either way.
                    if pl.try_place(f, CORRIDOR_HALF_WIDTH) {
                        let (base, low) = pl.ground_under(&f);
                        prims.push(Prim {
                            shape: obox(&f, base - height, low + SINK),
                            base,
                            material,
                        });
                    }
                    s += w;
                }
            }
        }
    }
    let top = prims
        .iter()
        .map(|p| match p.shape {
            Shape::OBox { y_top, .. } | Shape::Cylinder { y_top, .. } => y_top,
            Shape::Sphere { c, r } => c.y - r,
            Shape::Cuboid { min, .. } => min.y,
        })
        .fold(field.far_y, f32::min);
    field.ceiling = top - 1.0;
    let ground_seed = rng.r#gen::<u32>();
    Scene::with_field(prims, ground_seed, field)
}

/// A parked car on footprint `f` (tyres, painted body, cabin with a glass band), as oriented boxes.
fn add_car(prims: &mut Vec<Prim>, pl: &Placer<'_>, f: &Footprint, rng: &mut ChaCha8Rng) {
    let paint = rand_colour(rng, [0.1, 0.1, 0.1], [0.85, 0.85, 0.85]);
    let seed = rng.r#gen();
    let (base, low) = pl.ground_under(f);
    let shrink = |dl: f32, dw: f32| Footprint {
        h: [f.h[0] - dl, f.h[1] - dw],
        ..*f
    };
    prims.push(Prim {
        shape: obox(&shrink(0.4, 0.1), base - 0.32, low + SINK),
        base,
        material: Material::Tyre,
    });
    prims.push(Prim {
        shape: obox(f, base - 1.0, base - 0.3),
        base,
        material: Material::CarBody { paint, seed },
    });
    prims.push(Prim {
        shape: obox(&shrink(f.h[0] * 0.5, 0.08), base - 1.48, base - 1.0),
        base,
        material: Material::CarCabin { paint, seed },
    });
}
