//! Full-trajectory odometry metrics with the definitions of kitti-odom-eval
//! (Huangying-Zhan/kitti-odom-eval, `kitti_odometry.py`), which extends the official KITTI devkit.
//!
//! The steps, exactly as kitti-odom-eval runs them:
//! 1. Both trajectories are re-based on the first predicted frame `f0` (lowest index):
//!    `P_i <- inv(P_f0) P_i` and `G_i <- inv(G_f0) G_i` for every *predicted* frame `i` (ground-truth frames
//!    without a prediction keep their original pose; this matters only for the distance table below).
//! 2. Alignment ([`Alignment`]) on the positions of the predicted frames:
//!    `scale`: `t_i <- s t_i`, `s = sum(t . g) / sum(|t|^2)`;
//!    `scale_7dof`: the Umeyama Sim(3) scale only; `7dof`: `P_i <- [R t] diag(s,s,s,1) P_i` (Sim(3));
//!    `6dof`: the same with `s = 1` (SE(3)); `none`: nothing.
//! 3. KITTI t_err / r_err: `d_k` = cumulative ground-truth path length over all ground-truth frames; for every
//!    first frame `f = 0, 10, 20, ...` and length `L` in 100, 200, ..., 800 m, the last frame `l` is the first
//!    with `d_l > d_f + L`; segments whose `f` or `l` has no prediction are skipped. With
//!    `E = inv(inv(P_f) P_l) inv(G_f) G_l`: `t_err = |trans(E)| / L`, `r_err = acos(clamp((tr(R_E) - 1)/2)) / L`;
//!    both are averaged over all segments and reported as % and deg/100 m.
//! 4. ATE: `sqrt(mean_i |trans(G_i) - trans(P_i)|^2)` over the predicted frames (m).
//! 5. RPE: for each predicted frame `i` with a prediction for `i + 1` (kitti-odom-eval takes every predicted
//!    frame but the last in file order and fails on a gap; for a sorted gap-free file both are the same):
//!    `E = inv(inv(G_i) G_{i+1}) inv(P_i) P_{i+1}`; RPE (m) = mean `|trans(E)|`, RPE (deg) = mean rotation
//!    angle of `E`.

use nalgebra::{Matrix4, Vector3};
use serde::{Deserialize, Serialize};

use crate::align::{Sim3, least_squares_scale, umeyama};
use crate::poses::Trajectory;
use crate::{MetricsError, Result};

/// Segment lengths of the KITTI odometry benchmark (m).
pub const SEGMENT_LENGTHS_M: [f64; 8] = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0];
/// Step between the first frames of evaluated segments (frames).
pub const SEGMENT_STEP_FRAMES: usize = 10;
/// Frame period assumed by KITTI for the segment speed (s; 10 Hz).
pub const KITTI_FRAME_PERIOD_S: f64 = 0.1;

/// How the prediction is aligned to the ground truth before evaluation (kitti-odom-eval's `--align`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Alignment {
    /// No alignment beyond re-basing on the first predicted frame.
    #[cfg_attr(feature = "cli", value(name = "none"))]
    None,
    /// One least-squares scale on the positions.
    #[cfg_attr(feature = "cli", value(name = "scale"))]
    Scale,
    /// The scale of the Umeyama Sim(3) fit, without its rotation and translation.
    #[cfg_attr(feature = "cli", value(name = "scale_7dof"))]
    Scale7Dof,
    /// The full Umeyama Sim(3) fit (rotation, translation, scale).
    #[cfg_attr(feature = "cli", value(name = "7dof"))]
    SevenDof,
    /// The Umeyama SE(3) fit (rotation, translation).
    #[cfg_attr(feature = "cli", value(name = "6dof"))]
    SixDof,
}

impl Alignment {
    /// The name used on the command line and by kitti-odom-eval.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Scale => "scale",
            Self::Scale7Dof => "scale_7dof",
            Self::SevenDof => "7dof",
            Self::SixDof => "6dof",
        }
    }
}

