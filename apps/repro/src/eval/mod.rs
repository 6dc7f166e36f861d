//! `repro eval depth|pose` and `repro infer`: the forward half of a trained run (depth network and
//! pose network only; no backward half, no discriminator), predictions written to files and scored
//! with fogvo-metrics (the same code as `fogvo-eval eval-depth` / `eval-snippets` / `eval-traj`).
//! Also the two trivial baselines of the demo report: per-row-mean depth and constant-velocity pose.

pub mod eigen;
pub mod flip;
pub mod refine;
pub mod seq;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use nalgebra::{Matrix4, Quaternion, UnitQuaternion, Vector3};
use tch::{Device, Kind, Tensor};

use fogvo_metrics::depth::{
    Crop, DepthEvalConfig, DepthMap, depth_errors, mean_depth_errors, read_depth_png,
    write_depth_png,
};
use fogvo_metrics::odometry::{Alignment, evaluate_trajectory};
use fogvo_metrics::poses::{
    Trajectory, TumPose, read_kitti_poses, read_times, write_kitti_poses, write_tum,
};
use fogvo_metrics::snippets::{
    Snippet, sfmlearner_gt_snippets, snippet_ate, summarize_ate, write_snippets,
};
use fogvo_warp::{MAX_DEPTH, MIN_DEPTH, cpu as wcpu, disp_to_depth};

use crate::report::{AteScore, DepthScores};
use crate::train::checkpoint;
use crate::train::config::TrainConfig;
use crate::train::model::InferenceNets;
use crate::train::rundir::{RunDir, write_atomic};
use seq::{SequenceFiles, load_image, save_png};

/// Snippet length of the ATE protocol (SfMLearner: 5 frames).
pub const SNIPPET_LENGTH: usize = 5;
/// Windows per pose-net forward during evaluation.
const POSE_CHUNK: usize = 8;
/// Frames per depth-net forward during evaluation.
const DEPTH_CHUNK: usize = 8;

/// Which predictions are scored: the networks' own, or their average with the mirrored prediction
/// of the horizontally flipped frames ([`flip`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Averaging {
    /// The networks' own predictions.
    Plain,
    /// Test-time flip averaging.
    Flip,
}

/// A trained model's forward half.
pub struct Model {
    /// The run's config.
    pub cfg: TrainConfig,
    /// Depth + pose nets with the checkpoint loaded.
    pub nets: InferenceNets,
    /// Device.
    pub device: Device,
    /// Step of the loaded checkpoint.
    pub step: u64,
    /// Average every depth and pose with the mirrored prediction of the flipped frames ([`flip`]).
    pub flip_average: bool,
}

impl Model {
    /// `cfg`'s networks at their initialisation (step 0, no flip averaging).
    pub fn untrained(cfg: TrainConfig, device: Device) -> Result<Self> {
        let nets = InferenceNets::new(&cfg, device)?;
        Ok(Self {
            cfg,
            nets,
            device,
            step: 0,
            flip_average: false,
        })
    }

    /// Opens the latest checkpoint of `run`.
    pub fn open(run: &Path, device: Device) -> Result<Self> {
        let rd = RunDir::open(run)?;
        let cfg = TrainConfig::load(&rd.config())?;
        let (dir, state) = checkpoint::latest(&rd.checkpoints())?
            .with_context(|| format!("{} has no checkpoint yet", rd.checkpoints().display()))?;
        let mut model = Self::untrained(cfg, device)?;
        model.nets.load_checkpoint(&dir)?;
        model.step = state.step;
        Ok(model)
    }

    /// Training input size (height, width).
    pub fn size(&self) -> (usize, usize) {
        (self.cfg.data.height, self.cfg.data.width)
    }

    /// The averaging of [`Model::depth`] and [`Model::window_motions`] ([`Model::flip_average`]).
    pub fn averaging(&self) -> Averaging {
        if self.flip_average {
            Averaging::Flip
        } else {
            Averaging::Plain
        }
    }

    /// `f` of frames (N, 3, H, W), run without gradients on chunks of `DEPTH_CHUNK` frames on the
    /// model's device: each of the tensors `f` returns, concatenated over the chunks on the CPU.
    fn by_depth_chunks(
        &self,
        frames: &Tensor,
        f: impl Fn(&Tensor) -> Result<Vec<Tensor>>,
    ) -> Result<Vec<Tensor>> {
        tch::no_grad(|| {
            let mut out: Vec<Vec<Tensor>> = Vec::new();
            let n = frames.size()[0];
            let mut i = 0;
            while i < n {
                let len = (DEPTH_CHUNK as i64).min(n - i);
                let x = frames.narrow(0, i, len).to_device(self.device);
                for (k, t) in f(&x)?.into_iter().enumerate() {
                    if out.len() <= k {
                        out.push(Vec::new());
                    }
                    out[k].push(t.to_device(Device::Cpu));
                }
                i += len;
            }
            Ok(out.iter().map(|parts| Tensor::cat(parts, 0)).collect())
        })
    }

    /// Depth in metres (N, 1, H, W) of frames (N, 3, H, W) at the training size (with
    /// [`Model::flip_average`], of the mean disparity of the frames and the flipped frames).
    pub fn depth(&self, frames: &Tensor) -> Result<Tensor> {
        let mut d = self.depths(frames, &[self.averaging()])?;
        d.pop().context("no depth")
    }

