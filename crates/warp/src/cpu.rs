//! The f64 nalgebra twin of the tensor code: the same conventions and formulas on single points
//! and small images, for CPU-side geometry (data preparation, evaluation) and as the independent
//! reference the tensor version is tested against.

use nalgebra::{
    Isometry3, Matrix3, Matrix4, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3,
};

use crate::camera::MIN_PROJECTED_DEPTH;
use crate::error::{Result, WarpError};
use crate::intrinsics::Intrinsics;
use crate::reconstruct::INSIDE_TOLERANCE_PX;
use crate::se3::{NEAR_PI_COS, SMALL_ANGLE_SQ};

/// A 6-vector pose `[wx, wy, wz, tx, ty, tz]`: axis-angle (radians) then translation (metres).
pub type PoseVec = [f64; 6];

fn skew(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// Rodrigues' formula `R = I + (sin theta / theta) [w]_x + ((1 - cos theta) / theta^2) [w]_x^2`,
/// `theta = |w|` radians, with the Taylor coefficients below `SMALL_ANGLE_SQ` (as the tensor
/// version).
pub fn rodrigues(w: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = w.norm_squared();
    let (a, b) = if theta2 < SMALL_ANGLE_SQ {
        let theta4 = theta2 * theta2;
        (
            1.0 - theta2 / 6.0 + theta4 / 120.0,
            0.5 - theta2 / 24.0 + theta4 / 720.0,
        )
    } else {
        let theta = theta2.sqrt();
        let hs = (0.5 * theta).sin();
        (theta.sin() / theta, 2.0 * hs * hs / theta2)
    };
    let k = skew(w);
    Matrix3::identity() + k * a + k * k * b
}

/// The axis-angle vector (`|w| in [0, pi]`) of a rotation matrix: the same algorithm as
/// [`crate::se3::rotation_to_axis_angle`].
pub fn rotation_log(r: &Matrix3<f64>) -> Vector3<f64> {
    let v = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    let cos = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let sin2 = v.norm_squared() * 0.25;
    if cos < NEAR_PI_COS {
        let s = (r + r.transpose()) * 0.5 - Matrix3::identity() * cos;
        let d = s.diagonal();
        let k = d.imax();
        let norm = (d[k] * (1.0 - cos).max(f64::EPSILON))
            .max(f64::MIN_POSITIVE)
            .sqrt();
        let axis = s.column(k) / norm;
        let sign = if axis.dot(&v) >= 0.0 { 1.0 } else { -1.0 };
        return axis * (sign * sin2.max(0.0).sqrt().atan2(cos));
    }
    if sin2 < SMALL_ANGLE_SQ && cos > 0.0 {
        return v * (0.5 * (1.0 + sin2 / 6.0 + sin2 * sin2 * 3.0 / 40.0));
    }
    let sin = sin2.sqrt();
    v * (sin.atan2(cos) / (2.0 * sin))
}

/// `T = [[R(w), t], [0, 1]]` of a 6-vector pose (see [`crate::se3::pose_vec_to_matrix`]).
pub fn pose_vec_to_matrix(pose: &PoseVec) -> Matrix4<f64> {
    let r = rodrigues(&Vector3::new(pose[0], pose[1], pose[2]));
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 1>(0, 3)
        .copy_from(&Vector3::new(pose[3], pose[4], pose[5]));
    m
}

/// The 6-vector of a rigid transform: `[log(R), t]` (inverse of [`pose_vec_to_matrix`] for
/// `|w| < pi`). Only the top 3x4 block of `m` is read.
pub fn matrix_to_pose_vec(m: &Matrix4<f64>) -> PoseVec {
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let w = rotation_log(&r);
    [w.x, w.y, w.z, m[(0, 3)], m[(1, 3)], m[(2, 3)]]
}

/// The pose as an nalgebra isometry (rotation re-orthonormalised through a unit quaternion).
pub fn pose_vec_to_isometry(pose: &PoseVec) -> Isometry3<f64> {
    let rot = Rotation3::from_matrix_unchecked(rodrigues(&Vector3::new(pose[0], pose[1], pose[2])));
    Isometry3::from_parts(
        Translation3::new(pose[3], pose[4], pose[5]),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// The 6-vector of an isometry: `[axis-angle, translation]`.
pub fn isometry_to_pose_vec(iso: &Isometry3<f64>) -> PoseVec {
    let w = iso.rotation.scaled_axis();
    let t = iso.translation.vector;
    [w.x, w.y, w.z, t.x, t.y, t.z]
}

/// The inverse of a rigid transform, `[[R^T, -R^T t], [0, 1]]`.
pub fn invert(m: &Matrix4<f64>) -> Matrix4<f64> {
    let rt: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).transpose();
    let t: Vector3<f64> = m.fixed_view::<3, 1>(0, 3).into_owned();
    let mut out = Matrix4::identity();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&rt);
    out.fixed_view_mut::<3, 1>(0, 3).copy_from(&(-(rt * t)));
    out
}

/// SfMLearner's `euler2mat(z, y, x)`: `M = Rx(rx) Ry(ry) Rz(rz)`, radians.
pub fn euler_zyx_to_matrix(rz: f64, ry: f64, rx: f64) -> Matrix3<f64> {
    let (cz, sz) = (rz.cos(), rz.sin());
    let (cy, sy) = (ry.cos(), ry.sin());
    let (cx, sx) = (rx.cos(), rx.sin());
    let zm = Matrix3::new(cz, -sz, 0.0, sz, cz, 0.0, 0.0, 0.0, 1.0);
    let ym = Matrix3::new(cy, 0.0, sy, 0.0, 1.0, 0.0, -sy, 0.0, cy);
    let xm = Matrix3::new(1.0, 0.0, 0.0, 0.0, cx, -sx, 0.0, sx, cx);
    xm * ym * zm
}

/// Backprojects pixel `(u, v)` with depth `depth` (metres): `X = depth K^-1 [u, v, 1]^T`.
pub fn backproject_point(u: f64, v: f64, depth: f64, k: &Intrinsics) -> Point3<f64> {
    Point3::new((u - k.cx) / k.fx * depth, (v - k.cy) / k.fy * depth, depth)
}

/// Projects a camera-frame point: `[u, v] = (K X)[:2] / max(z, MIN_PROJECTED_DEPTH)`; returns the
/// pixel and the point's depth `z` (as [`crate::project`]).
pub fn project_point(p: &Point3<f64>, k: &Intrinsics) -> (Point2<f64>, f64) {
    let z = p.z.max(MIN_PROJECTED_DEPTH);
    (
        Point2::new(k.fx * p.x / z + k.cx, k.fy * p.y / z + k.cy),
        p.z,
    )
}

/// A planar-major image: `data[(c * height + y) * width + x]`, the layout of one (C, H, W) tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Number of channels C.
    pub channels: usize,
    /// Height H, pixels.
    pub height: usize,
    /// Width W, pixels.
    pub width: usize,
    /// C*H*W values, channel-major then row-major.
    pub data: Vec<f32>,
}

