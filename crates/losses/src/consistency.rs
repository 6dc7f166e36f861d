//! GeoNet's forward-backward geometric consistency check (Yin and Shi, CVPR 2018, Section 3.4).
//!
//! A pixel `p` of the target whose forward flow `f_fw(p)` (target -> source) is consistent is carried
//! back by the source's backward flow: `f_fw(p) + f_bw(p + f_fw(p)) ~ 0`. Where it is not, the pixel is
//! occluded or moving, and the flow losses should ignore it. The mask is
//!
//! `M(p) = [ |f_fw(p) + f_bw<p + f_fw(p)>|_2 < max(alpha, beta |f_fw(p)|_2) ]`
//!
//! with `f_bw<.>` bilinear sampling (border padding) and GeoNet's `alpha = 3` px, `beta = 0.05`. A pixel
//! whose flow leaves the image is flagged as well (no backward flow to check it against).

use tch::Tensor;

use crate::check::{floating, like};
use crate::error::LossError;

/// `flow_fw` and `flow_bw` must be (B, 2, H, W) floating flows, H, W >= 2, of one shape, dtype and
/// device.
pub(crate) fn check_flow_pair(
    function: &'static str,
    flow_fw: &Tensor,
    flow_bw: &Tensor,
) -> Result<(), LossError> {
    check_flow(function, "flow_fw", flow_fw)?;
    check_flow(function, "flow_bw", flow_bw)?;
    if flow_bw.size() != flow_fw.size() {
        return Err(LossError::Shape {
            function,
            arg: "flow_bw",
            expected: format!("the shape of `flow_fw`, {:?}", flow_fw.size()),
            got: flow_bw.size(),
        });
    }
    like(function, "flow_bw", flow_bw, "flow_fw", flow_fw, true)
}

/// GeoNet's absolute tolerance, pixels.
pub const GEOMETRIC_CONSISTENCY_ALPHA: f64 = 3.0;
/// GeoNet's tolerance relative to the flow's length.
pub const GEOMETRIC_CONSISTENCY_BETA: f64 = 0.05;

fn check_flow(function: &'static str, arg: &'static str, t: &Tensor) -> Result<(), LossError> {
    let s = t.size();
    if s.len() != 4 || s[1] != 2 || s[2] < 2 || s[3] < 2 {
        return Err(LossError::Shape {
            function,
            arg,
            expected: "(B, 2, H, W) with H, W >= 2 (channels [du, dv] in pixels)".to_string(),
            got: s,
        });
    }
    floating(function, arg, t)
}

/// The consistency mask `M` (B, 1, H, W) of the module docs, 1 = consistent, in the dtype of
/// `flow_fw`; no gradient. `flow_fw` (target -> source) and `flow_bw` (source -> target) are
/// (B, 2, H, W) flows in pixels (`[du, dv]`), same shape, dtype and device. `alpha` >= 0 pixels and
/// `beta` >= 0 (finite).
///
/// The absolute tolerance is in pixels of the flows' grid: at a pyramid level `s` of GeoNet's
/// (which compares in full-resolution pixels, `|d| 2^s < max(alpha, beta |f| 2^s)`) pass
/// `alpha / 2^s`.
pub fn geometric_consistency_mask(
    flow_fw: &Tensor,
    flow_bw: &Tensor,
    alpha: f64,
    beta: f64,
) -> Result<Tensor, LossError> {
    const F: &str = "geometric_consistency_mask";
    check_flow_pair(F, flow_fw, flow_bw)?;
    for (name, v) in [("alpha", alpha), ("beta", beta)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(LossError::Parameter {
                function: F,
                name,
                value: v,
                reason: "must be finite and >= 0",
            });
        }
    }
    let (diff, inside) = forward_backward_difference(F, flow_fw, flow_bw)?;
    Ok(tch::no_grad(|| {
        let kind = flow_fw.kind();
        let diff = diff
            .square()
            .sum_dim_intlist(Some(&[1i64][..]), true, kind)
            .sqrt();
        let len = flow_fw
            .square()
            .sum_dim_intlist(Some(&[1i64][..]), true, kind)
            .sqrt();
        let tol = (len * beta).clamp_min(alpha);
        (diff.lt_tensor(&tol) * inside).to_kind(kind)
    }))
}

/// `f_fw(p) + f_bw<p + f_fw(p)>` (B, 2, H, W), differentiable w.r.t. both flows, and where
/// `p + f_fw(p)` lies inside the image (B, 1, H, W, no gradient): the backward flow sampled along
/// the forward one with fogvo-warp's [`fogvo_warp::flow_warp`] (bilinear, border padding).
/// Arguments checked by the caller.
pub(crate) fn forward_backward_difference(
    function: &'static str,
    flow_fw: &Tensor,
    flow_bw: &Tensor,
) -> Result<(Tensor, Tensor), LossError> {
    let at = fogvo_warp::flow_warp(flow_bw, flow_fw)
        .map_err(|source| LossError::Warp { function, source })?;
    Ok((flow_fw + at.warped, at.valid))
}
