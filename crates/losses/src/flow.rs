//! GeoNet's second-stage losses on a full optical flow (Yin and Shi, CVPR 2018, Section 3.3-3.4):
//! the flow warp loss, the edge-aware flow smoothness and the forward-backward consistency loss,
//! each restricted to the non-occluded pixels of [`geometric_consistency_mask`].
//!
//! A flow is (B, 2, H, W), `[du, dv]` in pixels of its H x W grid; `f_fw` maps target pixels into
//! the source (`I_tgt(p) ~ I_src(p + f_fw(p))`), `f_bw` source pixels into the target.

use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::consistency::{check_flow_pair, forward_backward_difference};
use crate::mask::masked_mean_unchecked;
use crate::photometric::photometric_loss;
use crate::smoothness::{SmoothnessLoss, smoothness_scale_weight};
use crate::{
    GEOMETRIC_CONSISTENCY_ALPHA, GEOMETRIC_CONSISTENCY_BETA, LossError, PHOTOMETRIC_ALPHA, check,
    geometric_consistency_mask,
};

/// GeoNet's weight `lambda_fw` of the flow warp loss.
pub const FLOW_WARP_WEIGHT: f64 = 1.0;
/// GeoNet's weight `lambda_fs` of the flow smoothness.
pub const FLOW_SMOOTHNESS_WEIGHT: f64 = 0.2;
/// GeoNet's weight `lambda_gc` of the geometric consistency loss.
pub const FLOW_CONSISTENCY_WEIGHT: f64 = 0.2;

/// `flow` must be (B, 2, H, W) with the B, H, W, dtype and device of the image `name` (checked too).
fn check_flow_of(
    function: &'static str,
    flow: &Tensor,
    name: &'static str,
    image: &Tensor,
) -> Result<(), LossError> {
    let [b, _, h, w] = check::image(function, name, image, 2, 2)?;
    if flow.size() != [b, 2, h, w] {
        return Err(LossError::Shape {
            function,
            arg: "flow",
            expected: format!("(B, 2, H, W) = [{b}, 2, {h}, {w}] as `{name}`"),
            got: flow.size(),
        });
    }
    check::like(function, "flow", flow, name, image, true)
}

/// The flow warp loss of one direction: the Eq. 5 photometric error (SSIM + L1, [`photometric_loss`])
/// of the source warped along the flow against the target, over the pixels of `mask`:
///
/// `L_fw = sum(M pe(I_src<p + f(p)>, I_tgt)) / sum(M)`,
///
/// with bilinear sampling, border padding ([`fogvo_warp::flow_warp`]). `source`, `target`
/// (B, C, H, W) in [0, 1], `flow` (B, 2, H, W) pixels, `mask` (B, 1, H, W) optional (e.g. the
/// consistency mask), `alpha` the SSIM share (GeoNet: [`PHOTOMETRIC_ALPHA`]). Returns a scalar,
/// differentiable w.r.t. the flow and the images.
pub fn flow_warp_loss(
    source: &Tensor,
    target: &Tensor,
    flow: &Tensor,
    mask: Option<&Tensor>,
    alpha: f64,
) -> Result<Tensor, LossError> {
    const F: &str = "flow_warp_loss";
    check_flow_of(F, flow, "target", target)?;
    check::same(F, "source", source, "target", target)?;
    let warped = fogvo_warp::flow_warp(source, flow)
        .map_err(|source| LossError::Warp {
            function: F,
            source,
        })?
        .warped;
    photometric_loss(&warped, target, mask, alpha)
}

/// GeoNet's edge-aware first-order smoothness of a flow, the mean over its two components of
/// Eq. 6 without normalisation ([`SmoothnessLoss`] with `normalize = false`):
///
/// `L_fs = 1/2 sum_{c in (u, v)} [mean(|dx f_c| e^{-mean_ch |dx I|}) + mean(|dy f_c| e^{-mean_ch |dy I|})]`.
///
/// `flow` (B, 2, H, W) pixels, `image` (B, C, H, W) the image the flow is defined on (its target),
/// H, W >= 2, same dtype and device. Returns a scalar >= 0, 0 for a constant flow.
///
/// ```
/// use tch::{Device, Kind, Tensor};
/// let f = Tensor::full([1, 2, 6, 8], 1.5, (Kind::Float, Device::Cpu));
/// let i = Tensor::rand([1, 3, 6, 8], (Kind::Float, Device::Cpu));
/// assert_eq!(fogvo_losses::flow_smoothness(&f, &i).unwrap().double_value(&[]), 0.0);
/// ```
pub fn flow_smoothness(flow: &Tensor, image: &Tensor) -> Result<Tensor, LossError> {
    const F: &str = "flow_smoothness";
    check_flow_of(F, flow, "image", image)?;
    let raw = SmoothnessLoss { normalize: false };
    let u = raw.forward(&flow.narrow(1, 0, 1), image, None)?;
    let v = raw.forward(&flow.narrow(1, 1, 1), image, None)?;
    Ok((u + v) * 0.5)
}

