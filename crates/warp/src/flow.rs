//! Optical flow from depth and motion (the rigid flow) and view synthesis by a flow field.
//!
//! A flow `f` (B, 2, H, W) holds `[du, dv]` in pixels of its own H x W grid: the target pixel
//! `p = (u, v)` corresponds to `p + f(p)` in the source image (integer pixel centres, as everywhere).

use tch::{Kind, Tensor};

use crate::camera::{pixel_grid, project_target_pixels};
use crate::error::{Dim, Result, check};
use crate::reconstruct::{Reconstruction, check_image_and_map, sample_at};

/// The rigid flow of a target view: the displacement of every target pixel under Eq. 1,
///
/// `f_rig(p) = K T_src_tgt D_tgt(p) K^-1 [p, 1] (dehomogenised) - p`,
///
/// with the projection of [`crate::project`] (depth clamped at
/// [`crate::MIN_PROJECTED_DEPTH`]). `tgt_depth` (B, 1, H, W) metres (or any unit shared with the
/// translation of `t_src_tgt`), `t_src_tgt` (B, 4, 4), `k` (B, 3, 3) in pixels of H x W. Returns
/// (B, 2, H, W) `[du, dv]` in the kind and on the device of `tgt_depth`; differentiable w.r.t. depth,
/// pose and `k`. `flow_warp(src, &rigid_flow(d, t, k)?)` samples the same pixels as
/// `reconstruct(src, d, t, k)`.
pub fn rigid_flow(tgt_depth: &Tensor, t_src_tgt: &Tensor, k: &Tensor) -> Result<Tensor> {
    let s = check(
        "tgt_depth",
        tgt_depth,
        &[Dim::Any("B"), Dim::Is("", 1), Dim::Any("H"), Dim::Any("W")],
    )?;
    let (b, h, w) = (s[0], s[2], s[3]);
    let proj = project_target_pixels(tgt_depth, t_src_tgt, k, b, tgt_depth)?;
    let grid = pixel_grid(h, w, tgt_depth)?.narrow(0, 0, 2).unsqueeze(0);
    Ok((proj.pixels - grid).view([b, 2, h, w]))
}

/// Synthesises the target view from `src_image` (B, C, H, W) along `flow` (B, 2, H, W) in pixels:
/// `I_hat(p) = I_src<p + f(p)>`, bilinear sampling with border padding and `align_corners = true`,
/// H, W >= 2. The flow is converted to the kind and device of the image. `valid` marks the pixels
/// whose `p + f(p)` lies inside the source image (up to [`crate::INSIDE_TOLERANCE_PX`]), (B, 1, H, W),
/// no gradient. Differentiable w.r.t. the image and the flow (GeoNet's `flow_warp`).
pub fn flow_warp(src_image: &Tensor, flow: &Tensor) -> Result<Reconstruction> {
    let (b, h, w) = check_image_and_map(src_image, "flow", flow, 2)?;
    let flow = flow.to_kind(src_image.kind()).to_device(src_image.device());
    let grid = pixel_grid(h, w, src_image)?.narrow(0, 0, 2).unsqueeze(0);
    let pixels = grid + flow.view([b, 2, h * w]);
    let (warped, inside) = sample_at(src_image, &pixels, h, w)?;
    Ok(Reconstruction {
        warped,
        valid: inside.to_kind(src_image.kind()).view([b, 1, h, w]),
    })
}

/// The end-point error of a flow against a reference: `|f(p) - f_ref(p)|_2` averaged over the
/// pixels where `valid` (B, 1, H, W, any dtype, > 0 = counted) is set, or over all pixels. Both flows
/// (B, 2, H, W). Returns a scalar (f64) tensor of the flows' kind, 0 when no pixel counts.
pub fn end_point_error(
    flow: &Tensor,
    reference: &Tensor,
    valid: Option<&Tensor>,
) -> Result<Tensor> {
    let s = check(
        "flow",
        flow,
        &[Dim::Any("B"), Dim::Is("", 2), Dim::Any("H"), Dim::Any("W")],
    )?;
    let dims = [
        Dim::Is("B", s[0]),
        Dim::Is("", 2),
        Dim::Is("H", s[2]),
        Dim::Is("W", s[3]),
    ];
    check("reference", reference, &dims)?;
    let kind = flow.kind();
    let epe = (flow - reference.to_kind(kind).to_device(flow.device()))
        .square()
        .sum_dim_intlist(Some(&[1i64][..]), true, kind)
        .sqrt();
    let Some(m) = valid else {
        return Ok(epe.mean(kind));
    };
    check(
        "valid",
        &m.to_kind(Kind::Float),
        &[
            Dim::Is("B", s[0]),
            Dim::Is("", 1),
            Dim::Is("H", s[2]),
            Dim::Is("W", s[3]),
        ],
    )?;
    let m = m.gt(0.0).to_kind(kind).to_device(flow.device());
    Ok((epe * &m).sum(kind) / m.sum(kind).clamp_min(1.0))
}
