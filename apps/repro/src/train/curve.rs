//! The learning curve (`[run] eval_every`): the 5-frame snippet ATE of each test sequence and the
//! depth AbsRel, measured during training on a fixed subset of the test frames (the first
//! `[run] eval_frames` of each test sequence), beside the two trivial baselines measured on the same
//! subset with the same code: constant velocity (the mean training motion) and the per-row-mean depth.
//! The points go to `log.jsonl` (`"event": "curve"`, `"curve_baselines"`) and to
//! `plots/learning_curve_{depth,pose}.png`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use nalgebra::Matrix4;
use serde_json::json;
use tch::{Device, Kind, Tensor};

use fogvo_metrics::depth::{Crop, DepthEvalConfig, DepthMap, depth_errors, read_depth_png};
use fogvo_metrics::poses::{read_kitti_poses, read_times};
use fogvo_metrics::snippets::{Snippet, sfmlearner_gt_snippets, snippet_ate};
use fogvo_warp::{cpu as wcpu, end_point_error, flow_warp, rigid_flow};

use super::config::TrainConfig;
use super::cycle::{Arrangement, Batch};
use super::flow::flow_forward;
use super::model::{InferenceNets, Networks};
use crate::eval::seq::{SequenceFiles, load_image};
use crate::eval::{
    Model, SNIPPET_LENGTH, integrate, load_frames, mean_training_motion, row_mean_prior,
    sequence_k, tum_of, window_start,
};
use crate::plots::{Series, line_plot};

/// Depth cap of the curve's AbsRel (m), as the tables'.
const CAP_M: f64 = 50.0;
/// Every this many frames of the subset has its depth scored.
const DEPTH_STRIDE: usize = 4;

/// One test sequence's subset.
struct Subset {
    name: String,
    /// The first frames at the training size (N, 3, H, W).
    frames: Tensor,
    /// Ground-truth depth of every `DEPTH_STRIDE`-th of them: (frame index, file, map).
    depth: Vec<(usize, PathBuf, DepthMap)>,
    /// The ground-truth 5-frame snippets that start and end inside the subset.
    snippets: Vec<Snippet>,
    /// The sequence's timestamps.
    times: Vec<f64>,
}

/// What one measurement gives.
#[derive(Debug, Clone, PartialEq)]
pub struct CurvePoint {
    /// Mean AbsRel over the subset's scored frames (median-scaled, cap 50 m).
    pub abs_rel: f64,
    /// Mean 5-frame snippet ATE (m) per test sequence.
    pub ate: BTreeMap<String, f64>,
}

impl CurvePoint {
    fn json(&self) -> serde_json::Value {
        json!({"abs_rel": self.abs_rel, "ate": self.ate})
    }
}

/// The loaded subset of every test sequence.
pub struct CurveData {
    subsets: Vec<Subset>,
    depth_cfg: DepthEvalConfig,
}

/// The flow diagnostic of GeoNet's second stage: `[flow] epe_snippets` snippets of the first test
/// sequence, evenly spaced over its first `[run] eval_frames` frames, with
/// the ground-truth rigid flow of every forward (target -> source) pair of the `[recipe] target`
/// arrangement: `rigid_flow(D_gt, inv(P_src) P_tgt, K)` from the world's depth and camera poses, in
/// the order of [`super::flow::flow_forward`]'s forward rows.
pub struct FlowProbe {
    frames: Tensor,
    k: Tensor,
    gt: Tensor,
    /// Pixels with a ground-truth depth whose flow stays inside the image.
    valid: Tensor,
}

/// The end-point errors (px, mean over the probe's valid pixels at the input resolution) of the
/// rigid and the full flow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowEpe {
    /// The depth and pose nets' rigid flow.
    pub rigid: f64,
    /// Rigid plus ResFlowNet's residual.
    pub full: f64,
}

