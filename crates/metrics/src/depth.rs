//! Depth errors of the KITTI depth benchmark (Eigen et al. 2014; the monodepth2 / SfMLearner evaluation)
//! and KITTI 16-bit depth PNG I/O.
//!
//! Per image, on the valid pixels `V = {1e-3 < gt < cap} ∩ crop`:
//! optional median scaling `pred <- pred * median(gt_V) / median(pred_V)`, then `pred <- clamp(pred, 1e-3, cap)`,
//! and with `n = |V|`:
//! `AbsRel = 1/n sum |gt - pred| / gt`, `SqRel = 1/n sum (gt - pred)^2 / gt`,
//! `RMSE = sqrt(1/n sum (gt - pred)^2)`, `RMSE log = sqrt(1/n sum (ln gt - ln pred)^2)`,
//! `a_k = 1/n #{max(gt/pred, pred/gt) < 1.25^k}` for `k = 1, 2, 3`.
//! The dataset figure is the mean of the per-image values. Depth is in metres.

use std::path::{Path, PathBuf};

use image::{ImageBuffer, Luma};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::fsutil::write_atomic;
use crate::snippets::list_files;
use crate::{MetricsError, Result};

/// Lower bound of valid depth, and the lower clamp of predictions (m).
pub const MIN_DEPTH_M: f64 = 1e-3;
/// Default depth cap of the paper's tables (m).
pub const DEFAULT_DEPTH_CAP_M: f64 = 50.0;
/// KITTI depth PNGs store `depth * 256` as `u16`; 0 means "no value".
pub const KITTI_DEPTH_PNG_SCALE: f64 = 256.0;
/// Base of the accuracy thresholds `delta < 1.25^k`.
pub const DELTA_THRESHOLD_BASE: f64 = 1.25;

/// Crop fractions `[top, bottom) x [left, right)` of image height / width; each bound is
/// `int(fraction * size)` (truncation, as `numpy.astype(int32)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CropFractions {
    /// First row, as a fraction of the height.
    pub top: f64,
    /// One past the last row, as a fraction of the height.
    pub bottom: f64,
    /// First column, as a fraction of the width.
    pub left: f64,
    /// One past the last column, as a fraction of the width.
    pub right: f64,
}

/// The crop of Garg et al. (ECCV 2016), used by SfMLearner and monodepth2 for the Eigen split.
pub const GARG_CROP: CropFractions = CropFractions {
    top: 0.408_108_11,
    bottom: 0.991_891_89,
    left: 0.035_947_71,
    right: 0.964_052_29,
};
/// The crop found to reproduce Eigen et al. (NIPS 2014), from monodepth's `evaluate_kitti.py`.
pub const EIGEN_CROP: CropFractions = CropFractions {
    top: 0.332_432_4,
    bottom: 0.913_513_51,
    left: 0.035_947_7,
    right: 0.964_052_29,
};

/// Which evaluation crop to apply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Crop {
    /// [`GARG_CROP`].
    Garg,
    /// [`EIGEN_CROP`].
    Eigen,
    /// The whole image.
    None,
}

/// A pixel window `rows [top, bottom) x cols [left, right)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CropWindow {
    /// First row.
    pub top: usize,
    /// One past the last row.
    pub bottom: usize,
    /// First column.
    pub left: usize,
    /// One past the last column.
    pub right: usize,
}

impl Crop {
    /// The window of this crop on a `height x width` image.
    pub fn window(self, height: usize, width: usize) -> CropWindow {
        let f = match self {
            Self::Garg => GARG_CROP,
            Self::Eigen => EIGEN_CROP,
            Self::None => {
                return CropWindow {
                    top: 0,
                    bottom: height,
                    left: 0,
                    right: width,
                };
            }
        };
        // Truncation toward zero of a non-negative product, as numpy's astype(int32).
        let at = |frac: f64, size: usize| ((frac * size as f64) as usize).min(size);
        CropWindow {
            top: at(f.top, height),
            bottom: at(f.bottom, height),
            left: at(f.left, width),
            right: at(f.right, width),
        }
    }
}

