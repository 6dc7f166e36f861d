//! fogvo-losses: the self-supervised losses of monocular depth and visual odometry, after Eq. 5-13 of
//! "A high-precision self-supervised monocular visual odometry in foggy weather" (Li et al.).
//!
//! Every loss exists as a plain function (`ssim_loss`, `pixel_loss`, ...) and as a configured struct
//! (`SsimLoss`, `PixelLoss`, ...), works on tch tensors of any floating dtype on any device, checks
//! its arguments (typed [`LossError`]s naming the argument) and takes an optional validity mask:
//! an all-zero mask gives exactly 0 with zero gradient, never NaN. Images are (B, C, H, W) in [0, 1].
//!
//! | equation | function | struct |
//! |---|---|---|
//! | SSIM (monodepth2) | [`ssim_map`], [`ssim_dissimilarity`], [`ssim_loss`]; gradient-free fused CPU [`ssim_dissimilarity_fused_cpu`] | [`SsimLoss`] |
//! | Eq. 5 pixel loss | [`photometric_error_map`], [`photometric_loss`], [`explainability_regularization`], [`pixel_loss`] | [`PixelLoss`] |
//! | Eq. 6 smoothness | [`edge_aware_smoothness`]; SfMLearner's [`second_order_smoothness`] | [`SmoothnessLoss`] |
//! | Eq. 7-9 LSGAN | [`lsgan_discriminator_loss`], [`lsgan_generator_loss`] | [`LsganLoss`] |
//! | Eq. 10 pose cycle | [`pose_cycle_loss`] | [`PoseCycleLoss`] |
//! | Eq. 11 gradient | [`image_gradients`], [`gradient_loss`] | [`GradientLoss`] |
//! | Eq. 12 perceptual | [`perceptual_loss`] over a [`FeatureExtractor`] | [`PerceptualLoss`] |
//! | Vid2Depth's 3D alignment (for the comparison preset) | [`icp`], [`icp_loss`] | [`IcpLoss`] |
//! | Zhan et al.'s deep feature reconstruction (for the comparison preset) | [`feature_reconstruction_loss`] | [`FeatureReconstructionLoss`] |
//! | GeoNet's forward-backward check (for the comparison preset) | [`geometric_consistency_mask`] | - |
//! | GeoNet's second stage: full-flow warp, flow smoothness, consistency | [`flow_warp_loss`], [`flow_smoothness`], [`flow_consistency_loss`] | [`FlowLoss`] |
//! | Eq. 13 total | [`total_loss`] | [`LossWeights`], [`LossTerms`], [`TotalLoss`] |
//!
//! ```
//! use fogvo_losses::{LossTerms, LossWeights, PixelLoss, SourceView, edge_aware_smoothness, total_loss};
//! use tch::{Device, Kind, Tensor};
//!
//! let opts = (Kind::Float, Device::Cpu);
//! let target = Tensor::rand([2, 3, 32, 64], opts);
//! let warped = Tensor::rand([2, 3, 32, 64], opts).set_requires_grad(true); // fogvo_warp::reconstruct(..).warped
//! let valid = Tensor::ones([2, 1, 32, 64], opts); // fogvo_warp::reconstruct(..).valid
//! let disp = (Tensor::rand([2, 1, 32, 64], opts) + 0.1).set_requires_grad(true);
//! let view = SourceView { warped: &warped, valid: Some(&valid), explainability: None, identity: None };
//! let terms = LossTerms {
//!     photometric: Some(PixelLoss::default().forward(&target, &[view])?),
//!     smoothness: Some(edge_aware_smoothness(&disp, &target, None)?),
//!     ..LossTerms::default()
//! };
//! let loss = total_loss(&LossWeights::default(), &terms)?;
//! loss.total.backward();
//! for (name, value) in loss.values()? {
//!     println!("{name} {value:.4}");
//! }
//! # Ok::<(), fogvo_losses::LossError>(())
//! ```
#![deny(missing_docs)]

mod check;
mod consistency;
mod cycle;
mod error;
mod feature;
mod flow;
mod gan;
mod gradient;
mod icp;
mod mask;
mod perceptual;
mod photometric;
mod smoothness;
mod ssim;
mod ssim_fused;
mod total;

pub use consistency::{
    GEOMETRIC_CONSISTENCY_ALPHA, GEOMETRIC_CONSISTENCY_BETA, geometric_consistency_mask,
};
pub use cycle::{POSE_DIM, PoseCycleLoss, pose_cycle_loss};
pub use error::LossError;
pub use feature::{FeatureReconstructionLoss, feature_reconstruction_loss};
pub use flow::{
    FLOW_CONSISTENCY_WEIGHT, FLOW_SMOOTHNESS_WEIGHT, FLOW_WARP_WEIGHT, FlowLoss, FlowLossTerms,
    flow_consistency_loss, flow_smoothness, flow_warp_loss,
};
pub use gan::{
    LSGAN_FAKE_LABEL, LSGAN_REAL_LABEL, LsganLoss, lsgan_discriminator_loss, lsgan_generator_loss,
};
pub use gradient::{GradientLoss, ImageGradients, gradient_loss, image_gradients};
pub use icp::{IcpLoss, IcpOptions, IcpResult, icp, icp_loss};
pub use mask::{MASK_EPS, masked_mean};
pub use perceptual::{FeatureExtractor, PerceptualLoss, perceptual_loss};
pub use photometric::{
    AUTO_MASK_TIE, MASK_LOG_EPS, MASK_REG_WEIGHT, PHOTOMETRIC_ALPHA, PixelLoss, PixelLossTerms,
    SourceReduction, SourceView, UNSEEN_ERROR, explainability_regularization,
    photometric_error_map, photometric_loss, pixel_loss,
};
pub use smoothness::{
    DISPARITY_MEAN_EPS, SmoothnessLoss, edge_aware_smoothness, second_order_smoothness,
    smoothness_scale_weight,
};
pub use ssim::{SSIM_C1, SSIM_C2, SSIM_WINDOW, SsimLoss, ssim_dissimilarity, ssim_loss, ssim_map};
pub use ssim_fused::ssim_dissimilarity_fused_cpu;
pub use total::{
    DEFAULT_AUX_WEIGHT, DEFAULT_CYCLE_WEIGHT, DEFAULT_FEATURE_WEIGHT, DEFAULT_GAN_WEIGHT,
    DEFAULT_GRADIENT_WEIGHT, DEFAULT_ICP_WEIGHT, DEFAULT_MASK_REG_WEIGHT,
    DEFAULT_PERCEPTUAL_WEIGHT, DEFAULT_PHOTOMETRIC_WEIGHT, DEFAULT_REC_WEIGHT,
    DEFAULT_SMOOTHNESS_WEIGHT, DEFAULT_STEREO_WEIGHT, DEFAULT_TEACHER_WEIGHT, LossTerm, LossTerms,
    LossWeights, TermValue, TotalLoss, total_loss,
};

#[cfg(test)]
mod tests;
