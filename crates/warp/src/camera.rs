//! Backprojection, projection and the normalised sampling grid (tch tensors, batched).
//!
//! Pixel coordinates are integer pixel centres (`u = 0..W-1`, `v = 0..H-1`); the sampling grid
//! uses `align_corners = true`: `x = 2u / (W - 1) - 1`, `y = 2v / (H - 1) - 1`.

use tch::Tensor;

use crate::error::{Dim, Result, WarpError, check};

/// Points whose depth in the source camera is at most this (metres) count as behind the camera:
/// they are marked invalid and their projection divides by this value instead of `z`.
pub const MIN_PROJECTED_DEPTH: f64 = 1e-3;

/// The result of [`project`]: pixel coordinates and depth of points in the source camera.
#[derive(Debug)]
pub struct Projection {
    /// Pixel coordinates `(u, v)` (B, 2, N), integer pixel-centre convention.
    pub pixels: Tensor,
    /// Depth `z` of each point in the source camera's frame (B, 1, N), metres (may be `<= 0`
    /// for points behind the camera; their `pixels` are then meaningless).
    pub z: Tensor,
}

/// The homogeneous pixel grid `[u, v, 1]` (3, H*W) of integer pixel centres, row-major over
/// (v, u), in the kind and on the device of `like` (which must be floating point). Errors when a
/// size is below 1.
pub fn pixel_grid(height: i64, width: i64, like: &Tensor) -> Result<Tensor> {
    for (arg, v) in [("height", height), ("width", width)] {
        if v < 1 {
            return Err(WarpError::InvalidValue {
                arg,
                // Image sizes are small: exact in f64.
                value: v as f64,
                reason: "image size must be positive",
            });
        }
    }
    if !like.is_floating_point() {
        return Err(WarpError::Kind {
            arg: "like",
            kind: like.kind(),
        });
    }
    let opts = (like.kind(), like.device());
    let u = Tensor::arange(width, opts)
        .view([1, width])
        .expand([height, width], false);
    let v = Tensor::arange(height, opts)
        .view([height, 1])
        .expand([height, width], false);
    let one = Tensor::ones([height, width], opts);
    Ok(Tensor::stack(&[u, v, one], 0).view([3, height * width]))
}

/// Backprojects a depth map to camera points: `X(p) = D(p) K^-1 [u, v, 1]^T` for every pixel
/// `p = (u, v)`.
///
/// `depth` (B, 1, H, W) in metres, `k_inv` (B, 3, 3) the inverse intrinsics. Returns the points
/// (B, 3, H*W) in the camera's frame (metres), pixels in row-major order, in the kind and on the
/// device of `depth`.
pub fn backproject(depth: &Tensor, k_inv: &Tensor) -> Result<Tensor> {
    let s = check(
        "depth",
        depth,
        &[Dim::Any("B"), Dim::Is("", 1), Dim::Any("H"), Dim::Any("W")],
    )?;
    let (b, h, w) = (s[0], s[2], s[3]);
    check(
        "k_inv",
        k_inv,
        &[Dim::Is("B", b), Dim::Is("", 3), Dim::Is("", 3)],
    )?;
    let k_inv = k_inv.to_kind(depth.kind()).to_device(depth.device());
    let rays = k_inv.matmul(&pixel_grid(h, w, depth)?); // (B, 3, HW)
    Ok(rays * depth.view([b, 1, h * w]))
}

