//! Eq. 5 pixel loss: L1 + SSIM photometric error, explainability mask and its regulariser, and the
//! per-pixel minimum over source views.

use crate::mask::{masked_mean_unchecked, zero_like_scalar};
use crate::ssim::SsimLoss;
use crate::{LossError, check};
use serde::{Deserialize, Serialize};
use tch::Tensor;

/// Weight `a` of the SSIM term in the photometric error of Eq. 5 (monodepth2, GeoNet: 0.85).
pub const PHOTOMETRIC_ALPHA: f64 = 0.85;
/// Weight `lambda_reg` of the explainability regulariser `L_reg(M)` in Eq. 5 (SfMLearner's 0.2).
pub const MASK_REG_WEIGHT: f64 = 0.2;
/// Error given to a pixel that a source view does not see, so that the per-pixel minimum over views
/// ignores it (photometric errors lie in [0, 1] for images in [0, 1]).
pub const UNSEEN_ERROR: f64 = 1.0e4;
/// Lower clamp of the explainability mask inside `log` of `L_reg`, keeping `-log(M)` finite at M = 0.
pub const MASK_LOG_EPS: f64 = 1.0e-12;
/// Offset added to the identity (unwarped) errors of auto-masking, so that a pixel whose
/// reconstruction is exactly as good as the unwarped source keeps its reconstruction error
/// (monodepth2 breaks such ties with random noise of size 1e-5; a constant keeps the loss deterministic).
pub const AUTO_MASK_TIE: f64 = 1.0e-5;

/// Per-pixel photometric error of Eq. 5, averaged over channels:
///
/// `pe(Î, I) = (1 - a) mean_c |Î - I| + a mean_c clamp((1 - SSIM(Î, I)) / 2, 0, 1)`
///
/// with SSIM as in [`crate::ssim_map`]. `pred` (Î) and `target` (I) are (B, C, H, W) images in [0, 1]
/// with H, W >= 2, same shape, dtype and device; `alpha` (a) in [0, 1], usually [`PHOTOMETRIC_ALPHA`].
/// Returns (B, 1, H, W), 0 where the images agree.
pub fn photometric_error_map(
    pred: &Tensor,
    target: &Tensor,
    alpha: f64,
) -> Result<Tensor, LossError> {
    const F: &str = "photometric_error_map";
    check_pair(F, pred, target, alpha)?;
    Ok(error_map_unchecked(pred, target, alpha))
}

/// Photometric loss between one reconstruction and its target: the masked mean of
/// [`photometric_error_map`] over the valid pixels,
///
/// `L_pho = sum(m * pe(Î, I)) / sum(m)`,
///
/// `valid` (B, 1, H, W) or (B, C, H, W) optional. With `alpha = 0` this is the mean L1 distance.
/// Returns a scalar, 0 iff `pred == target` on the valid pixels.
///
/// ```
/// use tch::{Device, Kind, Tensor};
/// let i = Tensor::rand([2, 3, 8, 8], (Kind::Float, Device::Cpu));
/// let l = fogvo_losses::photometric_loss(&i, &i, None, fogvo_losses::PHOTOMETRIC_ALPHA).unwrap();
/// assert!(l.double_value(&[]).abs() < 1e-6);
/// ```
pub fn photometric_loss(
    pred: &Tensor,
    target: &Tensor,
    valid: Option<&Tensor>,
    alpha: f64,
) -> Result<Tensor, LossError> {
    const F: &str = "photometric_loss";
    check_pair(F, pred, target, alpha)?;
    let m = check::mask(F, "valid", valid, "target", target)?;
    Ok(masked_mean_unchecked(
        &error_map_unchecked(pred, target, alpha),
        m.as_ref(),
    ))
}

