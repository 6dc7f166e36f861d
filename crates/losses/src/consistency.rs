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
pub fn geometric_consistency_mask(
    flow_fw: &Tensor,
    flow_bw: &Tensor,
    alpha: f64,
    beta: f64,
) -> Result<Tensor, LossError> {
    const F: &str = "geometric_consistency_mask";
    check_flow(F, "flow_fw", flow_fw)?;
    check_flow(F, "flow_bw", flow_bw)?;
    if flow_bw.size() != flow_fw.size() {
        return Err(LossError::Shape {
            function: F,
            arg: "flow_bw",
            expected: format!("the shape of `flow_fw`, {:?}", flow_fw.size()),
            got: flow_bw.size(),
        });
    }
    like(F, "flow_bw", flow_bw, "flow_fw", flow_fw, true)?;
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
    Ok(tch::no_grad(|| {
        let s = flow_fw.size();
        let (h, w) = (s[2], s[3]);
        let opts = (flow_fw.kind(), flow_fw.device());
        let u = Tensor::arange(w, opts)
            .view([1, 1, w])
            .expand([s[0], h, w], false);
        let v = Tensor::arange(h, opts)
            .view([1, h, 1])
            .expand([s[0], h, w], false);
        let tu = &u + flow_fw.select(1, 0);
        let tv = &v + flow_fw.select(1, 1);
        let inside = tu.ge(0.0) * tu.le((w - 1) as f64) * tv.ge(0.0) * tv.le((h - 1) as f64);
        // Normalised coordinates for grid_sample (align_corners = true): x = 2 u / (W - 1) - 1.
        let gx = &tu * (2.0 / (w - 1) as f64) - 1.0;
        let gy = &tv * (2.0 / (h - 1) as f64) - 1.0;
        let grid = Tensor::stack(&[gx, gy], 3);
        let bw_at = flow_bw.grid_sampler(&grid, 0, 1, true);
        let diff = (flow_fw + bw_at)
            .square()
            .sum_dim_intlist(Some(&[1i64][..]), false, flow_fw.kind())
            .sqrt();
        let len = flow_fw
            .square()
            .sum_dim_intlist(Some(&[1i64][..]), false, flow_fw.kind())
            .sqrt();
        let tol = (len * beta).clamp_min(alpha);
        (diff.lt_tensor(&tol) * inside)
            .unsqueeze(1)
            .to_kind(flow_fw.kind())
    }))
}
