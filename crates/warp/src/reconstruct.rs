//! View reconstruction (the paper's Eq. 1) by inverse warping with bilinear sampling.

use tch::Tensor;

use crate::camera::{MIN_PROJECTED_DEPTH, pixel_to_grid, project_target_pixels};
use crate::error::{Dim, Result, check};

/// A projection counts as inside the source image when `-tol <= u <= W - 1 + tol` and likewise
/// for `v`, with this tolerance in pixels: it absorbs the rounding of `K K^-1` (an identity warp
/// must be valid at the last column), and border padding makes the sample exact there.
pub const INSIDE_TOLERANCE_PX: f64 = 1e-3;

/// `grid_sampler` interpolation mode: bilinear.
pub const GRID_SAMPLE_BILINEAR: i64 = 0;
/// `grid_sampler` padding mode: border (coordinates clamped to the image).
pub const GRID_SAMPLE_BORDER: i64 = 1;

/// The synthesised target view and where it is valid.
#[derive(Debug)]
pub struct Reconstruction {
    /// The source image sampled at the target pixels' projections (B, C, H, W).
    pub warped: Tensor,
    /// 1 where the target pixel's point is in front of the source camera
    /// (`z > MIN_PROJECTED_DEPTH`) and projects inside the source image (`0 <= u <= W-1`,
    /// `0 <= v <= H-1`, pixel centres, up to [`INSIDE_TOLERANCE_PX`]), else 0: (B, 1, H, W), the kind of `src_image`, no gradient.
    pub valid: Tensor,
}

/// Reconstructs the target view from the source image (Eq. 1):
/// `p_src ~ K T_src_tgt D_tgt(p_tgt) K^-1 p_tgt`, `I_hat(p_tgt) = I_src<p_src>` with bilinear
/// sampling, border padding and `align_corners = true` (integer pixel centres).
///
/// Shapes: `src_image` (B, C, H, W), `tgt_depth` (B, 1, H, W) metres, `t_src_tgt` (B, 4, 4)
/// (target frame to source frame), `k` (B, 3, 3) pixels of these H x W images, H, W >= 2. All
/// tensors are converted to the kind and device of `src_image`; the result lives there too.
/// Differentiable w.r.t. the image, the depth, the pose and `k`.
pub fn reconstruct(
    src_image: &Tensor,
    tgt_depth: &Tensor,
    t_src_tgt: &Tensor,
    k: &Tensor,
) -> Result<Reconstruction> {
    let (b, h, w) = check_image_and_map(src_image, "tgt_depth", tgt_depth, 1)?;
    let proj = project_target_pixels(tgt_depth, t_src_tgt, k, b, src_image)?;
    let (warped, inside) = sample_at(src_image, &proj.pixels, h, w)?;
    let valid = inside
        .logical_and(&proj.z.detach().gt(MIN_PROJECTED_DEPTH))
        .to_kind(src_image.kind())
        .view([b, 1, h, w]);
    Ok(Reconstruction { warped, valid })
}

/// Samples `src_image` (B, C, H, W) at `pixels` (B, 2, H*W) (bilinear, border padding,
/// `align_corners = true`): the sampled image (B, C, H, W) and, without gradient, whether each pixel
/// lies inside the image up to [`INSIDE_TOLERANCE_PX`] (bool, (B, 1, H*W)).
pub(crate) fn sample_at(
    src_image: &Tensor,
    pixels: &Tensor,
    h: i64,
    w: i64,
) -> Result<(Tensor, Tensor)> {
    let grid = pixel_to_grid(pixels, h, w)?;
    let warped = src_image.f_grid_sampler(&grid, GRID_SAMPLE_BILINEAR, GRID_SAMPLE_BORDER, true)?;
    let px = pixels.detach();
    let u = px.narrow(1, 0, 1);
    let v = px.narrow(1, 1, 1);
    let tol = INSIDE_TOLERANCE_PX;
    // Image sizes are small: exact in f64.
    let (umax, vmax) = ((w - 1) as f64 + tol, (h - 1) as f64 + tol);
    let inside = u
        .ge(-tol)
        .logical_and(&u.le(umax))
        .logical_and(&v.ge(-tol))
        .logical_and(&v.le(vmax));
    Ok((warped, inside))
}

/// Checks `image` (B, C, H, W) and a per-pixel map `arg` (B, `channels`, H, W) of the same B, H, W
/// (both floating point); returns (B, H, W).
pub(crate) fn check_image_and_map(
    image: &Tensor,
    arg: &'static str,
    map: &Tensor,
    channels: i64,
) -> Result<(i64, i64, i64)> {
    let s = check(
        "src_image",
        image,
        &[Dim::Any("B"), Dim::Any("C"), Dim::Any("H"), Dim::Any("W")],
    )?;
    let (b, h, w) = (s[0], s[2], s[3]);
    check(
        arg,
        map,
        &[
            Dim::Is("B", b),
            Dim::Is("", channels),
            Dim::Is("H", h),
            Dim::Is("W", w),
        ],
    )?;
    Ok((b, h, w))
}
