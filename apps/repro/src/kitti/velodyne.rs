//! Velodyne scans (`.bin`: float32 x, y, z, reflectance per point, little-endian) and their
//! projection to a sparse depth map exactly as monodepth2's `generate_depth_map`.

use anyhow::{Context, Result, bail};
use fogvo_haze::Plane;
use nalgebra::{Matrix3x4, Matrix4, Vector4};
use std::path::Path;

/// Bytes of one velodyne point (4 x f32).
const POINT_BYTES: usize = 16;

/// One LiDAR return in the velodyne frame (x forward, y left, z up; metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VeloPoint {
    /// Forward, metres.
    pub x: f32,
    /// Left, metres.
    pub y: f32,
    /// Up, metres.
    pub z: f32,
    /// Reflectance in `[0, 1]`.
    pub reflectance: f32,
}

/// Reads a KITTI velodyne `.bin` file.
pub fn read_velodyne(path: &Path) -> Result<Vec<VeloPoint>> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    if bytes.len() % POINT_BYTES != 0 {
        bail!(
            "{}: {} bytes is not a whole number of 16-byte points (x, y, z, reflectance as f32)",
            path.display(),
            bytes.len()
        );
    }
    let f = |c: &[u8]| f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
    let pts: Vec<VeloPoint> = bytes
        .chunks_exact(POINT_BYTES)
        .map(|c| VeloPoint {
            x: f(&c[0..4]),
            y: f(&c[4..8]),
            z: f(&c[8..12]),
            reflectance: f(&c[12..16]),
        })
        .collect();
    if let Some(i) = pts
        .iter()
        .position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
    {
        bail!("{}: point {i} has a non-finite coordinate", path.display());
    }
    Ok(pts)
}

/// The full velodyne-to-image projection `P_rect * R_rect * T_velo_to_cam` (3x4).
pub fn velo_to_image(
    p_rect: &Matrix3x4<f64>,
    r_rect: &Matrix4<f64>,
    velo_to_cam: &Matrix4<f64>,
) -> Matrix3x4<f64> {
    p_rect * r_rect * velo_to_cam
}

/// Sparse depth of a scan in a `width x height` image, as monodepth2's `generate_depth_map`:
/// points behind the sensor (`x < 0`) dropped; `[u', v', z] = P_velo2im [x y z 1]`; pixel
/// `(round(u'/z) - 1, round(v'/z) - 1)` (NumPy's round half to even, and monodepth2's `- 1`);
/// points inside the image kept; per pixel the smallest `z` (the nearest point); negative depths
/// set to 0 (0 = no value). Depth is the third projected coordinate (the forward distance), metres.
pub fn sparse_depth(
    points: &[VeloPoint],
    p_velo2im: &Matrix3x4<f64>,
    width: usize,
    height: usize,
) -> Result<Plane> {
    let data = nearest_projected_depth(points, p_velo2im, width, height, |_, z| z);
    Plane::new(width, height, data).context("sparse depth map")
}

/// The projection shared by [`sparse_depth`] and the Eigen ground truth (`eval::eigen`): points with
/// `x < 0` dropped, `[u', v', z] = P_velo2im [x y z 1]`, pixel `(round(u'/z) - 1, round(v'/z) - 1)`
/// (round half to even), points inside the `width x height` image kept; each pixel holds the smallest
/// `value(point, z)` of the points that land on it, non-positive or absent values 0. Row-major.
pub fn nearest_projected_depth(
    points: &[VeloPoint],
    p_velo2im: &Matrix3x4<f64>,
    width: usize,
    height: usize,
    value: impl Fn(&VeloPoint, f64) -> f64,
) -> Vec<f32> {
    let mut depth = vec![f64::INFINITY; width * height];
    for p in points.iter().filter(|p| p.x >= 0.0) {
        let q = p_velo2im * Vector4::new(f64::from(p.x), f64::from(p.y), f64::from(p.z), 1.0);
        let z = q[2];
        let u = (q[0] / z).round_ties_even() - 1.0;
        let v = (q[1] / z).round_ties_even() - 1.0;
        if u >= 0.0 && v >= 0.0 && u < width as f64 && v < height as f64 {
            let i = v as usize * width + u as usize;
            depth[i] = depth[i].min(value(p, z));
        }
    }
    depth
        .into_iter()
        .map(|d| {
            if d.is_finite() && d > 0.0 {
                d as f32
            } else {
                0.0
            }
        })
        .collect()
}
