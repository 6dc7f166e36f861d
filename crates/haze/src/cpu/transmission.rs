//! Traditional (dark-channel-prior) transmission on the CPU.

use super::dark::dark_channel;
use super::guided::guided_filter_gray;
use crate::error::{HazeError, Result};
use crate::image::{PlanarRgb, Plane};
use crate::transmission::TraditionalTransmission;

/// `t_tra = 1 - omega * dark(I / A)` (He et al.; `omega` = [`crate::DCP_OMEGA`], `patch` =
/// [`crate::DCP_PATCH`] by default), then, if `params.refine` is set, refined by a guided filter
/// with the image's gray value as guide, and clipped to `[0, 1]`. Every airlight channel must be > 0.
pub fn traditional_transmission(
    image: &PlanarRgb,
    airlight: [f32; 3],
    params: &TraditionalTransmission,
) -> Result<Plane> {
    for a in airlight {
        if !(a > 0.0 && a.is_finite()) {
            return Err(HazeError::InvalidParam {
                name: "airlight",
                value: f64::from(a),
                reason: "every channel must be > 0",
            });
        }
    }
    let (w, h) = (image.width(), image.height());
    let mut norm = image.clone();
    for (c, &a) in airlight.iter().enumerate() {
        let inv = 1.0 / a;
        norm.channel_mut(c).iter_mut().for_each(|v| *v *= inv);
    }
    let dark = dark_channel(&norm, params.patch)?;
    let raw: Vec<f32> = dark
        .data()
        .iter()
        .map(|&d| 1.0 - params.omega * d)
        .collect();
    let raw = Plane::from_parts(w, h, raw);
    let mut t = match &params.refine {
        Some(gf) => guided_filter_gray(&image.gray(), &raw, gf.radius, gf.eps)?,
        None => raw,
    };
    t.data_mut().iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
    Ok(t)
}
