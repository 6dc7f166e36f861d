//! KITTI calibration files: odometry `calib.txt` (P0..P3, Tr) and raw `calib_cam_to_cam.txt` /
//! `calib_velo_to_cam.txt`. Every error names the file and line.

use anyhow::{Context, Result, anyhow, bail};
use nalgebra::{Matrix3, Matrix3x4, Matrix4, Vector3};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The `key: values` lines of a KITTI calibration file; values kept as text until asked for.
#[derive(Debug, Clone)]
pub struct KeyValues {
    path: PathBuf,
    entries: BTreeMap<String, (usize, String)>,
}

impl KeyValues {
    /// Reads `key: v1 v2 ...` lines (also `key v1 v2 ...` without the colon, as in some odometry
    /// calib files). Blank lines are skipped; a line without a key is an error naming it.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        Self::parse(path, &text)
    }

    /// Parses the text of a calibration file (for errors, `path` names it).
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let mut entries = BTreeMap::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            let (key, rest) = match line.split_once(':') {
                Some((k, r)) if !k.contains(char::is_whitespace) => (k.trim(), r.trim()),
                _ => match line.split_once(char::is_whitespace) {
                    Some((k, r)) => (k.trim(), r.trim()),
                    None => bail!(
                        "{}: line {}: expected `KEY: values`, got {line:?}",
                        path.display(),
                        i + 1
                    ),
                },
            };
            entries.insert(key.to_string(), (i + 1, rest.to_string()));
        }
        Ok(Self {
            path: path.to_path_buf(),
            entries,
        })
    }

    /// Whether `key` is present.
    pub fn has(&self, key: &str) -> bool {
        self.entries.contains_key(key)
    }

    /// The `n` numbers of `key`; errors name the file, the line and the problem.
    pub fn numbers(&self, key: &str, n: usize) -> Result<Vec<f64>> {
        let (line, text) = self
            .entries
            .get(key)
            .ok_or_else(|| anyhow!("{}: no `{key}` entry", self.path.display()))?;
        let vals: Vec<f64> = text
            .split_whitespace()
            .map(|t| t.parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| {
                anyhow!(
                    "{}: line {line}: `{key}`: {e} in {text:?}",
                    self.path.display()
                )
            })?;
        if vals.len() != n {
            bail!(
                "{}: line {line}: `{key}` has {} numbers, expected {n}",
                self.path.display(),
                vals.len()
            );
        }
        if let Some(v) = vals.iter().find(|v| !v.is_finite()) {
            bail!(
                "{}: line {line}: `{key}` holds a non-finite value {v}",
                self.path.display()
            );
        }
        Ok(vals)
    }

    /// A 3x4 row-major matrix entry.
    pub fn mat3x4(&self, key: &str) -> Result<Matrix3x4<f64>> {
        Ok(Matrix3x4::from_row_slice(&self.numbers(key, 12)?))
    }

    /// A 3x3 row-major matrix entry.
    pub fn mat3(&self, key: &str) -> Result<Matrix3<f64>> {
        Ok(Matrix3::from_row_slice(&self.numbers(key, 9)?))
    }
}

/// A 3x4 `[R | t]` as a 4x4 homogeneous transform.
pub fn homogeneous(m: &Matrix3x4<f64>) -> Matrix4<f64> {
    let mut h = Matrix4::identity();
    h.fixed_view_mut::<3, 4>(0, 0).copy_from(m);
    h
}

/// Odometry `sequences/XX/calib.txt`: projection matrices `P0..P3` of the rectified cameras (3x4,
/// pixels) and `Tr` (velodyne to camera 0, 3x4) when present.
#[derive(Debug, Clone)]
pub struct OdometryCalib {
    /// `P0..P3`; `None` for a camera the file does not list.
    pub p: [Option<Matrix3x4<f64>>; 4],
    /// `Tr`, velodyne to rectified camera 0 (odometry files are already rectified).
    pub tr: Option<Matrix3x4<f64>>,
}

