//! The disparity-to-depth map of the depth network's sigmoid output.

use tch::Tensor;

use crate::error::{Result, WarpError};

/// Smallest depth the network can express, metres (DESIGN.md: `min_d`).
pub const MIN_DEPTH: f64 = 0.1;
/// Largest depth the network can express, metres (DESIGN.md: `max_d`).
pub const MAX_DEPTH: f64 = 100.0;

fn check_range(min_depth: f64, max_depth: f64) -> Result<()> {
    if !(min_depth.is_finite() && min_depth > 0.0) {
        return Err(WarpError::InvalidValue {
            arg: "min_depth",
            value: min_depth,
            reason: "must be finite and positive",
        });
    }
    if !(max_depth.is_finite() && max_depth > min_depth) {
        return Err(WarpError::InvalidValue {
            arg: "max_depth",
            value: max_depth,
            reason: "must be finite and greater than min_depth",
        });
    }
    Ok(())
}

/// Maps a sigmoid disparity `s` in [0, 1] (any shape, typically (B, 1, H, W)) to depth in metres:
/// `depth = 1 / (1/max_depth + (1/min_depth - 1/max_depth) s)`, so `s = 0` gives `max_depth` and
/// `s = 1` gives `min_depth`. Errors unless `0 < min_depth < max_depth` (both finite) or when
/// `disp` is not floating point.
pub fn disp_to_depth(disp: &Tensor, min_depth: f64, max_depth: f64) -> Result<Tensor> {
    check_range(min_depth, max_depth)?;
    if !disp.is_floating_point() {
        return Err(WarpError::Kind {
            arg: "disp",
            kind: disp.kind(),
        });
    }
    let (min_disp, max_disp) = (1.0 / max_depth, 1.0 / min_depth);
    Ok((disp * (max_disp - min_disp) + min_disp).reciprocal())
}

/// The inverse of [`disp_to_depth`]: `s = (1/depth - 1/max_depth) / (1/min_depth - 1/max_depth)`.
pub fn depth_to_disp(depth: &Tensor, min_depth: f64, max_depth: f64) -> Result<Tensor> {
    check_range(min_depth, max_depth)?;
    if !depth.is_floating_point() {
        return Err(WarpError::Kind {
            arg: "depth",
            kind: depth.kind(),
        });
    }
    let (min_disp, max_disp) = (1.0 / max_depth, 1.0 / min_depth);
    Ok((depth.reciprocal() - min_disp) / (max_disp - min_disp))
}