impl Subset {
    /// The first `cfg.run.eval_frames` frames (all when 0) of test sequence `name` at the training size,
    /// every `DEPTH_STRIDE`-th frame's ground-truth depth, and the ground-truth snippets inside them.
    fn load(cfg: &TrainConfig, root: &Path, name: &str) -> Result<Self> {
        let (h, w) = (cfg.data.height, cfg.data.width);
        let seq = SequenceFiles::open(root, name, &cfg.data.camera)?;
        let (Some(poses), Some(times_path), Some(depth_dir)) =
            (&seq.poses, &seq.times, &seq.depth_dir)
        else {
            bail!(
                "learning curve: test sequence {name} of {} needs poses, times.txt and depth/",
                root.display()
            );
        };
        let mut seq = seq.clone();
        let n = match cfg.run.eval_frames {
            0 => seq.images.len(),
            m => m.min(seq.images.len()),
        };
        if n < SNIPPET_LENGTH {
            bail!("learning curve: sequence {name} has {n} frames, fewer than {SNIPPET_LENGTH}");
        }
        seq.images.truncate(n);
        let (_, frames) = load_frames(&seq, h, w, 1)?;
        let times = read_times(times_path)?;
        let gt = read_kitti_poses(poses)?;
        let snippets = sfmlearner_gt_snippets(&gt, &times, times_path, SNIPPET_LENGTH)?
            .into_iter()
            .filter(|s| s.first_frame + SNIPPET_LENGTH <= n)
            .collect();
        let mut depth = Vec::new();
        for i in (0..n).step_by(DEPTH_STRIDE) {
            let file = depth_dir.join(seq.images[i].file_name().context("frame name")?);
            depth.push((i, file.clone(), read_depth_png(&file)?));
        }
        Ok(Subset {
            name: name.to_string(),
            frames,
            depth,
            snippets,
            times,
        })
    }
}

impl CurveData {
    /// Loads the first `cfg.run.eval_frames` frames (all when 0) of each test sequence of `root`,
    /// their ground-truth depth and snippets.
    pub fn load(cfg: &TrainConfig, root: &Path) -> Result<Self> {
        let subsets = cfg
            .data
            .test_sequences
            .iter()
            .map(|name| Subset::load(cfg, root, name))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            subsets,
            depth_cfg: DepthEvalConfig {
                cap_m: CAP_M,
                crop: Crop::None,
                median_scaling: true,
            },
        })
    }

    /// Scores `nets` (copied into an evaluation model: eval-mode batch norm, no dropout).
    pub fn score(&self, cfg: &TrainConfig, nets: &InferenceNets) -> Result<CurvePoint> {
        let device = nets.depth_vs.device();
        let mut model = Model::untrained(cfg.clone(), device)?;
        model.nets.copy_weights(nets)?;
        let mut abs_rel = Vec::new();
        let mut ate = BTreeMap::new();
        for sub in &self.subsets {
            let depth = model.depth(&sub.frames)?;
            for (i, file, gt) in &sub.depth {
                let pred = resized(&depth.get(*i as i64), gt.width(), gt.height())?;
                abs_rel.push(depth_errors(gt, &pred, &self.depth_cfg, file)?.abs_rel);
            }
            ate.insert(sub.name.clone(), self.model_ate(&model, sub)?);
        }
        Ok(CurvePoint {
            abs_rel: mean(&abs_rel),
            ate,
        })
    }

    fn model_ate(&self, model: &Model, sub: &Subset) -> Result<f64> {
        let n = sub.frames.size()[0] as usize;
        let lw = model.cfg.data.snippet_length.clamp(2, SNIPPET_LENGTH);
        let starts: Vec<usize> = (0..=n - lw).collect();
        let windows = model.window_motions(&sub.frames, &starts, lw)?;
        let predicted = |s0: usize| -> Vec<Matrix4<f64>> {
            let m: Vec<Matrix4<f64>> = (s0..s0 + SNIPPET_LENGTH - 1)
                .map(|j| {
                    let ws = window_start(s0, j, lw, n);
                    windows[ws][j - ws]
                })
                .collect();
            integrate(&m)
        };
        snippets_ate(sub, predicted)
    }

    /// The two trivial baselines on the same subset: constant velocity (the mean ground-truth motion
    /// of the training sequences) and the per-row-mean depth of the training frames.
    pub fn baselines(&self, cfg: &TrainConfig, root: &Path) -> Result<CurvePoint> {
        let d = &cfg.data;
        let motion = mean_training_motion(root, &d.train_sequences, &d.camera)?;
        let snippet = integrate(&vec![wcpu::pose_vec_to_matrix(&motion); SNIPPET_LENGTH - 1]);
        let (gw, gh, rows) = row_mean_prior(root, &d.train_sequences, &d.camera, CAP_M, 2)?;
        let prior: Vec<f32> = (0..gh)
            .flat_map(|v| std::iter::repeat_n(rows[v], gw))
            .collect();
        let prior = DepthMap::new(gw, gh, prior)?;
        let mut abs_rel = Vec::new();
        let mut ate = BTreeMap::new();
        for sub in &self.subsets {
            for (_, file, gt) in &sub.depth {
                if (gt.width(), gt.height()) != (gw, gh) {
                    bail!(
                        "{}: size differs from the training depth maps",
                        file.display()
                    );
                }
                abs_rel.push(depth_errors(gt, &prior, &self.depth_cfg, file)?.abs_rel);
            }
            ate.insert(sub.name.clone(), snippets_ate(sub, |_| snippet.clone())?);
        }
        Ok(CurvePoint {
            abs_rel: mean(&abs_rel),
            ate,
        })
    }
}

