//! SfMLearner's pose snippets: ground-truth generation (any length) and the snippet ATE.
//!
//! Ground truth, exactly as SfMLearner's `kitti_eval/generate_pose_snippets.py` (the only way to reproduce
//! its published files to print precision):
//! 1. each KITTI pose `P = [R | t]` (camera-to-world) becomes world-to-camera `W = [inv(R) | -inv(R) t]`
//!    with a true matrix inverse (KITTI rotations are not exactly orthonormal);
//! 2. `inv(R)` goes through z-y-x Euler angles ([`mat_to_euler_zyx`]) and back ([`euler_zyx_to_mat`],
//!    `M = Rx Ry Rz`), giving the homogeneous `W_k`;
//! 3. for a snippet of frames `f..f+L-1`, pose `k` is `W_f inv(W_k)` (4x4 true inverse);
//! 4. its quaternion is taken from the Euler angles of its rotation ([`euler_zyx_to_quaternion`]);
//! 5. each line is printed `%f %f %f %f %f %f %f %f` = `time tx ty tz qx qy qz qw`, the file named
//!    `%06d.txt` after the snippet's first frame.
//!
//! For odd `L` this is SfMLearner's snippet around target `f + (L-1)/2`; even `L` is allowed too
//! (frames `f..f+L-1`). A sequence of `N` frames gives `N - L + 1` snippets.
//!
//! ATE, SfMLearner's `compute_ate`: frames matched by timestamp (closest first, `|dt| < 0.01` s), the
//! prediction shifted so the first matched positions coincide, one scale `s = sum(g . p) / sum(|p|^2)`, then
//! `ATE = sqrt(sum |s p_i - g_i|^2) / n` (not an RMSE: the root of the sum divided by `n`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Matrix4, Quaternion, Vector3};
use rayon::prelude::*;
use serde::Serialize;

use crate::align::least_squares_scale;
use crate::fsutil::write_atomic;
use crate::poses::{Trajectory, TumPose, read_tum};
use crate::{MetricsError, Result};

/// Maximum timestamp difference for two snippet lines to match (s), as SfMLearner's `associate`.
pub const SNIPPET_MATCH_MAX_DT_S: f64 = 0.01;
/// Snippet length of the published ATE tables (frames).
pub const DEFAULT_SNIPPET_LENGTH: usize = 5;
/// `cos(y)` below which [`mat_to_euler_zyx`] treats the pose as gimbal-locked (`4 * f64::EPSILON`).
pub const EULER_CY_THRESHOLD: f64 = 4.0 * f64::EPSILON;

/// Euler angles (rad) of the z-y-x convention used by SfMLearner: the matrix is `M = Rx(x) Ry(y) Rz(z)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerZyx {
    /// Rotation about z (rad), applied first.
    pub z: f64,
    /// Rotation about y (rad).
    pub y: f64,
    /// Rotation about x (rad), applied last.
    pub x: f64,
}

/// Euler angles of `M = Rx Ry Rz` (nibabel's `mat2euler`, as vendored by SfMLearner):
/// `cy = sqrt(m33^2 + m23^2)`; if `cy > 4 eps`: `z = atan2(-m12, m11)`, `y = atan2(m13, cy)`,
/// `x = atan2(-m23, m33)`; else `z = atan2(m21, m22)`, `y = atan2(m13, cy)`, `x = 0`.
pub fn mat_to_euler_zyx(m: &Matrix3<f64>) -> EulerZyx {
    let cy = (m[(2, 2)] * m[(2, 2)] + m[(1, 2)] * m[(1, 2)]).sqrt();
    if cy > EULER_CY_THRESHOLD {
        EulerZyx {
            z: (-m[(0, 1)]).atan2(m[(0, 0)]),
            y: m[(0, 2)].atan2(cy),
            x: (-m[(1, 2)]).atan2(m[(2, 2)]),
        }
    } else {
        EulerZyx {
            z: m[(1, 0)].atan2(m[(1, 1)]),
            y: m[(0, 2)].atan2(cy),
            x: 0.0,
        }
    }
}