impl std::fmt::Display for Alignment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The five summary numbers of kitti-odom-eval (the JSON keys of `eval-traj`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryMetrics {
    /// Mean translational error over all segments (%); `None` when the sequence has no 100 m segment.
    pub t_err_pct: Option<f64>,
    /// Mean rotational error over all segments (deg / 100 m); `None` when there is no segment.
    pub r_err_deg_per_100m: Option<f64>,
    /// Absolute trajectory error, RMSE of the aligned positions (m).
    pub ate_m: f64,
    /// Mean frame-to-frame relative translation error (m).
    pub rpe_m: f64,
    /// Mean frame-to-frame relative rotation error (deg).
    pub rpe_deg: f64,
}

/// The error of one KITTI segment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SegmentError {
    /// First frame of the segment.
    pub first_frame: usize,
    /// Last frame of the segment.
    pub last_frame: usize,
    /// Nominal segment length (m).
    pub length_m: f64,
    /// Rotation error per metre (rad / m).
    pub r_err_rad_per_m: f64,
    /// Translation error per metre (m / m).
    pub t_err_per_m: f64,
    /// Speed `L / (0.1 s * frames)` (m/s; 10 Hz assumed, as KITTI).
    pub speed_mps: f64,
}

/// Everything [`evaluate_trajectory`] computes.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryEvaluation {
    /// The summary numbers.
    pub metrics: TrajectoryMetrics,
    /// Every evaluated segment.
    pub segments: Vec<SegmentError>,
    /// The alignment applied to the re-based prediction (identity for `none`; for `scale` and
    /// `scale_7dof` only the scale is applied).
    pub alignment: Sim3,
    /// Number of predicted frames.
    pub frames: usize,
    /// Number of frame pairs that entered the RPE.
    pub rpe_pairs: usize,
}

fn translation(m: &Matrix4<f64>) -> Vector3<f64> {
    Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)])
}

/// Rotation angle of the rotation part of `e`: `acos(clamp((tr - 1) / 2, -1, 1))` (rad).
pub fn rotation_error(e: &Matrix4<f64>) -> f64 {
    let d = 0.5 * (e[(0, 0)] + e[(1, 1)] + e[(2, 2)] - 1.0);
    d.clamp(-1.0, 1.0).acos()
}

/// Length of the translation part of `e` (m).
pub fn translation_error(e: &Matrix4<f64>) -> f64 {
    translation(e).norm()
}

fn invert(m: &Matrix4<f64>, traj: &Trajectory, line: usize) -> Result<Matrix4<f64>> {
    m.try_inverse().ok_or_else(|| MetricsError::SingularPose {
        path: traj.source.clone(),
        line,
    })
}

/// Cumulative path length over `poses` in order: `d_0 = 0`, `d_k = d_{k-1} + |t_k - t_{k-1}|` (m).
pub fn trajectory_distances(poses: &[Matrix4<f64>]) -> Vec<f64> {
    let mut dist = Vec::with_capacity(poses.len());
    let mut acc = 0.0;
    for (k, p) in poses.iter().enumerate() {
        if k > 0 {
            acc += (translation(&poses[k - 1]) - translation(p)).norm();
        }
        dist.push(acc);
    }
    dist
}

