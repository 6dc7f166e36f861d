//! `repro train`: the cycled-GAN trainer of the paper (DESIGN.md, "The method").
//!
//! [`cycle`] is the method (the two halves and Eq. 13); this module runs it: config, networks,
//! the two Adam optimisers, the data, logging, samples, checkpoints and `--resume`.

pub mod adam;
pub mod checkpoint;
pub mod config;
pub mod curve;
pub mod cycle;
pub mod data;
pub mod ema;
pub mod extras;
pub mod flow;
pub mod half;
pub mod levels;
pub mod model;
pub mod recipe;
pub mod rundir;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::json;
use tch::Device;

use adam::{Adam, AdamParams};
use checkpoint::{FORMAT, RngState, TrainState};
use config::TrainConfig;
use cycle::{Batch, ModuleCalls, Sample, StepLosses, train_step};
use model::{DISC, FLOW, Networks};
use rundir::{JsonlLog, RunDir, write_atomic};

/// The loss terms shown in the progress bar: the generator's, the discriminator's, and those of
/// GeoNet's second stage.
const BAR_TERMS: [&str; 7] = [
    "photometric",
    "cycle",
    "gan",
    "rec",
    "d_loss",
    "flow_warp",
    "flow_consistency",
];
/// Loss terms drawn in the training curves.
pub const CURVE_TERMS: [&str; 19] = [
    "g_total",
    "photometric",
    "photometric_fwd",
    "photometric_bwd",
    "smoothness",
    "gan",
    "d_loss",
    "cycle",
    "gradient",
    "perceptual",
    "rec",
    "aux",
    "icp",
    "teacher",
    "stereo",
    "feature",
    "f_total",
    "flow_warp",
    "flow_consistency",
];

/// A run's networks and optimisers, stepped batch by batch.
pub struct Trainer {
    /// The config.
    pub cfg: TrainConfig,
    /// Every network.
    pub nets: Networks,
    /// Generator optimiser (depth, pose, clear-image nets).
    pub adam_g: Adam,
    /// Discriminator optimiser.
    pub adam_d: Option<Adam>,
    /// Flow-net optimiser (GeoNet's second stage, `[flow] steps > 0`).
    pub adam_f: Option<Adam>,
    /// Steps completed.
    pub step: u64,
    /// Module-call counters (tests).
    pub calls: ModuleCalls,
    /// The averaged depth and pose nets (`[optim] ema > 0`).
    pub ema: Option<ema::Ema>,
}

fn adam_params(cfg: &TrainConfig, lr: f64) -> AdamParams {
    let o = &cfg.optim;
    AdamParams {
        lr,
        beta1: o.beta1,
        beta2: o.beta2,
        eps: o.eps,
        weight_decay: o.weight_decay,
        grad_clip: o.grad_clip,
    }
}

/// A per-step seed (dropout), so a resumed run draws the same dropout masks.
fn step_seed(seed: u64, step: u64) -> i64 {
    (seed.wrapping_mul(1_000_003).wrapping_add(step) & 0x7fff_ffff_ffff) as i64
}

impl Trainer {
    /// Builds the networks (seeded) and optimisers.
    pub fn new(cfg: &TrainConfig, device: Device, weights: Option<&Path>) -> Result<Self> {
        let nets = Networks::new(cfg, device, cfg.run.seed, weights)?;
        let adam_g = Adam::new(
            adam_params(cfg, cfg.optim.lr),
            Adam::collect(&nets.generator_stores()),
        )?;
        // The optimiser of a network that is built only for some variants (discriminator, flow).
        let optional = |vs: Option<&tch::nn::VarStore>, name: &str, lr: f64| {
            vs.map(|vs| Adam::new(adam_params(cfg, lr), Adam::collect(&[(name, vs)])))
                .transpose()
        };
        let adam_d = optional(
            nets.disc.as_ref().map(|(vs, _)| vs),
            DISC,
            cfg.optim.disc_lr,
        )?;
        let adam_f = optional(nets.flow.as_ref().map(|(vs, _)| vs), FLOW, cfg.flow.lr)?;
        let ema = ema::Ema::new(cfg, &nets.generator)?;
        let mut trainer = Self {
            cfg: cfg.clone(),
            nets,
            adam_g,
            adam_d,
            adam_f,
            step: 0,
            calls: ModuleCalls::default(),
            ema,
        };
        trainer.sync_rotation_gate()?;
        Ok(trainer)
    }