/// `M = Rx(x) Ry(y) Rz(z)`; a factor whose angle is exactly 0 is skipped, as in SfMLearner's `euler2mat`.
pub fn euler_zyx_to_mat(e: &EulerZyx) -> Matrix3<f64> {
    let mut factors: Vec<Matrix3<f64>> = Vec::with_capacity(3);
    // Built in the order z, y, x and multiplied in reverse: Rx * Ry * Rz.
    if e.z != 0.0 {
        let (s, c) = e.z.sin_cos();
        factors.push(Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0));
    }
    if e.y != 0.0 {
        let (s, c) = e.y.sin_cos();
        factors.push(Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c));
    }
    if e.x != 0.0 {
        let (s, c) = e.x.sin_cos();
        factors.push(Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c));
    }
    let mut it = factors.into_iter().rev();
    match it.next() {
        None => Matrix3::identity(),
        Some(first) => it.fold(first, |acc, m| acc * m),
    }
}

/// Quaternion of the z-y-x Euler angles (SfMLearner's `euler2quat`), with half angles `c* = cos(*/2)`,
/// `s* = sin(*/2)`: `w = cx cy cz - sx sy sz`, `x = cx sy sz + cy cz sx`, `y = cx cz sy - sx cy sz`,
/// `z = cx cy sz + sx cz sy`.
pub fn euler_zyx_to_quaternion(e: &EulerZyx) -> Quaternion<f64> {
    let (sz, cz) = (e.z / 2.0).sin_cos();
    let (sy, cy) = (e.y / 2.0).sin_cos();
    let (sx, cx) = (e.x / 2.0).sin_cos();
    Quaternion::new(
        cx * cy * cz - sx * sy * sz,
        cx * sy * sz + cy * cz * sx,
        cx * cz * sy - sx * cy * sz,
        cx * cy * sz + sx * cz * sy,
    )
}

/// One snippet: `length` consecutive frames, poses relative to its first frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Snippet {
    /// Index of the first frame (the file is named after it).
    pub first_frame: usize,
    /// The poses, in TUM form (time from `times.txt`).
    pub poses: Vec<TumPose>,
}

impl Snippet {
    /// File name SfMLearner gives this snippet: `%06d.txt` of the first frame.
    pub fn file_name(&self) -> String {
        snippet_file_name(self.first_frame)
    }

    /// The file's text, SfMLearner's `%f %f %f %f %f %f %f %f\n` per pose.
    pub fn to_text(&self) -> String {
        let mut s = String::with_capacity(self.poses.len() * 80);
        for p in &self.poses {
            let q = &p.rotation;
            let t = &p.translation;
            let _ = writeln!(
                s,
                "{:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6}",
                p.time, t.x, t.y, t.z, q.i, q.j, q.k, q.w
            );
        }
        s
    }
}

/// SfMLearner's snippet file name: the first frame as `%06d.txt`.
pub fn snippet_file_name(first_frame: usize) -> String {
    format!("{first_frame:06}.txt")
}

/// World-to-camera pose of one KITTI pose after SfMLearner's Euler round trip (steps 1-2 of the module doc).
fn world_to_camera(
    entry_pose: &Matrix4<f64>,
    traj: &Trajectory,
    line: usize,
) -> Result<Matrix4<f64>> {
    let r = entry_pose.fixed_view::<3, 3>(0, 0).into_owned();
    let t = Vector3::new(entry_pose[(0, 3)], entry_pose[(1, 3)], entry_pose[(2, 3)]);
    let r_inv = r.try_inverse().ok_or_else(|| MetricsError::SingularPose {
        path: traj.source.clone(),
        line,
    })?;
    let tran = -(r_inv * t);
    let rot = euler_zyx_to_mat(&mat_to_euler_zyx(&r_inv));
    let mut w = Matrix4::identity();
    w.fixed_view_mut::<3, 3>(0, 0).copy_from(&rot);
    w.fixed_view_mut::<3, 1>(0, 3).copy_from(&tran);
    Ok(w)
}