/// GeoNet's forward-backward consistency loss of one direction: the channel-mean L1 of the
/// round trip `f_fw(p) + f_bw<p + f_fw(p)>` over the pixels of `mask`,
///
/// `L_gc = sum(M mean_c |f_fw + f_bw<p + f_fw>|) / sum(M)`,
///
/// differentiable w.r.t. both flows (`mask` is a constant; GeoNet's is
/// [`geometric_consistency_mask`]). `flow_fw`, `flow_bw` (B, 2, H, W) pixels, one shape, dtype and
/// device; `mask` (B, 1, H, W) optional. Returns a scalar >= 0, 0 where the flows are inverse to each
/// other.
pub fn flow_consistency_loss(
    flow_fw: &Tensor,
    flow_bw: &Tensor,
    mask: Option<&Tensor>,
) -> Result<Tensor, LossError> {
    const F: &str = "flow_consistency_loss";
    check_flow_pair(F, flow_fw, flow_bw)?;
    let m = check::mask(F, "mask", mask, "flow_fw", flow_fw)?;
    let (diff, _) = forward_backward_difference(F, flow_fw, flow_bw)?;
    let per_pixel = diff.abs().mean_dim(&[1i64][..], true, flow_fw.kind());
    Ok(masked_mean_unchecked(&per_pixel, m.as_ref()))
}

/// The terms of [`FlowLoss::terms`] at one pyramid level, unweighted (scalars).
#[derive(Debug)]
pub struct FlowLossTerms {
    /// `L_fw`: forward plus backward flow warp loss (GeoNet sums the two directions).
    pub warp: Tensor,
    /// `L_fs`: forward plus backward flow smoothness, times `1 / 2^(level + 1)`.
    pub smoothness: Tensor,
    /// `L_gc`: the mean of the forward and backward consistency losses (0 when `consistency` = 0).
    pub consistency: Tensor,
    /// Share of the pixels that the consistency masks keep, both directions (detached).
    pub non_occluded: Tensor,
}

/// GeoNet's second-stage loss of a (target, source) pair at one pyramid level (struct form of
/// [`flow_warp_loss`], [`flow_smoothness`], [`flow_consistency_loss`]), as GeoNet's `build_losses`
/// combines them:
///
/// `L = lambda_fw (L_fw(fw) + L_fw(bw)) + lambda_fs / 2^(s+1) (L_fs(fw) + L_fs(bw))
///    + lambda_gc / 2 (L_gc(fw) + L_gc(bw))`,
///
/// with the warp and consistency losses over the non-occluded pixels `M_fw`, `M_bw` of
/// [`geometric_consistency_mask`] (tolerance `consistency_alpha / 2^s` in this level's pixels,
/// `consistency_beta`) when `consistency > 0`, else over every pixel (GeoNet's switch). The
/// `lambda`s are applied by the caller; [`FlowLossTerms`] holds the bracketed sums with their
/// per-level factors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlowLoss {
    /// SSIM share of the photometric error (GeoNet: 0.85).
    pub alpha: f64,
    /// Absolute tolerance of the consistency check, full-resolution pixels (GeoNet: 3).
    pub consistency_alpha: f64,
    /// Relative tolerance of the consistency check (GeoNet: 0.05).
    pub consistency_beta: f64,
    /// Whether the consistency term is on (its weight > 0): it also restricts the warp loss.
    pub consistency: bool,
}

impl Default for FlowLoss {
    fn default() -> Self {
        Self {
            alpha: PHOTOMETRIC_ALPHA,
            consistency_alpha: GEOMETRIC_CONSISTENCY_ALPHA,
            consistency_beta: GEOMETRIC_CONSISTENCY_BETA,
            consistency: true,
        }
    }
}

impl FlowLoss {
    /// The terms at pyramid level `level` (0 = full resolution) for `target` and `source`
    /// (B, C, H, W) and the full flows `flow_fw` (target -> source) and `flow_bw` (source -> target),
    /// (B, 2, H, W) pixels of this level.
    pub fn terms(
        &self,
        target: &Tensor,
        source: &Tensor,
        flow_fw: &Tensor,
        flow_bw: &Tensor,
        level: u32,
    ) -> Result<FlowLossTerms, LossError> {
        const F: &str = "FlowLoss::terms";
        check::parameter(F, "alpha", self.alpha, 0.0, 1.0, "must lie in [0, 1]")?;
        check_flow_pair(F, flow_fw, flow_bw)?;
        let scale = smoothness_scale_weight(level);
        let masks = if self.consistency {
            let a = self.consistency_alpha * scale;
            let b = self.consistency_beta;
            Some((
                geometric_consistency_mask(flow_fw, flow_bw, a, b)?,
                geometric_consistency_mask(flow_bw, flow_fw, a, b)?,
            ))
        } else {
            None
        };
        let (m_fw, m_bw) = match &masks {
            Some((f, b)) => (Some(f), Some(b)),
            None => (None, None),
        };
        let warp = flow_warp_loss(source, target, flow_fw, m_fw, self.alpha)?
            + flow_warp_loss(target, source, flow_bw, m_bw, self.alpha)?;
        let smoothness =
            (flow_smoothness(flow_fw, target)? + flow_smoothness(flow_bw, source)?) * (scale * 0.5);
        let (consistency, non_occluded) = match &masks {
            Some((f, b)) => (
                (flow_consistency_loss(flow_fw, flow_bw, Some(f))?
                    + flow_consistency_loss(flow_bw, flow_fw, Some(b))?)
                    * 0.5,
                ((f.mean(f.kind()) + b.mean(b.kind())) * 0.5).detach(),
            ),
            None => (warp.zeros_like(), warp.ones_like().detach()),
        };
        Ok(FlowLossTerms {
            warp,
            smoothness,
            consistency,
            non_occluded,
        })
    }
}
