//! Seeded smooth noise fields (value noise on a coarse grid, smoothstep-interpolated), used for
//! spatially varying fog density and local illumination changes.

use crate::error::{HazeError, Result};
use crate::image::Plane;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Smooth noise in `[-1, 1]` of `width x height` pixels: independent uniform values on a grid of
/// `cell_px` pixels (seeded, ChaCha8), interpolated with a smoothstep (`3s^2 - 2s^3`) blend in x and y,
/// so the field is C1-continuous and varies on the scale of `cell_px`.
pub fn smooth_noise(width: usize, height: usize, cell_px: f32, seed: u64) -> Result<Plane> {
    if !(cell_px.is_finite() && cell_px >= 1.0) {
        return Err(HazeError::InvalidParam {
            name: "cell_px",
            value: f64::from(cell_px),
            reason: "must be finite and >= 1 pixel",
        });
    }
    if width == 0 || height == 0 {
        return Err(HazeError::Empty {
            arg: "noise field",
            width,
            height,
        });
    }
    let gw = (width as f32 / cell_px).ceil() as usize + 2;
    let gh = (height as f32 / cell_px).ceil() as usize + 2;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let grid: Vec<f32> = (0..gw * gh).map(|_| rng.gen_range(-1.0f32..=1.0)).collect();
    let smooth = |s: f32| s * s * (3.0 - 2.0 * s);
    let inv = 1.0 / cell_px;
    let xs: Vec<(usize, f32)> = (0..width)
        .map(|x| {
            let g = x as f32 * inv;
            (g.floor() as usize, smooth(g.fract()))
        })
        .collect();
    let mut data = vec![0.0f32; width * height];
    for y in 0..height {
        let g = y as f32 * inv;
        let (gy, sy) = (g.floor() as usize, smooth(g.fract()));
        let row0 = &grid[gy * gw..(gy + 1) * gw];
        let row1 = &grid[(gy + 1) * gw..(gy + 2) * gw];
        for (x, &(gx, sx)) in xs.iter().enumerate() {
            let top = row0[gx] + (row0[gx + 1] - row0[gx]) * sx;
            let bot = row1[gx] + (row1[gx + 1] - row1[gx]) * sx;
            data[y * width + x] = top + (bot - top) * sy;
        }
    }
    Ok(Plane::from_parts(width, height, data))
}

/// A per-frame seed from a base seed and a frame index (SplitMix64 finaliser): distinct,
/// well-mixed seeds for consecutive frames.
pub fn frame_seed(base: u64, index: u64) -> u64 {
    let mut z = base ^ index.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
