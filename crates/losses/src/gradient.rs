//! Eq. 11 gradient loss: L1 distance between per-channel image gradients (central differences).

use crate::mask::masked_mean_unchecked;
use crate::{LossError, check};
use serde::{Deserialize, Serialize};
use tch::Tensor;

/// Per-channel image gradients by central differences, on the pixels where both neighbours exist.
#[derive(Debug)]
pub struct ImageGradients {
    /// `dx I(v, u) = (I(v, u + 1) - I(v, u - 1)) / 2` for `u = 1..W-2`: (B, C, H, W - 2).
    pub dx: Tensor,
    /// `dy I(v, u) = (I(v + 1, u) - I(v - 1, u)) / 2` for `v = 1..H-2`: (B, C, H - 2, W).
    pub dy: Tensor,
}

/// Per-channel x and y gradients of `image` (B, C, H, W), H, W >= 3, by central differences (the
/// operator of Eq. 11 in this crate; see [`ImageGradients`]). Units: intensity per pixel.
pub fn image_gradients(image: &Tensor) -> Result<ImageGradients, LossError> {
    let [_, _, h, w] = check::image("image_gradients", "image", image, 3, 3)?;
    Ok(gradients_unchecked(image, h, w))
}

/// Eq. 11 gradient loss, L1 between the per-channel image gradients of the synthesised and the real
/// image over the valid pixels:
///
/// `L_gra = sum(m_x |dx Î - dx I|) / sum(m_x) + sum(m_y |dy Î - dy I|) / sum(m_y)`
///
/// with `dx`, `dy` the central differences of [`image_gradients`] (per channel, averaged over
/// channels) and `m_x(v, u) = m(v, u - 1) m(v, u + 1)`, `m_y(v, u) = m(v - 1, u) m(v + 1, u)` (a
/// gradient counts when both pixels it reads are valid). Invariant to adding a constant to either
/// image (a per-image brightness offset).
///
/// `pred` (Î) and `target` (I) are (B, C, H, W), H, W >= 3, same shape, dtype and device; `valid`
/// optional (B, 1, H, W) or (B, C, H, W). Returns a scalar >= 0.
pub fn gradient_loss(
    pred: &Tensor,
    target: &Tensor,
    valid: Option<&Tensor>,
) -> Result<Tensor, LossError> {
    GradientLoss.forward(pred, target, valid)
}

/// The Eq. 11 loss as a struct (it has no parameters), for symmetry with the other losses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct GradientLoss;

impl GradientLoss {
    /// Eq. 11, as [`gradient_loss`]. Returns a scalar.
    pub fn forward(
        &self,
        pred: &Tensor,
        target: &Tensor,
        valid: Option<&Tensor>,
    ) -> Result<Tensor, LossError> {
        const F: &str = "gradient_loss";
        let [_, _, h, w] = check::image(F, "target", target, 3, 3)?;
        check::same(F, "pred", pred, "target", target)?;
        let m = check::mask(F, "valid", valid, "target", target)?;
        let gp = gradients_unchecked(pred, h, w);
        let gt = gradients_unchecked(target, h, w);
        let (mx, my) = match &m {
            None => (None, None),
            Some(m) => (
                Some(m.narrow(3, 2, w - 2) * m.narrow(3, 0, w - 2)),
                Some(m.narrow(2, 2, h - 2) * m.narrow(2, 0, h - 2)),
            ),
        };
        let ex = (gp.dx - gt.dx).abs();
        let ey = (gp.dy - gt.dy).abs();
        Ok(masked_mean_unchecked(&ex, mx.as_ref()) + masked_mean_unchecked(&ey, my.as_ref()))
    }
}

fn gradients_unchecked(image: &Tensor, h: i64, w: i64) -> ImageGradients {
    ImageGradients {
        dx: (image.narrow(3, 2, w - 2) - image.narrow(3, 0, w - 2)) * 0.5,
        dy: (image.narrow(2, 2, h - 2) - image.narrow(2, 0, h - 2)) * 0.5,
    }
}