/// A depth map in metres, row-major `height x width` (0 or any value outside the valid range = no value).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl DepthMap {
    /// A depth map from row-major data; `data.len()` must be `width * height`.
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Result<Self> {
        if data.len() != width * height {
            return Err(MetricsError::InvalidArgument {
                name: "data",
                reason: format!(
                    "{} values for a {width}x{height} depth map ({} expected)",
                    data.len(),
                    width * height
                ),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Width (pixels).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height (pixels).
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row-major depth values (m).
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// Depth at column `u`, row `v` (m), or `None` outside the image.
    pub fn get(&self, u: usize, v: usize) -> Option<f32> {
        (u < self.width && v < self.height).then(|| self.data[v * self.width + u])
    }
}

/// Evaluation settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthEvalConfig {
    /// Maximum valid depth and upper clamp of predictions (m).
    pub cap_m: f64,
    /// Evaluation crop.
    pub crop: Crop,
    /// Per-image median scaling (monocular methods).
    pub median_scaling: bool,
}

impl Default for DepthEvalConfig {
    /// The paper's protocol: cap 50 m, Garg crop, median scaling.
    fn default() -> Self {
        Self {
            cap_m: DEFAULT_DEPTH_CAP_M,
            crop: Crop::Garg,
            median_scaling: true,
        }
    }
}

/// The seven depth errors of one image or their mean over images.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DepthErrors {
    /// Mean absolute relative error.
    pub abs_rel: f64,
    /// Mean squared relative error (m).
    pub sq_rel: f64,
    /// Root mean squared error (m).
    pub rmse: f64,
    /// Root mean squared error of the log depth.
    pub rmse_log: f64,
    /// Fraction with `max(gt/pred, pred/gt) < 1.25`.
    pub a1: f64,
    /// Fraction with `max(gt/pred, pred/gt) < 1.25^2`.
    pub a2: f64,
    /// Fraction with `max(gt/pred, pred/gt) < 1.25^3`.
    pub a3: f64,
}

/// Mean errors over a set of images (the JSON keys of `eval-depth`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DepthSummary {
    /// The mean of the per-image errors.
    #[serde(flatten)]
    pub errors: DepthErrors,
    /// Number of images.
    pub count: usize,
}

/// Median of a non-empty slice (the mean of the two middle values for an even count, as `numpy.median`).
fn median(values: &mut [f64]) -> f64 {
    let n = values.len();
    let mid = n / 2;
    let (_, &mut upper, _) = values.select_nth_unstable_by(mid, f64::total_cmp);
    if n % 2 == 1 {
        upper
    } else {
        let lower = values[..mid]
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lower + upper)
    }
}

