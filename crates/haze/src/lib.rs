//! fogvo-haze: the haze imaging model (Eq. 2), fog synthesis, and the model-based dehazing priors
//! behind the multi-task depth module's losses (Eq. 3, Eq. 4).
//!
//! * Tensor functions (any device, `(B, C, H, W)` `f32`, shape-checked, typed errors) at the crate
//!   root: [`ray_distance`], [`transmission_from_distance`], [`hazy_from_clear`],
//!   [`clear_from_hazy`], [`dark_channel`], [`estimate_airlight`], [`box_filter`],
//!   [`guided_filter`], [`traditional_transmission`], [`reconstruction_loss`], [`auxiliary_loss`].
//! * CPU versions of the same names on [`PlanarRgb`] / [`Plane`] in [`cpu`], O(1) per pixel where a
//!   window is involved, for dataset making.
//! * [`synthesize_fog`]: the Foggy Cityscapes pipeline on CPU images with [`FogParams`] (presets
//!   [`FogParams::light`], [`FogParams::medium`], [`FogParams::dense`]).
//! * [`IlluminationChange`]: seeded per-frame global + local illumination changes.
//! * [`complete_depth`]: classical sparse-to-dense LiDAR depth completion (Ku et al., CRV 2018).
#![deny(missing_docs)]

mod airlight;
mod completion;
pub mod cpu;
mod dark;
mod error;
mod guided;
mod illumination;
mod image;
mod loss;
mod model;
mod noise;
mod shape;
mod synth;
mod transmission;

pub use airlight::{
    AIRLIGHT_TOP_FRACTION, AirlightMethod, airlight_candidate_count, estimate_airlight,
};
pub use completion::{
    COMPLETION_MAX_DEPTH, COMPLETION_MIN_VALID, COMPLETION_SKY_DEPTH, DepthCompletion,
    complete_depth,
};
pub use dark::{DCP_OMEGA, DCP_PATCH, dark_channel};
pub use error::{HazeError, Result};
pub use guided::{GUIDED_EPS, GUIDED_RADIUS, GuidedFilter, box_filter, guided_filter};
pub use illumination::{
    ILLUM_GAIN_MAX, ILLUM_GAIN_MIN, ILLUM_LOCAL_AMPLITUDE, ILLUM_LOCAL_CELL_PX, IlluminationChange,
    illumination_change,
};
pub use image::{LUMA_B, LUMA_G, LUMA_R, PlanarRgb, Plane};
pub use loss::{HazeLosses, auxiliary_loss, reconstruction_loss};
pub use model::{
    T0_MIN, clear_from_hazy, hazy_from_clear, ray_distance, transmission_from_distance,
};
pub use noise::{frame_seed, smooth_noise};
pub use synth::{
    Airlight, BETA_DENSE, BETA_LIGHT, BETA_MEDIUM, BetaField, FogParams, FoggyFrame, Guide, Refine,
    synthesize_fog,
};
pub use transmission::{TraditionalTransmission, traditional_transmission};

#[cfg(test)]
mod tests;