/// Generates every ground-truth snippet of `length` frames from full KITTI poses and their timestamps
/// (see the module documentation). `poses` must be consecutive frames `0..N` and `times` hold `N` values.
pub fn sfmlearner_gt_snippets(
    poses: &Trajectory,
    times: &[f64],
    times_source: &Path,
    length: usize,
) -> Result<Vec<Snippet>> {
    if length < 2 {
        return Err(MetricsError::InvalidArgument {
            name: "length",
            reason: format!("a snippet needs at least 2 frames, got {length}"),
        });
    }
    if poses.len() != times.len() {
        return Err(MetricsError::LengthMismatch {
            what: "poses and times".to_string(),
            left: poses.source.clone(),
            left_len: poses.len(),
            right: times_source.to_path_buf(),
            right_len: times.len(),
        });
    }
    for (i, e) in poses.entries.iter().enumerate() {
        if e.frame != i {
            return Err(MetricsError::FrameIndex {
                path: poses.source.clone(),
                line: e.line,
                reason: format!(
                    "poses must be frames 0..N in order; found frame {} at position {i}",
                    e.frame
                ),
            });
        }
    }
    if poses.len() < length {
        return Err(MetricsError::InvalidArgument {
            name: "length",
            reason: format!(
                "{} has {} poses, fewer than the snippet length {length}",
                poses.source.display(),
                poses.len()
            ),
        });
    }
    let w2c: Vec<Matrix4<f64>> = poses
        .entries
        .iter()
        .map(|e| world_to_camera(&e.pose, poses, e.line))
        .collect::<Result<_>>()?;
    let w2c_inv: Vec<Matrix4<f64>> = w2c
        .iter()
        .zip(&poses.entries)
        .map(|(w, e)| {
            w.try_inverse().ok_or_else(|| MetricsError::SingularPose {
                path: poses.source.clone(),
                line: e.line,
            })
        })
        .collect::<Result<_>>()?;
    let count = poses.len() - length + 1;
    Ok((0..count)
        .map(|first| {
            let first_pose = &w2c[first];
            let snippet_poses = (first..first + length)
                .map(|k| {
                    let rel = first_pose * w2c_inv[k];
                    let rot = rel.fixed_view::<3, 3>(0, 0).into_owned();
                    TumPose {
                        time: times[k],
                        translation: Vector3::new(rel[(0, 3)], rel[(1, 3)], rel[(2, 3)]),
                        rotation: euler_zyx_to_quaternion(&mat_to_euler_zyx(&rot)),
                        line: k - first + 1,
                    }
                })
                .collect();
            Snippet {
                first_frame: first,
                poses: snippet_poses,
            }
        })
        .collect())
}

/// Writes snippets into `dir` (created if missing), each file atomically; returns how many were written.
pub fn write_snippets(dir: &Path, snippets: &[Snippet]) -> Result<usize> {
    std::fs::create_dir_all(dir).map_err(|e| MetricsError::io(dir, e))?;
    snippets
        .par_iter()
        .try_for_each(|s| write_atomic(&dir.join(s.file_name()), s.to_text().as_bytes()))?;
    Ok(snippets.len())
}