/// The errors of one image (see the module documentation). `name` identifies the image in errors.
pub fn depth_errors(
    gt: &DepthMap,
    pred: &DepthMap,
    config: &DepthEvalConfig,
    name: &Path,
) -> Result<DepthErrors> {
    if config.cap_m.is_nan() || config.cap_m <= MIN_DEPTH_M {
        return Err(MetricsError::InvalidArgument {
            name: "cap_m",
            reason: format!("cap {} m must exceed {MIN_DEPTH_M} m", config.cap_m),
        });
    }
    if gt.width != pred.width || gt.height != pred.height {
        return Err(MetricsError::SizeMismatch {
            pred: name.to_path_buf(),
            pred_width: pred.width,
            pred_height: pred.height,
            gt: name.to_path_buf(),
            gt_width: gt.width,
            gt_height: gt.height,
        });
    }
    let w = config.crop.window(gt.height, gt.width);
    let mut g = Vec::new();
    let mut p = Vec::new();
    for v in w.top..w.bottom {
        let row = v * gt.width;
        for u in w.left..w.right {
            let d = f64::from(gt.data[row + u]);
            if d > MIN_DEPTH_M && d < config.cap_m {
                g.push(d);
                p.push(f64::from(pred.data[row + u]));
            }
        }
    }
    if g.is_empty() {
        return Err(MetricsError::NoValidPixel {
            image: name.to_path_buf(),
            min: MIN_DEPTH_M,
            cap: config.cap_m,
        });
    }
    if let Some(bad) = p.iter().find(|x| !x.is_finite()) {
        return Err(MetricsError::Degenerate {
            source_name: name.to_path_buf(),
            reason: format!("prediction holds a non-finite depth ({bad})"),
        });
    }
    if config.median_scaling {
        let med_g = median(&mut g.clone());
        let med_p = median(&mut p.clone());
        if med_p <= 0.0 {
            return Err(MetricsError::Degenerate {
                source_name: name.to_path_buf(),
                reason:
                    "median predicted depth over the valid pixels is 0: median scaling is undefined"
                        .to_string(),
            });
        }
        let ratio = med_g / med_p;
        p.iter_mut().for_each(|x| *x *= ratio);
    }
    let n = g.len() as f64;
    let (t1, t2, t3) = (
        DELTA_THRESHOLD_BASE,
        DELTA_THRESHOLD_BASE.powi(2),
        DELTA_THRESHOLD_BASE.powi(3),
    );
    let mut acc = [0.0f64; 4];
    let mut counts = [0usize; 3];
    for (&gt_d, &pred_raw) in g.iter().zip(&p) {
        let pr = pred_raw.clamp(MIN_DEPTH_M, config.cap_m);
        let diff = gt_d - pr;
        acc[0] += diff.abs() / gt_d;
        acc[1] += diff * diff / gt_d;
        acc[2] += diff * diff;
        let ld = gt_d.ln() - pr.ln();
        acc[3] += ld * ld;
        let thresh = (gt_d / pr).max(pr / gt_d);
        counts[0] += usize::from(thresh < t1);
        counts[1] += usize::from(thresh < t2);
        counts[2] += usize::from(thresh < t3);
    }
    Ok(DepthErrors {
        abs_rel: acc[0] / n,
        sq_rel: acc[1] / n,
        rmse: (acc[2] / n).sqrt(),
        rmse_log: (acc[3] / n).sqrt(),
        a1: counts[0] as f64 / n,
        a2: counts[1] as f64 / n,
        a3: counts[2] as f64 / n,
    })
}

/// The mean of per-image errors; errors on an empty slice.
pub fn mean_depth_errors(per_image: &[DepthErrors]) -> Result<DepthSummary> {
    if per_image.is_empty() {
        return Err(MetricsError::InvalidArgument {
            name: "per_image",
            reason: "no image to average".to_string(),
        });
    }
    let n = per_image.len() as f64;
    let mean = |f: fn(&DepthErrors) -> f64| per_image.iter().map(f).sum::<f64>() / n;
    Ok(DepthSummary {
        errors: DepthErrors {
            abs_rel: mean(|e| e.abs_rel),
            sq_rel: mean(|e| e.sq_rel),
            rmse: mean(|e| e.rmse),
            rmse_log: mean(|e| e.rmse_log),
            a1: mean(|e| e.a1),
            a2: mean(|e| e.a2),
            a3: mean(|e| e.a3),
        },
        count: per_image.len(),
    })
}

/// Reads a KITTI depth PNG: 16-bit grayscale, `depth = value / 256` m, 0 = no value.
pub fn read_depth_png(path: &Path) -> Result<DepthMap> {
    let img = image::open(path).map_err(|e| match e {
        image::ImageError::IoError(source) => MetricsError::io(path, source),
        other => MetricsError::Image {
            path: path.to_path_buf(),
            reason: format!("cannot decode: {other}"),
        },
    })?;
    let image::DynamicImage::ImageLuma16(buf) = img else {
        return Err(MetricsError::Image {
            path: path.to_path_buf(),
            reason: format!(
                "not a 16-bit grayscale KITTI depth PNG (found {:?})",
                img.color()
            ),
        });
    };
    let (w, h) = (buf.width() as usize, buf.height() as usize);
    let data = buf
        .into_raw()
        .into_iter()
        .map(|v| (f64::from(v) / KITTI_DEPTH_PNG_SCALE) as f32)
        .collect();
    DepthMap::new(w, h, data)
}

