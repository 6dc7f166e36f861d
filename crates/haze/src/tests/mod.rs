//! Unit tests of fogvo-haze.
#![allow(clippy::needless_range_loop)]

mod cpu_filters;
mod model;
mod synth;
mod tensor;

use crate::{PlanarRgb, Plane};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Random image in [0, 1].
pub(crate) fn random_rgb(w: usize, h: usize, seed: u64) -> PlanarRgb {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let data = (0..3 * w * h).map(|_| rng.gen_range(0.0f32..1.0)).collect();
    PlanarRgb::new(w, h, data).unwrap()
}

/// Random plane in [lo, hi).
pub(crate) fn random_plane(w: usize, h: usize, lo: f32, hi: f32, seed: u64) -> Plane {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let data = (0..w * h).map(|_| rng.gen_range(lo..hi)).collect();
    Plane::new(w, h, data).unwrap()
}

/// Largest absolute difference.
pub(crate) fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// Brute-force clamped-window reduction of a plane.
pub(crate) fn brute_window(p: &Plane, r: usize, f: impl Fn(&[f32]) -> f32) -> Vec<f32> {
    let (w, h) = (p.width(), p.height());
    let mut out = vec![0.0; w * h];
    let mut buf = Vec::new();
    for y in 0..h {
        for x in 0..w {
            buf.clear();
            for yy in y.saturating_sub(r)..=(y + r).min(h - 1) {
                for xx in x.saturating_sub(r)..=(x + r).min(w - 1) {
                    buf.push(p.data()[yy * w + xx]);
                }
            }
            out[y * w + x] = f(&buf);
        }
    }
    out
}

/// A KITTI-like scene with sky: textured, colourful ground below `horizon` at 4..60 m, sky above at
/// infinite depth. Returns (clear image, depth, intrinsics).
pub(crate) fn scene_with_sky(
    w: usize,
    h: usize,
    horizon: usize,
    seed: u64,
) -> (PlanarRgb, Plane, fogvo_warp::Intrinsics) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cells: Vec<[f32; 3]> = (0..64)
        .map(|_| {
            // saturated colours: one channel near zero, like real textures' dark channel
            let mut c = [
                rng.gen_range(0.2f32..0.9),
                rng.gen_range(0.2f32..0.9),
                rng.gen_range(0.2f32..0.9),
            ];
            c[rng.gen_range(0..3)] = rng.gen_range(0.0f32..0.05);
            c
        })
        .collect();
    let clear = PlanarRgb::from_fn(w, h, |x, y| {
        if y < horizon {
            [0.55, 0.6, 0.7]
        } else {
            cells[((x / 8) * 7 + (y / 8) * 3) % 64]
        }
    })
    .unwrap();
    let depth = Plane::from_fn(w, h, |_, y| {
        if y < horizon {
            f32::INFINITY
        } else {
            4.0 + 56.0 * (h - y) as f32 / (h - horizon) as f32
        }
    })
    .unwrap();
    let k = fogvo_warp::Intrinsics::new(
        0.58 * w as f64,
        0.58 * w as f64,
        w as f64 / 2.0,
        h as f64 / 2.0,
    );
    (clear, depth, k)
}