/// Evaluates a predicted trajectory against the ground truth with kitti-odom-eval's definitions
/// (see the module documentation for every step).
///
/// `gt` must list frames `0..N` in order (a plain KITTI pose file); `pred` may hold any subset of them, in
/// any order, with or without frame indices (without, its lines are frames `0, 1, ...`).
pub fn evaluate_trajectory(
    gt: &Trajectory,
    pred: &Trajectory,
    alignment: Alignment,
) -> Result<TrajectoryEvaluation> {
    for (i, e) in gt.entries.iter().enumerate() {
        if e.frame != i {
            return Err(MetricsError::FrameIndex {
                path: gt.source.clone(),
                line: e.line,
                reason: format!(
                    "ground truth must list frames 0..N in order; found frame {} at position {i}",
                    e.frame
                ),
            });
        }
    }
    if pred.is_empty() {
        return Err(MetricsError::Empty {
            path: pred.source.clone(),
        });
    }
    let n_gt = gt.len();
    // Predicted pose per ground-truth frame.
    let mut pred_at: Vec<Option<Matrix4<f64>>> = vec![None; n_gt];
    for e in &pred.entries {
        if e.frame >= n_gt {
            return Err(MetricsError::FrameNotInGroundTruth {
                pred: pred.source.clone(),
                line: e.line,
                frame: e.frame,
                gt: gt.source.clone(),
                gt_len: n_gt,
            });
        }
    }
    // 1. Re-base on the first predicted frame.
    let first = pred
        .entries
        .iter()
        .min_by_key(|e| e.frame)
        .ok_or_else(|| MetricsError::Empty {
            path: pred.source.clone(),
        })?;
    let pred0_inv = invert(&first.pose, pred, first.line)?;
    let gt0_inv = invert(
        &gt.entries[first.frame].pose,
        gt,
        gt.entries[first.frame].line,
    )?;
    let mut gt_work: Vec<Matrix4<f64>> = gt.poses();
    for e in &pred.entries {
        pred_at[e.frame] = Some(pred0_inv * e.pose);
        gt_work[e.frame] = gt0_inv * gt.entries[e.frame].pose;
    }
    // 2. Alignment on the positions of the predicted frames (file order).
    let xyz_pred: Vec<Vector3<f64>> = pred
        .entries
        .iter()
        .filter_map(|e| pred_at[e.frame].as_ref().map(translation))
        .collect();
    let xyz_gt: Vec<Vector3<f64>> = pred
        .entries
        .iter()
        .map(|e| translation(&gt_work[e.frame]))
        .collect();
    let degenerate = |e: MetricsError| MetricsError::Degenerate {
        source_name: pred.source.clone(),
        reason: format!("alignment `{alignment}` failed: {e}"),
    };
    let (sim, apply_rigid) = match alignment {
        Alignment::None => (Sim3::identity(), false),
        Alignment::Scale => {
            let s = least_squares_scale(&xyz_pred, &xyz_gt).map_err(degenerate)?;
            (
                Sim3 {
                    scale: s,
                    ..Sim3::identity()
                },
                false,
            )
        }
        Alignment::Scale7Dof | Alignment::SevenDof | Alignment::SixDof => {
            let sim =
                umeyama(&xyz_pred, &xyz_gt, alignment != Alignment::SixDof).map_err(degenerate)?;
            (sim, alignment != Alignment::Scale7Dof)
        }
    };
    let mut align_rigid = Matrix4::identity();
    align_rigid
        .fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&sim.rotation);
    align_rigid
        .fixed_view_mut::<3, 1>(0, 3)
        .copy_from(&sim.translation);
    for p in pred_at.iter_mut().flatten() {
        for r in 0..3 {
            p[(r, 3)] *= sim.scale;
        }
        if apply_rigid {
            *p = align_rigid * *p;
        }
    }
    let reported_alignment = if apply_rigid {
        sim
    } else {
        Sim3 {
            scale: sim.scale,
            ..Sim3::identity()
        }
    };
    // Inverses used by both the segments and the RPE.
    let gt_inv: Vec<Option<Matrix4<f64>>> = gt_work.iter().map(|m| m.try_inverse()).collect();
    let pred_inv: Vec<Option<Matrix4<f64>>> = pred_at
        .iter()
        .map(|m| m.as_ref().and_then(|m| m.try_inverse()))
        .collect();
    let line_of = |frame: usize| {
        pred.entries
            .iter()
            .find(|e| e.frame == frame)
            .map_or(0, |e| e.line)
    };
    let get_gt_inv = |f: usize| -> Result<Matrix4<f64>> {
        gt_inv[f].ok_or_else(|| MetricsError::SingularPose {
            path: gt.source.clone(),
            line: gt.entries[f].line,
        })
    };
    let get_pred_inv = |f: usize| -> Result<Matrix4<f64>> {
        pred_inv[f].ok_or_else(|| MetricsError::SingularPose {
            path: pred.source.clone(),
            line: line_of(f),
        })
    };
    // 3. KITTI segments.
    let dist = trajectory_distances(&gt_work);
    let mut segments = Vec::new();
    for first_frame in (0..n_gt).step_by(SEGMENT_STEP_FRAMES) {
        for &len in &SEGMENT_LENGTHS_M {
            let target = dist[first_frame] + len;
            let offset = dist[first_frame..].partition_point(|&d| d <= target);
            let last_frame = first_frame + offset;
            if last_frame >= n_gt {
                continue;
            }
            let (Some(_), Some(pl)) = (pred_at[first_frame], pred_at[last_frame]) else {
                continue;
            };
            let delta_gt = get_gt_inv(first_frame)? * gt_work[last_frame];
            let delta_pred = get_pred_inv(first_frame)? * pl;
            let delta_pred_inv =
                delta_pred
                    .try_inverse()
                    .ok_or_else(|| MetricsError::SingularPose {
                        path: pred.source.clone(),
                        line: line_of(last_frame),
                    })?;
            let err = delta_pred_inv * delta_gt;
            let frames = (last_frame - first_frame) as f64 + 1.0;
            segments.push(SegmentError {
                first_frame,
                last_frame,
                length_m: len,
                r_err_rad_per_m: rotation_error(&err) / len,
                t_err_per_m: translation_error(&err) / len,
                speed_mps: len / (KITTI_FRAME_PERIOD_S * frames),
            });
        }
    }
    let (t_err_pct, r_err_deg_per_100m) = if segments.is_empty() {
        (None, None)
    } else {
        let n = segments.len() as f64;
        let t: f64 = segments.iter().map(|s| s.t_err_per_m).sum::<f64>() / n;
        let r: f64 = segments.iter().map(|s| s.r_err_rad_per_m).sum::<f64>() / n;
        (Some(t * 100.0), Some(r.to_degrees() * 100.0))
    };
    // 4. ATE over the predicted frames.
    let mut sq = 0.0;
    for e in &pred.entries {
        if let Some(p) = &pred_at[e.frame] {
            sq += (translation(&gt_work[e.frame]) - translation(p)).norm_squared();
        }
    }
    let ate_m = (sq / pred.len() as f64).sqrt();
    // 5. RPE over consecutive predicted frames, in frame order.
    let (mut rpe_t, mut rpe_r, mut pairs) = (0.0, 0.0, 0usize);
    for i in 0..n_gt.saturating_sub(1) {
        let (Some(_), Some(p2)) = (pred_at[i], pred_at[i + 1]) else {
            continue;
        };
        let gt_rel = get_gt_inv(i)? * gt_work[i + 1];
        let pred_rel = get_pred_inv(i)? * p2;
        let gt_rel_inv = gt_rel
            .try_inverse()
            .ok_or_else(|| MetricsError::SingularPose {
                path: gt.source.clone(),
                line: gt.entries[i + 1].line,
            })?;
        let err = gt_rel_inv * pred_rel;
        rpe_t += translation_error(&err);
        rpe_r += rotation_error(&err);
        pairs += 1;
    }
    if pairs == 0 {
        return Err(MetricsError::Degenerate {
            source_name: pred.source.clone(),
            reason: "no two consecutive predicted frames: the RPE is undefined".to_string(),
        });
    }
    Ok(TrajectoryEvaluation {
        metrics: TrajectoryMetrics {
            t_err_pct,
            r_err_deg_per_100m,
            ate_m,
            rpe_m: rpe_t / pairs as f64,
            rpe_deg: (rpe_r / pairs as f64).to_degrees(),
        },
        segments,
        alignment: reported_alignment,
        frames: pred.len(),
        rpe_pairs: pairs,
    })
}
