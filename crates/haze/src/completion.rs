//! Classical sparse-to-dense depth completion for LiDAR depth maps: the morphological pipeline of
//! Ku, Harakeh, Waslander, "In Defense of Classical Image Processing: Fast Depth Completion on the
//! CPU" (CRV 2018; IP-Basic's `fill_in_fast`), with the empty top rows (sky) filled at a far depth.
//!
//! Steps, on the inverted depth `max_depth - d` (so that a dilation keeps the *nearest* point):
//!
//! 1. dilate with a 5x5 diamond kernel;
//! 2. close holes (5x5 full kernel: dilate then erode);
//! 3. fill still-empty pixels from a 7x7 full dilation;
//! 4. fill still-empty pixels from a 31x31 full dilation; pixels still empty *below* their
//!    column's top-most measurement (holes wider than 31 pixels) get up to 8 more such rounds
//!    (an addition to IP-Basic, which would leave them empty);
//! 5. 5x5 median filter;
//! 6. 5x5 Gaussian blur (sigma 1.1, OpenCV's default for a 5x5 kernel) on valid pixels only;
//! 7. invert back; pixels still empty (above the LiDAR's field of view: sky, tall structures) get
//!    `sky_depth`.
//!
//! Windows are clamped at the image borders (OpenCV pads instead; the difference is confined to a
//! 2-pixel border). IP-Basic's optional bilateral blur and top-row extrapolation are not used: the
//! sky is filled at `sky_depth` instead.

use crate::cpu::filters::{max_filter, min_filter};
use crate::error::{HazeError, Result};
use crate::image::Plane;

/// Depths above this are clamped; the inversion constant (IP-Basic: 100 m).
pub const COMPLETION_MAX_DEPTH: f32 = 100.0;
/// Depth given to pixels that no LiDAR point reaches (sky), metres.
pub const COMPLETION_SKY_DEPTH: f32 = 100.0;
/// Values at or below this (metres) count as "no measurement" (IP-Basic: 0.1 m).
pub const COMPLETION_MIN_VALID: f32 = 0.1;
/// Radius of the first hole-filling dilation (7x7).
const FILL_SMALL_RADIUS: usize = 3;
/// Radius of the large hole-filling dilation (31x31).
const FILL_LARGE_RADIUS: usize = 15;
/// Extra rounds of the 31x31 fill for holes below the LiDAR's top row.
const INTERIOR_FILL_ROUNDS: usize = 8;
/// Radius of the closing and of the median filter (5x5).
const CLOSE_RADIUS: usize = 2;
/// Sigma of the 5x5 Gaussian blur (OpenCV's `0.3 ((k - 1) / 2 - 1) + 0.8` for k = 5).
const BLUR_SIGMA: f32 = 1.1;

/// Parameters of [`complete_depth`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthCompletion {
    /// Inversion constant and clamp, metres (default 100).
    pub max_depth: f32,
    /// Depth of pixels left empty (sky), metres (default 100).
    pub sky_depth: f32,
}

impl Default for DepthCompletion {
    fn default() -> Self {
        Self {
            max_depth: COMPLETION_MAX_DEPTH,
            sky_depth: COMPLETION_SKY_DEPTH,
        }
    }
}

/// Dilation with the 5x5 diamond kernel (|dx| + |dy| <= 2), clamped at borders.
fn dilate_diamond5(src: &Plane) -> Plane {
    let (w, h) = (src.width(), src.height());
    let d = src.data();
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut m = f32::NEG_INFINITY;
            for dy in -2i64..=2 {
                let yy = y as i64 + dy;
                if yy < 0 || yy >= h as i64 {
                    continue;
                }
                let span = 2 - dy.abs();
                for dx in -span..=span {
                    let xx = x as i64 + dx;
                    if xx >= 0 && xx < w as i64 {
                        m = m.max(d[yy as usize * w + xx as usize]);
                    }
                }
            }
            out[y * w + x] = m;
        }
    }
    Plane::from_parts(w, h, out)
}

/// Median over the clamped 5x5 window.
fn median5(src: &Plane) -> Plane {
    let (w, h) = (src.width(), src.height());
    let d = src.data();
    let mut out = vec![0.0f32; w * h];
    let mut buf = Vec::with_capacity(25);
    for y in 0..h {
        for x in 0..w {
            buf.clear();
            for yy in y.saturating_sub(CLOSE_RADIUS)..=(y + CLOSE_RADIUS).min(h - 1) {
                for xx in x.saturating_sub(CLOSE_RADIUS)..=(x + CLOSE_RADIUS).min(w - 1) {
                    buf.push(d[yy * w + xx]);
                }
            }
            let mid = buf.len() / 2;
            buf.select_nth_unstable_by(mid, f32::total_cmp);
            out[y * w + x] = buf[mid];
        }
    }
    Plane::from_parts(w, h, out)
}