    /// [`Model::depth`] under each of `modes`, in their order, from one pass of the depth network
    /// over the frames and, when a mode is [`Averaging::Flip`], one over the flipped frames.
    pub fn depths(&self, frames: &Tensor, modes: &[Averaging]) -> Result<Vec<Tensor>> {
        let flip = modes.contains(&Averaging::Flip);
        self.by_depth_chunks(frames, |x| {
            let disp = self.nets.depth.disparities(x)?.swap_remove(0);
            let averaged = if flip {
                let of_flipped = self.nets.depth.disparities(&x.flip([3]))?.swap_remove(0);
                Some(flip::average_flipped_disparity(&disp, &of_flipped)?)
            } else {
                None
            };
            modes
                .iter()
                .map(|m| {
                    let d = match m {
                        Averaging::Plain => &disp,
                        Averaging::Flip => averaged.as_ref().context("no flipped pass")?,
                    };
                    Ok(disp_to_depth(d, MIN_DEPTH, MAX_DEPTH)?)
                })
                .collect()
        })
    }

    /// The learned depth level `l` (N, 1) of frames (N, 3, H, W) (`None` unless `[recipe]
    /// depth_unit = "learned"`).
    pub fn depth_levels(&self, frames: &Tensor) -> Result<Option<Tensor>> {
        let Some(head) = &self.nets.level else {
            return Ok(None);
        };
        let mut levels = self.by_depth_chunks(frames, |x| {
            Ok(vec![head.forward(&self.nets.depth.deepest_features(x)?)])
        })?;
        Ok(levels.pop())
    }

    /// Relative motions `T_{i+1<-i}` (maps points of frame i to frame i+1) of windows of
    /// `length` frames starting at each of `starts`, from `frames` (N, 3, H, W).
    pub fn window_motions(
        &self,
        frames: &Tensor,
        starts: &[usize],
        length: usize,
    ) -> Result<Vec<Vec<Matrix4<f64>>>> {
        let mut m = self.window_motions_as(frames, starts, length, &[self.averaging()])?;
        m.pop().context("no motions")
    }

    /// [`Model::window_motions`] under each of `modes`, in their order, from one pass of the pose
    /// network over the windows and, when a mode is [`Averaging::Flip`], one over the flipped windows.
    pub fn window_motions_as(
        &self,
        frames: &Tensor,
        starts: &[usize],
        length: usize,
        modes: &[Averaging],
    ) -> Result<Vec<Vec<Vec<Matrix4<f64>>>>> {
        let flip = modes.contains(&Averaging::Flip);
        tch::no_grad(|| {
            let mut out = vec![Vec::with_capacity(starts.len()); modes.len()];
            for chunk in starts.chunks(POSE_CHUNK) {
                let snippets: Vec<Tensor> = chunk
                    .iter()
                    .map(|&s| frames.narrow(0, s as i64, length as i64))
                    .collect();
                let x = Tensor::stack(&snippets, 0).to_device(self.device);
                let pose_values = |x: &Tensor| -> Result<Vec<f64>> {
                    let poses = self
                        .nets
                        .poses(&self.cfg, x, None, false, false)?
                        .poses
                        .to_device(Device::Cpu)
                        .to_kind(Kind::Double);
                    Ok(Vec::<f64>::try_from(&poses.contiguous().view([-1]))?)
                };
                let plain = pose_values(&x)?;
                let averaged = if flip {
                    Some(flip::average_with_mirrored(
                        &plain,
                        &pose_values(&x.flip([4]))?,
                    )?)
                } else {
                    None
                };
                for (m, into) in modes.iter().zip(out.iter_mut()) {
                    let v = match m {
                        Averaging::Plain => &plain,
                        Averaging::Flip => averaged.as_ref().context("no flipped pass")?,
                    };
                    for w in 0..chunk.len() {
                        let ms = (0..length - 1)
                            .map(|p| {
                                let o = (w * (length - 1) + p) * 6;
                                wcpu::pose_vec_to_matrix(&std::array::from_fn(|k| v[o + k]))
                            })
                            .collect();
                        into.push(ms);
                    }
                }
            }
            Ok(out)
        })
    }
}

/// Camera-to-first-frame poses from relative motions `T_{i+1<-i}`: `P_0 = I`, `P_{i+1} = P_i T^-1`.
pub fn integrate(motions: &[Matrix4<f64>]) -> Vec<Matrix4<f64>> {
    let mut poses = vec![Matrix4::identity()];
    for m in motions {
        let last = *poses.last().unwrap_or(&Matrix4::identity());
        poses.push(last * wcpu::invert(m));
    }
    poses
}

/// The relative motion `T_{i+1<-i} = P_{i+1}^-1 P_i` of camera-to-world poses.
pub fn relative_motions(poses: &[Matrix4<f64>]) -> Vec<Matrix4<f64>> {
    poses
        .windows(2)
        .map(|w| wcpu::invert(&w[1]) * w[0])
        .collect()
}

/// TUM poses (quaternions) of 4x4 camera poses at `times`.
pub fn tum_of(poses: &[Matrix4<f64>], times: &[f64]) -> Vec<TumPose> {
    poses
        .iter()
        .zip(times)
        .enumerate()
        .map(|(i, (p, &t))| {
            let r = p.fixed_view::<3, 3>(0, 0).into_owned();
            let q = UnitQuaternion::from_matrix(&r);
            TumPose {
                time: t,
                translation: Vector3::new(p[(0, 3)], p[(1, 3)], p[(2, 3)]),
                rotation: Quaternion::new(q.w, q.i, q.j, q.k),
                line: i + 1,
            }
        })
        .collect()
}

/// Loads every frame of a sequence at the training size: (N, 3, H, W).
pub fn load_frames(
    seq: &SequenceFiles,
    height: usize,
    width: usize,
    every: usize,
) -> Result<(Vec<usize>, Tensor)> {
    let idx: Vec<usize> = (0..seq.images.len()).step_by(every.max(1)).collect();
    let frames: Vec<Tensor> = idx
        .iter()
        .map(|&i| load_image(&seq.images[i], height, width))
        .collect::<Result<_>>()?;
    Ok((idx, Tensor::stack(&frames, 0)))
}