/// Encodes a depth map as a KITTI depth PNG (`round(depth * 256)`, 0 for depth <= 0 or non-finite values).
/// Depths above `65535 / 256` m (about 256 m) are an error.
pub fn encode_depth_png(depth: &DepthMap, name: &Path) -> Result<Vec<u8>> {
    let max = f64::from(u16::MAX) / KITTI_DEPTH_PNG_SCALE;
    let mut raw = Vec::with_capacity(depth.data.len());
    for (i, &d) in depth.data.iter().enumerate() {
        let d = f64::from(d);
        if d.is_finite() && d > 0.0 {
            if d > max {
                return Err(MetricsError::Image {
                    path: name.to_path_buf(),
                    reason: format!(
                        "depth {d} m at pixel ({}, {}) exceeds the PNG range {max} m",
                        i % depth.width,
                        i / depth.width
                    ),
                });
            }
            raw.push(((d * KITTI_DEPTH_PNG_SCALE).round() as u16).max(1));
        } else {
            raw.push(0);
        }
    }
    let invalid = || MetricsError::InvalidArgument {
        name: "depth",
        reason: "image dimensions do not fit a PNG".to_string(),
    };
    let w = u32::try_from(depth.width).map_err(|_| invalid())?;
    let h = u32::try_from(depth.height).map_err(|_| invalid())?;
    let buf: ImageBuffer<Luma<u16>, Vec<u16>> =
        ImageBuffer::from_raw(w, h, raw).ok_or_else(invalid)?;
    let mut bytes = std::io::Cursor::new(Vec::new());
    buf.write_to(&mut bytes, image::ImageFormat::Png)
        .map_err(|e| MetricsError::Image {
            path: name.to_path_buf(),
            reason: format!("cannot encode: {e}"),
        })?;
    Ok(bytes.into_inner())
}

/// Writes a KITTI depth PNG atomically (see [`encode_depth_png`]).
pub fn write_depth_png(path: &Path, depth: &DepthMap) -> Result<()> {
    write_atomic(path, &encode_depth_png(depth, path)?)
}

/// Evaluates every `gt_dir/*.png` against `pred_dir/<same name>` (KITTI depth PNGs) and averages.
pub fn evaluate_depth_dirs(
    gt_dir: &Path,
    pred_dir: &Path,
    config: &DepthEvalConfig,
) -> Result<DepthSummary> {
    let gts = list_files(gt_dir, "png")?;
    if !pred_dir.is_dir() {
        return Err(MetricsError::io(
            pred_dir,
            std::io::Error::new(std::io::ErrorKind::NotFound, "not a directory"),
        ));
    }
    // Each image in parallel; the results keep the sorted order of `gts`, so the error reported is
    // that of the first bad file by name, whatever thread finished first.
    let per_image: Vec<Result<DepthErrors>> = gts
        .par_iter()
        .map(|gt_path| {
            let pred_path: PathBuf = pred_dir.join(gt_path.file_name().unwrap_or_default());
            if !pred_path.is_file() {
                return Err(MetricsError::MissingCounterpart {
                    file: gt_path.clone(),
                    expected: pred_path,
                });
            }
            let gt = read_depth_png(gt_path)?;
            let pred = read_depth_png(&pred_path)?;
            if gt.width != pred.width || gt.height != pred.height {
                return Err(MetricsError::SizeMismatch {
                    pred: pred_path,
                    pred_width: pred.width,
                    pred_height: pred.height,
                    gt: gt_path.clone(),
                    gt_width: gt.width,
                    gt_height: gt.height,
                });
            }
            depth_errors(&gt, &pred, config, gt_path)
        })
        .collect();
    let per_image = per_image.into_iter().collect::<Result<Vec<_>>>()?;
    mean_depth_errors(&per_image)
}
