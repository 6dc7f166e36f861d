//! SSIM in the monodepth2 form: 3x3 box windows over reflection-padded images.

use crate::mask::masked_mean_unchecked;
use crate::{LossError, check};
use serde::{Deserialize, Serialize};
use tch::Tensor;

/// SSIM stabiliser of the means, `C1 = (0.01 L)^2` for a dynamic range `L = 1`.
pub const SSIM_C1: f64 = 0.01 * 0.01;
/// SSIM stabiliser of the variances, `C2 = (0.03 L)^2` for a dynamic range `L = 1`.
pub const SSIM_C2: f64 = 0.03 * 0.03;
/// Side of the square box window over which local statistics are averaged (pixels).
pub const SSIM_WINDOW: i64 = 3;

/// Per-pixel SSIM of two images, the monodepth2 form:
///
/// `SSIM(x, y) = ((2 mu_x mu_y + C1)(2 sigma_xy + C2)) / ((mu_x^2 + mu_y^2 + C1)(sigma_x^2 + sigma_y^2 + C2))`
///
/// with `mu`, `sigma^2`, `sigma_xy` the means, variances and covariance over 3x3 box windows
/// ([`SSIM_WINDOW`]) of the images reflection-padded by one pixel, `C1` = [`SSIM_C1`], `C2` = [`SSIM_C2`].
/// Not clamped (values lie in [-1, 1] up to rounding). `x` and `y` are (B, C, H, W) with H, W >= 2,
/// same shape, dtype and device; returns (B, C, H, W). SSIM(x, x) = 1.
pub fn ssim_map(x: &Tensor, y: &Tensor) -> Result<Tensor, LossError> {
    SsimLoss::default().map(x, y)
}

/// Per-pixel SSIM dissimilarity `clamp((1 - SSIM(x, y)) / 2, 0, 1)` (see [`ssim_map`]), (B, C, H, W),
/// 0 where the images agree. This is the per-pixel term `(1 - SSIM) / 2` of Eq. 5.
pub fn ssim_dissimilarity(x: &Tensor, y: &Tensor) -> Result<Tensor, LossError> {
    SsimLoss::default().dissimilarity(x, y)
}

/// SSIM loss: the mean of [`ssim_dissimilarity`] over pixels and channels, weighted by an optional
/// validity mask (B, 1, H, W) or (B, C, H, W) (see [`crate::masked_mean`]):
///
/// `L_ssim = sum(m * (1 - SSIM(x, y)) / 2) / sum(m)`
///
/// Returns a scalar in [0, 1]; 0 for equal images and for an all-zero mask.
///
/// ```
/// use tch::{Device, Kind, Tensor};
/// let x = Tensor::rand([1, 3, 8, 8], (Kind::Float, Device::Cpu));
/// let l = fogvo_losses::ssim_loss(&x, &x, None).unwrap();
/// assert!(l.double_value(&[]).abs() < 1e-6);
/// ```
pub fn ssim_loss(x: &Tensor, y: &Tensor, valid: Option<&Tensor>) -> Result<Tensor, LossError> {
    SsimLoss::default().forward(x, y, valid)
}

/// SSIM with configurable stabilisers (the struct form of [`ssim_map`], [`ssim_dissimilarity`],
/// [`ssim_loss`]). `Default` gives monodepth2's `C1 = 0.01^2`, `C2 = 0.03^2`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SsimLoss {
    /// Stabiliser of the means (default [`SSIM_C1`]); must be > 0.
    pub c1: f64,
    /// Stabiliser of the variances (default [`SSIM_C2`]); must be > 0.
    pub c2: f64,
}

impl Default for SsimLoss {
    fn default() -> Self {
        Self {
            c1: SSIM_C1,
            c2: SSIM_C2,
        }
    }
}

impl SsimLoss {
    fn check(&self, function: &'static str, x: &Tensor, y: &Tensor) -> Result<(), LossError> {
        check::parameter(
            function,
            "c1",
            self.c1,
            f64::MIN_POSITIVE,
            f64::MAX,
            "must be > 0",
        )?;
        check::parameter(
            function,
            "c2",
            self.c2,
            f64::MIN_POSITIVE,
            f64::MAX,
            "must be > 0",
        )?;
        check::image(function, "x", x, 2, 2)?;
        check::same(function, "y", y, "x", x)
    }