/// The ground-truth depth of each `(target, source)` frame pair's target at `h` x `w` (nearest)
/// and the motion `T_src<-tgt = P_src^-1 P_tgt` from the camera-to-world `poses`: (P, 1, h, w) and
/// (P, 4, 4).
fn gt_depth_and_motion(
    seq: &SequenceFiles,
    depth_dir: &Path,
    poses: &[Matrix4<f64>],
    pairs: &[(usize, usize)],
    (h, w): (i64, i64),
    name: &str,
) -> Result<(Tensor, Tensor)> {
    let (mut depth, mut motion) = (Vec::new(), Vec::new());
    for &(tgt, src) in pairs {
        let file = depth_dir.join(seq.images[tgt].file_name().context("frame name")?);
        let d = read_depth_png(&file)?;
        let t = Tensor::from_slice(d.data())
            .view([1, 1, d.height() as i64, d.width() as i64])
            .upsample_nearest2d([h, w], None, None);
        depth.push(t);
        let (Some(pt), Some(ps)) = (poses.get(tgt), poses.get(src)) else {
            bail!("flow diagnostic: sequence {name} has no pose for frame {tgt} or {src}");
        };
        let m = wcpu::invert(ps) * pt;
        let v: Vec<f32> = m.transpose().as_slice().iter().map(|&x| x as f32).collect();
        motion.push(Tensor::from_slice(&v).view([1, 4, 4]));
    }
    Ok((Tensor::cat(&depth, 0), Tensor::cat(&motion, 0)))
}

