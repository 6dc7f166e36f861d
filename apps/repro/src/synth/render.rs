//! The pinhole camera and the ray caster: 2x2 supersampled colour and exact z-depth per pixel.
//!
//! Pixel `(u, v)` (integer pixel centres, as DESIGN.md's conventions) casts the camera ray
//! `d_cam = ((u - cx) / fx, (v - cy) / fy, 1)`; its world direction is `R_world_cam d_cam`, so the ray
//! parameter `t` of a hit **is** the camera z-depth of the hit point. Colour is supersampled from the
//! pixel centre and the rays around it ([`Antialias`]: quincunx by default, or the 2x2 tent of worlds of
//! revision 2); depth is that of the centre ray (exact, never averaged across edges).

use super::geom::Vec3;
use super::path::CamPose;
use super::scene::{Scene, Surface};
use serde::{Deserialize, Serialize};

/// KITTI odometry left colour camera (P2 of sequences 00-02) at its native 1241x376 size.
pub const KITTI_FX: f64 = 718.856;
/// See [`KITTI_FX`].
pub const KITTI_CX: f64 = 607.1928;
/// See [`KITTI_FX`].
pub const KITTI_CY: f64 = 185.2157;
/// Native KITTI odometry image width (px).
pub const KITTI_WIDTH: f64 = 1241.0;
/// Native KITTI odometry image height (px).
pub const KITTI_HEIGHT: f64 = 376.0;

/// Pinhole camera: intrinsics (px) and image size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: usize,
    pub height: usize,
}

impl Camera {
    /// KITTI's left-camera intrinsics (P2 of sequences 00-02) scaled to `width x height` (the grid world).
    pub fn kitti_scaled(width: usize, height: usize) -> Self {
        Self::scaled(
            KITTI_FX,
            KITTI_CX,
            KITTI_CY,
            KITTI_WIDTH as usize,
            KITTI_HEIGHT as usize,
            width,
            height,
        )
    }

    /// KITTI odometry sequence `seq`'s P2 ([`super::kitti::calib`]) scaled to `width x height`.
    pub fn kitti_sequence(seq: usize, width: usize, height: usize) -> Self {
        let (f, cx, cy, w0, h0) = super::kitti::calib(seq);
        Self::scaled(f, cx, cy, w0, h0, width, height)
    }

    /// A camera with focal length `f` (px, fx = fy) and centre `(cx, cy)` at `w0 x h0`, resized to
    /// `width x height` with the project's centre-aligned map (`fogvo_warp::Intrinsics::resized`):
    /// `fx' = s_x f`, `fy' = s_y f`, `c' = s (c + 1/2) - 1/2`, `s_x = width / w0`, `s_y = height / h0`.
    pub fn scaled(
        f: f64,
        cx: f64,
        cy: f64,
        w0: usize,
        h0: usize,
        width: usize,
        height: usize,
    ) -> Self {
        let sx = width as f64 / w0 as f64;
        let sy = height as f64 / h0 as f64;
        Self {
            fx: f * sx,
            fy: f * sy,
            cx: fogvo_warp::resized_centre(cx, sx),
            cy: fogvo_warp::resized_centre(cy, sy),
            width,
            height,
        }
    }

    /// The intrinsics as `fogvo_warp::Intrinsics`.
    pub fn intrinsics(&self) -> fogvo_warp::Intrinsics {
        fogvo_warp::Intrinsics::new(self.fx, self.fy, self.cx, self.cy)
    }
}

/// What a pixel's centre ray hit (for tests and masks).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum PixelKind {
    /// Sky (depth 0 in the depth PNG).
    Sky = 0,
    /// The ground plane `Y = 0`.
    Ground = 1,
    /// A building, car, tree or pole.
    Object = 2,
}

