//! One half of the cycle (Section 3.A): a target view reconstructed from its source views with the
//! target's depth and the poses (Eq. 1), scored at every scale by Eq. 5 (with the explainability
//! mask) and Eq. 11, and averaged over scales (Eq. 13). The forward and the backward half are both
//! this function; they differ only in what they pass.

use anyhow::Result;
use tch::{Kind, Tensor};

use fogvo_losses::{PixelLoss, SourceView, gradient_loss};
use fogvo_warp::reconstruct;

/// One scale of a half: N targets, their depths and intrinsics, and V source views of each.
pub struct HalfScale {
    /// Target images (N, 3, h, w).
    pub target: Tensor,
    /// The targets' depth in the warps' unit (N, 1, h, w).
    pub depth: Tensor,
    /// Intrinsics of this scale (N, 3, 3).
    pub k: Tensor,
    /// Each source view's image (N, 3, h, w).
    pub sources: Vec<Tensor>,
    /// Each source view's explainability mask `M` (N, 1, h, w), or `None`.
    pub masks: Vec<Option<Tensor>>,
}

/// How a half scores its reconstructions.
pub struct HalfLoss {
    /// Eq. 5 with its source reduction and auto-masking.
    pub pixel: PixelLoss,
    /// Restrict the image losses to the warp's valid pixels (`[experimental] valid_mask`).
    pub valid_mask: bool,
    /// Compute Eq. 11 (the robust variants).
    pub gradient: bool,
}

/// What a half gives back.
pub struct HalfOutput {
    /// Eq. 5's photometric part, averaged over scales.
    pub photometric: Tensor,
    /// `L_reg(M)`, averaged over scales.
    pub mask_reg: Tensor,
    /// Eq. 11, averaged over scales and source views (`HalfLoss::gradient`).
    pub gradient: Option<Tensor>,
    /// The reconstructions `[scale][view]`, (N, 3, h, w).
    pub warped: Vec<Vec<Tensor>>,
    /// Their validity masks `[scale][view]`, (N, 1, h, w).
    pub valid: Vec<Vec<Tensor>>,
    /// Share of the errors that auto-masking removed, averaged over scales (auto-masking only).
    pub auto_masked: Option<f64>,
}

fn mean(v: &[Tensor]) -> Tensor {
    Tensor::stack(v, 0).mean(Kind::Float)
}

/// Runs one half: for every scale, each source `j` is warped into the target with
/// `T_src_tgt = transforms[j]` ((N, 4, 4), the same at every scale) and the target's depth, then
/// scored against the target.
pub fn half_cycle(
    loss: &HalfLoss,
    transforms: &[Tensor],
    scales: &[HalfScale],
) -> Result<HalfOutput> {
    let mut photometric = Vec::with_capacity(scales.len());
    let mut mask_reg = Vec::with_capacity(scales.len());
    let mut gradient = Vec::new();
    let mut auto_masked = Vec::new();
    let mut warped = Vec::with_capacity(scales.len());
    let mut valid = Vec::with_capacity(scales.len());
    for sc in scales {
        let recs = sc
            .sources
            .iter()
            .zip(transforms)
            .map(|(src, t)| reconstruct(src, &sc.depth, t, &sc.k))
            .collect::<Result<Vec<_>, _>>()?;
        let views: Vec<SourceView> = recs
            .iter()
            .enumerate()
            .map(|(j, r)| SourceView {
                warped: &r.warped,
                valid: loss.valid_mask.then_some(&r.valid),
                explainability: sc.masks[j].as_ref(),
                identity: loss.pixel.auto_mask.then_some(&sc.sources[j]),
            })
            .collect();
        let terms = loss.pixel.terms(&sc.target, &views)?;
        photometric.push(terms.photometric);
        mask_reg.push(terms.mask_reg);
        if let Some(a) = terms.auto_masked {
            auto_masked.push(a.double_value(&[]));
        }
        if loss.gradient {
            let per_view = recs
                .iter()
                .map(|r| gradient_loss(&r.warped, &sc.target, loss.valid_mask.then_some(&r.valid)))
                .collect::<Result<Vec<_>, _>>()?;
            gradient.push(if per_view.len() == 1 {
                per_view[0].shallow_clone()
            } else {
                mean(&per_view)
            });
        }
        valid.push(recs.iter().map(|r| r.valid.shallow_clone()).collect());
        warped.push(recs.into_iter().map(|r| r.warped).collect());
    }
    Ok(HalfOutput {
        photometric: mean(&photometric),
        mask_reg: mean(&mask_reg),
        gradient: (!gradient.is_empty()).then(|| mean(&gradient)),
        warped,
        valid,
        auto_masked: (!auto_masked.is_empty())
            .then(|| auto_masked.iter().sum::<f64>() / auto_masked.len() as f64),
    })
}
