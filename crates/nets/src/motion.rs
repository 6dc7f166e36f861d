//! Coarse optical-flow features of a frame pair, an optional extra input of the [`crate::PoseNet`]
//! (`PoseNetConfig::flow_features`).
//!
//! A pose network trained from random weights must first learn to see motion; on small frames it
//! may not within a short budget (the project's pose net predicted no rotation after 1500 steps,
//! docs/RESULTS.md section B). Giving the regressor optical flow directly is an old remedy
//! (Costante et al., RA-L 2016, regress ego-motion from dense flow with a CNN). Here the flow is a
//! parameter-free Lucas-Kanade estimate per cell of a coarse grid, at a few image scales:
//!
//! at level `k` (both frames area-averaged by `2^k`), with the grey images `g0, g1` (the mean of
//! R, G, B), `ḡ = (g0 + g1) / 2`, central differences `I_x = (ḡ(x+1) - ḡ(x-1)) / 2`,
//! `I_y` likewise, `I_t = g1 - g0`, and per cell `c` of a `FLOW_CELLS` grid the means
//!
//! `S = mean_c [[I_x², I_x I_y], [I_x I_y, I_y²]]`, `b = -mean_c [I_x I_t, I_y I_t]`,
//!
//! the flow is `(u, v) = (S + ε I)^-1 b` with `ε = FLOW_EPS_REL tr(S) / 2 + FLOW_EPS_ABS`, i.e. how
//! far the content of frame 0 moved to reach frame 1, in that level's pixels. The feature is
//! `clamp(2^k (u, v) / FLOW_UNIT, -FLOW_CLAMP, FLOW_CLAMP)`: input pixels over `FLOW_UNIT`. Coarse
//! levels see large motions (forward motion near the borders), fine ones small motions (a yaw of
//! 0.5 degrees is about 1 px at 192 px width). No learnable parameters; the features are a
//! function of the images only.

use crate::error::Result;
use tch::Tensor;

/// Image scales of the flow features: levels `0..FLOW_LEVELS`, level `k` at `1 / 2^k`.
pub const FLOW_LEVELS: i64 = 3;
/// Cells of the grid the structure tensor is averaged over, (rows, columns).
pub const FLOW_CELLS: (i64, i64) = (4, 12);
/// Input pixels that map to a feature of 1.
pub const FLOW_UNIT: f64 = 2.0;
/// Features are clamped to `[-FLOW_CLAMP, FLOW_CLAMP]` (a flat cell can give a wild solve).
pub const FLOW_CLAMP: f64 = 4.0;
/// Relative Tikhonov term of the 2x2 solve, times `tr(S) / 2`.
pub const FLOW_EPS_REL: f64 = 1e-2;
/// Absolute Tikhonov term of the 2x2 solve (a cell without texture gives flow 0).
pub const FLOW_EPS_ABS: f64 = 1e-7;
/// Features per pair: `FLOW_LEVELS * 2 * rows * columns` = 288.
pub const FLOW_FEATURES: i64 = FLOW_LEVELS * 2 * FLOW_CELLS.0 * FLOW_CELLS.1;

/// The flow features (N, [`FLOW_FEATURES`]) of pairs `prev`, `next` (N, 3, H, W), H and W at
/// least `4 * 2^(FLOW_LEVELS - 1)`; ordered level, then `u` cells (row-major), then `v` cells.
/// See the module docs for the equations. Computed without gradient.
pub fn cell_flow(prev: &Tensor, next: &Tensor) -> Result<Tensor> {
    tch::no_grad(|| -> Result<Tensor> {
        let mut g0 = prev.f_mean_dim([1i64].as_slice(), true, prev.kind())?;
        let mut g1 = next.f_mean_dim([1i64].as_slice(), true, next.kind())?;
        let mut out = Vec::with_capacity(FLOW_LEVELS as usize);
        for k in 0..FLOW_LEVELS {
            if k > 0 {
                g0 = g0.f_avg_pool2d([2, 2], [2, 2], [0, 0], false, true, None::<i64>)?;
                g1 = g1.f_avg_pool2d([2, 2], [2, 2], [0, 0], false, true, None::<i64>)?;
            }
            let flow = level_flow(&g0, &g1)?;
            out.push(
                (flow * ((1i64 << k) as f64 / FLOW_UNIT))
                    .f_clamp(-FLOW_CLAMP, FLOW_CLAMP)?
                    .f_flatten(1, -1)?,
            );
        }
        Ok(Tensor::f_cat(&out, 1)?)
    })
}