/// One rendered view: planar RGB in [0, 1] (`rgb[c * H * W + v * W + u]`), z-depth in metres
/// (`f32::INFINITY` for sky) and the kind of surface of each pixel's centre ray.
#[derive(Clone, Debug)]
pub struct RenderedFrame {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<f32>,
    pub depth: Vec<f32>,
    /// Read by the tests (road-plane pixels, texture coverage).
    #[cfg_attr(not(test), allow(dead_code))]
    pub kind: Vec<PixelKind>,
}

/// How a pixel's colour is filtered from the rays around it. Both patterns trace every pixel centre
/// (which also gives the exact depth) and the pixel corners, shared between the four pixels at a corner;
/// both have a `1/8 px^2` variance per axis and give the same colour to a pixel crossed by a horizontal
/// or vertical edge.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Antialias {
    /// Quincunx (2 rays per pixel): `1/2` the centre plus `1/8` each corner.
    #[default]
    Quincunx,
    /// 2x2 supersampling with a tent filter (4 rays per pixel): the `[1, 2, 1] / 4 x [1, 2, 1] / 4`
    /// weighted mean of the 3x3 half-pixel lattice around the centre (the corners, the four edge
    /// midpoints and the centre). Worlds of revision 2 and before were rendered so.
    Tent,
}

impl Antialias {
    /// What the manifest says.
    pub fn description(self) -> &'static str {
        match self {
            Self::Quincunx => "quincunx: 1/2 centre ray + 1/8 each of the four corner rays",
            Self::Tent => "tent: [1, 2, 1] / 4 x [1, 2, 1] / 4 over the 3x3 half-pixel lattice",
        }
    }
}

/// Renders a view on the calling thread (frames are rendered in parallel one level up) with the default
/// [`Antialias`] (the tests' form; the writer calls [`render_aa`] with the world's setting).
#[cfg(test)]
pub fn render(scene: &Scene, cam: &Camera, pose: &CamPose) -> RenderedFrame {
    render_aa(scene, cam, pose, Antialias::default())
}

/// Renders a view with the given antialiasing pattern.
///
/// Pixel centres are traced first through the whole scene, then the other samples (lattice points at
/// half-pixel coordinates, shared between neighbouring pixels). A sample between centres that all see
/// the same surface (ground, sky or one primitive) is intersected with that surface alone, and traced
/// through the scene only when it misses it (adaptive supersampling: an object thinner than half a
/// pixel lying wholly between such centres can be missed by the in-between samples). The depth is
/// always the centre ray's (exact, never averaged across edges).
pub fn render_aa(scene: &Scene, cam: &Camera, pose: &CamPose, aa: Antialias) -> RenderedFrame {
    SCRATCH.with_borrow_mut(|scratch| render_with(scene, cam, pose, aa, scratch))
}

