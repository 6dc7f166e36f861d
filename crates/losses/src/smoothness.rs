//! Eq. 6 edge-aware smoothness of mean-normalised inverse depth.

use crate::mask::masked_mean_unchecked;
use crate::{LossError, check};
use serde::{Deserialize, Serialize};
use tch::Tensor;

/// Added to the mean disparity before dividing by it, so that a zero disparity map stays finite.
pub const DISPARITY_MEAN_EPS: f64 = 1e-7;

/// Eq. 6 edge-aware smoothness (first order, x and y; monodepth2's form):
///
/// `L_s = mean(|dx d*| e^{-mean_c |dx I|}) + mean(|dy d*| e^{-mean_c |dy I|})`,
/// `d* = d / (mean_{H,W}(d) + DISPARITY_MEAN_EPS)`,
///
/// with `d` the disparity (inverse depth), `I` the image, and forward differences
/// `dx f(v, u) = f(v, u + 1) - f(v, u)`, `dy f(v, u) = f(v + 1, u) - f(v, u)`. The normalisation
/// makes the loss invariant to the scale of `d` (which monocular depth cannot know). With a
/// validity mask, a difference counts where both of its pixels are valid (masked means).
///
/// `disparity` is (B, 1, H, W) > 0, `image` (B, C, H, W) in [0, 1], H, W >= 2, same dtype and device;
/// `valid` optional (B, 1, H, W). Returns a scalar >= 0. The paper's per-scale weight `1 / 2^scale`
/// is [`smoothness_scale_weight`], applied by the caller.
///
/// ```
/// use tch::{Device, Kind, Tensor};
/// let d = Tensor::full([1, 1, 6, 6], 0.3, (Kind::Float, Device::Cpu));
/// let i = Tensor::rand([1, 3, 6, 6], (Kind::Float, Device::Cpu));
/// let l = fogvo_losses::edge_aware_smoothness(&d, &i, None).unwrap();
/// assert_eq!(l.double_value(&[]), 0.0);
/// ```
pub fn edge_aware_smoothness(
    disparity: &Tensor,
    image: &Tensor,
    valid: Option<&Tensor>,
) -> Result<Tensor, LossError> {
    SmoothnessLoss::default().forward(disparity, image, valid)
}

/// The weight of the smoothness term at pyramid level `scale` (0 = full resolution), relative to
/// level 0: `1 / 2^scale` (monodepth2).
pub fn smoothness_scale_weight(scale: u32) -> f64 {
    1.0 / f64::from(2u32.saturating_pow(scale))
}

/// The configured Eq. 6 loss (struct form of [`edge_aware_smoothness`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmoothnessLoss {
    /// Divide the disparity by its per-image mean first (default `true`, the scale-free form of Eq. 6).
    pub normalize: bool,
}

impl Default for SmoothnessLoss {
    fn default() -> Self {
        Self { normalize: true }
    }
}

impl SmoothnessLoss {
    /// Eq. 6, as [`edge_aware_smoothness`]. Returns a scalar.
    pub fn forward(
        &self,
        disparity: &Tensor,
        image: &Tensor,
        valid: Option<&Tensor>,
    ) -> Result<Tensor, LossError> {
        const F: &str = "edge_aware_smoothness";
        let [b, _, h, w] = check::image(F, "image", image, 2, 2)?;
        check::image(F, "disparity", disparity, 2, 2)?;
        if disparity.size() != [b, 1, h, w] {
            return Err(LossError::Shape {
                function: F,
                arg: "disparity",
                expected: format!("(B, 1, H, W) = [{b}, 1, {h}, {w}] as `image`"),
                got: disparity.size(),
            });
        }
        check::like(F, "disparity", disparity, "image", image, true)?;
        let m = check::mask(F, "valid", valid, "disparity", disparity)?;
        let kind = image.kind();
        let d = if self.normalize {
            let mean = disparity.mean_dim(&[2i64, 3][..], true, kind);
            disparity / (mean + DISPARITY_MEAN_EPS)
        } else {
            disparity.shallow_clone()
        };
        let dx = |t: &Tensor| t.narrow(3, 1, w - 1) - t.narrow(3, 0, w - 1);
        let dy = |t: &Tensor| t.narrow(2, 1, h - 1) - t.narrow(2, 0, h - 1);
        let ix = dx(image).abs().mean_dim(&[1i64][..], true, kind);
        let iy = dy(image).abs().mean_dim(&[1i64][..], true, kind);
        let sx = dx(&d).abs() * (-ix).exp();
        let sy = dy(&d).abs() * (-iy).exp();
        let (mx, my) = match &m {
            None => (None, None),
            Some(m) => (
                Some(m.narrow(3, 1, w - 1) * m.narrow(3, 0, w - 1)),
                Some(m.narrow(2, 1, h - 1) * m.narrow(2, 0, h - 1)),
            ),
        };
        Ok(masked_mean_unchecked(&sx, mx.as_ref()) + masked_mean_unchecked(&sy, my.as_ref()))
    }
}

/// SfMLearner's second-order smoothness of a disparity map (Zhou et al. 2017):
///
/// `L_s2 = mean|dxx d| + mean|dxy d| + mean|dyx d| + mean|dyy d|`,
///
/// with the forward differences `dx`, `dy` of [`edge_aware_smoothness`] applied twice (`dxy = dy(dx d)`,
/// `dyx = dx(dy d)`). It is zero for any disparity that is affine in the pixel coordinates (a plane
/// seen by a pinhole camera has an affine inverse depth), and not edge-aware. `disparity` is
/// (B, 1, H, W), H, W >= 3. Returns a scalar >= 0; the per-scale weight is the caller's.
///
/// ```
/// use tch::{Device, Kind, Tensor};
/// let u = Tensor::arange(8, (Kind::Float, Device::Cpu)).view([1, 1, 1, 8]).expand([1, 1, 5, 8], false);
/// let plane = &u * 0.01 + 0.2;
/// let l = fogvo_losses::second_order_smoothness(&plane).unwrap();
/// assert!(l.double_value(&[]).abs() < 1e-7);
/// ```
pub fn second_order_smoothness(disparity: &Tensor) -> Result<Tensor, LossError> {
    const F: &str = "second_order_smoothness";
    let [_, c, _, _] = check::image(F, "disparity", disparity, 3, 3)?;
    if c != 1 {
        return Err(LossError::Shape {
            function: F,
            arg: "disparity",
            expected: "(B, 1, H, W)".to_string(),
            got: disparity.size(),
        });
    }
    let kind = disparity.kind();
    let dx = |t: &Tensor| {
        let w = t.size()[3];
        t.narrow(3, 1, w - 1) - t.narrow(3, 0, w - 1)
    };
    let dy = |t: &Tensor| {
        let h = t.size()[2];
        t.narrow(2, 1, h - 1) - t.narrow(2, 0, h - 1)
    };
    let (gx, gy) = (dx(disparity), dy(disparity));
    let parts = [dx(&gx), dy(&gx), dx(&gy), dy(&gy)];
    let mut total = parts[0].abs().mean(kind);
    for p in &parts[1..] {
        total += p.abs().mean(kind);
    }
    Ok(total)
}
