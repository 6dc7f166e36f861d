//! Pinhole camera intrinsics `K` in pixels of the image they describe.

use nalgebra::Matrix3;
use tch::{Device, Kind, Tensor};

use crate::error::{Dim, Result, WarpError, check};

/// Pinhole intrinsics in pixels, under the integer pixel-centre convention (pixel `u` covers
/// `[u - 0.5, u + 0.5]`, `u = 0..W-1`).
///
/// ```text
///     | fx  0  cx |
/// K = |  0 fy  cy |        [u, v, 1]^T ~ K [x, y, z]^T
///     |  0  0   1 |
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

fn check_dim(arg: &'static str, value: usize) -> Result<f64> {
    if value == 0 {
        return Err(WarpError::InvalidValue {
            arg,
            value: 0.0,
            reason: "image size must be positive",
        });
    }
    // Image sizes are far below 2^53: the conversion is exact.
    Ok(value as f64)
}

impl Intrinsics {
    /// Intrinsics from focal lengths and principal point, all in pixels (not validated; see
    /// [`Intrinsics::validate`]).
    pub const fn new(fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self { fx, fy, cx, cy }
    }

    /// Checks that all four values are finite and both focal lengths are positive.
    pub fn validate(&self) -> Result<()> {
        for (arg, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(WarpError::InvalidValue {
                    arg,
                    value: v,
                    reason: "focal length must be finite and positive",
                });
            }
        }
        for (arg, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !v.is_finite() {
                return Err(WarpError::InvalidValue {
                    arg,
                    value: v,
                    reason: "principal point must be finite",
                });
            }
        }
        Ok(())
    }

    /// Intrinsics from a KITTI 3x4 projection matrix `P = K [I | t]`, row-major (the 12 numbers of
    /// a `P0:`..`P3:` line of `calib.txt`): `fx = P[0]`, `cx = P[2]`, `fy = P[5]`, `cy = P[6]`.
    ///
    /// Errors when the focal lengths are not finite and positive.
    pub fn from_kitti_projection(p: &[f64; 12]) -> Result<Self> {
        let k = Self::new(p[0], p[5], p[2], p[6]);
        k.validate()?;
        Ok(k)
    }

    /// The intrinsics of the same camera after resizing its image from `from_w x from_h` to
    /// `to_w x to_h` pixels (a dataset resize or a pyramid level), under the crate's integer
    /// pixel-centre convention:
    ///
    /// `fx' = sx fx`, `cx' = sx (cx + 1/2) - 1/2`, `fy' = sy fy`, `cy' = sy (cy + 1/2) - 1/2`,
    /// with `sx = to_w / from_w`, `sy = to_h / from_h`.
    ///
    /// This is the map of a centre-aligned resize (area averaging as in `adaptive_avg_pool2d`, a
    /// filtered resize such as `image::imageops::resize`, bilinear with `align_corners = false`):
    /// pixel `i` spans `[i - 1/2, i + 1/2]`, so the edges `-1/2` and `W - 1/2` of the old image
    /// land on `-1/2` and `W' - 1/2` of the new one, and a pixel centre `u` lands on
    /// `sx (u + 1/2) - 1/2`. Scaling `cx` by `sx` alone (monodepth2, SfMLearner) puts the
    /// principal point `(1 - sx)/2` new pixels to the right of where it is; at pyramid level `s`
    /// (`sx = 2^-s`) that is `(1 - 2^-s)/2` pixels, 0.44 px at level 3, and a warp at that level
    /// then explains straight-ahead motion best with a sideways (leftward) translation
    /// (docs/METHOD.md item 14).
    /// Identity when the sizes are equal.
    ///
    /// Errors when a size is zero.
    pub fn resized(&self, from_w: usize, from_h: usize, to_w: usize, to_h: usize) -> Result<Self> {
        let sx = check_dim("to_w", to_w)? / check_dim("from_w", from_w)?;
        let sy = check_dim("to_h", to_h)? / check_dim("from_h", from_h)?;
        Ok(Self::new(
            self.fx * sx,
            self.fy * sy,
            resized_centre(self.cx, sx),
            resized_centre(self.cy, sy),
        ))
    }

    /// The intrinsics that describe the horizontally flipped image (`u' = (W - 1) - u`) of width
    /// `width`: `cx' = (W - 1) - cx`, `fx, fy, cy` unchanged. Under the integer pixel-centre
    /// convention this is exact: a point that projects to `u` in the original image projects to
    /// `(W - 1) - u` in the flipped one once its x coordinate is negated.
    pub fn mirrored(&self, width: usize) -> Self {
        // Image widths are far below 2^53: the conversion is exact.
        let w = width as f64;
        Self::new(self.fx, self.fy, (w - 1.0) - self.cx, self.cy)
    }

    /// The matrix `K` (3x3, pixels).
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.fx, 0.0, self.cx, //
            0.0, self.fy, self.cy, //
            0.0, 0.0, 1.0,
        )
    }

    /// The inverse `K^-1 = [[1/fx, 0, -cx/fx], [0, 1/fy, -cy/fy], [0, 0, 1]]` in closed form
    /// (non-finite entries if a focal length is zero; see [`Intrinsics::validate`]).
    pub fn inverse_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            1.0 / self.fx,
            0.0,
            -self.cx / self.fx,
            0.0,
            1.0 / self.fy,
            -self.cy / self.fy,
            0.0,
            0.0,
            1.0,
        )
    }

    /// `K` repeated over a batch: a (B, 3, 3) `f32` tensor on `device`.
    pub fn to_tensor(&self, batch: usize, device: Device) -> Tensor {
        matrix_tensor(&self.matrix(), batch, device)
    }

    /// `K^-1` repeated over a batch: a (B, 3, 3) `f32` tensor on `device`.
    pub fn inverse_tensor(&self, batch: usize, device: Device) -> Tensor {
        matrix_tensor(&self.inverse_matrix(), batch, device)
    }
}