impl Image {
    /// Wraps `data` as a (C, H, W) image; errors when the length is not `C*H*W` or a size is 0.
    pub fn new(channels: usize, height: usize, width: usize, data: Vec<f32>) -> Result<Self> {
        let img = Self {
            channels,
            height,
            width,
            data,
        };
        img.validate("data")?;
        Ok(img)
    }

    /// `C*H*W`, or 0 when it overflows.
    fn expected_len(&self) -> usize {
        self.channels
            .checked_mul(self.height)
            .and_then(|n| n.checked_mul(self.width))
            .unwrap_or(0)
    }

    /// Checks that no size is 0 and that `data` holds `C*H*W` values (the fields are public, so an
    /// image may have been built by hand); `arg` names the image in the error.
    pub fn validate(&self, arg: &'static str) -> Result<()> {
        let expected = self.expected_len();
        if expected == 0 || self.data.len() != expected {
            return Err(WarpError::Length {
                arg,
                shape: format!("(C={}, H={}, W={})", self.channels, self.height, self.width),
                expected,
                got: self.data.len(),
            });
        }
        Ok(())
    }

    /// The value at channel `c`, row `y`, column `x`, or `None` outside the image (or when the
    /// image is inconsistent, see [`Image::validate`]).
    pub fn get(&self, c: usize, y: usize, x: usize) -> Option<f32> {
        if c >= self.channels
            || y >= self.height
            || x >= self.width
            || self.data.len() != self.expected_len()
        {
            return None;
        }
        self.data
            .get((c * self.height + y) * self.width + x)
            .copied()
    }