impl FlowProbe {
    /// Loads the probe of `cfg` from `root`; `None` without a second stage or with
    /// `epe_snippets = 0`.
    pub fn load(cfg: &TrainConfig, root: &Path) -> Result<Option<Self>> {
        if !cfg.flow.enabled() || cfg.flow.epe_snippets == 0 {
            return Ok(None);
        }
        let (h, w) = (cfg.data.height as i64, cfg.data.width as i64);
        let l = cfg.data.snippet_length;
        let name = cfg
            .data
            .test_sequences
            .first()
            .context("flow diagnostic: no test sequence")?;
        let seq = SequenceFiles::open(root, name, &cfg.data.camera)?;
        let n = match cfg.run.eval_frames {
            0 => seq.images.len(),
            m => m.min(seq.images.len()),
        };
        if n < l {
            bail!("flow diagnostic: sequence {name} has {n} frames, fewer than {l}");
        }
        let (Some(poses), Some(depth_dir)) = (&seq.poses, &seq.depth_dir) else {
            bail!("flow diagnostic: sequence {name} needs poses and depth/");
        };
        let poses: Vec<Matrix4<f64>> = read_kitti_poses(poses)?
            .entries
            .iter()
            .map(|e| e.pose)
            .collect();
        let k = sequence_k(
            root,
            name,
            &cfg.data.camera,
            &seq.images[0],
            h as usize,
            w as usize,
        )?;
        let count = cfg.flow.epe_snippets.min(n - l + 1);
        // Evenly spaced, the first and the last snippet of the subset included.
        let span = (count - 1).max(1);
        let starts: Vec<usize> = (0..count).map(|i| i * (n - l) / span).collect();
        let arr = Arrangement::new(cfg.recipe.target, l as i64);
        let pairs: Vec<(usize, usize)> = arr
            .sources
            .iter()
            .flat_map(|&src| {
                starts.iter().flat_map(move |&s0| {
                    (0..arr.count)
                        .map(move |i| (s0 + (arr.first + i) as usize, s0 + (src + i) as usize))
                })
            })
            .collect();
        let (depth, motion) = gt_depth_and_motion(&seq, depth_dir, &poses, &pairs, (h, w), name)?;
        let p = depth.size()[0];
        let k_p = k.unsqueeze(0).expand([p, 3, 3], false).contiguous();
        let gt = rigid_flow(&depth.clamp_min(1e-3), &motion, &k_p)?;
        let inside = flow_warp(&depth, &gt)?.valid;
        let valid = inside * depth.gt(0.0).to_kind(Kind::Float);
        let mut snippets = Vec::with_capacity(starts.len());
        for &s0 in &starts {
            let frames: Vec<Tensor> = seq.images[s0..s0 + l]
                .iter()
                .map(|f| load_image(f, h as usize, w as usize))
                .collect::<Result<_>>()?;
            snippets.push(Tensor::stack(&frames, 0));
        }
        let frames = Tensor::stack(&snippets, 0);
        let kb = k
            .unsqueeze(0)
            .expand([starts.len() as i64, 3, 3], false)
            .contiguous();
        Ok(Some(Self {
            frames,
            k: kb,
            gt,
            valid,
        }))
    }

