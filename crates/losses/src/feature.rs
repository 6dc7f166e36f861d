//! Zhan et al.'s deep feature reconstruction (CVPR 2018, "Unsupervised learning of monocular depth
//! estimation and visual odometry with deep feature reconstruction"): the target view's feature map
//! against the source view's feature map warped into the target with the estimated depth and motion.

use crate::mask::masked_mean_unchecked;
use crate::{LossError, check};
use serde::{Deserialize, Serialize};
use tch::Tensor;

/// The feature reconstruction loss, an L1 distance averaged over channels and valid pixels:
///
/// `L_ft = sum_p m(p) (1/C) sum_c |F_src->tgt(c, p) - F_tgt(c, p)| / sum_p m(p)`
///
/// with `F_src->tgt` the source's feature map warped into the target (`fogvo_warp::reconstruct` on
/// the features, as on the image for Eq. 5) and `F_tgt` the target's. `warped` and `target` are
/// (B, C, H, W) of one floating dtype and device; `valid` optional (B, 1, H, W) or (B, C, H, W) (the
/// warp's validity; detached). The caller decides what the gradient reaches: the trainer detaches
/// both feature maps, so that the term trains depth and pose through the warp's sampling positions and
/// cannot be lowered by making the features constant. An all-zero mask gives exactly 0 with zero
/// gradient. Returns a scalar >= 0.
///
/// ```
/// use tch::{Kind, Tensor};
/// let t = Tensor::zeros([1, 4, 2, 3], (Kind::Float, tch::Device::Cpu));
/// let l = fogvo_losses::feature_reconstruction_loss(&(&t + 0.25), &t, None).unwrap();
/// assert!((l.double_value(&[]) - 0.25).abs() < 1e-7);
/// ```
pub fn feature_reconstruction_loss(
    warped: &Tensor,
    target: &Tensor,
    valid: Option<&Tensor>,
) -> Result<Tensor, LossError> {
    FeatureReconstructionLoss.forward(warped, target, valid)
}

/// The feature reconstruction loss as a struct (it has no parameters), for symmetry with the other
/// losses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct FeatureReconstructionLoss;

impl FeatureReconstructionLoss {
    /// As [`feature_reconstruction_loss`]. Returns a scalar.
    pub fn forward(
        &self,
        warped: &Tensor,
        target: &Tensor,
        valid: Option<&Tensor>,
    ) -> Result<Tensor, LossError> {
        const F: &str = "feature_reconstruction_loss";
        check::image(F, "target", target, 1, 1)?;
        check::same(F, "warped", warped, "target", target)?;
        let m = check::mask(F, "valid", valid, "target", target)?;
        let err = (warped - target).abs().mean_dim(1, true, target.kind());
        Ok(masked_mean_unchecked(&err, m.as_ref()))
    }
}