    /// Whether the next step is one of GeoNet's second stage (`[flow]`, after `run.steps`).
    pub fn in_flow_stage(&self) -> bool {
        self.adam_f.is_some() && self.step >= self.cfg.run.steps
    }

    /// One optimisation step on `batch`: the configured method during `run.steps`, then
    /// GeoNet's second stage ([`flow::train_step`]) for `[flow] steps`.
    /// The batch is moved to the networks' device first (the loader builds CPU tensors).
    pub fn train_step(&mut self, batch: &Batch) -> Result<(StepLosses, Sample)> {
        tch::manual_seed(step_seed(self.cfg.run.seed, self.step));
        self.sync_rotation_gate()?;
        let device = self.nets.generator.depth_vs.device();
        let batch = Batch {
            frames: batch.frames.to_device(device),
            k: batch.k.to_device(device),
            gt_poses: batch.gt_poses.as_ref().map(|p| p.shallow_clone()),
            right_frames: batch.right_frames.as_ref().map(|r| r.to_device(device)),
            baselines: batch.baselines.as_ref().map(|b| b.to_device(device)),
        };
        if self.in_flow_stage() {
            let adam_f = self.adam_f.as_mut().context("the flow optimiser")?;
            adam_f.set_lr(self.cfg.flow.lr);
            let mut out = flow::train_step(&self.cfg, &self.nets, adam_f, &batch, self.step)?;
            out.0.values.insert("lr".to_string(), self.cfg.flow.lr);
            out.0.values.insert("stage".to_string(), 2.0);
            self.step += 1;
            return Ok(out);
        }
        let factor = self.cfg.optim.lr_factor(self.step, self.cfg.run.steps);
        self.adam_g.set_lr(self.cfg.optim.lr * factor);
        let pose_factor = self.cfg.optim.pose_lr_factor(self.step, self.cfg.run.steps);
        self.adam_g.set_factor(model::POSE, pose_factor);
        if let Some(d) = self.adam_d.as_mut() {
            d.set_lr(self.cfg.optim.disc_lr * factor);
        }
        let mut out = train_step(
            &self.cfg,
            &self.nets,
            &mut self.adam_g,
            self.adam_d.as_mut(),
            &batch,
            self.step,
            &mut self.calls,
        )?;
        out.0
            .values
            .insert("lr".to_string(), self.cfg.optim.lr * factor);
        if !self.cfg.optim.pose_lr_decay_at.is_empty() {
            out.0.values.insert(
                "lr_pose".to_string(),
                self.cfg.optim.lr * factor * pose_factor,
            );
        }
        if !self.cfg.recipe.rotation_warmup.is_empty() {
            out.0.values.insert(
                "rot_gate".to_string(),
                self.nets.generator.pose.rotation_gate(),
            );
        }
        self.step += 1;
        self.sync_rotation_gate()?;
        if let Some(ema) = self.ema.as_mut() {
            ema.update(&self.nets.generator, self.step - 1)
                .context("the weight average ([optim] ema)")?;
        }
        Ok(out)
    }

    /// The depth and pose nets that are evaluated: the averages with `[optim] ema`, else the
    /// trained ones.
    pub fn evaluated(&self) -> &model::InferenceNets {
        self.ema.as_ref().map_or(&self.nets.generator, |e| &e.nets)
    }

    /// Sets the pose net's rotation gate for the next step (`[recipe] rotation_warmup`), so the
    /// learning curve between steps and a resumed run see the gate the schedule gives.
    fn sync_rotation_gate(&mut self) -> Result<()> {
        let gate = self.cfg.recipe.rotation_gate(self.step);
        self.nets
            .generator
            .pose
            .set_rotation_gate(gate)
            .context("the rotation warm-up")
    }