fn matrix_tensor(m: &Matrix3<f64>, batch: usize, device: Device) -> Tensor {
    // Row-major order for the tensor (nalgebra stores column-major). f32 is the project's
    // tensor precision; the narrowing is intended.
    let rows: Vec<f32> = (0..3)
        .flat_map(|r| (0..3).map(move |c| (r, c)))
        .map(|(r, c)| m[(r, c)] as f32)
        .collect();
    let b = i64::try_from(batch).unwrap_or(i64::MAX);
    Tensor::from_slice(&rows)
        .view([1, 3, 3])
        .to_device(device)
        .repeat([b, 1, 1])
        .to_kind(Kind::Float)
}

/// A principal-point coordinate after a centre-aligned resize by `s`: `s (c + 1/2) - 1/2`
/// (see [`Intrinsics::resized`]).
pub fn resized_centre(c: f64, s: f64) -> f64 {
    s * (c + 0.5) - 0.5
}

/// The batched form of [`Intrinsics::resized`]: `k` (B, 3, 3) for `from_w x from_h` images, returned
/// for `to_w x to_h` images (`fx, fy` scaled, `cx, cy` moved by [`resized_centre`]), on `k`'s
/// device and kind.
///
/// Errors when a size is zero or `k` is not (B, 3, 3).
pub fn resize_intrinsics(
    k: &Tensor,
    from_w: usize,
    from_h: usize,
    to_w: usize,
    to_h: usize,
) -> Result<Tensor> {
    let sx = check_dim("to_w", to_w)? / check_dim("from_w", from_w)?;
    let sy = check_dim("to_h", to_h)? / check_dim("from_h", from_h)?;
    // The centre map c' = s c + resized_centre(0, s) is affine in c.
    affine_intrinsics(k, sx, sy, resized_centre(0.0, sx), resized_centre(0.0, sy))
}

/// `k` (B, 3, 3) with `fx, cx` scaled by `sx` and `fy, cy` by `sy`, then `cx += dx`, `cy += dy`: every
/// resize of a pixel grid maps intrinsics this way. On `k`'s device and kind; errors when `k` is not
/// a floating-point (B, 3, 3) tensor.
pub(crate) fn affine_intrinsics(k: &Tensor, sx: f64, sy: f64, dx: f64, dy: f64) -> Result<Tensor> {
    check("k", k, &[Dim::Any("B"), Dim::Is("", 3), Dim::Is("", 3)])?;
    let opts = |t: Tensor| t.to_device(k.device()).to_kind(k.kind());
    let scale = opts(Tensor::from_slice(&[sx, sy, 1.0]).view([1, 3, 1]));
    let shift =
        opts(Tensor::from_slice(&[0.0, 0.0, dx, 0.0, 0.0, dy, 0.0, 0.0, 0.0]).view([1, 3, 3]));
    Ok(k * scale + shift)
}