/// SfMLearner's timestamp association: every pair with `|a - b| < max_dt`, taken greedily from the smallest
/// difference, each timestamp used once; returns index pairs `(i_a, i_b)` sorted by `a`.
pub fn associate(a: &[f64], b: &[f64], max_dt: f64) -> Vec<(usize, usize)> {
    let mut candidates: Vec<(f64, usize, usize)> = Vec::new();
    for (i, &ta) in a.iter().enumerate() {
        for (j, &tb) in b.iter().enumerate() {
            let d = (ta - tb).abs();
            if d < max_dt {
                candidates.push((d, i, j));
            }
        }
    }
    candidates.sort_by(|x, y| {
        x.0.total_cmp(&y.0)
            .then(a[x.1].total_cmp(&a[y.1]))
            .then(b[x.2].total_cmp(&b[y.2]))
    });
    let (mut used_a, mut used_b) = (vec![false; a.len()], vec![false; b.len()]);
    let mut matches = Vec::new();
    for (_, i, j) in candidates {
        if !used_a[i] && !used_b[j] {
            used_a[i] = true;
            used_b[j] = true;
            matches.push((i, j));
        }
    }
    matches.sort_by(|x, y| a[x.0].total_cmp(&a[y.0]));
    matches
}

/// Snippet ATE of SfMLearner (see the module documentation), on the positions of frames matched by time.
/// `pred_source` names the prediction in errors.
pub fn snippet_ate(gt: &[TumPose], pred: &[TumPose], pred_source: &Path) -> Result<f64> {
    let ta: Vec<f64> = gt.iter().map(|p| p.time).collect();
    let tb: Vec<f64> = pred.iter().map(|p| p.time).collect();
    let matches = associate(&ta, &tb, SNIPPET_MATCH_MAX_DT_S);
    if matches.len() < 2 {
        return Err(MetricsError::Degenerate {
            source_name: pred_source.to_path_buf(),
            reason: format!(
                "only {} frame(s) match the ground truth by timestamp (|dt| < {SNIPPET_MATCH_MAX_DT_S} s); need 2",
                matches.len()
            ),
        });
    }
    let g: Vec<Vector3<f64>> = matches.iter().map(|&(i, _)| gt[i].translation).collect();
    let offset = g[0] - pred[matches[0].1].translation;
    let p: Vec<Vector3<f64>> = matches
        .iter()
        .map(|&(_, j)| pred[j].translation + offset)
        .collect();
    let scale = least_squares_scale(&p, &g).map_err(|_| MetricsError::Degenerate {
        source_name: pred_source.to_path_buf(),
        reason: "all aligned predicted positions are zero: the scale is undefined".to_string(),
    })?;
    let sum_sq: f64 = p
        .iter()
        .zip(&g)
        .map(|(p, g)| (p * scale - g).norm_squared())
        .sum();
    Ok(sum_sq.sqrt() / matches.len() as f64)
}

/// Mean, (population) standard deviation and count of snippet ATEs (the JSON keys of `eval-snippets`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SnippetAteSummary {
    /// Mean ATE (m).
    pub mean: f64,
    /// Standard deviation `sqrt(mean((ate - mean)^2))` (m), as `numpy.std`.
    pub std: f64,
    /// Number of snippets.
    pub count: usize,
}

/// Mean and population standard deviation of `values`; errors on an empty slice.
pub fn summarize_ate(values: &[f64]) -> Result<SnippetAteSummary> {
    if values.is_empty() {
        return Err(MetricsError::InvalidArgument {
            name: "values",
            reason: "no snippet ATE to summarise".to_string(),
        });
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    Ok(SnippetAteSummary {
        mean,
        std: var.sqrt(),
        count: values.len(),
    })
}

/// Sorted `*.ext` files of a directory; hidden names (`.NAME...`, the temporaries of a killed
/// writer) are skipped.
pub(crate) fn list_files(dir: &Path, ext: &str) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| MetricsError::io(dir, e))?;
    let mut files = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|e| MetricsError::io(dir, e))?;
        let path = entry.path();
        let hidden = entry.file_name().to_string_lossy().starts_with('.');
        if !hidden && path.is_file() && path.extension().is_some_and(|e| e == ext) {
            files.push(path);
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(MetricsError::EmptyDir {
            dir: dir.to_path_buf(),
            extension: ext.to_string(),
        });
    }
    Ok(files)
}