    /// Saves a checkpoint of the current state under `ckpt_root`.
    pub fn save(&self, ckpt_root: &Path, last: &StepLosses) -> Result<PathBuf> {
        let state = TrainState {
            format: FORMAT,
            step: self.step,
            variant: self.cfg.run.name.clone(),
            adam_g: adam::AdamState {
                params: adam_params(&self.cfg, self.cfg.optim.lr),
                step: 0,
                names: vec![],
            },
            adam_d: None,
            adam_f: None,
            rng: RngState {
                seed: self.cfg.run.seed,
                next_step: self.step,
            },
            nets: vec![],
            last_losses: serde_json::to_value(&last.values)?,
        };
        let adam = checkpoint::Optimisers {
            g: &self.adam_g,
            d: self.adam_d.as_ref(),
            f: self.adam_f.as_ref(),
        };
        let mut stores = self.nets.all_stores();
        if let Some(e) = &self.ema {
            stores.extend(e.stores());
        }
        checkpoint::save(ckpt_root, &state, &stores, &adam)
    }

    /// Restores the latest checkpoint under `ckpt_root`; returns its step, or `None` when there is none.
    pub fn resume(&mut self, ckpt_root: &Path) -> Result<Option<u64>> {
        let Some((dir, state)) = checkpoint::latest(ckpt_root)? else {
            return Ok(None);
        };
        if state.variant != self.cfg.run.name {
            anyhow::bail!(
                "{} is a checkpoint of variant {}, not {}",
                dir.display(),
                state.variant,
                self.cfg.run.name
            );
        }
        self.nets.load_checkpoint(&dir)?;
        if let Some(e) = self.ema.as_mut() {
            e.load(&dir, &self.nets.generator)?;
        }
        checkpoint::load_adam(&dir, "g", &state.adam_g, &mut self.adam_g)?;
        if let (Some(a), Some(s)) = (self.adam_d.as_mut(), state.adam_d.as_ref()) {
            checkpoint::load_adam(&dir, "d", s, a)?;
        }
        // A rigid-stage checkpoint written without `[flow]` may start the second stage: the flow
        // net and its optimiser then start fresh (the net from its seeded initialisation).
        let flow_loaded = self.nets.load_flow(&dir)?;
        if let Some(a) = self.adam_f.as_mut() {
            match (&state.adam_f, flow_loaded) {
                (Some(s), true) => checkpoint::load_adam(&dir, "f", s, a)?,
                _ if state.step <= self.cfg.run.steps => {}
                _ => anyhow::bail!(
                    "{} is a checkpoint of step {} of the second stage but lacks the flow net or its optimiser",
                    dir.display(),
                    state.step
                ),
            }
        }
        self.step = state.step;
        self.sync_rotation_gate()?;
        Ok(Some(state.step))
    }
}

/// `repro train` arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct TrainArgs {
    /// Config file (`configs/<variant>.toml`).
    #[arg(long)]
    pub config: PathBuf,
    /// Data root (overrides data.root).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Run directory (default runs/<run.name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Device: auto, cpu, cuda, cuda:N (overrides run.device).
    #[arg(long)]
    pub device: Option<String>,
    /// Number of steps (overrides run.steps).
    #[arg(long, conflicts_with = "epochs")]
    pub steps: Option<u64>,
    /// Number of epochs over the training snippets (sets the steps).
    #[arg(long)]
    pub epochs: Option<u64>,
    /// Continue from the run directory's latest checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// Folder of torchvision weights (resnet18/34/50.safetensors, vgg16.safetensors); else random init.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Seed (overrides run.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// No progress bar (plain log lines every run.log_every steps).
    #[arg(long)]
    pub quiet: bool,
}

/// What a finished run reports.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TrainSummary {
    /// Run directory.
    pub run_dir: PathBuf,
    /// Steps completed.
    pub steps: u64,
    /// Wall time of this invocation (s).
    pub seconds: f64,
    /// Mean frames per second of this invocation.
    pub frames_per_second: f64,
    /// Losses of the last step.
    pub last_losses: std::collections::BTreeMap<String, f64>,
    /// How each network was initialised.
    pub init: Vec<(String, String)>,
}

