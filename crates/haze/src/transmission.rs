//! The traditional (dark-channel-prior) transmission `t_tra` of Eq. 4, on tensors.

use crate::dark::{DCP_OMEGA, DCP_PATCH, dark_channel};
use crate::error::{HazeError, Result};
use crate::guided::{GuidedFilter, guided_filter};
use crate::model::gray;
use crate::shape::{dims4, expect_airlight, same_device};
use tch::Tensor;

/// Parameters of the traditional transmission `t_tra = 1 - omega * dark(I / A)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraditionalTransmission {
    /// Haze kept for depth perception, `omega` (He et al.: 0.95).
    pub omega: f32,
    /// Dark-channel patch side (odd; He et al.: 15).
    pub patch: usize,
    /// Guided-filter refinement with the image's gray value as guide; `None` keeps the raw,
    /// blocky estimate.
    pub refine: Option<GuidedFilter>,
}

impl Default for TraditionalTransmission {
    /// `omega` = [`DCP_OMEGA`] 0.95, `patch` = [`DCP_PATCH`] 15, refined with
    /// [`GuidedFilter::default`] (window 41, eps 1e-3).
    fn default() -> Self {
        Self {
            omega: DCP_OMEGA,
            patch: DCP_PATCH,
            refine: Some(GuidedFilter::default()),
        }
    }
}

/// Traditional transmission (He et al.), the target `t_tra` of Eq. 4:
/// `t_tra = clip(GF(gray(I), 1 - omega * dark(I / A)), 0, 1)`.
///
/// `image` `I`: `(B, 3, H, W)` in `[0, 1]`; `airlight` `A`: `(B, 3)`, every channel > 0 (for
/// example from [`crate::estimate_airlight`]). Returns `(B, 1, H, W)`. It is a target: detach it
/// before use as one ([`crate::auxiliary_loss`] does).
pub fn traditional_transmission(
    image: &Tensor,
    airlight: &Tensor,
    params: &TraditionalTransmission,
) -> Result<Tensor> {
    let [b, _, _, _] = dims4("image", image, Some(3))?;
    expect_airlight("airlight", airlight, b)?;
    same_device("airlight", airlight, image.device())?;
    let min_a = airlight.min().double_value(&[]);
    if min_a.is_nan() || min_a <= 0.0 {
        return Err(HazeError::InvalidParam {
            name: "airlight",
            value: min_a,
            reason: "every channel must be > 0",
        });
    }
    let a = airlight.view([b, 3, 1, 1]).to_kind(image.kind());
    let dark = dark_channel(&(image / a), params.patch)?;
    let raw = dark * (-f64::from(params.omega)) + 1.0;
    let t = match &params.refine {
        Some(gf) => guided_filter(&gray(image), &raw, *gf)?,
        None => raw,
    };
    Ok(t.clamp(0.0, 1.0))
}