/// SfMLearner's explainability regulariser `L_reg(M)`: the binary cross-entropy of the mask against
/// the constant label 1, which keeps the mask from collapsing to 0,
///
/// `L_reg(M) = mean(-log(max(M, MASK_LOG_EPS)))`.
///
/// `mask` is (B, 1, H, W) (or any 4-D shape) with values in [0, 1]. Returns a scalar >= 0, 0 at M = 1.
pub fn explainability_regularization(mask: &Tensor) -> Result<Tensor, LossError> {
    const F: &str = "explainability_regularization";
    check::dims4(F, "mask", mask)?;
    check::floating(F, "mask", mask)?;
    Ok(reg_unchecked(mask))
}

/// How the per-view losses of several source views are combined in [`pixel_loss`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceReduction {
    /// Mean over views of each view's masked mean error (SfMLearner sums over views; the mean differs
    /// only by the factor of the number of views).
    #[default]
    Mean,
    /// monodepth2's per-pixel minimum reprojection error: at each pixel, the smallest error among the
    /// views that see it (occlusion-robust); then the mean over pixels seen by at least one view.
    Min,
}

/// One synthesised view for the pixel loss: the source image warped into the target view (Eq. 1),
/// with the warp's validity mask and, optionally, the pose network's explainability mask `M`.
#[derive(Debug, Clone, Copy)]
pub struct SourceView<'a> {
    /// The reconstruction Î of the target from this source, (B, C, H, W) in [0, 1].
    pub warped: &'a Tensor,
    /// Which pixels the warp could fill (in front of the camera, inside the source image),
    /// (B, 1, H, W), bool or {0, 1}/[0, 1] floats; `None` = all.
    pub valid: Option<&'a Tensor>,
    /// SfMLearner's explainability mask `M` for this view, (B, 1, H, W) in (0, 1), same dtype as the
    /// images; `None` = 1 everywhere (and no `L_reg` term for this view).
    pub explainability: Option<&'a Tensor>,
    /// The unwarped source image, (B, C, H, W) like `warped`: with [`PixelLoss::auto_mask`] its
    /// identity error `pe(I_src, I)` competes with the reconstruction's (monodepth2's auto-masking of
    /// pixels that do not move relative to the camera). Required for every view when `auto_mask` is on,
    /// ignored otherwise.
    pub identity: Option<&'a Tensor>,
}

impl<'a> SourceView<'a> {
    /// A view with only the reconstruction (all pixels valid, no explainability mask).
    pub fn new(warped: &'a Tensor) -> Self {
        Self {
            warped,
            valid: None,
            explainability: None,
            identity: None,
        }
    }
}

/// The parts of the Eq. 5 pixel loss (scalars), for logging; `total` is what to optimise.
#[derive(Debug)]
pub struct PixelLossTerms {
    /// `L_p = photometric + mask_reg_weight * mask_reg`.
    pub total: Tensor,
    /// The explainability-weighted photometric term, combined over views.
    pub photometric: Tensor,
    /// `L_reg(M)` averaged over the views that carry a mask (0 when none does).
    pub mask_reg: Tensor,
    /// With [`PixelLoss::auto_mask`]: the share of (pixel, view) errors (`Mean`) or of pixels (`Min`)
    /// where an identity error was the smaller, i.e. that auto-masking removed (detached scalar).
    pub auto_masked: Option<Tensor>,
}