    /// Bilinear sample of channel `c` at pixel coordinates `(u, v)` with border padding: the
    /// coordinates are clamped to `[0, W-1] x [0, H-1]` first (`grid_sampler` with
    /// `align_corners = true`, border padding). Computed in f64; `None` when `c` is not a channel
    /// or the image is inconsistent (see [`Image::validate`]).
    pub fn sample_bilinear_border(&self, c: usize, u: f64, v: f64) -> Option<f64> {
        if self.width == 0 || self.height == 0 {
            return None;
        }
        // Sizes are small: exact in f64.
        let u = u.clamp(0.0, (self.width - 1) as f64);
        let v = v.clamp(0.0, (self.height - 1) as f64);
        let (x0, y0) = (u.floor(), v.floor());
        let (fx, fy) = (u - x0, v - y0);
        // Clamped above to the image, so the casts are in range (NaN casts to 0).
        let (x0, y0) = (x0 as usize, y0 as usize);
        let x1 = (x0 + 1).min(self.width - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let p = |y, x| self.get(c, y, x).map(f64::from);
        Some(
            (1.0 - fy) * ((1.0 - fx) * p(y0, x0)? + fx * p(y0, x1)?)
                + fy * ((1.0 - fx) * p(y1, x0)? + fx * p(y1, x1)?),
        )
    }
}

/// The CPU reconstruction: warped image and validity per target pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct CpuReconstruction {
    /// The source image sampled at each target pixel's projection, (C, H, W).
    pub warped: Image,
    /// `valid[y * W + x]`: in front of the source camera and inside the source image.
    pub valid: Vec<bool>,
}

/// Eq. 1 on the CPU, pixel by pixel: `p_src ~ K T_src_tgt D_tgt(p) K^-1 p`, bilinear sampling
/// with border padding (as [`crate::reconstruct`]). `tgt_depth` is a 1-channel image of the same
/// size as `src` (metres).
pub fn reconstruct(
    src: &Image,
    tgt_depth: &Image,
    t_src_tgt: &Matrix4<f64>,
    k: &Intrinsics,
) -> Result<CpuReconstruction> {
    src.validate("src")?;
    tgt_depth.validate("tgt_depth")?;
    if tgt_depth.channels != 1 || tgt_depth.height != src.height || tgt_depth.width != src.width {
        return Err(WarpError::Shape {
            arg: "tgt_depth",
            expected: format!("(1, H={}, W={})", src.height, src.width),
            got: [tgt_depth.channels, tgt_depth.height, tgt_depth.width]
                .iter()
                .map(|&d| i64::try_from(d).unwrap_or(i64::MAX))
                .collect(),
        });
    }
    let (h, w) = (src.height, src.width);
    let rot: Matrix3<f64> = t_src_tgt.fixed_view::<3, 3>(0, 0).into_owned();
    let tr: Vector3<f64> = t_src_tgt.fixed_view::<3, 1>(0, 3).into_owned();
    let mut data = vec![0.0f32; src.channels * h * w];
    let mut valid = vec![false; h * w];
    for y in 0..h {
        for x in 0..w {
            // Pixel indices are small: exact in f64.
            let (u, v) = (x as f64, y as f64);
            let d = f64::from(tgt_depth.data[y * w + x]);
            let p = backproject_point(u, v, d, k);
            let q = Point3::from(rot * p.coords + tr);
            let (pix, z) = project_point(&q, k);
            let tol = INSIDE_TOLERANCE_PX;
            let inside = (-tol..=(w - 1) as f64 + tol).contains(&pix.x)
                && (-tol..=(h - 1) as f64 + tol).contains(&pix.y);
            valid[y * w + x] = z > MIN_PROJECTED_DEPTH && inside;
            for c in 0..src.channels {
                // f32 is the image precision; the narrowing is intended.
                let s = src
                    .sample_bilinear_border(c, pix.x, pix.y)
                    .unwrap_or(f64::NAN);
                data[(c * h + y) * w + x] = s as f32;
            }
        }
    }
    Ok(CpuReconstruction {
        warped: Image::new(src.channels, h, w, data)?,
        valid,
    })
}
