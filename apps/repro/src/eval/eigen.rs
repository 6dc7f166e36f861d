//! `repro eval depth --split eigen`: the KITTI raw Eigen test split (Eigen et al., NIPS 2014) with
//! velodyne ground truth, scored as the community does it (monodepth2's `export_gt_depth.py --split
//! eigen` followed by `evaluate_depth.py --eval_split eigen`).
//!
//! Per line `DATE/DRIVE FRAME SIDE` of the split file:
//! 1. ground truth [`eigen_gt_depth`]: the scan `RAW/DATE/DRIVE/velodyne_points/data/FRAME.bin`
//!    projected with `P_velo2im = P_rect_0c R_rect_00 T_velo2cam` into a `S_rect_02`-sized map
//!    (`c` = 2 for side `l`, 3 for `r`; monodepth2's export always uses camera 2, the same for the
//!    all-`l` Eigen list), each pixel holding the velodyne `x` of its nearest point
//!    ([`GtDepthValue`], `--eigen-gt`);
//! 2. prediction: the image `RAW/DATE/DRIVE/image_0c/data/FRAME.png` resized to the model's training
//!    size, the depth net's depth resized bilinearly to the ground-truth size (as the other splits
//!    here; monodepth2 resizes the disparity and inverts it, which differs only where depth varies
//!    within a resampling footprint);
//! 3. fogvo-metrics' seven errors with per-image median scaling on `1e-3 < gt < cap` inside the crop
//!    (Garg by default), averaged over the lines.
//!
//! The split list itself (697 lines) is not shipped: it is monodepth2's `splits/eigen/test_files.txt`.

use std::collections::BTreeMap;
use std::collections::btree_map::Entry;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use nalgebra::Matrix3x4;
use tch::Tensor;

use fogvo_metrics::depth::{
    Crop, DepthEvalConfig, DepthMap, depth_errors, mean_depth_errors, write_depth_png,
};

use super::seq::load_image;
use super::{DEPTH_CHUNK, Model, parse_crop, resize_depth};
use crate::kitti::calib::{CamToCam, read_velo_to_cam};
use crate::kitti::layout::RawDrive;
use crate::kitti::velodyne::{VeloPoint, nearest_projected_depth, read_velodyne, velo_to_image};
use crate::report::DepthScores;

/// The `--split` name of this split.
pub const SPLIT_NAME: &str = "eigen";
/// Lines of the Eigen test list (monodepth2 `splits/eigen/test_files.txt`).
pub const EIGEN_TEST_LINES: usize = 697;
/// Where the split list comes from, for error messages and help.
pub const EIGEN_LIST_SOURCE: &str = "monodepth2's splits/eigen/test_files.txt \
     (https://github.com/nianticlabs/monodepth2/blob/master/splits/eigen/test_files.txt)";
/// Digits of a raw frame file name (`0000000069.png`).
const FRAME_DIGITS: usize = 10;
/// The camera whose `S_rect_0X` gives the ground-truth size whatever the side (monodepth2 reads
/// `S_rect_02`).
const SIZE_CAMERA: usize = 2;
/// Fields of a split line: folder, frame index, side.
const SPLIT_FIELDS: usize = 3;

/// Which camera of the colour stereo pair a split line names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// `l`: left colour camera, `image_02`, `P_rect_02`.
    Left,
    /// `r`: right colour camera, `image_03`, `P_rect_03`.
    Right,
}

impl Side {
    /// KITTI camera index: 2 (left) or 3 (right).
    pub fn camera(self) -> usize {
        match self {
            Self::Left => 2,
            Self::Right => 3,
        }
    }
}

/// One line of a split file: `2011_09_26/2011_09_26_drive_0002_sync 69 l`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitEntry {
    /// Date folder, holding the calibration files (`2011_09_26`).
    pub date: String,
    /// Drive folder (`2011_09_26_drive_0002_sync`).
    pub drive: String,
    /// Frame index (file `{frame:010}.png` / `.bin`).
    pub frame: u64,
    /// Camera.
    pub side: Side,
    /// 1-based line in the split file, for error messages.
    pub line: usize,
}

impl SplitEntry {
    /// The raw drive of this line under `root`.
    pub fn raw_drive(&self, root: &Path) -> RawDrive {
        RawDrive {
            date_dir: root.join(&self.date),
            name: self.drive.clone(),
        }
    }

    /// The frame id as the raw files name it: ten digits, zero-padded.
    pub fn frame_id(&self) -> String {
        format!("{:0width$}", self.frame, width = FRAME_DIGITS)
    }

    /// `root/DATE/DRIVE/image_0c/data/FRAME.png`.
    pub fn image_path(&self, root: &Path) -> PathBuf {
        self.raw_drive(root)
            .image_path(self.side.camera(), &self.frame_id())
    }

    /// `root/DATE/DRIVE/velodyne_points/data/FRAME.bin`.
    pub fn velodyne_path(&self, root: &Path) -> PathBuf {
        self.raw_drive(root).velodyne_path(&self.frame_id())
    }