    /// Per-pixel SSIM, as [`ssim_map`] with this struct's constants. (B, C, H, W) -> (B, C, H, W).
    pub fn map(&self, x: &Tensor, y: &Tensor) -> Result<Tensor, LossError> {
        self.check("ssim_map", x, y)?;
        Ok(self.map_unchecked(x, y))
    }

    /// Per-pixel dissimilarity `clamp((1 - SSIM) / 2, 0, 1)`, as [`ssim_dissimilarity`].
    pub fn dissimilarity(&self, x: &Tensor, y: &Tensor) -> Result<Tensor, LossError> {
        self.check("ssim_dissimilarity", x, y)?;
        Ok(self.dissimilarity_unchecked(x, y))
    }

    /// Masked mean dissimilarity, as [`ssim_loss`]. Returns a scalar.
    pub fn forward(
        &self,
        x: &Tensor,
        y: &Tensor,
        valid: Option<&Tensor>,
    ) -> Result<Tensor, LossError> {
        const F: &str = "ssim_loss";
        self.check(F, x, y)?;
        let m = check::mask(F, "valid", valid, "x", x)?;
        Ok(masked_mean_unchecked(
            &self.dissimilarity_unchecked(x, y),
            m.as_ref(),
        ))
    }

    pub(crate) fn dissimilarity_unchecked(&self, x: &Tensor, y: &Tensor) -> Tensor {
        ((1.0f64 - self.map_unchecked(x, y)) * 0.5).clamp(0.0, 1.0)
    }

    pub(crate) fn map_unchecked(&self, x: &Tensor, y: &Tensor) -> Tensor {
        let pad = SSIM_WINDOW / 2;
        let pool = box_mean_valid;
        let xp = reflection_pad(x, pad);
        let yp = reflection_pad(y, pad);
        let mu_x = pool(&xp);
        let mu_y = pool(&yp);
        let mu_xx = &mu_x * &mu_x;
        let mu_yy = &mu_y * &mu_y;
        let mu_xy = &mu_x * &mu_y;
        let sigma_x = pool(&(&xp * &xp)) - &mu_xx;
        let sigma_y = pool(&(&yp * &yp)) - &mu_yy;
        let sigma_xy = pool(&(&xp * &yp)) - &mu_xy;
        let num = (mu_xy * 2.0 + self.c1) * (sigma_xy * 2.0 + self.c2);
        let den = (mu_xx + mu_yy + self.c1) * (sigma_x + sigma_y + self.c2);
        num / den
    }
}

/// The mean over every `SSIM_WINDOW x SSIM_WINDOW` window lying inside `t` (N, C, H, W):
/// `(N, C, H - k + 1, W - k + 1)`, `out[i, j] = (1 / k^2) sum_{a, b < k} t[i + a, j + b]`. The same
/// values as `avg_pool2d` with stride 1 and no padding, summed separably (rows, then columns) from
/// shifted views: elementwise adds that libtorch vectorises, where its CPU `avg_pool2d` kernel is
/// scalar and took about a fifth of a demo training step (docs/RESULTS.md section I).
fn box_mean_valid(t: &Tensor) -> Tensor {
    let k = SSIM_WINDOW;
    let shifted_sum = |t: &Tensor, dim: i64| {
        let n = t.size()[dim as usize] - k + 1;
        (1..k).fold(t.narrow(dim, 0, n), |acc, i| acc + t.narrow(dim, i, n))
    };
    shifted_sum(&shifted_sum(t, 2), 3) * (1.0 / (k * k) as f64)
}

/// `reflection_pad2d([p; 4])` of `t` (N, C, H, W), `p < H, W`, built from shifted views and `cat`:
/// the same values, with a backward of slice copies that libtorch vectorises (its CPU
/// `reflection_pad2d` backward is scalar).
fn reflection_pad(t: &Tensor, p: i64) -> Tensor {
    let along = |t: &Tensor, dim: i64| {
        let n = t.size()[dim as usize];
        let before: Vec<Tensor> = (0..p).map(|i| t.narrow(dim, p - i, 1)).collect();
        let after: Vec<Tensor> = (0..p).map(|i| t.narrow(dim, n - 2 - i, 1)).collect();
        let parts: Vec<&Tensor> = before.iter().chain([t]).chain(after.iter()).collect();
        Tensor::cat(&parts, dim)
    };
    along(&along(t, 2), 3)
}
