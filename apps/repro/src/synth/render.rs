//! The pinhole camera and the ray caster: 2x2 supersampled colour and exact z-depth per pixel.
//!
//! Pixel `(u, v)` (integer pixel centres, as DESIGN.md's conventions) casts the camera ray
//! `d_cam = ((u - cx) / fx, (v - cy) / fy, 1)`; its world direction is `R_world_cam d_cam`, so the ray
//! parameter `t` of a hit **is** the camera z-depth of the hit point. Colour is 2x2 supersampled: rays on
//! the half-pixel lattice, filtered with a `[1, 2, 1] / 4` tent per axis (see [`render`]); depth is that
//! of the centre ray (exact, never averaged across edges).

use super::geom::Vec3;
use super::path::CamPose;
use super::scene::{Scene, Surface};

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

/// Renders a view on the calling thread (frames are rendered in parallel one level up).
///
/// Samples lie on the half-pixel lattice, `(2W + 1) x (2H + 1)` rays shared between neighbouring pixels;
/// pixel `(u, v)` is the `[1, 2, 1] / 4` x `[1, 2, 1] / 4` weighted mean of the 3x3 samples around its
/// centre (2x2 supersampling with a tent reconstruction filter), and the centre sample gives the exact
/// depth. Pixel centres are traced first through the whole scene; a sample between centres that all
/// see the same surface (ground, sky or one primitive) is intersected with that surface alone, and
/// traced through the scene only when it misses it (adaptive supersampling: an object thinner than half
/// a pixel lying wholly between such centres can be missed by the in-between samples).
pub fn render(scene: &Scene, cam: &Camera, pose: &CamPose) -> RenderedFrame {
    SCRATCH.with_borrow_mut(|scratch| render_with(scene, cam, pose, scratch))
}

/// Per-thread work buffers of [`render`], reused across frames (no allocation, no page faults per frame).
#[derive(Default)]
struct Scratch {
    surf: Vec<Surface>,
    centre_colour: Vec<[f32; 3]>,
    /// One row of lattice samples.
    lattice: Vec<[f32; 3]>,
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
    scratch: &mut Scratch,
) -> RenderedFrame {
    let (w, h) = (cam.width, cam.height);
    let (ifx, ify) = (1.0 / cam.fx as f32, 1.0 / cam.fy as f32);
    let (cx, cy) = (cam.cx as f32, cam.cy as f32);
    let o = pose.pos;
    let dir = |x: f32, y: f32| pose.rotate(Vec3::new((x - cx) * ifx, (y - cy) * ify, 1.0));
    let Scratch {
        surf,
        centre_colour,
        lattice,
        cols,
        horiz,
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
            let d = dir(u as f32, v as f32);
            let hit = scene.trace(o, d);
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
    // Lattice sample (i, j) sits at pixel coordinates (i / 2 - 1/2, j / 2 - 1/2); centres at odd i, j.
    let (lw, lh) = (2 * w + 1, 2 * h + 1);
    let neighbours = |k: usize, n: usize| -> (usize, usize) {
        if k % 2 == 1 {
            let c = (k - 1) / 2;
            (c, c)
        } else {
            ((k / 2).saturating_sub(1), (k / 2).min(n - 1))
        }
    };
    // Streaming: each lattice row is traced, filtered along the row into one of three rolling
    // horizontal-filter rows, and every second row completes an output row (no full-frame lattice).
    lattice.clear();
    lattice.resize(lw, [0.0; 3]);
    cols.clear();
    cols.extend((0..lw).map(|i| neighbours(i, w)));
    horiz.clear();
    horiz.resize(3 * w, [0.0; 3]);
    let mut rgb = vec![0.0f32; 3 * w * h];
    for j in 0..lh {
        let (v0, v1) = neighbours(j, h);
        for (i, (sample, &(u0, u1))) in lattice.iter_mut().zip(cols.iter()).enumerate() {
            if i % 2 == 1 && j % 2 == 1 {
                *sample = centre_colour[v0 * w + u0];
                continue;
            }
            let s = surf[v0 * w + u0];
            // The ground counts as one surface whatever its cell (`trace_surface` walks the cells).
            let eq =
                |a: Surface| a == s || matches!((a, s), (Surface::Ground(_), Surface::Ground(_)));
            let same = eq(surf[v0 * w + u1]) && eq(surf[v1 * w + u0]) && eq(surf[v1 * w + u1]);
            let d = dir(i as f32 * 0.5 - 0.5, j as f32 * 0.5 - 0.5);
            let hit = if same {
                scene.trace_surface(o, d, s)
            } else {
                None
            };
            let hit = hit.unwrap_or_else(|| scene.trace(o, d));
            *sample = scene.colour(&hit, d);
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
    RenderedFrame {
        width: w,
        height: h,
        rgb,
        depth,
        kind,
    }
}