fn resize_depth(depth: &Tensor, width: usize, height: usize) -> Result<DepthMap> {
    let d = depth.view([1, 1, depth.size()[1], depth.size()[2]]);
    let d = if d.size()[2] as usize != height || d.size()[3] as usize != width {
        d.upsample_bilinear2d([height as i64, width as i64], false, None, None)
    } else {
        d
    };
    let v: Vec<f32> = Vec::<f32>::try_from(&d.contiguous().view([-1]))?;
    Ok(DepthMap::new(width, height, v)?)
}

/// Options of depth evaluation.
#[derive(Debug, Clone)]
pub struct DepthEvalOptions {
    /// Data root (KITTI odometry layout with `depth/` folders).
    pub data: PathBuf,
    /// Sequences to evaluate.
    pub sequences: Vec<String>,
    /// Depth cap (m).
    pub cap: f64,
    /// Crop.
    pub crop: Crop,
    /// Use every n-th frame.
    pub every: usize,
}

fn depth_config(o: &DepthEvalOptions) -> DepthEvalConfig {
    DepthEvalConfig {
        cap_m: o.cap,
        crop: o.crop,
        median_scaling: true,
    }
}

/// Predicts depth for the test frames, writes `out/depth/XX/NNNNNN.png` (KITTI 16-bit) and returns
/// the seven metrics averaged over all evaluated images.
pub fn eval_depth(model: &Model, o: &DepthEvalOptions, out: &Path) -> Result<DepthScores> {
    let mut s = eval_depth_as(model, o, &[(out, model.averaging())])?;
    s.pop().context("no depth scores")
}

/// [`eval_depth`] under each `(out, averaging)` of `outs`, in their order: the frames are loaded and
/// the depth network run once for all of them ([`Model::depths`]).
pub fn eval_depth_as(
    model: &Model,
    o: &DepthEvalOptions,
    outs: &[(&Path, Averaging)],
) -> Result<Vec<DepthScores>> {
    let (h, w) = model.size();
    let cfg = depth_config(o);
    let modes: Vec<Averaging> = outs.iter().map(|(_, m)| *m).collect();
    let mut per_image: Vec<Vec<_>> = outs.iter().map(|_| Vec::new()).collect();
    for name in &o.sequences {
        let seq = SequenceFiles::open(&o.data, name, &model.cfg.data.camera)?;
        let gt_dir = seq.depth_dir.clone().with_context(|| {
            format!(
                "sequence {name} of {} has no depth/ folder of ground-truth depth PNGs",
                o.data.display()
            )
        })?;
        let (idx, frames) = load_frames(&seq, h, w, o.every)?;
        let depths = model.depths(&frames, &modes)?;
        let dirs: Vec<PathBuf> = outs
            .iter()
            .map(|(out, _)| out.join("depth").join(name))
            .collect();
        for dir in &dirs {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        for (j, &i) in idx.iter().enumerate() {
            let stem = seq.images[i].file_name().context("frame name")?.to_owned();
            let gt_path = gt_dir.join(&stem);
            let gt = read_depth_png(&gt_path)?;
            for ((depth, dir), scores) in depths.iter().zip(&dirs).zip(per_image.iter_mut()) {
                let pred = resize_depth(&depth.get(j as i64), gt.width(), gt.height())?;
                write_depth_png(&dir.join(&stem), &pred)?;
                scores.push(depth_errors(&gt, &pred, &cfg, &gt_path)?);
            }
        }
    }
    per_image
        .iter()
        .map(|p| Ok(mean_depth_errors(p)?))
        .collect()
}

/// The per-row-mean depth prior: for each image row, the mean ground-truth depth of that row (valid
/// pixels below `cap`) over every `stride`-th training frame. Returns `(width, height, rows)`.
pub fn row_mean_prior(
    data: &Path,
    train: &[String],
    camera: &str,
    cap: f64,
    stride: usize,
) -> Result<(usize, usize, Vec<f32>)> {
    let mut sums: Vec<f64> = Vec::new();
    let mut counts: Vec<f64> = Vec::new();
    let mut size = None;
    for name in train {
        let seq = SequenceFiles::open(data, name, camera)?;
        let Some(dir) = seq.depth_dir.clone() else {
            continue;
        };
        for img in seq.images.iter().step_by(stride.max(1)) {
            let gt = read_depth_png(&dir.join(img.file_name().context("frame name")?))?;
            if size.is_none() {
                size = Some((gt.width(), gt.height()));
                sums = vec![0.0; gt.height()];
                counts = vec![0.0; gt.height()];
            }
            if Some((gt.width(), gt.height())) != size {
                continue;
            }
            for v in 0..gt.height() {
                for u in 0..gt.width() {
                    let d = gt.data()[v * gt.width() + u] as f64;
                    if d > 1e-3 && d < cap {
                        sums[v] += d;
                        counts[v] += 1.0;
                    }
                }
            }
        }
    }
    let (gw, gh) = size.context("no training ground-truth depth to build the per-row mean from")?;
    let total: f64 = sums.iter().sum::<f64>() / counts.iter().sum::<f64>().max(1.0);
    let rows: Vec<f32> = sums
        .iter()
        .zip(&counts)
        .map(|(s, c)| {
            if *c > 0.0 {
                (s / c) as f32
            } else {
                total as f32
            }
        })
        .collect();
    Ok((gw, gh, rows))
}

/// The per-row-mean depth baseline: for each image row, the mean ground-truth depth of that row
/// over the training frames (every `every`-th), predicted for every test image; scored like a model.
pub fn eval_row_mean_depth(
    data: &Path,
    train: &[String],
    camera: &str,
    o: &DepthEvalOptions,
) -> Result<DepthScores> {
    let (gw, gh, rows) = row_mean_prior(data, train, camera, o.cap, o.every.max(1) * 2)?;
    let cfg = depth_config(o);
    let mut per_image = Vec::new();
    for name in &o.sequences {
        let seq = SequenceFiles::open(data, name, camera)?;
        let dir = seq
            .depth_dir
            .clone()
            .with_context(|| format!("sequence {name} has no depth/ folder"))?;
        for img in seq.images.iter().step_by(o.every.max(1)) {
            let gt_path = dir.join(img.file_name().context("frame name")?);
            let gt = read_depth_png(&gt_path)?;
            if (gt.width(), gt.height()) != (gw, gh) {
                bail!(
                    "{}: size differs from the training depth maps",
                    gt_path.display()
                );
            }
            let data: Vec<f32> = (0..gh)
                .flat_map(|v| std::iter::repeat_n(rows[v], gw))
                .collect();
            let pred = DepthMap::new(gw, gh, data)?;
            per_image.push(depth_errors(&gt, &pred, &cfg, &gt_path)?);
        }
    }
    Ok(mean_depth_errors(&per_image)?)
}

/// What pose evaluation produced for one sequence.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PoseResult {
    /// Snippet ATE (SfMLearner), 5-frame snippets.
    pub ate: AteScore,
    /// Full-trajectory metrics (7-DoF alignment) when the sequence has GT poses.
    pub trajectory: Option<fogvo_metrics::odometry::TrajectoryMetrics>,
    /// Predicted camera positions (first frame = origin), for plots.
    #[serde(skip)]
    pub positions: Vec<[f64; 3]>,
    /// Ground-truth positions relative to frame 0, for plots.
    #[serde(skip)]
    pub gt_positions: Vec<[f64; 3]>,
}