/// Per-thread work buffers of [`render_aa`], reused across frames (no allocation, no page faults per frame).
#[derive(Default)]
struct Scratch {
    surf: Vec<Surface>,
    centre_colour: Vec<[f32; 3]>,
    /// One row of lattice samples.
    lattice: Vec<[f32; 3]>,
    /// The previous row of corner samples (quincunx).
    prev: Vec<[f32; 3]>,
    /// The pixel columns `(u0, u1)` on either side of each lattice column.
    cols: Vec<(usize, usize)>,
    /// Three rolling rows of the horizontal tent filter.
    horiz: Vec<[f32; 3]>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

fn render_with(
    scene: &Scene,
    cam: &Camera,
    pose: &CamPose,
    aa: Antialias,
    scratch: &mut Scratch,
) -> RenderedFrame {
    let (w, h) = (cam.width, cam.height);
    let rays = Rays {
        scene,
        pose,
        o: pose.pos,
        inv_f: (1.0 / cam.fx as f32, 1.0 / cam.fy as f32),
        c: (cam.cx as f32, cam.cy as f32),
        w,
    };
    let Scratch {
        surf,
        centre_colour,
        ..
    } = scratch;
    surf.clear();
    surf.resize(w * h, Surface::Sky);
    centre_colour.clear();
    centre_colour.resize(w * h, [0.0; 3]);
    // Pixel centres.
    let mut depth = vec![0.0f32; w * h];
    let mut kind = vec![PixelKind::Sky; w * h];
    for v in 0..h {
        for u in 0..w {
            let d = rays.dir(u as f32, v as f32);
            let hit = scene.trace(rays.o, d);
            let i = v * w + u;
            surf[i] = hit.surface;
            centre_colour[i] = scene.colour(&hit, d);
            depth[i] = hit.t;
            kind[i] = match hit.surface {
                Surface::Sky => PixelKind::Sky,
                Surface::Ground(_) => PixelKind::Ground,
                Surface::Object(_) => PixelKind::Object,
            };
        }
    }
    let rgb = match aa {
        Antialias::Quincunx => quincunx(&rays, h, scratch),
        Antialias::Tent => tent(&rays, h, scratch),
    };
    RenderedFrame {
        width: w,
        height: h,
        rgb,
        depth,
        kind,
    }
}

/// The camera's rays into a scene: its pose and origin, `(1 / fx, 1 / fy)`, `(cx, cy)` and the image
/// width.
struct Rays<'a> {
    scene: &'a Scene,
    pose: &'a CamPose,
    o: Vec3,
    inv_f: (f32, f32),
    c: (f32, f32),
    w: usize,
}

impl Rays<'_> {
    /// World direction of the ray through pixel coordinates `(x, y)`: `R ((x - cx) / fx, (y - cy) / fy, 1)`.
    #[inline]
    fn dir(&self, x: f32, y: f32) -> Vec3 {
        self.pose.rotate(Vec3::new(
            (x - self.c.0) * self.inv_f.0,
            (y - self.c.1) * self.inv_f.1,
            1.0,
        ))
    }

    /// Colour of the sample at pixel coordinates `(x, y)` lying between the pixel centres of columns
    /// `u0, u1` and rows `v0, v1` (`surf`: what each centre saw).
    #[inline]
    fn between(
        &self,
        surf: &[Surface],
        x: f32,
        y: f32,
        (u0, u1): (usize, usize),
        (v0, v1): (usize, usize),
    ) -> [f32; 3] {
        let w = self.w;
        let s = surf[v0 * w + u0];
        // The ground counts as one surface whatever its cell (`trace_surface` walks the cells).
        let eq = |a: Surface| a == s || matches!((a, s), (Surface::Ground(_), Surface::Ground(_)));
        let same = eq(surf[v0 * w + u1]) && eq(surf[v1 * w + u0]) && eq(surf[v1 * w + u1]);
        let d = self.dir(x, y);
        let hit = if same {
            self.scene.trace_surface(self.o, d, s)
        } else {
            None
        };
        let hit = hit.unwrap_or_else(|| self.scene.trace(self.o, d));
        self.scene.colour(&hit, d)
    }
}

/// The pixel centres on either side of corner `k` (at pixel coordinate `k - 1/2`) of an axis of `n`
/// pixels, clamped at the border.
fn corner_neighbours(k: usize, n: usize) -> (usize, usize) {
    (k.saturating_sub(1), k.min(n - 1))
}

