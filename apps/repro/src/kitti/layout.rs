//! KITTI folder layouts: odometry (`sequences/XX/image_N/NNNNNN.png`, `calib.txt`, `times.txt`,
//! `poses/XX.txt`, `velodyne/NNNNNN.bin`) and raw (`DATE/DATE_drive_XXXX_sync/image_0N/data/*.png`,
//! `DATE/calib_cam_to_cam.txt`, `DATE/calib_velo_to_cam.txt`, `velodyne_points/data/*.bin`).

use super::calib::{CamToCam, OdometryCalib, read_velo_to_cam};
use super::text::{read_poses, read_times};
use super::velodyne::velo_to_image;
use anyhow::{Context, Result, bail};
use nalgebra::{Matrix3x4, Matrix4};
use std::path::{Path, PathBuf};

/// Frame files (`*.png`) of a folder, sorted by name; stems are the frame ids. Hidden names (the
/// temporaries of a killed writer) are skipped.
pub fn list_frames(dir: &Path) -> Result<Vec<String>> {
    let mut out = Vec::new();
    for e in
        std::fs::read_dir(dir).with_context(|| format!("{}: cannot list frames", dir.display()))?
    {
        let p = e
            .with_context(|| format!("{}: cannot list frames", dir.display()))?
            .path();
        let hidden = p
            .file_name()
            .is_some_and(|n| crate::fsutil::is_hidden(&n.to_string_lossy()));
        if !hidden && p.extension().is_some_and(|x| x == "png") {
            if let Some(stem) = p.file_stem().and_then(|s| s.to_str()) {
                out.push(stem.to_string());
            }
        }
    }
    out.sort();
    Ok(out)
}

/// One odometry sequence `ROOT/sequences/XX`.
#[derive(Debug, Clone)]
pub struct OdometrySequence {
    /// Dataset root (holding `sequences/` and optionally `poses/`).
    pub root: PathBuf,
    /// Sequence name, e.g. `06`.
    pub name: String,
}

impl OdometrySequence {
    /// The sequence `name` under `root`; errors when its folder does not exist.
    pub fn open(root: &Path, name: &str) -> Result<Self> {
        let s = Self {
            root: root.to_path_buf(),
            name: name.to_string(),
        };
        if !s.dir().is_dir() {
            bail!("{}: no such sequence folder", s.dir().display());
        }
        Ok(s)
    }

    /// Sequence names under `root/sequences`, sorted.
    pub fn list(root: &Path) -> Result<Vec<String>> {
        let dir = root.join("sequences");
        let mut out: Vec<String> = std::fs::read_dir(&dir)
            .with_context(|| format!("{}: cannot list sequences", dir.display()))?
            .filter_map(|e| e.ok())
            .filter(|e| e.path().is_dir())
            .filter_map(|e| e.file_name().to_str().map(str::to_string))
            .collect();
        out.sort();
        Ok(out)
    }

    /// `root/sequences/XX`.
    pub fn dir(&self) -> PathBuf {
        self.root.join("sequences").join(&self.name)
    }

    /// `root/sequences/XX/image_N`.
    pub fn image_dir(&self, cam: usize) -> PathBuf {
        self.dir().join(format!("image_{cam}"))
    }

    /// Cameras whose `image_N` folder exists.
    pub fn cameras(&self) -> Vec<usize> {
        (0..4).filter(|&c| self.image_dir(c).is_dir()).collect()
    }

    /// The image path of frame `id` of camera `cam`.
    pub fn image_path(&self, cam: usize, id: &str) -> PathBuf {
        self.image_dir(cam).join(format!("{id}.png"))
    }

    /// The velodyne scan of frame `id`.
    pub fn velodyne_path(&self, id: &str) -> PathBuf {
        self.dir().join("velodyne").join(format!("{id}.bin"))
    }

    /// Frame ids of camera `cam`.
    pub fn frames(&self, cam: usize) -> Result<Vec<String>> {
        list_frames(&self.image_dir(cam))
    }

    /// `calib.txt`.
    pub fn calib(&self) -> Result<OdometryCalib> {
        OdometryCalib::read(&self.dir().join("calib.txt"))
    }

    /// `times.txt`.
    pub fn times(&self) -> Result<Vec<f64>> {
        read_times(&self.dir().join("times.txt"))
    }