fn positions(poses: &[Matrix4<f64>]) -> Vec<[f64; 3]> {
    poses
        .iter()
        .map(|p| [p[(0, 3)], p[(1, 3)], p[(2, 3)]])
        .collect()
}

fn rebase(poses: &[Matrix4<f64>]) -> Vec<Matrix4<f64>> {
    let inv0 = poses
        .first()
        .map(wcpu::invert)
        .unwrap_or_else(Matrix4::identity);
    poses.iter().map(|p| inv0 * p).collect()
}

/// Scores predicted snippets (`first frame -> 5 relative poses`) and a full trajectory against a
/// sequence's ground truth, writing the SfMLearner snippet files, KITTI and TUM trajectories.
fn score_pose(
    seq: &SequenceFiles,
    pred_snippets: &[(usize, Vec<Matrix4<f64>>)],
    trajectory: &[Matrix4<f64>],
    out: &Path,
) -> Result<PoseResult> {
    let gt_path = seq
        .poses
        .clone()
        .with_context(|| format!("sequence {} has no ground-truth poses", seq.name))?;
    let times_path = seq
        .times
        .clone()
        .with_context(|| format!("sequence {} has no times.txt", seq.name))?;
    let gt = read_kitti_poses(&gt_path)?;
    let times = read_times(&times_path)?;
    let gt_snippets = sfmlearner_gt_snippets(&gt, &times, &times_path, SNIPPET_LENGTH)?;
    let dir = out.join(&seq.name);
    write_snippets(&dir.join("gt_snippets"), &gt_snippets)?;
    let pred: Vec<Snippet> = pred_snippets
        .iter()
        .map(|(first, poses)| Snippet {
            first_frame: *first,
            poses: tum_of(poses, &times[*first..*first + poses.len()]),
        })
        .collect();
    write_snippets(&dir.join("pred_snippets"), &pred)?;
    let mut ates = Vec::new();
    for p in &pred {
        let g = gt_snippets
            .iter()
            .find(|g| g.first_frame == p.first_frame)
            .context("snippet without ground truth")?;
        ates.push(snippet_ate(
            &g.poses,
            &p.poses,
            &dir.join("pred_snippets").join(p.file_name()),
        )?);
    }
    let summary = summarize_ate(&ates)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_kitti_poses(&out.join(format!("{}.txt", seq.name)), trajectory)?;
    write_tum(
        &out.join(format!("{}_tum.txt", seq.name)),
        &tum_of(trajectory, &times),
    )?;
    let pred_traj = Trajectory::from_poses(out.join(format!("{}.txt", seq.name)), trajectory);
    let traj_metrics = evaluate_trajectory(&gt, &pred_traj, Alignment::SevenDof)
        .ok()
        .map(|e| e.metrics);
    let gt_rel = rebase(&gt.poses());
    Ok(PoseResult {
        ate: AteScore {
            mean: summary.mean,
            std: summary.std,
            count: summary.count,
        },
        trajectory: traj_metrics,
        positions: positions(trajectory),
        gt_positions: positions(&gt_rel),
    })
}

/// The first frame of the `lw`-frame window whose motions give pair `j` (frame j -> j+1) of a chain
/// that starts at frame `s0`, in a sequence of `n >= lw` frames:
/// `min(s0 + floor((j - s0) / (lw - 1)) (lw - 1), n - lw)`; pair `j` is then the window's pair `j - start`.
pub fn window_start(s0: usize, j: usize, lw: usize, n: usize) -> usize {
    let step = lw - 1;
    (s0 + (j - s0) / step * step).min(n - lw)
}

/// Pose evaluation of a model on one sequence: 5-frame snippets at every start and a full trajectory.
///
/// The pose network sees windows of its training snippet length `L` (`data.snippet_length`, at most 5):
/// the motion of pair `j` (frame j -> j+1) inside a snippet starting at `s0` comes from the window that
/// starts at `min(s0 + floor((j - s0) / (L-1)) (L-1), n - L)`, so a snippet is chained from consecutive
/// `L`-frame windows (one window when `L = 5`). The full trajectory uses the same rule with `s0 = 0`.
///
/// With `refine.iterations > 0`, every window's motions are refined photometrically on the depth
/// network's depth before they are chained ([`refine`]).
pub fn eval_pose_sequence(
    model: &Model,
    data: &Path,
    name: &str,
    out: &Path,
    refine: &refine::RefineOptions,
) -> Result<PoseResult> {
    let variant = PoseVariant {
        out,
        refine,
        averaging: model.averaging(),
    };
    let mut scored = eval_pose_sequence_variants(model, data, name, &[variant])?;
    scored.remove(0)
}