/// Lucas-Kanade flow per cell of grey images `g0`, `g1` (N, 1, h, w): (N, 2, rows, columns).
fn level_flow(g0: &Tensor, g1: &Tensor) -> Result<Tensor> {
    let s = g0.size();
    let (h, w) = (s[2], s[3]);
    let mean = (g0 + g1) * 0.5;
    let inner =
        |t: &Tensor| -> Result<Tensor> { Ok(t.f_narrow(2, 1, h - 2)?.f_narrow(3, 1, w - 2)?) };
    let ix =
        (mean.f_narrow(3, 2, w - 2)? - mean.f_narrow(3, 0, w - 2)?).f_narrow(2, 1, h - 2)? * 0.5;
    let iy =
        (mean.f_narrow(2, 2, h - 2)? - mean.f_narrow(2, 0, h - 2)?).f_narrow(3, 1, w - 2)? * 0.5;
    let it = inner(g1)? - inner(g0)?;
    let cells = |t: Tensor| -> Result<Tensor> {
        Ok(t.f_adaptive_avg_pool2d([FLOW_CELLS.0, FLOW_CELLS.1])?)
    };
    let sxx = cells(&ix * &ix)?;
    let syy = cells(&iy * &iy)?;
    let sxy = cells(&ix * &iy)?;
    let bx = -cells(&ix * &it)?;
    let by = -cells(&iy * &it)?;
    let eps = (&sxx + &syy) * (FLOW_EPS_REL * 0.5) + FLOW_EPS_ABS;
    let a = &sxx + &eps;
    let d = &syy + &eps;
    let det = &a * &d - &sxy * &sxy;
    let u = (&d * &bx - &sxy * &by) / &det;
    let v = (&a * &by - &sxy * &bx) / &det;
    Ok(Tensor::f_cat(&[u, v], 1)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    /// A smooth texture `0.5 + 0.2 sin(a x + 0.3 y) + 0.15 cos(b y - 0.2 x)` (3 equal channels),
    /// shifted by `(dx, dy)` pixels.
    fn texture(h: i64, w: i64, dx: f64, dy: f64) -> Tensor {
        let x = Tensor::arange(w, (Kind::Double, Device::Cpu)).view([1, w]) - dx;
        let y = Tensor::arange(h, (Kind::Double, Device::Cpu)).view([h, 1]) - dy;
        let g = ((&x * 0.21 + &y * 0.3).sin() * 0.2 + (&y * 0.17 - &x * 0.2).cos() * 0.15) + 0.5;
        g.unsqueeze(0)
            .expand([3, h, w], false)
            .unsqueeze(0)
            .to_kind(Kind::Float)
    }

    #[test]
    fn a_known_shift_gives_its_flow_at_every_level() {
        let (h, w) = (64, 192);
        for (dx, dy) in [(1.0, 0.0), (-0.6, 0.4)] {
            let f = cell_flow(&texture(h, w, 0.0, 0.0), &texture(h, w, dx, dy)).unwrap();
            assert_eq!(f.size(), [1, FLOW_FEATURES]);
            let cells = FLOW_CELLS.0 * FLOW_CELLS.1;
            for k in 0..FLOW_LEVELS {
                let u = f.narrow(1, 2 * k * cells, cells);
                let v = f.narrow(1, (2 * k + 1) * cells, cells);
                // Features are input pixels / FLOW_UNIT; Lucas-Kanade is a linearisation, so a
                // 1 px shift of this texture is recovered to within 12%.
                let (um, vm) = (
                    u.mean(Kind::Double).double_value(&[]) * FLOW_UNIT,
                    v.mean(Kind::Double).double_value(&[]) * FLOW_UNIT,
                );
                assert!((um - dx).abs() < 0.12, "level {k}: u {um} for dx {dx}");
                assert!((vm - dy).abs() < 0.12, "level {k}: v {vm} for dy {dy}");
            }
        }
    }

    #[test]
    fn identical_or_flat_frames_give_zero_flow() {
        let t = texture(64, 96, 0.0, 0.0);
        let f = cell_flow(&t, &t).unwrap();
        assert_eq!(f.abs().max().double_value(&[]), 0.0);
        let flat = Tensor::full([2, 3, 64, 96], 0.4, (Kind::Float, Device::Cpu));
        let g = cell_flow(&flat, &(&flat + 0.1)).unwrap();
        assert_eq!(g.size(), [2, FLOW_FEATURES]);
        assert_eq!(g.abs().max().double_value(&[]), 0.0);
    }
}