/// Projects target-frame points into the source camera: `X_src = R X + t` with
/// `[R | t] = T_src_tgt[:3]`, then `[u, v] = (K X_src)[:2] / max(z, MIN_PROJECTED_DEPTH)`,
/// `z = X_src[2]`.
///
/// `points` (B, 3, N) metres, `k` (B, 3, 3) pixels, `t_src_tgt` (B, 4, 4). Returns
/// [`Projection`] with pixels (B, 2, N) and z (B, 1, N) in the kind and on the device of
/// `points`.
pub fn project(points: &Tensor, k: &Tensor, t_src_tgt: &Tensor) -> Result<Projection> {
    let s = check(
        "points",
        points,
        &[Dim::Any("B"), Dim::Is("", 3), Dim::Any("N")],
    )?;
    let b = s[0];
    check("k", k, &[Dim::Is("B", b), Dim::Is("", 3), Dim::Is("", 3)])?;
    check(
        "t_src_tgt",
        t_src_tgt,
        &[Dim::Is("B", b), Dim::Is("", 4), Dim::Is("", 4)],
    )?;
    let opts = |t: &Tensor| t.to_kind(points.kind()).to_device(points.device());
    let k = opts(k);
    let t = opts(t_src_tgt);
    let r = t.narrow(1, 0, 3).narrow(2, 0, 3);
    let tr = t.narrow(1, 0, 3).narrow(2, 3, 1);
    let cam = r.matmul(points) + tr; // (B, 3, N)
    let z = cam.narrow(1, 2, 1);
    let img = k.matmul(&cam);
    let pixels = img.narrow(1, 0, 2) / z.clamp_min(MIN_PROJECTED_DEPTH);
    Ok(Projection { pixels, z })
}

/// Projects every target pixel into the source camera, Eq. 1 before the sampling:
/// `p_src ~ K T_src_tgt D_tgt(p) K^-1 [p, 1]` ([`backproject`], then [`project`]), for
/// `tgt_depth` (B, 1, H, W) of batch size `b` (already checked by the caller), after checking
/// `t_src_tgt` (B, 4, 4) and `k` (B, 3, 3) against `b` (in that order, so each is named in its
/// error). The depth, pose and intrinsics are converted to the kind and on the device of `like`,
/// where the projection (pixels (B, 2, H*W)) lives too.
pub(crate) fn project_target_pixels(
    tgt_depth: &Tensor,
    t_src_tgt: &Tensor,
    k: &Tensor,
    b: i64,
    like: &Tensor,
) -> Result<Projection> {
    check(
        "t_src_tgt",
        t_src_tgt,
        &[Dim::Is("B", b), Dim::Is("", 4), Dim::Is("", 4)],
    )?;
    check("k", k, &[Dim::Is("B", b), Dim::Is("", 3), Dim::Is("", 3)])?;
    let to = |t: &Tensor| t.to_kind(like.kind()).to_device(like.device());
    let (depth, t, k) = (to(tgt_depth), to(t_src_tgt), to(k));
    let points = backproject(&depth, &k.f_inverse()?)?;
    project(&points, &k, &t)
}

/// Converts pixel coordinates (B, 2, H*W) of an image `height x width` to the sampling grid of
/// `grid_sampler` with `align_corners = true`: `x = 2u / (W - 1) - 1`, `y = 2v / (H - 1) - 1`,
/// returned as (B, H, W, 2) (last axis `[x, y]`). Both sizes must be at least 2.
pub fn pixel_to_grid(pixels: &Tensor, height: i64, width: i64) -> Result<Tensor> {
    for (arg, v) in [("height", height), ("width", width)] {
        if v < 2 {
            return Err(WarpError::InvalidValue {
                arg,
                // Image sizes are small: exact in f64.
                value: v as f64,
                reason: "image size must be at least 2 for align_corners = true",
            });
        }
    }
    let s = check(
        "pixels",
        pixels,
        &[
            Dim::Any("B"),
            Dim::Is("", 2),
            Dim::Is("H*W", height * width),
        ],
    )?;
    let x = pixels.narrow(1, 0, 1) * (2.0 / (width - 1) as f64) - 1.0;
    let y = pixels.narrow(1, 1, 1) * (2.0 / (height - 1) as f64) - 1.0;
    Ok(Tensor::cat(&[x, y], 1)
        .view([s[0], 2, height, width])
        .permute([0, 2, 3, 1]))
}