/// Eq. 5 pixel loss of a target image against its reconstructions from one or more source views:
///
/// `L_p = lambda_reg L_reg(M) + sum(v * M * pe(Î, I)) / sum(v)`,
/// `pe = (1 - a) |Î - I| + a (1 - SSIM(Î, I)) / 2` (channel means, see [`photometric_error_map`]),
///
/// with `v` the warp's validity mask, `M` the explainability mask (1 when absent), `a` = `alpha`,
/// `lambda_reg` = `mask_reg_weight` and [`explainability_regularization`] for `L_reg`. Several views are
/// combined per `reduction` ([`SourceReduction::Mean`]: the mean of the per-view losses;
/// [`SourceReduction::Min`]: the per-pixel minimum over the views that see the pixel). The paper's
/// printed Eq. 5 writes SSIM where the dissimilarity `(1 - SSIM) / 2` is meant. The 2^scale pyramid
/// weighting is the caller's.
///
/// `target` is (B, C, H, W), each view's tensors as documented on [`SourceView`]. Returns a scalar.
pub fn pixel_loss(
    target: &Tensor,
    views: &[SourceView<'_>],
    alpha: f64,
    mask_reg_weight: f64,
    reduction: SourceReduction,
) -> Result<Tensor, LossError> {
    Ok(PixelLoss {
        alpha,
        mask_reg_weight,
        reduction,
        auto_mask: false,
    }
    .terms(target, views)?
    .total)
}

/// The configured Eq. 5 pixel loss (struct form of [`pixel_loss`]); serde so it sits in a training
/// config. Defaults: `alpha` = [`PHOTOMETRIC_ALPHA`], `mask_reg_weight` = [`MASK_REG_WEIGHT`],
/// `reduction` = [`SourceReduction::Mean`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PixelLoss {
    /// SSIM weight `a` in [0, 1].
    pub alpha: f64,
    /// Weight `lambda_reg` >= 0 of the explainability regulariser.
    pub mask_reg_weight: f64,
    /// How several source views are combined.
    pub reduction: SourceReduction,
    /// monodepth2's auto-masking: each view's identity error `pe(I_src, I) + AUTO_MASK_TIE`
    /// ([`SourceView::identity`], no gradient) competes with its reconstruction error, so pixels that
    /// the unwarped source already explains (a car moving with the camera, a static camera, a
    /// texture-less region) carry no gradient. `Mean`: each view's error becomes
    /// `min(pe(Î, I), pe(I_src, I) + tie)`; `Min`: the identity errors join the per-pixel minimum.
    pub auto_mask: bool,
}

impl Default for PixelLoss {
    fn default() -> Self {
        Self {
            alpha: PHOTOMETRIC_ALPHA,
            mask_reg_weight: MASK_REG_WEIGHT,
            reduction: SourceReduction::Mean,
            auto_mask: false,
        }
    }
}