    /// Where the predicted depth PNG of this line goes under an output folder:
    /// `out/depth/eigen/DATE/DRIVE/image_0c/FRAME.png`.
    pub fn prediction_path(&self, out: &Path) -> PathBuf {
        out.join("depth")
            .join(SPLIT_NAME)
            .join(&self.date)
            .join(&self.drive)
            .join(format!("image_0{}", self.side.camera()))
            .join(format!("{}.png", self.frame_id()))
    }
}

/// Reads a split file (see [`parse_split`]).
pub fn read_split_file(path: &Path) -> Result<Vec<SplitEntry>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read the split file", path.display()))?;
    parse_split(path, &text)
}

/// Parses the text of a split file in monodepth2's format: one `DATE/DRIVE FRAME SIDE` per line,
/// whitespace-separated, `SIDE` = `l` (image_02) or `r` (image_03), `FRAME` a non-negative integer
/// (leading zeros allowed). Blank lines are skipped. Errors name `path` and the 1-based line.
pub fn parse_split(path: &Path, text: &str) -> Result<Vec<SplitEntry>> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let at = || format!("{}: line {line}", path.display());
        let fields: Vec<&str> = raw.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        if fields.len() != SPLIT_FIELDS {
            bail!(
                "{}: expected `DATE/DRIVE FRAME SIDE` (3 fields, e.g. \
                 `2011_09_26/2011_09_26_drive_0002_sync 69 l`), got {} in {raw:?}",
                at(),
                fields.len()
            );
        }
        let parts: Vec<&str> = fields[0].split('/').collect();
        let (date, drive) = match parts.as_slice() {
            [d, r] if !d.is_empty() && !r.is_empty() && *d != ".." && *r != ".." => (*d, *r),
            _ => bail!(
                "{}: folder {:?} is not `DATE/DRIVE` (e.g. `2011_09_26/2011_09_26_drive_0002_sync`)",
                at(),
                fields[0]
            ),
        };
        let frame: u64 = fields[1].parse().with_context(|| {
            format!(
                "{}: frame index {:?} is not a non-negative integer",
                at(),
                fields[1]
            )
        })?;
        let side = match fields[2] {
            "l" => Side::Left,
            "r" => Side::Right,
            other => bail!("{}: side {other:?} is neither `l` nor `r`", at()),
        };
        out.push(SplitEntry {
            date: date.to_string(),
            drive: drive.to_string(),
            frame,
            side,
            line,
        });
    }
    if out.is_empty() {
        bail!("{}: the split file lists no frame", path.display());
    }
    Ok(out)
}

/// What a ground-truth pixel holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum GtDepthValue {
    /// The point's velodyne `x` (forward) coordinate: monodepth2's `export_gt_depth.py` calls
    /// `generate_depth_map(..., cam=2, vel_depth=True)` for the Eigen split (so did monodepth
    /// before it); the community's Eigen ground truth.
    VelodyneX,
    /// The third projected coordinate `[P_velo2im X]_3` (the rectified camera's depth plus
    /// `P_rect`'s small `t_z`): `generate_depth_map`'s default `vel_depth=False`, as monodepth2's
    /// training loader and `kitti::velodyne::sparse_depth`.
    CameraZ,
}

/// The calibration of one raw date folder as the Eigen ground truth needs it.
#[derive(Debug, Clone)]
pub struct EigenCalib {
    /// `P_velo2im = P_rect_0c R_rect_00 T_velo2cam` (3x4) for c = 2 ([`Side::Left`]) and 3.
    pub velo2im: [Matrix3x4<f64>; 2],
    /// Ground-truth width: `S_rect_02`'s first value (pixels).
    pub width: usize,
    /// Ground-truth height: `S_rect_02`'s second value (pixels).
    pub height: usize,
}

impl EigenCalib {
    /// Reads `date_dir/calib_cam_to_cam.txt` and `date_dir/calib_velo_to_cam.txt`.
    pub fn read(date_dir: &Path) -> Result<Self> {
        let c2c = CamToCam::read(&date_dir.join("calib_cam_to_cam.txt"))?;
        let v2c = read_velo_to_cam(&date_dir.join("calib_velo_to_cam.txt"))?;
        let (width, height) = c2c.size[SIZE_CAMERA];
        if width == 0 || height == 0 {
            bail!(
                "{}: S_rect_0{SIZE_CAMERA} is {width}x{height}, an empty image",
                date_dir.join("calib_cam_to_cam.txt").display()
            );
        }
        let p = |side: Side| velo_to_image(&c2c.p_rect[side.camera()], &c2c.r_rect, &v2c);
        Ok(Self {
            velo2im: [p(Side::Left), p(Side::Right)],
            width,
            height,
        })
    }

    /// `P_velo2im` of a side.
    pub fn velo_to_image(&self, side: Side) -> &Matrix3x4<f64> {
        match side {
            Side::Left => &self.velo2im[0],
            Side::Right => &self.velo2im[1],
        }
    }
}

