//! Masked means: the reduction every loss of this crate ends with.

use crate::{LossError, check};
use tch::Tensor;

/// Smallest denominator of a masked mean: with an all-zero mask the numerator is exactly 0, so the
/// mean is 0 (never 0/0 = NaN) and its gradient is 0.
pub const MASK_EPS: f64 = 1e-7;

/// Mean of `values` over the pixels where `mask` is non-zero, weighted by the mask:
///
/// `masked_mean(v, m) = sum(m * v) / max(sum(m broadcast to v), MASK_EPS)`, or `mean(v)` without a mask.
///
/// `values` is (B, C, H, W); `mask` is (B, 1, H, W) or (B, C, H, W), bool or floating with values in
/// [0, 1], on the same device. The mask is detached (validity is not learned). Values at masked-out
/// pixels are replaced by 0 before the product, so NaN or infinite values there cannot reach the
/// result (nor the gradient with respect to `values`; the ops that produced a NaN still give NaN
/// gradients upstream). An all-zero mask gives exactly 0 with zero gradient. Returns a scalar.
///
/// ```
/// use tch::Tensor;
/// let v = Tensor::from_slice(&[1.0f32, 2.0, 3.0, 10.0]).view([1, 1, 2, 2]);
/// let m = Tensor::from_slice(&[1.0f32, 1.0, 1.0, 0.0]).view([1, 1, 2, 2]);
/// let mean = fogvo_losses::masked_mean(&v, Some(&m)).unwrap();
/// assert!((mean.double_value(&[]) - 2.0).abs() < 1e-6);
/// ```
pub fn masked_mean(values: &Tensor, mask: Option<&Tensor>) -> Result<Tensor, LossError> {
    const F: &str = "masked_mean";
    check::dims4(F, "values", values)?;
    check::floating(F, "values", values)?;
    let m = check::mask(F, "mask", mask, "values", values)?;
    Ok(masked_mean_unchecked(values, m.as_ref()))
}

/// [`masked_mean`] for arguments already checked (mask already detached and of the values' dtype).
pub(crate) fn masked_mean_unchecked(values: &Tensor, mask: Option<&Tensor>) -> Tensor {
    match mask {
        None => values.mean(values.kind()),
        Some(m) => {
            let m = m.expand_as(values);
            let kept = values.where_self(&m.gt(0.0), &values.zeros_like());
            let num = (kept * &m).sum(values.kind());
            let den = m.sum(values.kind()).clamp_min(MASK_EPS);
            num / den
        }
    }
}

/// A scalar zero of the dtype and device of `like` (the value of a loss with nothing to average).
pub(crate) fn zero_like_scalar(like: &Tensor) -> Tensor {
    Tensor::zeros([0i64; 0], (like.kind(), like.device()))
}