fn save_sample(dir: &Path, step: u64, s: &Sample) -> Result<()> {
    use crate::eval::seq::save_rgb;
    let d = dir.join(format!("step-{step:08}"));
    save_rgb(&d.join("target.png"), &s.target)?;
    save_rgb(&d.join("synthesised_fwd.png"), &s.synthesised)?;
    if let Some(b) = &s.synthesised_b {
        save_rgb(&d.join("synthesised_bwd.png"), b)?;
    }
    let disp = &s.disparity;
    let max = disp.max().double_value(&[]).max(1e-6);
    save_rgb(&d.join("disparity.png"), &(disp / max))?;
    if let Some(t) = &s.transmission {
        save_rgb(&d.join("transmission.png"), t)?;
    }
    if let Some(j) = &s.clear {
        save_rgb(&d.join("clear.png"), j)?;
    }
    Ok(())
}

/// Resolves the config of `args` (file plus overrides).
pub fn resolve_config(args: &TrainArgs) -> Result<TrainConfig> {
    let mut cfg = TrainConfig::load(&args.config)?;
    if let Some(d) = &args.data {
        cfg.data.root = d.to_string_lossy().into_owned();
    }
    if let Some(d) = &args.device {
        cfg.run.device = d.clone();
    }
    if let Some(s) = args.steps {
        cfg.run.steps = s;
    }
    if let Some(s) = args.seed {
        cfg.run.seed = s;
    }
    cfg.validate()?;
    Ok(cfg)
}

/// The learning curve of a run, when `[run] eval_every > 0`.
struct Curve {
    data: curve::CurveData,
    every: u64,
}

impl Curve {
    /// Loads the subset and logs the baselines once (a resumed run logs them again; the plot takes
    /// the last).
    fn start(cfg: &TrainConfig, root: &Path, log: &mut JsonlLog) -> Result<Option<Self>> {
        if cfg.run.eval_every == 0 {
            return Ok(None);
        }
        let data = curve::CurveData::load(cfg, root)?;
        log.write(&curve::baselines_entry(&data.baselines(cfg, root)?))?;
        Ok(Some(Self {
            data,
            every: cfg.run.eval_every,
        }))
    }

    fn maybe_measure(&self, trainer: &Trainer, log: &mut JsonlLog, last: bool) -> Result<()> {
        let step = trainer.step;
        if step % self.every != 0 && !last {
            return Ok(());
        }
        let t = Instant::now();
        let p = self.data.score(&trainer.cfg, trainer.evaluated())?;
        log.write(&curve::point_entry(step, &p, t.elapsed().as_secs_f64()))
    }
}

/// A run may gain or lengthen its second stage on `--resume` (GeoNet trains ResFlowNet from a
/// finished rigid run), but not change the second stage it already trained with.
fn flow_resumable(previous: &config::FlowConfig, now: &config::FlowConfig) -> bool {
    let mut same_length = previous.clone();
    same_length.steps = now.steps;
    !previous.enabled() || same_length == *now
}

/// Logs the flow diagnostic (`"event": "flow_epe"`, the end-point errors of the rigid and the full
/// flow on the probe's fixed test pairs) at the stage boundary, every `[run] eval_every` steps of the
/// second stage and at the end.
fn maybe_flow_epe(
    probe: Option<&curve::FlowProbe>,
    trainer: &Trainer,
    log: &mut JsonlLog,
    last: bool,
) -> Result<()> {
    let Some(probe) = probe else {
        return Ok(());
    };
    let (cfg, step) = (&trainer.cfg, trainer.step);
    let every = cfg.run.eval_every;
    let periodic = every > 0 && step > cfg.run.steps && step % every == 0;
    if !(last || step == cfg.run.steps || periodic) {
        return Ok(());
    }
    let t = Instant::now();
    if let Some(e) = probe.measure(cfg, &trainer.nets)? {
        log.write(
            &json!({"event": "flow_epe", "step": step, "rigid": e.rigid, "full": e.full,
            "seconds": t.elapsed().as_secs_f64()}),
        )?;
    }
    Ok(())
}

/// Refuses `--resume` into a run folder whose config trained something else.
fn check_resumable(rd: &RunDir, cfg: &TrainConfig) -> Result<()> {
    if !rd.config().is_file() {
        return Ok(());
    }
    let previous = TrainConfig::load(&rd.config())?;
    if previous.method != cfg.method
        || previous.model != cfg.model
        || previous.loss != cfg.loss
        || previous.recipe != cfg.recipe
        || previous.experimental != cfg.experimental
        || !flow_resumable(&previous.flow, &cfg.flow)
    {
        anyhow::bail!(
            "--resume: {} was trained with a different method/model/loss/recipe/flow config",
            rd.config().display()
        );
    }
    Ok(())
}