impl OdometryCalib {
    /// Reads `calib.txt`; at least one `P` line is required.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        Self::parse(path, &text)
    }

    /// Parses the text of a `calib.txt` (`path` names it in errors).
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let kv = KeyValues::parse(path, text)?;
        let mut p = [None, None, None, None];
        for (i, slot) in p.iter_mut().enumerate() {
            let key = format!("P{i}");
            if kv.has(&key) {
                *slot = Some(kv.mat3x4(&key)?);
            }
        }
        if p.iter().all(Option::is_none) {
            bail!("{}: no P0..P3 line", path.display());
        }
        let tr = if kv.has("Tr") {
            Some(kv.mat3x4("Tr")?)
        } else {
            None
        };
        Ok(Self { p, tr })
    }

    /// `P_cam`, or an error naming the camera.
    pub fn projection(&self, cam: usize) -> Result<Matrix3x4<f64>> {
        self.p
            .get(cam)
            .copied()
            .flatten()
            .ok_or_else(|| anyhow!("calib.txt has no P{cam} line (camera {cam})"))
    }

    /// Intrinsics of camera `cam` (`fx = P[0,0]`, `fy = P[1,1]`, `cx = P[0,2]`, `cy = P[1,2]`).
    pub fn intrinsics(&self, cam: usize) -> Result<fogvo_warp::Intrinsics> {
        intrinsics_from_projection(&self.projection(cam)?)
    }
}

/// Intrinsics of a rectified KITTI projection matrix `P = K [I | t]`.
pub fn intrinsics_from_projection(p: &Matrix3x4<f64>) -> Result<fogvo_warp::Intrinsics> {
    let mut rows = [0.0; 12];
    for r in 0..3 {
        for c in 0..4 {
            rows[r * 4 + c] = p[(r, c)];
        }
    }
    fogvo_warp::Intrinsics::from_kitti_projection(&rows)
        .map_err(|e| anyhow!("projection matrix: {e}"))
}

/// Raw `calib_cam_to_cam.txt`: for camera `cam`, the rectified image size `S_rect_0X`, the
/// rectified projection `P_rect_0X`, and the rectifying rotation `R_rect_00`.
#[derive(Debug, Clone)]
pub struct CamToCam {
    /// `R_rect_00` as 4x4 (the rotation rectifying camera 0, which every `P_rect` is relative to).
    pub r_rect: Matrix4<f64>,
    /// `P_rect_0X` for X = 0..3.
    pub p_rect: [Matrix3x4<f64>; 4],
    /// `S_rect_0X` as (width, height) for X = 0..3.
    pub size: [(usize, usize); 4],
}

impl CamToCam {
    /// Reads `calib_cam_to_cam.txt`.
    pub fn read(path: &Path) -> Result<Self> {
        let kv = KeyValues::read(path)?;
        let mut r_rect = Matrix4::identity();
        r_rect
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&kv.mat3("R_rect_00")?);
        let mut p_rect = [Matrix3x4::zeros(); 4];
        let mut size = [(0, 0); 4];
        for i in 0..4 {
            p_rect[i] = kv.mat3x4(&format!("P_rect_0{i}"))?;
            let s = kv.numbers(&format!("S_rect_0{i}"), 2)?;
            size[i] = (s[0].round() as usize, s[1].round() as usize);
        }
        Ok(Self {
            r_rect,
            p_rect,
            size,
        })
    }
}

/// Raw `calib_velo_to_cam.txt`: `R` (3x3) and `T` (3) from velodyne to (unrectified) camera 0.
pub fn read_velo_to_cam(path: &Path) -> Result<Matrix4<f64>> {
    let kv = KeyValues::read(path)?;
    let r = kv.mat3("R")?;
    let t = Vector3::from_row_slice(&kv.numbers("T", 3)?);
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
    Ok(m)
}