/// One way of scoring a sequence's poses in [`eval_pose_sequence_variants`].
#[derive(Clone, Copy)]
pub struct PoseVariant<'a> {
    /// Output folder of the snippets and trajectories.
    pub out: &'a Path,
    /// Rotation refinement (0 iterations = the network's own motions).
    pub refine: &'a refine::RefineOptions,
    /// The network's own motions or their flip average (the refinement then runs on the depth of
    /// the same averaging).
    pub averaging: Averaging,
}

/// [`eval_pose_sequence`] for several variants of one sequence, in their order: the frames are loaded
/// and the pose network run once per direction for all of them ([`Model::window_motions_as`]). The
/// outer error is the loading or the network's; each variant's refinement or scoring can fail on its
/// own.
pub fn eval_pose_sequence_variants(
    model: &Model,
    data: &Path,
    name: &str,
    variants: &[PoseVariant],
) -> Result<Vec<Result<PoseResult>>> {
    let (h, w) = model.size();
    let seq = SequenceFiles::open(data, name, &model.cfg.data.camera)?;
    let (_, frames) = load_frames(&seq, h, w, 1)?;
    let n = frames.size()[0] as usize;
    if n < SNIPPET_LENGTH {
        bail!("sequence {name} has {n} frames, fewer than {SNIPPET_LENGTH}");
    }
    let lw = model.cfg.data.snippet_length.clamp(2, SNIPPET_LENGTH);
    let starts: Vec<usize> = (0..=n - lw).collect();
    let modes = [Averaging::Plain, Averaging::Flip];
    let used: Vec<Averaging> = modes
        .into_iter()
        .filter(|m| variants.iter().any(|v| v.averaging == *m))
        .collect();
    let network: Vec<(Averaging, Vec<Vec<Matrix4<f64>>>)> = used
        .iter()
        .copied()
        .zip(model.window_motions_as(&frames, &starts, lw, &used)?)
        .collect();
    let score = |windows: &[Vec<Matrix4<f64>>], out: &Path| -> Result<PoseResult> {
        let pair = |s0: usize, j: usize| -> Matrix4<f64> {
            let ws = window_start(s0, j, lw, n);
            windows[ws][j - ws]
        };
        let snippets: Vec<(usize, Vec<Matrix4<f64>>)> = (0..=n - SNIPPET_LENGTH)
            .map(|s0| {
                let m: Vec<Matrix4<f64>> =
                    (s0..s0 + SNIPPET_LENGTH - 1).map(|j| pair(s0, j)).collect();
                (s0, integrate(&m))
            })
            .collect();
        let pair_motion: Vec<Matrix4<f64>> = (0..n - 1).map(|j| pair(0, j)).collect();
        score_pose(&seq, &snippets, &integrate(&pair_motion), out)
    };
    Ok(variants
        .iter()
        .map(|v| {
            let own = network
                .iter()
                .find(|(m, _)| *m == v.averaging)
                .map(|(_, w)| w)
                .context("no motions of this averaging")?;
            if v.refine.iterations == 0 {
                return score(own, v.out);
            }
            let refined = refined_windows(model, &seq, data, &frames, own, lw, v)?;
            score(&refined, v.out)
        })
        .collect())
}

/// `windows` (motions of the `lw`-frame windows starting at 0, 1, ...) with refined rotations: each
/// pair `(j, j+1)` is refined once, from the first window that holds it, and its rotation replaces
/// the rotation of that pair in every window (each window keeps its own translation).
fn refined_windows(
    model: &Model,
    seq: &SequenceFiles,
    data: &Path,
    frames: &Tensor,
    windows: &[Vec<Matrix4<f64>>],
    lw: usize,
    v: &PoseVariant,
) -> Result<Vec<Vec<Matrix4<f64>>>> {
    let (h, w) = model.size();
    let k = sequence_k(
        data,
        &seq.name,
        &model.cfg.data.camera,
        &seq.images[0],
        h,
        w,
    )?;
    let mut depth = model.depths(frames, &[v.averaging])?;
    let depth = refine::unit_depths(
        &depth.pop().context("no depth")?,
        model.depth_levels(frames)?.as_ref(),
        &model.cfg.recipe,
        lw,
    )?;
    let n = frames.size()[0] as usize;
    let pairs: Vec<(usize, Matrix4<f64>)> = (0..n - 1)
        .map(|j| {
            let s = j.min(n - lw);
            (j, windows[s][j - s])
        })
        .collect();
    let refined = refine::refine_pairs(frames, &depth, &k, &pairs, v.refine, model.device)
        .with_context(|| format!("refining the poses of sequence {}", seq.name))?;
    Ok(windows
        .iter()
        .enumerate()
        .map(|(s, ms)| {
            ms.iter()
                .enumerate()
                .map(|(p, m)| {
                    let mut out = *m;
                    out.fixed_view_mut::<3, 3>(0, 0)
                        .copy_from(&refined[s + p].fixed_view::<3, 3>(0, 0));
                    out
                })
                .collect()
        })
        .collect())
}