/// [`Antialias::Quincunx`]: corner `(i, j)` sits at pixel coordinates `(i - 1/2, j - 1/2)`; each row of
/// corners is traced once and completes the output row above it.
fn quincunx(rays: &Rays, h: usize, scratch: &mut Scratch) -> Vec<f32> {
    let w = rays.w;
    let Scratch {
        surf,
        centre_colour,
        lattice: cur,
        prev,
        cols,
        ..
    } = scratch;
    cols.clear();
    cols.extend((0..=w).map(|i| corner_neighbours(i, w)));
    cur.clear();
    cur.resize(w + 1, [0.0; 3]);
    prev.clear();
    prev.resize(w + 1, [0.0; 3]);
    let mut rgb = vec![0.0f32; 3 * w * h];
    for j in 0..=h {
        let rows = corner_neighbours(j, h);
        let y = j as f32 - 0.5;
        for (i, (sample, &c)) in cur.iter_mut().zip(cols.iter()).enumerate() {
            *sample = rays.between(surf, i as f32 - 0.5, y, c, rows);
        }
        if j >= 1 {
            let v = j - 1;
            for u in 0..w {
                let (a, b, c, d) = (prev[u], prev[u + 1], cur[u], cur[u + 1]);
                let m = centre_colour[v * w + u];
                for ch in 0..3 {
                    let val = 0.5 * m[ch] + 0.125 * (a[ch] + b[ch] + c[ch] + d[ch]);
                    rgb[ch * w * h + v * w + u] = val.clamp(0.0, 1.0);
                }
            }
        }
        std::mem::swap(cur, prev);
    }
    rgb
}

/// [`Antialias::Tent`]: lattice sample `(i, j)` sits at pixel coordinates `(i / 2 - 1/2, j / 2 - 1/2)`,
/// centres at odd `i, j`. Streaming: each lattice row is traced, filtered along the row into one of
/// three rolling horizontal-filter rows, and every second row completes an output row.
fn tent(rays: &Rays, h: usize, scratch: &mut Scratch) -> Vec<f32> {
    let w = rays.w;
    let (lw, lh) = (2 * w + 1, 2 * h + 1);
    let neighbours = |k: usize, n: usize| -> (usize, usize) {
        if k % 2 == 1 {
            let c = (k - 1) / 2;
            (c, c)
        } else {
            corner_neighbours(k / 2, n)
        }
    };
    let Scratch {
        surf,
        centre_colour,
        lattice,
        cols,
        horiz,
        ..
    } = scratch;
    lattice.clear();
    lattice.resize(lw, [0.0; 3]);
    cols.clear();
    cols.extend((0..lw).map(|i| neighbours(i, w)));
    horiz.clear();
    horiz.resize(3 * w, [0.0; 3]);
    let mut rgb = vec![0.0f32; 3 * w * h];
    for j in 0..lh {
        let rows = neighbours(j, h);
        for (i, (sample, &c)) in lattice.iter_mut().zip(cols.iter()).enumerate() {
            *sample = if i % 2 == 1 && j % 2 == 1 {
                centre_colour[rows.0 * w + c.0]
            } else {
                rays.between(surf, i as f32 * 0.5 - 0.5, j as f32 * 0.5 - 0.5, c, rows)
            };
        }
        // Separable tent filter: along the row (lattice row j -> output columns) ...
        let out = &mut horiz[(j % 3) * w..(j % 3 + 1) * w];
        for (u, o) in out.iter_mut().enumerate() {
            let (a, b, c) = (lattice[2 * u], lattice[2 * u + 1], lattice[2 * u + 2]);
            for ch in 0..3 {
                o[ch] = 0.25 * a[ch] + 0.5 * b[ch] + 0.25 * c[ch];
            }
        }
        // ... then down the columns: output row v uses lattice rows 2v, 2v + 1 and 2v + 2.
        if j >= 2 && j % 2 == 0 {
            let v = (j - 2) / 2;
            let (r0, r1, r2) = (
                &horiz[((j - 2) % 3) * w..((j - 2) % 3 + 1) * w],
                &horiz[((j - 1) % 3) * w..((j - 1) % 3 + 1) * w],
                &horiz[(j % 3) * w..(j % 3 + 1) * w],
            );
            for u in 0..w {
                for ch in 0..3 {
                    let val = 0.25 * r0[u][ch] + 0.5 * r1[u][ch] + 0.25 * r2[u][ch];
                    rgb[ch * w * h + v * w + u] = val.clamp(0.0, 1.0);
                }
            }
        }
    }
    rgb
}
