//! The KITTI object-benchmark calibration in the JSON form of the fixture `object_000008`
//! (`CAM2_cam2img`, `R0_rect`, `Tr_velo_to_cam` as 4x4 lists of rows).

use anyhow::{Context, Result, bail};
use nalgebra::{Matrix3x4, Matrix4};
use std::path::Path;

/// Camera-2 calibration of one object frame.
#[derive(Debug, Clone)]
pub struct ObjectCalib {
    /// `P2` (3x4).
    pub p2: Matrix3x4<f64>,
    /// `R0_rect` (4x4).
    pub r0_rect: Matrix4<f64>,
    /// `Tr_velo_to_cam` (4x4).
    pub tr_velo_to_cam: Matrix4<f64>,
    /// Image size `(width, height)` (`img_hw` reversed).
    pub size: (usize, usize),
}

fn mat4(path: &Path, v: &serde_json::Value, key: &str) -> Result<Matrix4<f64>> {
    let rows = v
        .get(key)
        .and_then(|r| r.as_array())
        .with_context(|| format!("{}: no `{key}` array", path.display()))?;
    if rows.len() != 4 {
        bail!(
            "{}: `{key}` has {} rows, expected 4",
            path.display(),
            rows.len()
        );
    }
    let mut m = Matrix4::zeros();
    for (r, row) in rows.iter().enumerate() {
        let row = row
            .as_array()
            .with_context(|| format!("{}: `{key}` row {r} is not an array", path.display()))?;
        if row.len() != 4 {
            bail!(
                "{}: `{key}` row {r} has {} values, expected 4",
                path.display(),
                row.len()
            );
        }
        for (c, x) in row.iter().enumerate() {
            m[(r, c)] = x.as_f64().with_context(|| {
                format!("{}: `{key}`[{r}][{c}] is not a number", path.display())
            })?;
        }
    }
    Ok(m)
}

impl ObjectCalib {
    /// Reads the JSON calibration.
    pub fn read_json(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: invalid JSON", path.display()))?;
        let cam2img = mat4(path, &v, "CAM2_cam2img")?;
        let p2 = cam2img.fixed_view::<3, 4>(0, 0).into_owned();
        let hw = v
            .get("img_hw")
            .and_then(|a| a.as_array())
            .filter(|a| a.len() == 2)
            .with_context(|| format!("{}: `img_hw` must be [height, width]", path.display()))?;
        let dim = |i: usize| {
            hw[i]
                .as_u64()
                .with_context(|| format!("{}: `img_hw`[{i}] is not an integer", path.display()))
        };
        Ok(Self {
            p2,
            r0_rect: mat4(path, &v, "R0_rect")?,
            tr_velo_to_cam: mat4(path, &v, "Tr_velo_to_cam")?,
            size: (dim(1)? as usize, dim(0)? as usize),
        })
    }

    /// `P2 * R0_rect * Tr_velo_to_cam`.
    pub fn velo_to_image(&self) -> Matrix3x4<f64> {
        super::velodyne::velo_to_image(&self.p2, &self.r0_rect, &self.tr_velo_to_cam)
    }
}