/// The intrinsics (3, 3) of sequence `name`'s `camera` (`P_N` of its `calib.txt` for `image_N`, `P2`
/// for any other folder name, as in training) for frames resized from `first_image`'s size to
/// `height x width`.
pub fn sequence_k(
    data: &Path,
    name: &str,
    camera: &str,
    first_image: &Path,
    height: usize,
    width: usize,
) -> Result<Tensor> {
    let cam = crate::train::data::camera(camera).0.index();
    let calib_path = data.join("sequences").join(name).join("calib.txt");
    let calib = crate::kitti::calib::OdometryCalib::read(&calib_path)?;
    let native = calib
        .intrinsics(cam)
        .with_context(|| format!("{}", calib_path.display()))?;
    let (w0, h0) = image::image_dimensions(first_image)
        .with_context(|| format!("reading the size of {}", first_image.display()))?;
    let k = native
        .resized(w0 as usize, h0 as usize, width, height)
        .map_err(|e| anyhow::anyhow!("{}: {e}", first_image.display()))?;
    Ok(k.to_tensor(1, Device::Cpu).view([3, 3]))
}

/// The mean ground-truth frame-to-frame motion (mean 6-vector `[w, t]` of `T_{i+1<-i}`) of the
/// training sequences: the constant-velocity ("mean odometry") baseline's motion.
pub fn mean_training_motion(data: &Path, train: &[String], camera: &str) -> Result<[f64; 6]> {
    let mut sum = [0.0f64; 6];
    let mut count = 0.0;
    for t in train {
        let seq = SequenceFiles::open(data, t, camera)?;
        let Some(p) = &seq.poses else { continue };
        for m in relative_motions(&read_kitti_poses(p)?.poses()) {
            let v = wcpu::matrix_to_pose_vec(&m);
            for k in 0..6 {
                sum[k] += v[k];
            }
            count += 1.0;
        }
    }
    if count == 0.0 {
        bail!("no training poses to build the constant-velocity baseline from");
    }
    Ok(std::array::from_fn(|k| sum[k] / count))
}

/// The constant-velocity ("mean odometry") baseline: the mean ground-truth frame-to-frame motion of
/// the training sequences (mean 6-vector), applied at every frame of the test sequence.
pub fn eval_constant_velocity(
    data: &Path,
    train: &[String],
    camera: &str,
    name: &str,
    out: &Path,
) -> Result<PoseResult> {
    let mean = mean_training_motion(data, train, camera)?;
    let m = wcpu::pose_vec_to_matrix(&mean);
    let seq = SequenceFiles::open(data, name, camera)?;
    let n = seq.images.len();
    if n < SNIPPET_LENGTH {
        bail!("sequence {name} has {n} frames, fewer than {SNIPPET_LENGTH}");
    }
    let snippet = integrate(&vec![m; SNIPPET_LENGTH - 1]);
    let snippets: Vec<(usize, Vec<Matrix4<f64>>)> = (0..=n - SNIPPET_LENGTH)
        .map(|s| (s, snippet.clone()))
        .collect();
    score_pose(&seq, &snippets, &integrate(&vec![m; n - 1]), out)
}

/// `repro eval depth` arguments.
#[derive(clap::Args, Debug)]
pub struct EvalDepthArgs {
    /// Run directory (config.toml + checkpoints/).
    #[arg(long)]
    pub run: PathBuf,
    /// Data root (default: the run config's data.root); for `--split eigen` the KITTI raw root
    /// (required).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Which frames: `synthetic`, `odom-test` or `eigen`.
    ///
    /// `synthetic` / `odom-test`: the config's test sequences (odometry layout) with `depth/`
    /// ground-truth PNGs. `eigen`: the KITTI raw Eigen test split listed by `--split-file`, with
    /// ground truth projected from the velodyne scans as monodepth2's `export_gt_depth.py`
    /// (`DATE/DRIVE/velodyne_points/data/FRAME.bin`, `DATE/calib_cam_to_cam.txt`,
    /// `DATE/calib_velo_to_cam.txt`; size `S_rect_02`), predictions written to
    /// `OUT/depth/eigen/DATE/DRIVE/image_0X/FRAME.png`.
    #[arg(long, default_value = "synthetic")]
    pub split: String,
    /// Split list for `--split eigen` (required there; not shipped with fogvo).
    ///
    /// monodepth2's `splits/eigen/test_files.txt` (697 lines), one frame per line:
    /// `DATE/DRIVE FRAME SIDE`, e.g. `2011_09_26/2011_09_26_drive_0002_sync 69 l`; FRAME is the
    /// frame index (`69` or `0000000069`, the file being `image_0X/data/0000000069.png`), SIDE `l`
    /// (image_02, P_rect_02) or `r` (image_03, P_rect_03). Blank lines are skipped.
    #[arg(long)]
    pub split_file: Option<PathBuf>,
    /// `--split eigen`: what a ground-truth pixel holds.
    ///
    /// `velodyne-x` (default): the point's velodyne forward coordinate, as monodepth2's
    /// `export_gt_depth.py` (`vel_depth=True`) and the published Eigen tables; `camera-z`: the
    /// projected camera depth (`vel_depth=False`, ~0.27 m smaller).
    #[arg(long, value_enum, default_value = "velodyne-x")]
    pub eigen_gt: eigen::GtDepthValue,
    /// Depth cap in metres (the paper's tables: 50; the community's Eigen-split tables use 80).
    #[arg(long, default_value_t = 50.0)]
    pub cap: f64,
    /// Evaluation crop: garg, eigen or none (default: none for synthetic, garg for odom-test and
    /// eigen).
    #[arg(long)]
    pub crop: Option<String>,
    /// Use every n-th frame.
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// Device.
    #[arg(long, default_value = "auto")]
    pub device: String,
    /// Output folder (default RUN/eval).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Average every prediction with the mirrored prediction of the horizontally flipped frames
    /// (test-time flip averaging, docs/METHOD.md "Test-time flip averaging"; 2x the network cost).
    #[arg(long)]
    pub flip_average: bool,
}

