//! Multi-scale image pyramids whose pixel grid matches the one a network's coarse outputs live on.
//!
//! A warp at pyramid level `s` needs three things on one grid: the level's images, the level's
//! intrinsics and the depth the network predicts there. Two grids are in use:
//!
//! * [`PyramidGrid::Centre`]: level pixel `m` is the average of the full-resolution pixels it covers,
//!   centred at `u = f (m + 1/2) - 1/2` (area downsampling, `f = W / W_s`), so
//!   `c_s = (c + 1/2) / f - 1/2` ([`crate::resize_intrinsics`]). This is the grid of SfMLearner's and
//!   monodepth2's image pyramids (which, however, scale `c` by `1 / f` alone).
//! * [`PyramidGrid::Stride`]: level pixel `m` sits on full-resolution pixel `u = f m`, the grid
//!   that stride-2 convolutions with `padding = kernel / 2` sample (a ResNet's `conv1`, max-pool and
//!   strided blocks all put output `j` over input `2 j`). Images are box-filtered over the
//!   `2 floor(f/2) + 1` pixels centred there (edges replicated), and `c_s = c / f`, `f_s = f / f`.
//!   A decoder that upsamples so that coarse pixel `j` lands on fine pixel `2 j`
//!   (`fogvo_nets::Upsample::Aligned`) predicts on this grid at every level.
//!
//! Both grids share the scale factor: `f` must be the same integer in both directions.

use tch::Tensor;

use crate::error::{Dim, check};
use crate::error::{Result, WarpError};
use crate::intrinsics::{affine_intrinsics, resized_centre};

/// The pixel grid of an image pyramid's levels (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PyramidGrid {
    /// Area averaging: level pixel `m` is centred at full-resolution `f (m + 1/2) - 1/2`.
    #[default]
    Centre,
    /// Stride sampling: level pixel `m` is centred at full-resolution pixel `f m`.
    Stride,
}

/// The integer factor `f` with `h = f h_s` and `w = f w_s`, or an error naming `arg`.
fn factor(arg: &'static str, h: i64, w: i64, h_s: i64, w_s: i64) -> Result<i64> {
    let ok = h_s > 0 && w_s > 0 && h % h_s == 0 && w % w_s == 0 && h / h_s == w / w_s;
    if !ok {
        return Err(WarpError::Shape {
            arg,
            expected: format!(
                "a level of ({h}, {w}) reduced by one integer factor in both directions"
            ),
            got: vec![h_s, w_s],
        });
    }
    Ok(h / h_s)
}

/// The spatial size (H, W) of a floating-point (N, C, H, W) tensor, or an error naming `arg`.
fn spatial(arg: &'static str, x: &Tensor) -> Result<(i64, i64)> {
    let dims = [Dim::Any("N"), Dim::Any("C"), Dim::Any("H"), Dim::Any("W")];
    let size = check(arg, x, &dims)?;
    Ok((size[2], size[3]))
}

impl PyramidGrid {
    /// Downsamples images `x` (N, C, H, W) to the level `(h_s, w_s)` on this grid.
    ///
    /// * `Centre`: `x_s(m) = mean of x over [f m, f m + f - 1]` (in both directions).
    /// * `Stride`: `x_s(m) = mean of x over [f m - r, f m + r]`, `r = floor(f / 2)`, with the edge
    ///   pixels replicated outside the image.
    ///
    /// The identity at the same size. Errors when `x` is not 4-D or the level is not an integer
    /// reduction of the same factor in both directions.
    pub fn downsample(self, x: &Tensor, h_s: i64, w_s: i64) -> Result<Tensor> {
        let (h, w) = spatial("x", x)?;
        let f = factor("(h_s, w_s)", h, w, h_s, w_s)?;
        if f == 1 {
            return Ok(x.shallow_clone());
        }
        Ok(match self {
            PyramidGrid::Centre => x.f_adaptive_avg_pool2d([h_s, w_s])?,
            PyramidGrid::Stride => {
                let r = f / 2;
                x.f_replication_pad2d([r, r, r, r])?.f_avg_pool2d(
                    [2 * r + 1, 2 * r + 1],
                    [f, f],
                    [0, 0],
                    false,
                    true,
                    None::<i64>,
                )?
            }
        })
    }

    /// The intrinsics `k` (B, 3, 3) of `(h, w)` images, for the level `(h_s, w_s)` on this grid.
    ///
    /// * `Centre`: `fx / f`, `(cx + 1/2) / f - 1/2` and alike in y ([`crate::resize_intrinsics`]).
    /// * `Stride`: `fx / f`, `cx / f`, `fy / f`, `cy / f` (level pixel `m` is pixel `f m`).
    ///
    /// Errors as [`PyramidGrid::downsample`], or when `k` is not (B, 3, 3).
    pub fn intrinsics(self, k: &Tensor, h: i64, w: i64, h_s: i64, w_s: i64) -> Result<Tensor> {
        let f = factor("(h_s, w_s)", h, w, h_s, w_s)?;
        // Level pixel m is at u = f (m + 1/2) - 1/2 (centre) or u = f m (stride); both are affine.
        let inv = 1.0 / f as f64;
        let shift = match self {
            PyramidGrid::Centre => resized_centre(0.0, inv),
            PyramidGrid::Stride => 0.0,
        };
        affine_intrinsics(k, inv, inv, shift, shift)
    }

    /// Upsamples a level map `x` (N, C, h_s, w_s) to the full `(h, w)` grid: bilinear between the
    /// positions its pixels stand for on this grid, edges held constant.
    ///
    /// * `Centre`: bilinear with `align_corners = false` (pixel `m` at `f (m + 1/2) - 1/2`).
    /// * `Stride`: pixel `m` at `f m`: bilinear with `align_corners = true` onto the
    ///   `f (w_s - 1) + 1` pixels from 0 to `f (w_s - 1)`, then the last `f - 1` columns (and rows)
    ///   repeat the edge.
    ///
    /// Errors as [`PyramidGrid::downsample`].
    pub fn upsample(self, x: &Tensor, h: i64, w: i64) -> Result<Tensor> {
        let (h_s, w_s) = spatial("x", x)?;
        let f = factor("x", h, w, h_s, w_s)?;
        if f == 1 {
            return Ok(x.shallow_clone());
        }
        Ok(match self {
            PyramidGrid::Centre => x.f_upsample_bilinear2d([h, w], false, None, None)?,
            PyramidGrid::Stride => {
                let (h1, w1) = (f * (h_s - 1) + 1, f * (w_s - 1) + 1);
                x.f_upsample_bilinear2d([h1, w1], true, None, None)?
                    .f_replication_pad2d([0, f - 1, 0, f - 1])?
            }
        })
    }
}