    /// `root/poses/XX.txt`, camera-0-to-world.
    pub fn poses(&self) -> Result<Vec<Matrix4<f64>>> {
        read_poses(&self.poses_path())
    }

    /// `root/poses/XX.txt`.
    pub fn poses_path(&self) -> PathBuf {
        self.root.join("poses").join(format!("{}.txt", self.name))
    }

    /// Velodyne-to-image projection for camera `cam`: `P_cam * Tr` (odometry images are rectified).
    pub fn velo_to_image(&self, cam: usize) -> Result<Matrix3x4<f64>> {
        let calib = self.calib()?;
        let tr = calib
            .tr
            .with_context(|| format!("{}: calib.txt has no Tr line", self.dir().display()))?;
        Ok(velo_to_image(
            &calib.projection(cam)?,
            &Matrix4::identity(),
            &super::calib::homogeneous(&tr),
        ))
    }
}

/// One raw drive `ROOT/DATE/DATE_drive_XXXX_sync`.
#[derive(Debug, Clone)]
pub struct RawDrive {
    /// The date folder (holding the calibration files).
    pub date_dir: PathBuf,
    /// The drive folder name, e.g. `2011_09_26_drive_0001_sync`.
    pub name: String,
}

impl RawDrive {
    /// All drives under a raw root (`ROOT/DATE/*_sync`), sorted.
    pub fn list(root: &Path) -> Result<Vec<RawDrive>> {
        let mut out = Vec::new();
        for d in std::fs::read_dir(root)
            .with_context(|| format!("{}: cannot list raw dates", root.display()))?
        {
            let d = d?.path();
            if !d.is_dir() || !d.join("calib_cam_to_cam.txt").is_file() {
                continue;
            }
            for e in std::fs::read_dir(&d)
                .with_context(|| format!("{}: cannot list drives", d.display()))?
            {
                let e = e?.path();
                if let Some(n) = e.file_name().and_then(|n| n.to_str()) {
                    if e.is_dir() && n.ends_with("_sync") {
                        out.push(RawDrive {
                            date_dir: d.clone(),
                            name: n.to_string(),
                        });
                    }
                }
            }
        }
        out.sort_by(|a, b| (&a.date_dir, &a.name).cmp(&(&b.date_dir, &b.name)));
        Ok(out)
    }

    /// The drive folder.
    pub fn dir(&self) -> PathBuf {
        self.date_dir.join(&self.name)
    }

    /// `image_0N/data`.
    pub fn image_dir(&self, cam: usize) -> PathBuf {
        self.dir().join(format!("image_0{cam}")).join("data")
    }

    /// Cameras whose folder exists.
    pub fn cameras(&self) -> Vec<usize> {
        (0..4).filter(|&c| self.image_dir(c).is_dir()).collect()
    }

    /// Image path of frame `id` of camera `cam`.
    pub fn image_path(&self, cam: usize, id: &str) -> PathBuf {
        self.image_dir(cam).join(format!("{id}.png"))
    }

    /// `velodyne_points/data/ID.bin`.
    pub fn velodyne_path(&self, id: &str) -> PathBuf {
        self.dir()
            .join("velodyne_points")
            .join("data")
            .join(format!("{id}.bin"))
    }

    /// Frame ids of camera `cam`.
    pub fn frames(&self, cam: usize) -> Result<Vec<String>> {
        list_frames(&self.image_dir(cam))
    }

    /// `calib_cam_to_cam.txt`.
    pub fn cam_to_cam(&self) -> Result<CamToCam> {
        CamToCam::read(&self.date_dir.join("calib_cam_to_cam.txt"))
    }

    /// Intrinsics of rectified camera `cam` from `P_rect_0N`.
    pub fn intrinsics(&self, cam: usize) -> Result<fogvo_warp::Intrinsics> {
        super::calib::intrinsics_from_projection(&self.cam_to_cam()?.p_rect[cam.min(3)])
    }

    /// `P_rect_0N * R_rect_00 * T_velo_to_cam` (monodepth2's `P_velo2im`).
    pub fn velo_to_image(&self, cam: usize) -> Result<Matrix3x4<f64>> {
        let c2c = self.cam_to_cam()?;
        let v2c = read_velo_to_cam(&self.date_dir.join("calib_velo_to_cam.txt"))?;
        Ok(velo_to_image(&c2c.p_rect[cam.min(3)], &c2c.r_rect, &v2c))
    }
}