/// The Eigen-split ground-truth depth map of one velodyne scan, monodepth2's `generate_depth_map`:
///
/// - points with velodyne `x < 0` (behind the sensor) are dropped; the reflectance is replaced by 1;
/// - `[a, b, c]^T = P_velo2im [x, y, z, 1]^T` with `P_velo2im = P_rect_0c (3x4) R_rect_00 (4x4)
///   T_velo2cam (4x4)`, all in f64 (the f32 coordinates widened exactly);
/// - pixel `(u, v) = (round(a / c) - 1, round(b / c) - 1)`: round half to even as NumPy, and the
///   `- 1` of the KITTI MATLAB devkit's 1-based pixels; kept when `0 <= u < width`, `0 <= v < height`
///   (`width x height` = `S_rect_02`);
/// - depth = `x` ([`GtDepthValue::VelodyneX`]) or `c` ([`GtDepthValue::CameraZ`]), metres; where
///   several points fall on one pixel the smallest depth (the nearest point) is kept; negative
///   depths become 0; 0 = no ground truth. Stored as f32 (monodepth2's `astype(np.float32)`).
///
/// Differences from the existing [`crate::kitti::velodyne::sparse_depth`] (used by `repro fog`,
/// left unchanged): that one always takes `c` as the depth (`vel_depth=False`) and returns a
/// `fogvo_haze::Plane`; with [`GtDepthValue::CameraZ`] this function gives the same values.
/// One deliberate difference from monodepth2: its duplicate search keys pixels with a faulty
/// `sub2ind(v, u) = v (W - 1) + u - 1`, which also merges pixel `(W-1, v)` with `(0, v+1)`; here
/// every pixel is its own key. Only columns 0 and `W-1` can differ, both outside the Garg and
/// Eigen crops. A point with `0 <= x` but `c < 0` (less than ~0.27 m ahead of the velodyne, behind
/// the camera) still projects as monodepth2 does it (through the negative `c`), so with
/// `VelodyneX` it can land on a pixel with depth `x`.
pub fn eigen_gt_depth(
    points: &[VeloPoint],
    velo2im: &Matrix3x4<f64>,
    width: usize,
    height: usize,
    value: GtDepthValue,
) -> Result<DepthMap> {
    let data = nearest_projected_depth(points, velo2im, width, height, |p, z| match value {
        GtDepthValue::VelodyneX => f64::from(p.x),
        GtDepthValue::CameraZ => z,
    });
    DepthMap::new(width, height, data).context("Eigen ground-truth depth map")
}

/// Reads a scan and its date's calibration and returns its ground truth (see [`eigen_gt_depth`]).
pub fn entry_gt_depth(
    root: &Path,
    entry: &SplitEntry,
    calib: &EigenCalib,
    value: GtDepthValue,
) -> Result<DepthMap> {
    let points = read_velodyne(&entry.velodyne_path(root))?;
    eigen_gt_depth(
        &points,
        calib.velo_to_image(entry.side),
        calib.width,
        calib.height,
        value,
    )
}

/// Options of an Eigen-split evaluation.
#[derive(Debug, Clone)]
pub struct EigenOptions {
    /// KITTI raw root (`ROOT/2011_09_26/calib_cam_to_cam.txt`, ...).
    pub data: PathBuf,
    /// The split file the entries were read from.
    pub split_file: PathBuf,
    /// The lines to evaluate.
    pub entries: Vec<SplitEntry>,
    /// Depth cap (m): valid ground truth `1e-3 < gt < cap`, predictions clamped to it.
    pub cap: f64,
    /// Crop (Garg unless overridden).
    pub crop: Crop,
    /// Use every n-th line.
    pub every: usize,
    /// What a ground-truth pixel holds.
    pub gt_depth: GtDepthValue,
}

impl EigenOptions {
    /// Options from the command line: `data` (the raw root) and `split_file` are required; `crop`
    /// defaults to Garg.
    pub fn new(
        data: Option<&Path>,
        split_file: Option<&Path>,
        cap: f64,
        crop: Option<&str>,
        every: usize,
        gt_depth: GtDepthValue,
    ) -> Result<Self> {
        let split_file = split_file.with_context(|| {
            format!(
                "--split eigen needs --split-file FILE: the {EIGEN_TEST_LINES}-line Eigen test list, \
                 lines like `2011_09_26/2011_09_26_drive_0002_sync 69 l`. fogvo does not ship it; \
                 it is {EIGEN_LIST_SOURCE}"
            )
        })?;
        let data = data.context(
            "--split eigen needs --data RAW_ROOT: the KITTI raw root holding \
             DATE/calib_cam_to_cam.txt, DATE/calib_velo_to_cam.txt and DATE/DRIVE/{image_02,velodyne_points}",
        )?;
        let crop = match crop {
            Some(c) => parse_crop(c)?,
            None => Crop::Garg,
        };
        Ok(Self {
            data: data.to_path_buf(),
            split_file: split_file.to_path_buf(),
            entries: read_split_file(split_file)?,
            cap,
            crop,
            every,
            gt_depth,
        })
    }
}

