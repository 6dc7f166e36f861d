//! Eq. 12 perceptual loss: mean squared distance between features of a frozen extractor.

use crate::mask::masked_mean_unchecked;
use crate::{LossError, check};
use tch::Tensor;

/// A frozen feature extractor for the perceptual loss (Eq. 12). It receives RGB images in [0, 1],
/// (B, 3, H, W), and does its own input normalisation (e.g. ImageNet mean/std).
pub trait FeatureExtractor {
    /// Features of `images`, any shape (B, C', H', W').
    fn features(&self, images: &tch::Tensor) -> Result<tch::Tensor, tch::TchError>;
}

impl<T: FeatureExtractor + ?Sized> FeatureExtractor for &T {
    fn features(&self, images: &Tensor) -> Result<Tensor, tch::TchError> {
        (**self).features(images)
    }
}

impl<T: FeatureExtractor + ?Sized> FeatureExtractor for Box<T> {
    fn features(&self, images: &Tensor) -> Result<Tensor, tch::TchError> {
        (**self).features(images)
    }
}

/// Eq. 12 perceptual loss, the mean squared distance between the features of the synthesised and
/// the real image:
///
/// `L_per = mean_{c, x, y} (phi(Î) - phi(I))^2`
///
/// with `phi` = `extractor` (fogvo-nets' VGG-16 at relu5_1 in the paper). This is the paper's
/// `1 / (W H) sum_{x, y} |phi(Î) - phi(I)|^2` divided by the feature count C' (a constant absorbed
/// by `lambda_per`). With `valid` (B, 1, H, W), the mask is area-resized to the feature grid
/// (adaptive average pooling) and weights a masked mean; features must then be (B, C', H', W').
///
/// `pred` (Î) and `target` (I) are (B, 3, H, W) in [0, 1], same shape, dtype and device; gradients
/// flow into `pred` through the extractor. Returns a scalar >= 0.
pub fn perceptual_loss(
    extractor: &dyn FeatureExtractor,
    pred: &Tensor,
    target: &Tensor,
    valid: Option<&Tensor>,
) -> Result<Tensor, LossError> {
    const F: &str = "perceptual_loss";
    let [b, _, _, _] = check::image(F, "target", target, 1, 1)?;
    if target.size()[1] != 3 {
        return Err(LossError::Shape {
            function: F,
            arg: "target",
            expected: "an RGB image (B, 3, H, W)".to_string(),
            got: target.size(),
        });
    }
    check::same(F, "pred", pred, "target", target)?;
    let m = check::mask(F, "valid", valid, "target", target)?;
    let fp = extractor
        .features(pred)
        .map_err(|source| LossError::Extractor {
            function: F,
            arg: "pred",
            source,
        })?;
    let ft = extractor
        .features(target)
        .map_err(|source| LossError::Extractor {
            function: F,
            arg: "target",
            source,
        })?;
    if fp.size() != ft.size() || fp.numel() == 0 || fp.size().first() != Some(&b) {
        return Err(LossError::Shape {
            function: F,
            arg: "extractor.features(pred)",
            expected: format!(
                "non-empty features with batch {b}, the shape of the target's {:?}",
                ft.size()
            ),
            got: fp.size(),
        });
    }
    check::floating(F, "extractor.features(pred)", &fp)?;
    check::like(
        F,
        "extractor.features(target)",
        &ft,
        "extractor.features(pred)",
        &fp,
        true,
    )?;
    let sq = (fp - ft).square();
    match m {
        None => Ok(sq.mean(sq.kind())),
        Some(m) => {
            let fs = sq.size();
            if fs.len() != 4 {
                return Err(LossError::Shape {
                    function: F,
                    arg: "extractor.features(pred)",
                    expected: "4-D features (B, C', H', W') when a validity mask is given"
                        .to_string(),
                    got: fs,
                });
            }
            let mask = m
                .mean_dim(&[1i64][..], true, m.kind())
                .adaptive_avg_pool2d([fs[2], fs[3]])
                .to_kind(sq.kind());
            Ok(masked_mean_unchecked(&sq, Some(&mask)))
        }
    }
}

/// The Eq. 12 loss holding its extractor (struct form of [`perceptual_loss`]).
pub struct PerceptualLoss<E: FeatureExtractor> {
    /// The frozen feature extractor `phi`.
    pub extractor: E,
}

impl<E: FeatureExtractor> PerceptualLoss<E> {
    /// A perceptual loss over `extractor`'s features.
    pub fn new(extractor: E) -> Self {
        Self { extractor }
    }

    /// Eq. 12, as [`perceptual_loss`]. Returns a scalar.
    pub fn forward(
        &self,
        pred: &Tensor,
        target: &Tensor,
        valid: Option<&Tensor>,
    ) -> Result<Tensor, LossError> {
        perceptual_loss(&self.extractor, pred, target, valid)
    }
}