/// Separable 5x5 Gaussian (sigma [`BLUR_SIGMA`]), weights renormalised inside the image.
fn gauss5(src: &Plane) -> Plane {
    let (w, h) = (src.width(), src.height());
    let k: Vec<f32> = (-2i32..=2)
        .map(|i| (-((i * i) as f32) / (2.0 * BLUR_SIGMA * BLUR_SIGMA)).exp())
        .collect();
    let pass = |d: &[f32], horizontal: bool| -> Vec<f32> {
        let mut out = vec![0.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let (mut s, mut ws) = (0.0f32, 0.0f32);
                for (j, &kw) in k.iter().enumerate() {
                    let o = j as i64 - 2;
                    let (xx, yy) = if horizontal {
                        (x as i64 + o, y as i64)
                    } else {
                        (x as i64, y as i64 + o)
                    };
                    if xx >= 0 && xx < w as i64 && yy >= 0 && yy < h as i64 {
                        s += kw * d[yy as usize * w + xx as usize];
                        ws += kw;
                    }
                }
                out[y * w + x] = s / ws;
            }
        }
        out
    };
    let hpass = pass(src.data(), true);
    Plane::from_parts(w, h, pass(&hpass, false))
}

/// Replaces the empty pixels (`<= COMPLETION_MIN_VALID`) of `dst` by those of `fill`.
fn fill_empty(dst: &mut Plane, fill: &Plane) {
    for (d, &f) in dst.data_mut().iter_mut().zip(fill.data()) {
        if *d <= COMPLETION_MIN_VALID {
            *d = f;
        }
    }
}

/// Completes a sparse depth map (metres, 0 = no measurement, e.g. projected LiDAR) to a dense one
/// with the morphological pipeline of Ku et al. (see the module docs for every step and
/// parameter). Values above `max_depth` are clamped to it; NaN or negative input is an error.
pub fn complete_depth(sparse: &Plane, params: &DepthCompletion) -> Result<Plane> {
    if !(params.max_depth.is_finite() && params.max_depth > COMPLETION_MIN_VALID) {
        return Err(HazeError::InvalidParam {
            name: "max_depth",
            value: f64::from(params.max_depth),
            reason: "must be finite and > 0.1 m",
        });
    }
    if !(params.sky_depth.is_finite() && params.sky_depth > 0.0) {
        return Err(HazeError::InvalidParam {
            name: "sky_depth",
            value: f64::from(params.sky_depth),
            reason: "must be finite and > 0",
        });
    }
    let (w, h) = (sparse.width(), sparse.height());
    if let Some((i, &v)) = sparse
        .data()
        .iter()
        .enumerate()
        .find(|(_, v)| v.is_nan() || **v < 0.0)
    {
        return Err(HazeError::InvalidValue {
            arg: "sparse depth",
            x: i % w,
            y: i / w,
            value: v,
            reason: "depth must be >= 0 (0 = empty)",
        });
    }
    let md = params.max_depth;
    // invert
    let inv: Vec<f32> = sparse
        .data()
        .iter()
        .map(|&d| {
            if d > COMPLETION_MIN_VALID {
                md - d.min(md)
            } else {
                0.0
            }
        })
        .collect();
    let mut cur = Plane::from_parts(w, h, inv);
    // 1. diamond dilation, 2. closing
    cur = dilate_diamond5(&cur);
    cur = min_filter(&max_filter(&cur, CLOSE_RADIUS), CLOSE_RADIUS);
    // 3. small fill, 4. large fill
    let small = max_filter(&cur, FILL_SMALL_RADIUS);
    fill_empty(&mut cur, &small);
    let large = max_filter(&cur, FILL_LARGE_RADIUS);
    fill_empty(&mut cur, &large);
    // 4b. holes below the LiDAR's top row that a 31x31 dilation cannot bridge (e.g. beside a close
    // car at the image side): repeat the large dilation a few times; only pixels above each
    // column's top-most measurement are left for the sky fill
    let top: Vec<usize> = (0..w)
        .map(|x| {
            (0..h)
                .find(|&y| cur.data()[y * w + x] > COMPLETION_MIN_VALID)
                .unwrap_or(h)
        })
        .collect();
    for _ in 0..INTERIOR_FILL_ROUNDS {
        let interior_empty =
            (0..w * h).any(|i| i / w >= top[i % w] && cur.data()[i] <= COMPLETION_MIN_VALID);
        if !interior_empty {
            break;
        }
        let large = max_filter(&cur, FILL_LARGE_RADIUS);
        for (i, (d, &f)) in cur.data_mut().iter_mut().zip(large.data()).enumerate() {
            if *d <= COMPLETION_MIN_VALID && i / w >= top[i % w] {
                *d = f;
            }
        }
    }
    // 5. median, 6. blur on valid pixels
    cur = median5(&cur);
    let blurred = gauss5(&cur);
    for (c, &b) in cur.data_mut().iter_mut().zip(blurred.data()) {
        if *c > COMPLETION_MIN_VALID {
            *c = b;
        }
    }
    // 7. invert back, sky fill
    for v in cur.data_mut() {
        *v = if *v > COMPLETION_MIN_VALID {
            (md - *v).max(COMPLETION_MIN_VALID)
        } else {
            params.sky_depth
        };
    }
    Ok(cur)
}