/// Evaluates `model` on the Eigen split: predicts every listed frame, writes its depth as a KITTI
/// 16-bit PNG at the ground-truth size under `out/depth/eigen/DATE/DRIVE/image_0c/FRAME.png`, and
/// returns the seven errors averaged over the lines (see the module documentation). Errors name the
/// split file and line of the frame that failed.
pub fn eval_eigen(model: &Model, o: &EigenOptions, out: &Path) -> Result<DepthScores> {
    let (h, w) = model.size();
    let cfg = DepthEvalConfig {
        cap_m: o.cap,
        crop: o.crop,
        median_scaling: true,
    };
    let entries: Vec<&SplitEntry> = o.entries.iter().step_by(o.every.max(1)).collect();
    if o.entries.len() != EIGEN_TEST_LINES {
        eprintln!(
            "note: {} lists {} frames (the Eigen test split has {EIGEN_TEST_LINES}); evaluating {}",
            o.split_file.display(),
            o.entries.len(),
            entries.len()
        );
    }
    let at = |e: &SplitEntry| format!("{}: line {}", o.split_file.display(), e.line);
    let bar = indicatif::ProgressBar::new(entries.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("eigen {bar:40} {pos}/{len} frames eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut calibs: BTreeMap<String, EigenCalib> = BTreeMap::new();
    let mut per_image = Vec::with_capacity(entries.len());
    for chunk in entries.chunks(DEPTH_CHUNK) {
        let frames: Vec<Tensor> = chunk
            .iter()
            .map(|e| load_image(&e.image_path(&o.data), h, w).with_context(|| at(e)))
            .collect::<Result<_>>()?;
        let depth = model.depth(&Tensor::stack(&frames, 0))?;
        for (j, e) in chunk.iter().enumerate() {
            let calib = match calibs.entry(e.date.clone()) {
                Entry::Occupied(c) => c.into_mut(),
                Entry::Vacant(slot) => {
                    slot.insert(EigenCalib::read(&o.data.join(&e.date)).with_context(|| at(e))?)
                }
            };
            let gt = entry_gt_depth(&o.data, e, calib, o.gt_depth).with_context(|| at(e))?;
            let pred = resize_depth(&depth.get(j as i64), gt.width(), gt.height())?;
            let png = e.prediction_path(out);
            if let Some(dir) = png.parent() {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
            }
            write_depth_png(&png, &pred)?;
            per_image.push(
                depth_errors(&gt, &pred, &cfg, &e.velodyne_path(&o.data)).with_context(|| at(e))?,
            );
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    Ok(mean_depth_errors(&per_image)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kitti::velodyne::sparse_depth;
    use crate::train::config::TrainConfig;
    use nalgebra::{Matrix4, Vector4};
    use tch::Device;

    fn fixtures() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/kitti")
    }

    fn calib_dir() -> PathBuf {
        fixtures().join("raw_2011_09_26_calib")
    }

    fn write_scan(path: &Path, points: &[VeloPoint]) {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        let bytes: Vec<u8> = points
            .iter()
            .flat_map(|p| [p.x, p.y, p.z, p.reflectance])
            .flat_map(f32::to_le_bytes)
            .collect();
        std::fs::write(path, bytes).unwrap();
    }

    /// `T = [P_rect_0c; 0 0 0 1] R_rect_00 T_velo2cam` (4x4) from the calibration text, parsed
    /// here independently of the readers under test: `T [x y z 1]^T = [s u, s v, s, 1]^T`.
    fn full_projection(cam: usize) -> Matrix4<f64> {
        let read = |file: &str, key: &str| -> Vec<f64> {
            let text = std::fs::read_to_string(calib_dir().join(file)).unwrap();
            let line = text
                .lines()
                .find(|l| l.starts_with(&format!("{key}:")))
                .unwrap();
            line[key.len() + 1..]
                .split_whitespace()
                .map(|t| t.parse().unwrap())
                .collect()
        };
        let p = read("calib_cam_to_cam.txt", &format!("P_rect_0{cam}"));
        let r = read("calib_cam_to_cam.txt", "R_rect_00");
        let vr = read("calib_velo_to_cam.txt", "R");
        let vt = read("calib_velo_to_cam.txt", "T");
        let mut p4 = Matrix4::identity();
        for i in 0..3 {
            for j in 0..4 {
                p4[(i, j)] = p[i * 4 + j];
            }
        }
        let mut r4 = Matrix4::identity();
        let mut v4 = Matrix4::identity();
        for i in 0..3 {
            for j in 0..3 {
                r4[(i, j)] = r[i * 3 + j];
                v4[(i, j)] = vr[i * 3 + j];
            }
            v4[(i, 3)] = vt[i];
        }
        p4 * r4 * v4
    }

    /// The velodyne point (as f32) seen at image position `(u, v)` (continuous, 0-based before
    /// monodepth2's shift) whose velodyne `x` is `x`: on the ray `T^-1 [s u, s v, s, 1]`, affine in `s`.
    fn point_at(t: &Matrix4<f64>, u: f64, v: f64, x: f64) -> VeloPoint {
        let inv = t.try_inverse().unwrap();
        let at = |s: f64| inv * Vector4::new(s * u, s * v, s, 1.0);
        let (a, b) = (at(0.0), at(1.0) - at(0.0));
        let s = (x - a[0]) / b[0];
        let q = at(s);
        VeloPoint {
            x: q[0] as f32,
            y: q[1] as f32,
            z: q[2] as f32,
            reflectance: 0.37,
        }
    }

    /// The third projected coordinate of an f32 point.
    fn camera_z(t: &Matrix4<f64>, p: &VeloPoint) -> f64 {
        (t * Vector4::new(f64::from(p.x), f64::from(p.y), f64::from(p.z), 1.0))[2]
    }

    #[test]
    fn split_files_parse_and_errors_name_the_file_and_line() {
        let path = Path::new("test_files.txt");
        let text = "2011_09_26/2011_09_26_drive_0002_sync 69 l\n\n\
                    2011_09_30/2011_09_30_drive_0016_sync 0000000012 r\n";
        let e = parse_split(path, text).unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(
            e[0],
            SplitEntry {
                date: "2011_09_26".into(),
                drive: "2011_09_26_drive_0002_sync".into(),
                frame: 69,
                side: Side::Left,
                line: 1,
            }
        );
        assert_eq!((e[1].frame, e[1].side, e[1].line), (12, Side::Right, 3));
        let root = Path::new("/raw");
        assert_eq!(
            e[0].image_path(root),
            Path::new("/raw/2011_09_26/2011_09_26_drive_0002_sync/image_02/data/0000000069.png")
        );
        assert_eq!(
            e[0].velodyne_path(root),
            Path::new(
                "/raw/2011_09_26/2011_09_26_drive_0002_sync/velodyne_points/data/0000000069.bin"
            )
        );
        assert_eq!(
            e[1].prediction_path(Path::new("out")),
            Path::new(
                "out/depth/eigen/2011_09_30/2011_09_30_drive_0016_sync/image_03/0000000012.png"
            )
        );
        for (bad, what) in [
            ("2011_09_26/2011_09_26_drive_0002_sync 69", "3 fields"),
            ("2011_09_26/2011_09_26_drive_0002_sync x69 l", "frame index"),
            ("2011_09_26/2011_09_26_drive_0002_sync -1 l", "frame index"),
            ("2011_09_26/2011_09_26_drive_0002_sync 69 left", "side"),
            ("2011_09_26_drive_0002_sync 69 l", "DATE/DRIVE"),
            ("../2011_09_26_drive_0002_sync 69 l", "DATE/DRIVE"),
        ] {
            let text = format!("2011_09_26/2011_09_26_drive_0002_sync 69 l\n{bad}\n");
            let err = format!("{:#}", parse_split(path, &text).unwrap_err());
            assert!(err.contains("test_files.txt: line 2"), "{err}");
            assert!(err.contains(what), "{err}");
        }
        let err = parse_split(path, "\n  \n").unwrap_err().to_string();
        assert!(err.contains("no frame"), "{err}");
        let err = read_split_file(Path::new("/nonexistent/test_files.txt"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("/nonexistent/test_files.txt"), "{err}");
    }

    #[test]
    fn help_documents_the_eigen_split_and_its_file_format() {
        use clap::{CommandFactory, Parser};
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            args: super::super::EvalDepthArgs,
        }
        let help = Cli::command().render_long_help().to_string();
        for want in [
            "--split-file",
            "eigen",
            "splits/eigen/test_files.txt",
            "2011_09_26/2011_09_26_drive_0002_sync 69 l",
            "velodyne-x",
            "use 80",
        ] {
            assert!(help.contains(want), "{want:?} missing from:\n{help}");
        }
        let a = Cli::try_parse_from(["t", "--run", "r", "--split", "eigen", "--split-file", "f"])
            .unwrap()
            .args;
        assert_eq!(a.split_file.as_deref(), Some(Path::new("f")));
        assert_eq!(a.eigen_gt, GtDepthValue::VelodyneX);
        assert_eq!(a.cap, 50.0);
        let a = Cli::try_parse_from(["t", "--run", "r", "--eigen-gt", "camera-z"])
            .unwrap()
            .args;
        assert_eq!(a.eigen_gt, GtDepthValue::CameraZ);
    }

    #[test]
    fn missing_split_file_says_where_the_list_comes_from() {
        let err = EigenOptions::new(
            Some(Path::new("/raw")),
            None,
            50.0,
            None,
            1,
            GtDepthValue::VelodyneX,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("--split-file"), "{err}");
        assert!(err.contains("697"), "{err}");
        assert!(err.contains("splits/eigen/test_files.txt"), "{err}");
        let dir = tempfile::tempdir().unwrap();
        let list = dir.path().join("l.txt");
        std::fs::write(&list, "2011_09_26/2011_09_26_drive_0001_sync 0 l\n").unwrap();
        let err = EigenOptions::new(None, Some(&list), 50.0, None, 1, GtDepthValue::VelodyneX)
            .unwrap_err()
            .to_string();
        assert!(err.contains("--data RAW_ROOT"), "{err}");
        let o = EigenOptions::new(
            Some(dir.path()),
            Some(&list),
            80.0,
            None,
            1,
            GtDepthValue::VelodyneX,
        )
        .unwrap();
        assert_eq!((o.crop, o.entries.len(), o.cap), (Crop::Garg, 1, 80.0));
        let o = EigenOptions::new(
            Some(dir.path()),
            Some(&list),
            80.0,
            Some("none"),
            1,
            GtDepthValue::CameraZ,
        )
        .unwrap();
        assert_eq!(o.crop, Crop::None);
    }

    #[test]
    fn ground_truth_of_placed_points_on_the_real_calibration() {
        let calib = EigenCalib::read(&calib_dir()).unwrap();
        assert_eq!((calib.width, calib.height), (1242, 375));
        let (w, h) = (calib.width as f64, calib.height as f64);
        let t = full_projection(2);
        // (u, v) continuous image positions; the map pixel is (round(u) - 1, round(v) - 1).
        let near = point_at(&t, 101.3, 201.2, 12.5); // pixel (100, 200)
        let far = point_at(&t, 100.8, 200.7, 20.0); // also pixel (100, 200): the nearer one wins
        let corner = point_at(&t, 1.4, 1.4, 7.25); // pixel (0, 0) only through the - 1 shift ...
        let dropped = point_at(&t, 0.4, 50.0, 9.0); // ... which drops u = 0.4 (round 0 -> -1)
        let right = point_at(&t, w + 0.3, h + 0.2, 30.0); // pixel (W-1, H-1), outside without it
        let valid = point_at(&t, 600.0, 300.0, 15.5); // pixel (599, 299)
        let behind = point_at(&t, 600.0, 300.0, -8.0); // x < 0 at the same pixel: dropped
        let close = point_at(&t, 400.0, 100.0, 0.125); // 0 <= x but camera z < 0 (monodepth2 quirk)
        assert!(behind.x < 0.0 && camera_z(&t, &behind) < 0.0);
        assert!(camera_z(&t, &close) < 0.0);
        let outside = point_at(&t, -5.0, 100.0, 10.0);
        // a second duplicate pair in the other order: neither first nor last write wins
        let near2 = point_at(&t, 701.2, 251.1, 9.5); // pixel (700, 250)
        let far2 = point_at(&t, 700.9, 250.9, 33.0);
        let points = [
            near, far, corner, dropped, right, behind, valid, close, outside, far2, near2,
        ];
        let dir = tempfile::tempdir().unwrap();
        let bin = dir.path().join("scan.bin");
        write_scan(&bin, &points);
        let back = read_velodyne(&bin).unwrap();
        assert_eq!(back, points);

        let at = |m: &DepthMap, u: usize, v: usize| m.get(u, v).unwrap();
        let nonzero = |m: &DepthMap| m.data().iter().filter(|d| **d > 0.0).count();
        let gt = eigen_gt_depth(
            &back,
            calib.velo_to_image(Side::Left),
            calib.width,
            calib.height,
            GtDepthValue::VelodyneX,
        )
        .unwrap();
        assert_eq!((gt.width(), gt.height()), (1242, 375));
        assert_eq!(at(&gt, 100, 200), 12.5);
        assert_eq!(at(&gt, 0, 0), 7.25);
        assert_eq!(at(&gt, 1241, 374), 30.0);
        assert_eq!(at(&gt, 599, 299), 15.5);
        assert_eq!(at(&gt, 399, 99), 0.125);
        assert_eq!(at(&gt, 700, 250), 9.5);
        assert_eq!(nonzero(&gt), 6);

        let gz = eigen_gt_depth(
            &back,
            calib.velo_to_image(Side::Left),
            calib.width,
            calib.height,
            GtDepthValue::CameraZ,
        )
        .unwrap();
        for (p, u, v) in [
            (&near, 100, 200),
            (&corner, 0, 0),
            (&right, 1241, 374),
            (&valid, 599, 299),
        ] {
            let want = camera_z(&t, p);
            assert!((f64::from(at(&gz, u, v)) - want).abs() < 1e-5, "({u}, {v})");
            assert!(want < f64::from(p.x), "the camera is behind the velodyne");
        }
        assert_eq!(at(&gz, 399, 99), 0.0);
        assert!((f64::from(at(&gz, 700, 250)) - camera_z(&t, &near2)).abs() < 1e-5);
        assert_eq!(nonzero(&gz), 5);
        // CameraZ is exactly the existing sparse_depth (vel_depth=False)
        let sd = sparse_depth(
            &back,
            calib.velo_to_image(Side::Left),
            calib.width,
            calib.height,
        )
        .unwrap();
        assert_eq!(sd.data(), gz.data());

        // the right camera: P_rect_03, same S_rect_02 size
        let t3 = full_projection(3);
        let p3 = point_at(&t3, 51.0, 61.0, 11.0);
        let g3 = eigen_gt_depth(
            &[p3],
            calib.velo_to_image(Side::Right),
            calib.width,
            calib.height,
            GtDepthValue::VelodyneX,
        )
        .unwrap();
        assert_eq!(at(&g3, 50, 60), 11.0);
        assert_eq!(nonzero(&g3), 1);
    }

    #[test]
    fn camera_z_mode_matches_sparse_depth_on_a_random_scan() {
        use rand::{Rng, SeedableRng};
        let calib = EigenCalib::read(&calib_dir()).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let points: Vec<VeloPoint> = (0..20_000)
            .map(|_| VeloPoint {
                x: rng.gen_range(-5.0..60.0),
                y: rng.gen_range(-20.0..20.0),
                z: rng.gen_range(-3.0..2.0),
                reflectance: rng.gen_range(0.0..1.0),
            })
            .collect();
        let p = calib.velo_to_image(Side::Left);
        let gz =
            eigen_gt_depth(&points, p, calib.width, calib.height, GtDepthValue::CameraZ).unwrap();
        let sd = sparse_depth(&points, p, calib.width, calib.height).unwrap();
        assert_eq!(sd.data(), gz.data());
        let n = gz.data().iter().filter(|d| **d > 0.0).count();
        assert!(n > 1000, "{n} pixels with ground truth");
        let gx = eigen_gt_depth(
            &points,
            p,
            calib.width,
            calib.height,
            GtDepthValue::VelodyneX,
        )
        .unwrap();
        // the two conventions differ (the camera sits ~0.27 m behind the velodyne)
        let larger = gx
            .data()
            .iter()
            .zip(gz.data())
            .filter(|(x, z)| **z > 1.0 && **x > **z)
            .count();
        assert!(larger > n / 2, "{larger} of {n}");
    }

    #[test]
    fn velodyne_x_mode_matches_monodepth2_export_in_numpy() {
        // monodepth2's generate_depth_map(calib_dir, velo, cam=2, vel_depth=True) step by step in
        // NumPy, its sub2ind included, on the raw calibration and a real scan (KITTI object 000008)
        let py = std::env::var("FOGVO_PYTHON").unwrap_or_else(|_| ".venv/bin/python".into());
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("depth.f32");
        let scan = fixtures().join("object_000008/000008.bin");
        let script = r#"
import sys, numpy as np
from collections import Counter
def read_calib_file(path):
    data = {}
    for line in open(path):
        key, value = line.split(':', 1)
        try:
            data[key] = np.array([float(x) for x in value.split()])
        except ValueError:
            pass
    return data
def sub2ind(matrixSize, rowSub, colSub):
    m, n = matrixSize
    return rowSub * (n - 1) + colSub - 1
calib_dir, velo_filename, out = sys.argv[1:4]
cam2cam = read_calib_file(calib_dir + '/calib_cam_to_cam.txt')
velo2cam = read_calib_file(calib_dir + '/calib_velo_to_cam.txt')
velo2cam = np.hstack((velo2cam['R'].reshape(3, 3), velo2cam['T'][..., np.newaxis]))
velo2cam = np.vstack((velo2cam, np.array([0, 0, 0, 1.0])))
im_shape = cam2cam["S_rect_02"][::-1].astype(np.int32)
R_cam2rect = np.eye(4)
R_cam2rect[:3, :3] = cam2cam['R_rect_00'].reshape(3, 3)
P_rect = cam2cam['P_rect_02'].reshape(3, 4)
P_velo2im = np.dot(np.dot(P_rect, R_cam2rect), velo2cam)
velo = np.fromfile(velo_filename, dtype=np.float32).reshape(-1, 4)
velo[:, 3] = 1.0
velo = velo[velo[:, 0] >= 0, :]
velo_pts_im = np.dot(P_velo2im, velo.T).T
velo_pts_im[:, :2] = velo_pts_im[:, :2] / velo_pts_im[:, 2][..., np.newaxis]
velo_pts_im[:, 2] = velo[:, 0]
velo_pts_im[:, 0] = np.round(velo_pts_im[:, 0]) - 1
velo_pts_im[:, 1] = np.round(velo_pts_im[:, 1]) - 1
val_inds = (velo_pts_im[:, 0] >= 0) & (velo_pts_im[:, 1] >= 0)
val_inds = val_inds & (velo_pts_im[:, 0] < im_shape[1]) & (velo_pts_im[:, 1] < im_shape[0])
velo_pts_im = velo_pts_im[val_inds, :]
depth = np.zeros((im_shape[:2]))
depth[velo_pts_im[:, 1].astype(int), velo_pts_im[:, 0].astype(int)] = velo_pts_im[:, 2]
inds = sub2ind(depth.shape, velo_pts_im[:, 1], velo_pts_im[:, 0])
dupe_inds = [item for item, count in Counter(inds).items() if count > 1]
for dd in dupe_inds:
    pts = np.where(inds == dd)[0]
    x_loc = int(velo_pts_im[pts[0], 0])
    y_loc = int(velo_pts_im[pts[0], 1])
    depth[y_loc, x_loc] = velo_pts_im[pts, 2].min()
depth[depth < 0] = 0
depth.astype(np.float32).tofile(out)
"#;
        let status = std::process::Command::new(&py)
            .args([
                "-c",
                script,
                calib_dir().to_str().unwrap(),
                scan.to_str().unwrap(),
                out.to_str().unwrap(),
            ])
            .status()
            .unwrap_or_else(|e| panic!("cannot run {py}: {e}"));
        assert!(status.success());
        let reference: Vec<f32> = std::fs::read(&out)
            .unwrap()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let calib = EigenCalib::read(&calib_dir()).unwrap();
        let gt = entry_gt_depth_of(&read_velodyne(&scan).unwrap(), &calib);
        assert_eq!(reference.len(), gt.data().len());
        let w = calib.width;
        let mut edge_diffs = 0;
        for (i, (a, b)) in reference.iter().zip(gt.data()).enumerate() {
            let u = i % w;
            if u == 0 || u == w - 1 {
                // monodepth2's sub2ind merges (W-1, v) with (0, v+1); outside every crop
                edge_diffs += usize::from(a != b);
            } else {
                assert_eq!(a, b, "pixel ({u}, {})", i / w);
            }
        }
        let valid = reference.iter().filter(|&&v| v > 0.0).count();
        assert!(valid > 5_000, "{valid} ground-truth pixels");
        assert!(edge_diffs <= 10, "{edge_diffs}");
    }

    fn entry_gt_depth_of(points: &[VeloPoint], calib: &EigenCalib) -> DepthMap {
        eigen_gt_depth(
            points,
            calib.velo_to_image(Side::Left),
            calib.width,
            calib.height,
            GtDepthValue::VelodyneX,
        )
        .unwrap()
    }

    /// A raw tree with the real frame-0 image, the real calibration and a synthetic scan of a
    /// slanted wall 8..40 m ahead seen by the left camera.
    fn raw_tree(root: &Path) {
        let date = root.join("2011_09_26");
        let drive = date.join("2011_09_26_drive_0001_sync");
        let img = drive.join("image_02/data");
        std::fs::create_dir_all(&img).unwrap();
        for f in ["calib_cam_to_cam.txt", "calib_velo_to_cam.txt"] {
            std::fs::copy(calib_dir().join(f), date.join(f)).unwrap();
        }
        std::fs::copy(
            fixtures().join("raw_2011_09_26_drive_0001_f0000/0000000000.png"),
            img.join("0000000000.png"),
        )
        .unwrap();
        let t = full_projection(2);
        let mut points = Vec::new();
        for v in (150..375).step_by(3) {
            for u in (0..1242).step_by(4) {
                let x = 8.0 + 32.0 * (f64::from(u) / 1242.0);
                points.push(point_at(&t, f64::from(u), f64::from(v), x));
            }
        }
        write_scan(&drive.join("velodyne_points/data/0000000000.bin"), &points);
    }

    fn tiny_model() -> Model {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let mut cfg = TrainConfig::load(&configs.join("demo.toml")).unwrap();
        cfg.data.height = 64;
        cfg.data.width = 192;
        cfg.run.device = "cpu".into();
        Model::untrained(cfg, Device::Cpu).unwrap()
    }

    #[test]
    fn eigen_eval_of_a_random_model_on_a_one_frame_raw_tree() {
        let _guard = crate::train::tests::rng_lock(); // the model's build seeds libtorch's generator
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("raw");
        raw_tree(&root);
        let list = dir.path().join("test_files.txt");
        std::fs::write(&list, "2011_09_26/2011_09_26_drive_0001_sync 0 l\n").unwrap();
        let model = tiny_model();
        let o = EigenOptions::new(
            Some(&root),
            Some(&list),
            80.0,
            None,
            1,
            GtDepthValue::VelodyneX,
        )
        .unwrap();
        let out = dir.path().join("eval");
        let s = eval_eigen(&model, &o, &out).unwrap();
        assert_eq!(s.count, 1);
        let e = s.errors;
        for v in [e.abs_rel, e.sq_rel, e.rmse, e.rmse_log, e.a1, e.a2, e.a3] {
            assert!(v.is_finite(), "{s:?}");
        }
        assert!(e.abs_rel > 0.0 && e.rmse > 0.0);
        assert!((0.0..=1.0).contains(&e.a1) && e.a1 <= e.a2 && e.a2 <= e.a3 && e.a3 <= 1.0);
        let png =
            out.join("depth/eigen/2011_09_26/2011_09_26_drive_0001_sync/image_02/0000000000.png");
        let pred = fogvo_metrics::depth::read_depth_png(&png).unwrap();
        assert_eq!((pred.width(), pred.height()), (1242, 375));
        // the same errors again, step by step: the prediction at the training size resized to
        // the S_rect_02 size, against the scan's ground truth; the PNG holds it to 1/256 m
        let gt = entry_gt_depth(
            &root,
            &o.entries[0],
            &EigenCalib::read(&root.join("2011_09_26")).unwrap(),
            GtDepthValue::VelodyneX,
        )
        .unwrap();
        assert_eq!((gt.width(), gt.height()), (1242, 375));
        let frame = load_image(&o.entries[0].image_path(&root), 64, 192).unwrap();
        let depth = model.depth(&frame.unsqueeze(0)).unwrap();
        let direct = resize_depth(&depth.get(0), 1242, 375).unwrap();
        for (a, b) in direct.data().iter().zip(pred.data()) {
            assert!((a - b).abs() <= 0.5 / 256.0 + 1e-6, "{a} vs {b}");
        }
        let cfg = DepthEvalConfig {
            cap_m: 80.0,
            crop: Crop::Garg,
            median_scaling: true,
        };
        let again = depth_errors(&gt, &direct, &cfg, &png).unwrap();
        assert_eq!(again, e);

        // a missing frame names the split file and its line
        std::fs::write(
            &list,
            "2011_09_26/2011_09_26_drive_0001_sync 0 l\n2011_09_26/2011_09_26_drive_0001_sync 5 l\n",
        )
        .unwrap();
        let o = EigenOptions::new(
            Some(&root),
            Some(&list),
            80.0,
            None,
            1,
            GtDepthValue::VelodyneX,
        )
        .unwrap();
        let err = format!("{:#}", eval_eigen(&model, &o, &out).unwrap_err());
        assert!(err.contains("test_files.txt: line 2"), "{err}");
        assert!(err.contains("0000000005.png"), "{err}");
    }
}