impl PixelLoss {
    /// Eq. 5 total, as [`pixel_loss`]. Returns a scalar.
    pub fn forward(&self, target: &Tensor, views: &[SourceView<'_>]) -> Result<Tensor, LossError> {
        Ok(self.terms(target, views)?.total)
    }

    /// Eq. 5 with its parts, for logging. Errors name the view index only through the argument names
    /// `views.warped`, `views.valid`, `views.explainability`.
    pub fn terms(
        &self,
        target: &Tensor,
        views: &[SourceView<'_>],
    ) -> Result<PixelLossTerms, LossError> {
        const F: &str = "pixel_loss";
        check::parameter(
            F,
            "mask_reg_weight",
            self.mask_reg_weight,
            0.0,
            f64::MAX,
            "must be >= 0",
        )?;
        if views.is_empty() {
            return Err(LossError::Empty {
                function: F,
                arg: "views",
                what: "at least one source view",
            });
        }
        let [b, _, h, w] = check::image(F, "target", target, 2, 2)?;
        let mut errors = Vec::with_capacity(views.len());
        let mut valids = Vec::with_capacity(views.len());
        let mut regs = Vec::new();
        let mut identities = Vec::new();
        for view in views {
            check_pair(F, view.warped, target, self.alpha)?;
            let valid = check::mask(F, "views.valid", view.valid, "target", target)?;
            if let Some(v) = &valid {
                if v.size()[1] != 1 {
                    return Err(LossError::Shape {
                        function: F,
                        arg: "views.valid",
                        expected: format!("(B, 1, H, W) = [{b}, 1, {h}, {w}]"),
                        got: v.size(),
                    });
                }
            }
            if let Some(m) = view.explainability {
                if m.size() != [b, 1, h, w] {
                    return Err(LossError::Shape {
                        function: F,
                        arg: "views.explainability",
                        expected: format!("(B, 1, H, W) = [{b}, 1, {h}, {w}]"),
                        got: m.size(),
                    });
                }
                check::like(F, "views.explainability", m, "target", target, true)?;
            }
            let error = error_map_unchecked(view.warped, target, self.alpha);
            let error = match view.explainability {
                None => error,
                Some(m) => {
                    regs.push(reg_unchecked(m));
                    error * m
                }
            };
            if self.auto_mask {
                let source = view.identity.ok_or(LossError::Empty {
                    function: F,
                    arg: "views.identity",
                    what: "the unwarped source of every view when auto_mask is on",
                })?;
                check::same(F, "views.identity", source, "target", target)?;
                let id = error_map_unchecked(&source.detach(), target, self.alpha) + AUTO_MASK_TIE;
                identities.push(id.detach());
            }
            errors.push(error);
            valids.push(valid);
        }
        let mut auto_masked = None;
        let photometric = match self.reduction {
            SourceReduction::Mean => {
                let mut per_view = Vec::with_capacity(errors.len());
                let mut removed = Vec::new();
                for (i, (e, v)) in errors.iter().zip(&valids).enumerate() {
                    let e = match identities.get(i) {
                        Some(id) => {
                            removed
                                .push(id.lt_tensor(e).to_kind(target.kind()).mean(target.kind()));
                            e.minimum(id)
                        }
                        None => e.shallow_clone(),
                    };
                    per_view.push(masked_mean_unchecked(&e, v.as_ref()));
                }
                if !removed.is_empty() {
                    auto_masked = Some(Tensor::stack(&removed, 0).mean(target.kind()).detach());
                }
                Tensor::stack(&per_view, 0).mean(target.kind())
            }
            SourceReduction::Min => {
                let unseen = errors[0].full_like(UNSEEN_ERROR);
                let mut seen: Option<Tensor> = None;
                let mut masked = Vec::with_capacity(errors.len() + identities.len());
                for (e, v) in errors.iter().zip(&valids) {
                    match v {
                        None => {
                            masked.push(e.shallow_clone());
                            seen = Some(e.ones_like());
                        }
                        Some(v) => {
                            masked.push(e.where_self(&v.gt(0.0), &unseen));
                            seen = Some(match seen {
                                None => v.shallow_clone(),
                                Some(s) => s.maximum(v),
                            });
                        }
                    }
                }
                if identities.is_empty() {
                    let min = Tensor::stack(&masked, 0).amin([0i64], false);
                    masked_mean_unchecked(&min, seen.as_ref())
                } else {
                    // The unwarped sources see every pixel.
                    let n = masked.len() as i64;
                    masked.extend(identities.iter().map(|t| t.shallow_clone()));
                    let (min, arg) = Tensor::stack(&masked, 0).min_dim(0, false);
                    auto_masked = Some(arg.ge(n).to_kind(target.kind()).mean(target.kind()));
                    min.mean(target.kind())
                }
            }
        };
        let mask_reg = if regs.is_empty() {
            zero_like_scalar(target)
        } else {
            Tensor::stack(&regs, 0).mean(target.kind())
        };
        let total = &photometric + &mask_reg * self.mask_reg_weight;
        Ok(PixelLossTerms {
            total,
            photometric,
            mask_reg,
            auto_masked,
        })
    }
}

fn check_pair(
    function: &'static str,
    pred: &Tensor,
    target: &Tensor,
    alpha: f64,
) -> Result<(), LossError> {
    check::parameter(function, "alpha", alpha, 0.0, 1.0, "must lie in [0, 1]")?;
    check::image(function, "target", target, 2, 2)?;
    check::same(function, "pred", pred, "target", target)
}

fn error_map_unchecked(pred: &Tensor, target: &Tensor, alpha: f64) -> Tensor {
    let kind = target.kind();
    let l1 = (pred - target).abs().mean_dim(&[1i64][..], true, kind);
    if alpha == 0.0 {
        return l1;
    }
    let dssim = SsimLoss::default()
        .dissimilarity_unchecked(pred, target)
        .mean_dim(&[1i64][..], true, kind);
    l1 * (1.0 - alpha) + dssim * alpha
}

fn reg_unchecked(mask: &Tensor) -> Tensor {
    -mask.clamp_min(MASK_LOG_EPS).log().mean(mask.kind())
}