/// The progress bar of a run (hidden with `--quiet`).
fn progress_bar(cfg: &TrainConfig, start: u64, quiet: bool) -> ProgressBar {
    let bar = ProgressBar::new(cfg.total_steps());
    if quiet {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_prefix(cfg.run.name.clone());
    bar.set_position(start);
    bar
}

/// Logs a step's losses (every `log_every` steps and at the end) and shows them on the bar.
fn log_step(
    cfg: &TrainConfig,
    log: &mut JsonlLog,
    bar: &ProgressBar,
    quiet: bool,
    (done, last): (u64, &StepLosses),
    (fps, elapsed): (f64, f64),
) -> Result<()> {
    log.write(
        &json!({"step": done, "losses": last.values, "frames_per_s": fps, "elapsed_s": elapsed}),
    )?;
    let msg: Vec<String> = BAR_TERMS
        .iter()
        .filter_map(|k| last.values.get(*k).map(|v| format!("{k} {v:.4}")))
        .collect();
    bar.set_message(format!("{fps:.1} frames/s {}", msg.join(" ")));
    if quiet {
        eprintln!(
            "[{}] step {done}/{} {fps:.1} frames/s {}",
            cfg.run.name,
            cfg.total_steps(),
            msg.join(" ")
        );
    }
    Ok(())
}

/// Runs `repro train`.
pub fn run(args: &TrainArgs) -> Result<TrainSummary> {
    let mut cfg = resolve_config(args)?;
    let device = crate::device::parse_device(&cfg.run.device)?;
    if cfg.run.threads > 0 {
        tch::set_num_threads(cfg.run.threads as i32);
    }
    if let Device::Cuda(_) = device {
        tch::Cuda::cudnn_set_benchmark(true);
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&cfg.run.name));
    let root = data::data_root(&cfg, None);
    let dataset = data::SnippetDataset::open(&cfg, &root)?;
    if let Some(e) = args.epochs {
        cfg.run.steps = (e * dataset.steps_per_epoch()).max(1);
    }
    let rd = RunDir::create(&out)?;
    if args.resume {
        check_resumable(&rd, &cfg)?;
    }
    write_atomic(&rd.config(), cfg.to_toml_string()?.as_bytes())?;
    let mut trainer = Trainer::new(&cfg, device, args.weights.as_deref())?;
    let resumed = if args.resume {
        trainer.resume(&rd.checkpoints())?
    } else {
        None
    };
    let start = trainer.step;
    let mut log = JsonlLog::open(&rd.log(), resumed)?;
    log_start(
        &mut log,
        &cfg,
        &trainer,
        &dataset,
        device,
        args.weights.as_deref(),
        resumed.is_some(),
    )?;
    if start >= cfg.total_steps() {
        eprintln!(
            "repro train: {} already has {start} >= {} steps",
            out.display(),
            cfg.total_steps()
        );
    }
    let curve = Curve::start(&cfg, &root, &mut log)?;
    let probe = curve::FlowProbe::load(&cfg, &root)?;
    let loader = data::Prefetcher::start(dataset, start, cfg.total_steps());
    let (last, seconds) = train_loop(
        &cfg,
        &mut trainer,
        loader,
        &rd,
        &mut log,
        (curve.as_ref(), probe.as_ref()),
        args.quiet,
    )?;
    let ran = trainer.step - start;
    log.write(&json!({"event": "end", "step": trainer.step, "seconds": seconds}))?;
    write_plots(&cfg, &rd)?;
    let frames_per_step = (cfg.data.batch_size * cfg.data.snippet_length) as f64;
    Ok(TrainSummary {
        run_dir: out,
        steps: trainer.step,
        seconds,
        frames_per_second: frames_per_step * ran as f64 / seconds.max(1e-9),
        last_losses: last.values,
        init: trainer.nets.init.clone(),
    })
}