/// `repro eval pose` arguments.
#[derive(clap::Args, Debug)]
pub struct EvalPoseArgs {
    /// Run directory.
    #[arg(long)]
    pub run: PathBuf,
    /// Data root (default: the run config's data.root).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Comma-separated sequences (default: the config's test sequences).
    #[arg(long)]
    pub sequences: Option<String>,
    /// Device.
    #[arg(long, default_value = "auto")]
    pub device: String,
    /// Output folder (default RUN/eval).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Average every prediction with the mirrored prediction of the horizontally flipped frames
    /// (test-time flip averaging, docs/METHOD.md "Test-time flip averaging"; 2x the network cost).
    #[arg(long)]
    pub flip_average: bool,
    /// Refine the rotation of every motion of the pose network by N iterations of direct
    /// photometric alignment on the depth network's depth, at half resolution (0 = the network's
    /// own poses; docs/METHOD.md "Test-time rotation refinement").
    #[arg(long, default_value_t = 0)]
    pub refine: usize,
    /// Step of the refinement's first iteration, radians (cosine-decayed to 0).
    #[arg(long, default_value_t = 2e-3)]
    pub refine_lr: f64,
    /// Refine at full resolution too, after the half-resolution pass (5x the cost).
    #[arg(long)]
    pub refine_full_res: bool,
}

/// `repro eval` subcommands.
#[derive(clap::Subcommand, Debug)]
pub enum EvalCommand {
    /// Depth metrics (Table 1/2) of a run's depth network.
    Depth(EvalDepthArgs),
    /// Snippet ATE (Table 3/4) and full-trajectory metrics of a run's pose network.
    Pose(EvalPoseArgs),
}

fn parse_crop(s: &str) -> Result<Crop> {
    Ok(match s {
        "garg" => Crop::Garg,
        "eigen" => Crop::Eigen,
        "none" => Crop::None,
        other => bail!("--crop {other}: expected garg, eigen or none"),
    })
}

/// Depth options from arguments and the run config.
pub fn depth_options(
    cfg: &TrainConfig,
    data: Option<&Path>,
    split: &str,
    cap: f64,
    crop: Option<&str>,
    every: usize,
) -> Result<DepthEvalOptions> {
    let default_crop = match split {
        "synthetic" => Crop::None,
        "odom-test" => Crop::Garg,
        eigen::SPLIT_NAME => bail!(
            "--split eigen reads a KITTI raw tree and a split file, not the config's sequences: \
             use eigen::EigenOptions and eigen::eval_eigen (repro eval depth --split eigen --split-file FILE)"
        ),
        other => bail!("--split {other}: expected synthetic, odom-test or eigen"),
    };
    let crop = match crop {
        Some(c) => parse_crop(c)?,
        None => default_crop,
    };
    Ok(DepthEvalOptions {
        data: data
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from(&cfg.data.root)),
        sequences: cfg.data.test_sequences.clone(),
        cap,
        crop,
        every,
    })
}

/// Refuses a depth cap that is not a finite positive number and `--every 0`, before any model is
/// loaded or anything written.
pub fn check_depth_args(cap: f64, every: usize) -> Result<()> {
    if !(cap.is_finite() && cap > 0.0) {
        bail!("--cap {cap}: the depth cap must be a finite number of metres > 0");
    }
    if every == 0 {
        bail!("--every 0: must be >= 1 (1 = every frame)");
    }
    Ok(())
}

/// Runs `repro eval ...`.
pub fn run(cmd: &EvalCommand) -> Result<()> {
    match cmd {
        EvalCommand::Depth(a) => {
            check_depth_args(a.cap, a.every)?;
            let eigen_options = if a.split == eigen::SPLIT_NAME {
                Some(eigen::EigenOptions::new(
                    a.data.as_deref(),
                    a.split_file.as_deref(),
                    a.cap,
                    a.crop.as_deref(),
                    a.every,
                    a.eigen_gt,
                )?)
            } else {
                None
            };
            let mut model = Model::open(&a.run, crate::device::parse_device(&a.device)?)?;
            model.flip_average = a.flip_average;
            let out = a.out.clone().unwrap_or_else(|| a.run.join("eval"));
            let s = match &eigen_options {
                Some(o) => eigen::eval_eigen(&model, o, &out)?,
                None => {
                    let o = depth_options(
                        &model.cfg,
                        a.data.as_deref(),
                        &a.split,
                        a.cap,
                        a.crop.as_deref(),
                        a.every,
                    )?;
                    eval_depth(&model, &o, &out)?
                }
            };
            write_atomic(
                &out.join("depth_metrics.json"),
                serde_json::to_string_pretty(&s)?.as_bytes(),
            )?;
            println!("{}", serde_json::to_string_pretty(&s)?);
        }
        EvalCommand::Pose(a) => {
            let mut model = Model::open(&a.run, crate::device::parse_device(&a.device)?)?;
            model.flip_average = a.flip_average;
            let data = a
                .data
                .clone()
                .unwrap_or_else(|| PathBuf::from(&model.cfg.data.root));
            let seqs: Vec<String> = match &a.sequences {
                Some(s) => s
                    .split(',')
                    .map(|x| x.trim().to_string())
                    .filter(|x| !x.is_empty())
                    .collect(),
                None => model.cfg.data.test_sequences.clone(),
            };
            let out = a.out.clone().unwrap_or_else(|| a.run.join("eval"));
            let mut all = BTreeMap::new();
            for s in &seqs {
                let r = eval_pose_sequence(
                    &model,
                    &data,
                    s,
                    &out.join("pose"),
                    &refine::RefineOptions {
                        iterations: a.refine,
                        lr: a.refine_lr,
                        full_resolution: a.refine_full_res,
                    },
                )?;
                crate::plots::trajectory_plot(
                    &out.join("plots").join(format!("trajectory_{s}")),
                    &format!("sequence {s}: predicted (one least-squares scale) vs ground truth"),
                    &r.gt_positions,
                    &[(model.cfg.run.name.clone(), r.positions.clone())],
                )?;
                all.insert(s.clone(), r);
            }
            write_atomic(
                &out.join("pose_metrics.json"),
                serde_json::to_string_pretty(&all)?.as_bytes(),
            )?;
            println!("{}", serde_json::to_string_pretty(&all)?);
        }
    }
    Ok(())
}