    /// The flow diagnostic of `nets` (evaluation mode, no gradient), when the run has a flow net.
    pub fn measure(&self, cfg: &TrainConfig, nets: &Networks) -> Result<Option<FlowEpe>> {
        let probe = self;
        let Some((vs, net)) = &nets.flow else {
            return Ok(None);
        };
        let device = vs.device();
        let batch = Batch {
            frames: probe.frames.to_device(device),
            k: probe.k.to_device(device),
            gt_poses: None,
            right_frames: None,
            baselines: None,
        };
        tch::no_grad(|| {
            let scales = flow_forward(cfg, nets, net, &batch, false)?;
            let p = scales[0].pairs();
            let epe = |f: &Tensor| -> Result<f64> {
                let f = f.narrow(0, 0, p).to_device(Device::Cpu);
                Ok(end_point_error(&f, &probe.gt, Some(&probe.valid))?.double_value(&[]))
            };
            Ok(Some(FlowEpe {
                rigid: epe(&scales[0].rigid)?,
                full: epe(&scales[0].full)?,
            }))
        })
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The mean snippet ATE of `sub` with `predicted(first frame)` the 5 camera-to-first poses.
fn snippets_ate(sub: &Subset, predicted: impl Fn(usize) -> Vec<Matrix4<f64>>) -> Result<f64> {
    let mut ates = Vec::with_capacity(sub.snippets.len());
    for gt in &sub.snippets {
        let first = gt.first_frame;
        let poses = tum_of(&predicted(first), &sub.times[first..first + SNIPPET_LENGTH]);
        let name = PathBuf::from(format!("{}/{}", sub.name, gt.file_name()));
        ates.push(snippet_ate(&gt.poses, &poses, &name)?);
    }
    Ok(mean(&ates))
}

/// A (1, H, W) depth tensor bilinearly resized to `width x height` as a metrics depth map.
fn resized(depth: &Tensor, width: usize, height: usize) -> Result<DepthMap> {
    let d = depth.view([1, 1, depth.size()[1], depth.size()[2]]);
    let d = if (d.size()[2], d.size()[3]) != (height as i64, width as i64) {
        d.upsample_bilinear2d([height as i64, width as i64], false, None, None)
    } else {
        d
    };
    let v: Vec<f32> = Vec::<f32>::try_from(&d.to_device(Device::Cpu).contiguous().view([-1]))?;
    Ok(DepthMap::new(width, height, v)?)
}

/// The log line of the baselines.
pub fn baselines_entry(b: &CurvePoint) -> serde_json::Value {
    let mut v = b.json();
    v["event"] = json!("curve_baselines");
    v
}

/// The log line of a measurement at `step` that took `seconds`.
pub fn point_entry(step: u64, p: &CurvePoint, seconds: f64) -> serde_json::Value {
    let mut v = p.json();
    v["event"] = json!("curve");
    v["step"] = json!(step);
    v["seconds"] = json!(seconds);
    v
}

/// Plots the curve entries of a `log.jsonl` beside its baselines: `dir/learning_curve_depth.png`
/// (AbsRel) and `dir/learning_curve_pose.png` (ATE-5 per test sequence). Nothing when the log has
/// no curve.
pub fn plot(dir: &Path, title: &str, log: &[serde_json::Value]) -> Result<()> {
    let points: Vec<&serde_json::Value> = log.iter().filter(|v| v["event"] == "curve").collect();
    let Some(base) = log.iter().rev().find(|v| v["event"] == "curve_baselines") else {
        return Ok(());
    };
    if points.is_empty() {
        return Ok(());
    }
    let steps: Vec<f64> = points.iter().filter_map(|v| v["step"].as_f64()).collect();
    let (lo, hi) = (steps[0], *steps.last().unwrap_or(&steps[0]));
    let series = |name: String, get: &dyn Fn(&serde_json::Value) -> Option<f64>| Series {
        name,
        points: points
            .iter()
            .filter_map(|v| Some((v["step"].as_f64()?, get(v)?)))
            .collect(),
    };
    let flat = |name: String, y: Option<f64>| Series {
        name,
        points: y.map(|y| vec![(lo, y), (hi, y)]).unwrap_or_default(),
    };
    let depth = [
        series("model".into(), &|v| v["abs_rel"].as_f64()),
        flat("per-row-mean depth".into(), base["abs_rel"].as_f64()),
    ];
    line_plot(
        &dir.join("learning_curve_depth"),
        &format!("{title}: AbsRel on the curve subset"),
        "step",
        "AbsRel",
        &depth,
        false,
        false,
    )?;
    let mut pose = Vec::new();
    if let Some(seqs) = base["ate"].as_object() {
        for name in seqs.keys() {
            pose.push(series(format!("model {name}"), &|v| {
                v["ate"][name].as_f64()
            }));
            pose.push(flat(
                format!("constant velocity {name}"),
                base["ate"][name].as_f64(),
            ));
        }
    }
    line_plot(
        &dir.join("learning_curve_pose"),
        &format!("{title}: 5-frame ATE on the curve subset"),
        "step",
        "ATE (m)",
        &pose,
        false,
        false,
    )
}