/// How much of the ground truth an `eval-snippets` run covered.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SnippetCoverage {
    /// Ground-truth snippet files in the ground-truth directory.
    pub gt_snippets: usize,
    /// Of those, how many have a prediction (the number averaged).
    pub predicted: usize,
    /// Predictions that match fewer frames (by time) than their ground-truth snippet has:
    /// `(file name, matched frames, ground-truth frames)`.
    pub short: Vec<(String, usize, usize)>,
}

impl SnippetCoverage {
    /// Whether every ground-truth snippet was predicted with all its frames.
    pub fn is_complete(&self) -> bool {
        self.predicted == self.gt_snippets && self.short.is_empty()
    }

    /// The counts in words, e.g. `2 of 5 ground-truth snippets predicted; 1 short: 000003.txt (3 of 5 frames)`.
    pub fn describe(&self) -> String {
        let mut s = format!(
            "{} of {} ground-truth snippets predicted",
            self.predicted, self.gt_snippets
        );
        if !self.short.is_empty() {
            let list: Vec<String> = self
                .short
                .iter()
                .take(5)
                .map(|(n, m, g)| format!("{n} ({m} of {g} frames)"))
                .collect();
            let more = if self.short.len() > 5 { ", ..." } else { "" };
            s.push_str(&format!(
                "; {} short: {}{more}",
                self.short.len(),
                list.join(", ")
            ));
        }
        s
    }
}

/// Evaluates every predicted snippet `pred_dir/*.txt` against `gt_dir/<same name>` and summarises the ATEs.
///
/// Unlike SfMLearner's `eval_pose.py`, which skips them silently, a prediction without a ground-truth file or
/// with fewer than two time-matched frames is an error naming the file, and an ATE of exactly 0 is counted.
pub fn evaluate_snippet_dirs(gt_dir: &Path, pred_dir: &Path) -> Result<SnippetAteSummary> {
    evaluate_snippet_dirs_with_coverage(gt_dir, pred_dir).map(|(s, _)| s)
}

/// [`evaluate_snippet_dirs`], and how much of the ground truth it covered ([`SnippetCoverage`]): the
/// ground-truth snippets without a prediction and the predictions shorter than their ground truth.
pub fn evaluate_snippet_dirs_with_coverage(
    gt_dir: &Path,
    pred_dir: &Path,
) -> Result<(SnippetAteSummary, SnippetCoverage)> {
    let preds = list_files(pred_dir, "txt")?;
    if !gt_dir.is_dir() {
        return Err(MetricsError::io(
            gt_dir,
            std::io::Error::new(std::io::ErrorKind::NotFound, "not a directory"),
        ));
    }
    let ates = preds
        .par_iter()
        .map(|pred_path| {
            let name = pred_path.file_name().unwrap_or_default();
            let gt_path = gt_dir.join(name);
            if !gt_path.is_file() {
                return Err(MetricsError::MissingCounterpart {
                    file: pred_path.clone(),
                    expected: gt_path,
                });
            }
            let gt = read_tum(&gt_path)?;
            let pred = read_tum(pred_path)?;
            let ta: Vec<f64> = gt.iter().map(|p| p.time).collect();
            let tb: Vec<f64> = pred.iter().map(|p| p.time).collect();
            let matched = associate(&ta, &tb, SNIPPET_MATCH_MAX_DT_S).len();
            let short = (matched < gt.len())
                .then(|| (name.to_string_lossy().into_owned(), matched, gt.len()));
            Ok((snippet_ate(&gt, &pred, pred_path)?, short))
        })
        .collect::<Result<Vec<(f64, Option<(String, usize, usize)>)>>>()?;
    let gt_snippets = list_files(gt_dir, "txt").map_or(0, |v| v.len());
    let coverage = SnippetCoverage {
        gt_snippets,
        predicted: ates.len(),
        short: ates.iter().filter_map(|(_, s)| s.clone()).collect(),
    };
    let values: Vec<f64> = ates.iter().map(|(a, _)| *a).collect();
    Ok((summarize_ate(&values)?, coverage))
}