/// `repro infer` arguments.
#[derive(clap::Args, Debug)]
pub struct InferArgs {
    /// Run directory.
    #[arg(long)]
    pub run: PathBuf,
    /// Folder of frames (PNG or JPEG, sorted by name = time order).
    #[arg(long)]
    pub images: PathBuf,
    /// Output folder: depth/ (KITTI 16-bit PNG), depth_color/, trajectory.txt (KITTI), trajectory_tum.txt.
    #[arg(long)]
    pub out: PathBuf,
    /// Device.
    #[arg(long, default_value = "auto")]
    pub device: String,
}

/// Runs `repro infer`.
pub fn infer(a: &InferArgs) -> Result<()> {
    let model = Model::open(&a.run, crate::device::parse_device(&a.device)?)?;
    let (h, w) = model.size();
    let mut files = seq::list_files(&a.images, "png")?;
    files.extend(seq::list_files(&a.images, "jpg")?);
    files.sort();
    if files.is_empty() {
        bail!("{}: no PNG or JPEG frames", a.images.display());
    }
    let mut frames = Vec::new();
    let mut native = Vec::new();
    for f in &files {
        let (fw, fh) =
            image::image_dimensions(f).with_context(|| format!("reading {}", f.display()))?;
        native.push((fw as usize, fh as usize));
        frames.push(load_image(f, h, w)?);
    }
    let frames = Tensor::stack(&frames, 0);
    let depth = model.depth(&frames)?;
    for (i, f) in files.iter().enumerate() {
        let stem = f
            .file_stem()
            .context("frame name")?
            .to_string_lossy()
            .into_owned();
        let (fw, fh) = native[i];
        let d = resize_depth(&depth.get(i as i64), fw, fh)?;
        std::fs::create_dir_all(a.out.join("depth"))
            .with_context(|| format!("creating {}", a.out.display()))?;
        write_depth_png(&a.out.join("depth").join(format!("{stem}.png")), &d)?;
        let inv: Vec<f32> = d
            .data()
            .iter()
            .map(|v| if *v > 0.0 { 1.0 / v } else { 0.0 })
            .collect();
        let hi = inv.iter().cloned().fold(0.0f32, f32::max);
        let rgb = crate::plots::colour_map(&inv, fw as u32, fh as u32, 0.0, hi);
        let img = image::RgbImage::from_raw(rgb.width, rgb.height, rgb.data)
            .context("colour map buffer")?;
        save_png(
            &a.out.join("depth_color").join(format!("{stem}.png")),
            &image::DynamicImage::ImageRgb8(img),
        )?;
    }
    let n = files.len();
    if n >= 2 {
        let length = SNIPPET_LENGTH.min(n);
        let step = length - 1;
        let starts: Vec<usize> = (0..n - 1)
            .step_by(step)
            .map(|s| s.min(n - length))
            .collect();
        let motions = model.window_motions(&frames, &starts, length)?;
        let pair: Vec<Matrix4<f64>> = (0..n - 1)
            .map(|j| {
                let wi = (j / step).min(starts.len() - 1);
                motions[wi][j - starts[wi]]
            })
            .collect();
        let traj = integrate(&pair);
        std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
        write_kitti_poses(&a.out.join("trajectory.txt"), &traj)?;
        let times: Vec<f64> = (0..n).map(|i| i as f64 * 0.1).collect();
        write_tum(&a.out.join("trajectory_tum.txt"), &tum_of(&traj, &times))?;
    }
    println!(
        "wrote {} depth maps and a {n}-frame trajectory to {}",
        n,
        a.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_windows_chain_training_length_windows() {
        // L = 5: every pair of a snippet from the snippet's own window.
        for j in 7..11 {
            assert_eq!(window_start(7, j, 5, 80), 7);
        }
        // L = 3: pairs (7, 8) from the window at 7, pairs (9, 10) from the window at 9.
        let got: Vec<usize> = (7..11).map(|j| window_start(7, j, 3, 80)).collect();
        assert_eq!(got, [7, 7, 9, 9]);
        // At the end of the sequence the window moves back to stay inside (n = 12: last start 9).
        let got: Vec<usize> = (0..11).map(|j| window_start(0, j, 3, 12)).collect();
        assert_eq!(got, [0, 0, 2, 2, 4, 4, 6, 6, 8, 8, 9]);
        for (j, s) in got.iter().enumerate() {
            assert!(j >= *s && j - s < 2, "pair {j} inside its window at {s}");
        }
        // L = 2: one window per pair.
        let got: Vec<usize> = (3..7).map(|j| window_start(3, j, 2, 80)).collect();
        assert_eq!(got, [3, 4, 5, 6]);
    }

    #[test]
    fn integrate_inverts_relative_motions() {
        let poses: Vec<Matrix4<f64>> = (0..6)
            .map(|i| {
                wcpu::pose_vec_to_matrix(&[
                    0.0,
                    0.02 * i as f64,
                    0.0,
                    0.1 * i as f64,
                    0.0,
                    1.0 * i as f64,
                ])
            })
            .collect();
        let rebased = rebase(&poses);
        let back = integrate(&relative_motions(&poses));
        for (a, b) in rebased.iter().zip(&back) {
            assert!((a - b).abs().max() < 1e-12);
        }
    }
}
