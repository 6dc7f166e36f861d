//! Airlight (atmospheric light) estimation from the dark channel, on tensors.

use crate::dark::dark_channel;
use crate::error::Result;
use crate::model::gray;
use crate::shape::dims4;
use tch::Tensor;

/// Fraction of the dark channel's pixels taken as airlight candidates, 0.1% (He et al.).
pub const AIRLIGHT_TOP_FRACTION: f64 = 0.001;

/// How the airlight `A` is picked among the brightest 0.1% of the dark channel's pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AirlightMethod {
    /// He et al.: the candidate with the largest gray value of the input image.
    He,
    /// Foggy Cityscapes (Sakaridis et al.): the candidate count is made odd and the candidate of
    /// median gray value is taken (robust to isolated bright pixels such as lamps).
    #[default]
    Median,
}

impl std::fmt::Display for AirlightMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::He => "he",
            Self::Median => "median",
        })
    }
}

impl std::str::FromStr for AirlightMethod {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "he" => Ok(Self::He),
            "median" => Ok(Self::Median),
            other => Err(format!(
                "unknown airlight method `{other}` (expected `he` or `median`)"
            )),
        }
    }
}

/// Number of candidates for an image of `pixels` pixels: `max(1, floor(pixels * 0.001))`,
/// plus one when even for [`AirlightMethod::Median`] (never more than `pixels`).
pub fn airlight_candidate_count(pixels: usize, method: AirlightMethod) -> usize {
    let mut n = ((pixels as f64 * AIRLIGHT_TOP_FRACTION).floor() as usize).max(1);
    if method == AirlightMethod::Median && n % 2 == 0 {
        n = if n < pixels { n + 1 } else { n - 1 };
    }
    n.min(pixels)
}

/// Airlight of each image: `image` `(B, 3, H, W)` in `[0, 1]` -> `A` `(B, 3)`.
///
/// Candidates: the [`airlight_candidate_count`] pixels of largest dark channel (`patch x patch`,
/// default [`crate::DCP_PATCH`]), ties broken by raster order (a stable sort); then
/// [`AirlightMethod::He`] takes the candidate of largest gray value, [`AirlightMethod::Median`]
/// the one of median gray value (ties again by candidate order). Gray = BT.601 luma.
/// The result is a selection, not differentiable (it is returned detached).
pub fn estimate_airlight(image: &Tensor, method: AirlightMethod, patch: usize) -> Result<Tensor> {
    let [b, _, h, w] = dims4("image", image, Some(3))?;
    let image = image.detach();
    let n = airlight_candidate_count((h * w) as usize, method) as i64;
    let dark = dark_channel(&image, patch)?.view([b, h * w]);
    let (_, order) = dark.f_sort_stable(true, 1, true)?;
    let cand = order.narrow(1, 0, n);
    let g = gray(&image).view([b, h * w]).gather(1, &cand, false);
    let (_, by_gray) = g.f_sort_stable(true, 1, method == AirlightMethod::He)?;
    let slot = match method {
        AirlightMethod::He => 0,
        AirlightMethod::Median => (n - 1) / 2,
    };
    let pick = cand.gather(1, &by_gray.narrow(1, slot, 1), false); // (B, 1) pixel index
    let flat = image.view([b, 3, h * w]);
    let idx = pick.view([b, 1, 1]).expand([b, 3, 1], false);
    Ok(flat.gather(2, &idx, false).view([b, 3]))
}