/// The log's start (or resume) event, with the networks' initialisation and the data; warns about
/// random initialisation.
fn log_start(
    log: &mut JsonlLog,
    cfg: &TrainConfig,
    trainer: &Trainer,
    dataset: &data::SnippetDataset,
    device: Device,
    weights: Option<&Path>,
    resumed: bool,
) -> Result<()> {
    log.write(&json!({
        "event": if resumed { "resume" } else { "start" },
        "variant": cfg.run.name,
        "step": trainer.step,
        "device": format!("{device:?}"),
        "data": dataset.describe(),
        "steps": cfg.total_steps(),
        "flow_steps": cfg.flow.steps,
        "init": trainer.nets.init,
        "weights": weights.map(|p| p.display().to_string()),
    }))?;
    for (net, how) in &trainer.nets.init {
        if how.starts_with("random") {
            eprintln!("repro train: {net}: {how}");
        }
    }
    Ok(())
}

/// The training-loss and learning-curve plots of the run's log (a failed plot is a warning).
fn write_plots(cfg: &TrainConfig, rd: &RunDir) -> Result<()> {
    let entries = rundir::read_jsonl(&rd.log())?;
    let title = format!("{}: training losses", cfg.run.name);
    if let Err(e) = crate::plots::training_curves(
        &rd.plots().join("training_curves"),
        &title,
        &entries,
        &CURVE_TERMS,
    ) {
        eprintln!("repro train: no training-curve plot: {e:#}");
    }
    if let Err(e) = curve::plot(&rd.plots(), &cfg.run.name, &entries) {
        eprintln!("repro train: no learning-curve plot: {e:#}");
    }
    Ok(())
}

/// Steps `trainer` to `run.steps`: logs, samples, checkpoints, the learning curve. Returns the last
/// step's losses and the wall time. A non-finite step saves the last finite state, then stops.
fn train_loop(
    cfg: &TrainConfig,
    trainer: &mut Trainer,
    mut loader: data::Prefetcher,
    rd: &RunDir,
    log: &mut JsonlLog,
    (curve, probe): (Option<&Curve>, Option<&curve::FlowProbe>),
    quiet: bool,
) -> Result<(StepLosses, f64)> {
    let frames_per_step = (cfg.data.batch_size * cfg.data.snippet_length) as f64;
    let bar = progress_bar(cfg, trainer.step, quiet);
    let t0 = Instant::now();
    let mut last = StepLosses {
        values: Default::default(),
    };
    let mut window = (Instant::now(), 0u64);
    let total = cfg.total_steps();
    while trainer.step < total {
        let step = trainer.step;
        let batch = loader.next(step)?;
        let (losses, sample) = match trainer.train_step(&batch) {
            Ok(v) => v,
            Err(e) if e.downcast_ref::<cycle::NonFinite>().is_some() => {
                // Parameters were not updated: save the last finite state, then stop.
                let dir = trainer.save(&rd.checkpoints(), &last)?;
                log.write(
                    &json!({"event": "non_finite", "step": step, "message": format!("{e:#}"),
                    "checkpoint": dir.display().to_string()}),
                )?;
                bar.abandon();
                return Err(e.context(format!(
                    "training stopped at step {step}; last finite state saved in {}",
                    dir.display()
                )));
            }
            Err(e) => return Err(e.context(format!("training step {step}"))),
        };
        last = losses;
        let done = trainer.step;
        let end = done == total;
        window.1 += 1;
        let fps = frames_per_step * window.1 as f64 / window.0.elapsed().as_secs_f64().max(1e-9);
        if done % cfg.run.log_every == 0 || end {
            let timing = (fps, t0.elapsed().as_secs_f64());
            log_step(cfg, log, &bar, quiet, (done, &last), timing)?;
            window = (Instant::now(), 0);
        }
        if cfg.run.sample_every > 0 && done % cfg.run.sample_every == 0 {
            save_sample(&rd.samples(), done, &sample)?;
        }
        if done % cfg.run.checkpoint_every == 0 || end {
            trainer.save(&rd.checkpoints(), &last)?;
        }
        if let Some(c) = curve {
            c.maybe_measure(trainer, log, end)?;
        }
        maybe_flow_epe(probe, trainer, log, end)?;
        bar.set_position(done);
    }
    bar.finish();
    Ok((last, t0.elapsed().as_secs_f64()))
}

#[cfg(test)]
pub(crate) mod tests;
