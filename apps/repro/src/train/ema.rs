//! Polyak averaging of the depth and pose nets (`[optim] ema`), the weights that are evaluated.
//!
//! After every generator step `t` (0-based), every floating-point variable `w` of the depth and pose
//! nets, batch norm's running statistics included, updates its average
//! `w̄ ← γ_t w̄ + (1 - γ_t) w` with `γ_t = min(γ, (1 + t) / (10 + t))` (the warm-up of TensorFlow's
//! `ExponentialMovingAverage` with `num_updates`, so the first steps' weights do not linger); integer
//! buffers are copied. `w̄` starts as the initial weights. The learning curve, `repro eval`, the
//! report and `repro export` read the averages (`depth_ema`, `pose_ema` in a checkpoint); training
//! and `--resume` use the trained weights. The pose net's rotation gate is not averaged or kept:
//! evaluation scores fresh nets built from the stores (`curve::CurveData::score`, `eval::Model::open`).

use std::path::Path;

use anyhow::{Context, Result};
use tch::nn::VarStore;

use super::checkpoint::load_net;
use super::config::TrainConfig;
use super::model::InferenceNets;

/// Checkpoint name of the averaged depth net.
pub const DEPTH_EMA: &str = "depth_ema";
/// Checkpoint name of the averaged pose net.
pub const POSE_EMA: &str = "pose_ema";

/// The averaged depth and pose nets of a run.
pub struct Ema {
    /// `γ` of `[optim] ema`.
    pub decay: f64,
    /// The averages, with the architecture of the trained nets.
    pub nets: InferenceNets,
}

/// Whether checkpoint folder `dir` holds weight averages.
pub fn saved_in(dir: &Path) -> bool {
    dir.join(format!("{DEPTH_EMA}.safetensors")).is_file()
}

/// Loads the weight averages of checkpoint folder `dir` into `nets`.
pub fn load_averages(dir: &Path, nets: &mut InferenceNets) -> Result<()> {
    load_net(dir, DEPTH_EMA, &mut nets.depth_vs)?;
    load_net(dir, POSE_EMA, &mut nets.pose_vs)
}

impl Ema {
    /// `None` when `[optim] ema` is 0, else averages that start as `src`'s weights.
    pub fn new(cfg: &TrainConfig, src: &InferenceNets) -> Result<Option<Self>> {
        if cfg.optim.ema == 0.0 {
            return Ok(None);
        }
        let mut nets = InferenceNets::new(cfg, src.depth_vs.device())?;
        nets.copy_weights(src)?;
        Ok(Some(Self {
            decay: cfg.optim.ema,
            nets,
        }))
    }

    /// `γ_t` of the update after step `step` (0-based).
    pub fn decay_at(&self, step: u64) -> f64 {
        let t = step as f64;
        self.decay.min((1.0 + t) / (10.0 + t))
    }

    /// The update after step `step` (0-based) from the trained nets `src`.
    pub fn update(&mut self, src: &InferenceNets, step: u64) -> Result<()> {
        let w = 1.0 - self.decay_at(step);
        tch::no_grad(|| -> Result<()> {
            blend(&self.nets.depth_vs, &src.depth_vs, w).context("depth net")?;
            blend(&self.nets.pose_vs, &src.pose_vs, w).context("pose net")
        })
    }

    /// Restores the averages of checkpoint folder `dir` on `--resume`; a checkpoint written without
    /// `[optim] ema` has none, and the averages then restart from the trained nets `src` (said on
    /// stderr).
    pub fn load(&mut self, dir: &Path, src: &InferenceNets) -> Result<()> {
        if saved_in(dir) {
            return load_averages(dir, &mut self.nets);
        }
        eprintln!(
            "repro train: {} holds no weight average; [optim] ema starts from its trained weights",
            dir.display()
        );
        self.nets.copy_weights(src)
    }

    /// The averaged stores under their checkpoint names.
    pub fn stores(&self) -> [(&'static str, &VarStore); 2] {
        [
            (DEPTH_EMA, &self.nets.depth_vs),
            (POSE_EMA, &self.nets.pose_vs),
        ]
    }
}

/// `dst ← dst + w (src - dst)` for every floating-point variable, `dst ← src` for the others.
fn blend(dst: &VarStore, src: &VarStore, w: f64) -> Result<()> {
    let from = src.variables();
    for (name, mut t) in dst.variables() {
        let s = from
            .get(&name)
            .with_context(|| format!("variable {name} missing from the trained net"))?;
        if t.is_floating_point() {
            let _ = t.f_lerp_(s, w)?;
        } else {
            t.f_copy_(s)?;
        }
    }
    Ok(())
}
