//! `repro ablation` (train + evaluate the variants, then the tables and plots) and `repro report`
//! (evaluate existing runs, optionally with the two trivial baselines, and write `report.md`).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use tch::Tensor;

use crate::eval::{self, Averaging, DepthEvalOptions, Model, PoseResult, PoseVariant};
use crate::plots::{self, Rgb, Series};
use crate::report::{self, ABLATION_ROWS, DepthScores, Outcome, TableInputs, VariantResult};
use crate::train::config::TrainConfig;
use crate::train::rundir::{read_jsonl, write_atomic};
use crate::train::{self, TrainArgs};

/// `repro ablation` arguments.
#[derive(clap::Args, Debug)]
pub struct AblationArgs {
    /// Folder of variant configs (baseline, cycle, robust, multitask, complete .toml).
    #[arg(long, default_value = "configs")]
    pub configs: PathBuf,
    /// Data root (overrides each config's data.root).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Output folder: one run folder per variant, tables.md, tables.json, report.md, plots/.
    #[arg(long)]
    pub out: PathBuf,
    /// Comma-separated config names to run instead of the paper's five (e.g. `demo`).
    #[arg(long)]
    pub variants: Option<String>,
    /// Steps per variant (overrides run.steps).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Take everything from this config but what makes a variant: its `[method]`, `[loss]`,
    /// `[recipe]` (the rotation warm-up excepted), `[flow]`, stereo flag and run name
    /// (`TrainConfig::with_variant`); e.g. `configs/synthetic-cpu.toml` to run the five variants
    /// with small networks.
    #[arg(long)]
    pub base: Option<PathBuf>,
    /// With `--base`: take `[recipe]` from the base as well, for a preset whose recipe differs from
    /// the one the paper's variants share (`configs/cpu64.toml`).
    #[arg(long, requires = "base")]
    pub base_recipe: bool,
    /// Device (overrides run.device).
    #[arg(long)]
    pub device: Option<String>,
    /// Seed of every variant (overrides each config's `[run] seed`; `repro seeds` combines the
    /// tables of several seeds).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Folder of torchvision weights.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Continue interrupted variant runs from their checkpoints.
    #[arg(long)]
    pub resume: bool,
    /// Also measure the trivial baselines (per-row-mean depth, constant-velocity pose).
    #[arg(long)]
    pub baselines: bool,
    /// Evaluate depth on every n-th test frame.
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// Also score each variant's poses with their rotations refined by N iterations of direct
    /// photometric alignment on its depth (`repro eval pose --refine`), as extra rows
    /// "`<variant> + rotation refinement`" (0 = no such rows).
    #[arg(long, default_value_t = 0)]
    pub refine_pose: usize,
    /// Also score each variant with test-time flip averaging (each depth and pose the mean with the
    /// mirrored prediction of the flipped frames; `repro eval pose --flip-average`), as extra rows
    /// "`<variant> + flip average`".
    #[arg(long)]
    pub flip_average: bool,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

/// `repro report` arguments.
#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// Trained run folders (repeat the flag).
    #[arg(long = "run", required = true)]
    pub runs: Vec<PathBuf>,
    /// Data root (default: the first run's data.root).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Output folder for tables.md, tables.json, report.md and plots/.
    #[arg(long)]
    pub out: PathBuf,
    /// Also measure the trivial baselines.
    #[arg(long)]
    pub baselines: bool,
    /// Evaluate depth on every n-th test frame.
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// Also score the poses with refined rotations (see `repro ablation --refine-pose`).
    #[arg(long, default_value_t = 0)]
    pub refine_pose: usize,
    /// Also score with test-time flip averaging (see `repro ablation --flip-average`).
    #[arg(long)]
    pub flip_average: bool,
    /// Device.
    #[arg(long, default_value = "auto")]
    pub device: String,
}

/// How the variants are evaluated.
struct EvalSettings {
    /// Depth on every n-th test frame.
    every: usize,
    /// Rotation-refinement iterations of the extra pose rows (0 = none).
    refine: usize,
    /// Extra rows with test-time flip averaging ([`eval::flip`]).
    flip_average: bool,
}

impl EvalSettings {
    fn of(every: usize, refine: usize, flip_average: bool) -> Self {
        Self {
            every,
            refine,
            flip_average,
        }
    }
}

/// A trained (or failed) variant.
struct RunRecord {
    variant: String,
    run_dir: PathBuf,
    train: Result<Option<train::TrainSummary>, String>,
}

fn variant_configs(dir: &Path, list: Option<&str>) -> Result<Vec<PathBuf>> {
    let names: Vec<String> = match list {
        Some(l) => l
            .split(',')
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
            .collect(),
        None => ABLATION_ROWS.iter().map(|(k, _)| k.to_string()).collect(),
    };
    let mut out = Vec::new();
    for n in names {
        let p = dir.join(format!("{n}.toml"));
        if !p.is_file() {
            bail!("no config {}", p.display());
        }
        out.push(p);
    }
    Ok(out)
}

/// Runs `repro ablation`.
pub fn ablation(a: &AblationArgs) -> Result<()> {
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut records = Vec::new();
    let base = a.base.as_deref().map(TrainConfig::load).transpose()?;
    for variant_path in variant_configs(&a.configs, a.variants.as_deref())? {
        let variant = TrainConfig::load(&variant_path)?;
        let (cfg, cfg_path) = match &base {
            Some(b) => {
                let c = if a.base_recipe {
                    b.with_variant_keeping_recipe(&variant)
                } else {
                    b.with_variant(&variant)
                };
                let p = a.out.join(format!("{}.config.toml", c.run.name));
                write_atomic(&p, c.to_toml_string()?.as_bytes())?;
                (c, p)
            }
            None => (variant, variant_path.clone()),
        };
        let run_dir = a.out.join(&cfg.run.name);
        let args = TrainArgs {
            config: cfg_path.clone(),
            data: a.data.clone(),
            out: Some(run_dir.clone()),
            device: a.device.clone(),
            steps: a.steps,
            epochs: None,
            resume: a.resume,
            weights: a.weights.clone(),
            seed: a.seed,
            quiet: a.quiet,
        };
        eprintln!(
            "repro ablation: training {} ({})",
            cfg.run.name,
            cfg_path.display()
        );
        let t = train::run(&args).map(Some).map_err(|e| format!("{e:#}"));
        if let Err(e) = &t {
            eprintln!("repro ablation: {} FAILED: {e}", cfg.run.name);
        }
        records.push(RunRecord {
            variant: cfg.run.name.clone(),
            run_dir,
            train: t,
        });
    }
    let device = a.device.clone().unwrap_or_else(|| "auto".into());
    build_report(
        &records,
        a.data.as_deref(),
        &a.out,
        a.baselines,
        &EvalSettings::of(a.every, a.refine_pose, a.flip_average),
        &device,
    )
}

/// Runs `repro report`.
pub fn report_cmd(a: &ReportArgs) -> Result<()> {
    let mut records = Vec::new();
    for r in &a.runs {
        let cfg = TrainConfig::of_run(r)?;
        records.push(RunRecord {
            variant: cfg.run.name.clone(),
            run_dir: r.clone(),
            train: Ok(None),
        });
    }
    build_report(
        &records,
        a.data.as_deref(),
        &a.out,
        a.baselines,
        &EvalSettings::of(a.every, a.refine_pose, a.flip_average),
        &a.device,
    )
}

/// The row name of a variant scored with test-time flip averaging.
fn flipped_label(variant: &str) -> String {
    format!("{}{}", report::label(variant), report::FLIP_SUFFIX)
}

/// The row name of a variant's poses with refined rotations.
fn refined_label(variant: &str) -> String {
    format!("{}{}", report::label(variant), report::REFINED_SUFFIX)
}

/// The full-trajectory metrics of the sequences that have them.
fn trajectories(
    poses: &BTreeMap<String, PoseResult>,
) -> BTreeMap<String, report::TrajectoryMetrics> {
    poses
        .iter()
        .filter_map(|(k, v)| v.trajectory.map(|t| (k.clone(), t)))
        .collect()
}

struct Evaluated {
    result: VariantResult,
    poses: BTreeMap<String, PoseResult>,
    /// The poses with refined rotations (empty without `--refine-pose`).
    refined: BTreeMap<String, PoseResult>,
    cfg: Option<TrainConfig>,
    step: u64,
}

/// Scores one run into `RUN/eval` with the networks' own predictions and, with
/// `settings.flip_average`, into `RUN/eval_flip` with test-time flip averaging (no refined rows
/// there): both from one pass of each network over the frames and one over the flipped frames. The
/// second value is the flip row (`None` without `settings.flip_average`).
fn evaluate_run(
    rec: &RunRecord,
    data: Option<&Path>,
    settings: &EvalSettings,
    device: tch::Device,
) -> (Evaluated, Option<VariantResult>) {
    // The plain output first, then the flip average's: (folder, averaging, row name).
    let mut outs = vec![(
        rec.run_dir.join("eval"),
        Averaging::Plain,
        rec.variant.clone(),
    )];
    if settings.flip_average {
        outs.push((
            rec.run_dir.join("eval_flip"),
            Averaging::Flip,
            flipped_label(&rec.variant),
        ));
    }
    let failed = |why: String| {
        // A failed run still names its seed (its config is written before training starts).
        let seed = TrainConfig::of_run(&rec.run_dir).ok().map(|c| c.run.seed);
        let mut rows = outs.iter().map(|(_, _, row)| VariantResult {
            variant: row.clone(),
            depth: Outcome::Failed(why.clone()),
            pose: Outcome::Failed(why.clone()),
            trajectory: BTreeMap::new(),
            seed,
        });
        let e = Evaluated {
            result: rows
                .next()
                .unwrap_or_else(|| unreachable!("one output at least")),
            poses: BTreeMap::new(),
            refined: BTreeMap::new(),
            cfg: None,
            step: 0,
        };
        (e, rows.next())
    };
    if let Err(e) = &rec.train {
        return failed(format!("training: {e}"));
    }
    let model = match Model::open(&rec.run_dir, device) {
        Ok(m) => m,
        Err(e) => return failed(format!("loading: {e:#}")),
    };
    let out_refs: Vec<(&Path, Averaging)> =
        outs.iter().map(|(p, m, _)| (p.as_path(), *m)).collect();
    let depths: Vec<Result<DepthScores, String>> =
        eval::depth_options(&model.cfg, data, "synthetic", 50.0, None, settings.every)
            .and_then(|o| eval::eval_depth_as(&model, &o, &out_refs))
            .map_or_else(
                |e| vec![Err(format!("depth evaluation: {e:#}")); outs.len()],
                |v| v.into_iter().map(Ok).collect(),
            );
    let data_root = data
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(&model.cfg.data.root));
    let (own, with_refine) = (
        eval::refine::RefineOptions::new(0),
        eval::refine::RefineOptions::new(settings.refine),
    );
    let pose_outs: Vec<PathBuf> = outs.iter().map(|(p, _, _)| p.join("pose")).collect();
    let refined_out = outs[0].0.join("pose_refined");
    let mut variants: Vec<PoseVariant> = pose_outs
        .iter()
        .zip(&outs)
        .map(|(p, (_, m, _))| PoseVariant {
            out: p,
            refine: &own,
            averaging: *m,
        })
        .collect();
    if settings.refine > 0 {
        variants.push(PoseVariant {
            out: &refined_out,
            refine: &with_refine,
            averaging: Averaging::Plain,
        });
    }
    let ScoredPoses {
        mut poses,
        errors: pose_errs,
        refined,
    } = score_poses(&model, &data_root, &variants, outs.len());
    let rows: Vec<VariantResult> = outs
        .iter()
        .zip(depths)
        .zip(poses.iter().zip(pose_errs))
        .map(|(((out, _, row), depth), (poses, pose_err))| {
            scored_run(row, &model.cfg, out, depth, poses, pose_err)
        })
        .collect();
    let mut rows = rows.into_iter();
    let evaluated = Evaluated {
        result: rows
            .next()
            .unwrap_or_else(|| unreachable!("one output at least")),
        poses: poses.swap_remove(0),
        refined,
        step: model.step,
        cfg: Some(model.cfg),
    };
    (evaluated, rows.next())
}

/// What [`score_poses`] gives back.
struct ScoredPoses {
    /// Per output folder: the poses of each sequence scored so far.
    poses: Vec<BTreeMap<String, PoseResult>>,
    /// Per output folder: the first error, if any.
    errors: Vec<Option<String>>,
    /// The refined poses of each sequence.
    refined: BTreeMap<String, PoseResult>,
}

/// The pose rows of `variants` (the first `outs` of them one per output folder, then the refined
/// variant, if any) over the test sequences: per output the poses of each sequence or its first
/// error, and the refined poses (empty if any refinement or the plain output failed).
fn score_poses(
    model: &Model,
    data_root: &Path,
    variants: &[PoseVariant],
    outs: usize,
) -> ScoredPoses {
    // Per output: the poses of each sequence, or the first error.
    let mut poses = vec![BTreeMap::new(); outs];
    let mut pose_errs: Vec<Option<String>> = vec![None; outs];
    let mut refined = BTreeMap::new();
    let mut refine_failed = false;
    for s in &model.cfg.data.test_sequences {
        match eval::eval_pose_sequence_variants(model, data_root, s, variants) {
            Ok(scored) => {
                let mut scored = scored.into_iter();
                for (k, r) in scored.by_ref().take(outs).enumerate() {
                    match (r, &pose_errs[k]) {
                        (_, Some(_)) => {}
                        (Ok(r), None) => {
                            poses[k].insert(s.clone(), r);
                        }
                        (Err(e), None) => {
                            pose_errs[k] = Some(format!("pose evaluation of {s}: {e:#}"));
                        }
                    }
                }
                match scored.next() {
                    Some(Ok(r)) => {
                        refined.insert(s.clone(), r);
                    }
                    Some(Err(e)) => {
                        eprintln!("repro report: rotation refinement of {s}: {e:#}");
                        refine_failed = true;
                    }
                    None => {}
                }
            }
            Err(e) => {
                let why = format!("pose evaluation of {s}: {e:#}");
                for err in pose_errs.iter_mut().filter(|e| e.is_none()) {
                    *err = Some(why.clone());
                }
            }
        }
    }
    if pose_errs[0].is_some() || refine_failed {
        refined.clear();
    }
    ScoredPoses {
        poses,
        errors: pose_errs,
        refined,
    }
}

/// The row of one scored output folder `out` of a run, with its metrics written there
/// (`depth_metrics.json`, `pose_metrics.json`).
fn scored_run(
    variant: &str,
    cfg: &TrainConfig,
    out: &Path,
    depth: Result<DepthScores, String>,
    poses: &BTreeMap<String, PoseResult>,
    pose_err: Option<String>,
) -> VariantResult {
    if let Ok(d) = &depth {
        let _ = write_atomic(
            &out.join("depth_metrics.json"),
            serde_json::to_string_pretty(d)
                .unwrap_or_default()
                .as_bytes(),
        );
    }
    let _ = write_atomic(
        &out.join("pose_metrics.json"),
        serde_json::to_string_pretty(poses)
            .unwrap_or_default()
            .as_bytes(),
    );
    VariantResult {
        variant: variant.to_string(),
        depth: match depth {
            Ok(d) => Outcome::Ok(d),
            Err(e) => Outcome::Failed(e),
        },
        pose: match pose_err {
            Some(e) => Outcome::Failed(e),
            None => Outcome::Ok(poses.iter().map(|(k, v)| (k.clone(), v.ate)).collect()),
        },
        trajectory: trajectories(poses),
        seed: Some(cfg.run.seed),
    }
}

fn rgb_of(t: &Tensor) -> Result<Rgb> {
    let t = t.detach().to_device(tch::Device::Cpu).clamp(0.0, 1.0);
    let s = t.size();
    let bytes: Vec<u8> =
        Vec::<f32>::try_from(&(t.permute([1, 2, 0]).contiguous().view([-1]) * 255.0).round())?
            .into_iter()
            .map(|v| v as u8)
            .collect();
    Ok(Rgb {
        width: s[2] as u32,
        height: s[1] as u32,
        data: bytes,
    })
}

fn inverse_depth_rgb(depth: &[f32], w: u32, h: u32, hi: f32) -> Rgb {
    let inv: Vec<f32> = depth
        .iter()
        .map(|d| if *d > 0.0 { 1.0 / d } else { 0.0 })
        .collect();
    plots::colour_map(&inv, w, h, 0.0, hi)
}

fn build_report(
    records: &[RunRecord],
    data: Option<&Path>,
    out: &Path,
    baselines: bool,
    settings: &EvalSettings,
    device: &str,
) -> Result<()> {
    let (every, refine) = (settings.every, settings.refine);
    let device = crate::device::parse_device(device)?;
    std::fs::create_dir_all(out.join("plots"))
        .with_context(|| format!("creating {}", out.join("plots").display()))?;
    let mut evals = Vec::new();
    let mut flipped = Vec::new();
    for rec in records {
        eprintln!(
            "repro report: evaluating {}{}",
            rec.run_dir.display(),
            if settings.flip_average {
                " (and with flip averaging)"
            } else {
                ""
            }
        );
        let (mut e, flip) = evaluate_run(rec, data, settings, device);
        // Remember where the predictions are for the depth panel.
        if let Some(c) = &mut e.cfg {
            c.run.name = rec.run_dir.join("eval").to_string_lossy().into_owned();
        }
        evals.push(e);
        flipped.extend(flip);
    }
    let cfg0 = evals.iter().find_map(|e| e.cfg.clone());
    let data_root = match (data, &cfg0) {
        (Some(d), _) => d.to_path_buf(),
        (None, Some(c)) => PathBuf::from(&c.data.root),
        (None, None) => {
            let cfg = TrainConfig::of_run(&records[0].run_dir);
            PathBuf::from(cfg.map(|c| c.data.root).unwrap_or_default())
        }
    };
    let base_cfg = match &cfg0 {
        Some(c) => c.clone(),
        None => TrainConfig::of_run(&records[0].run_dir)?,
    };
    let seqs = base_cfg.data.test_sequences.clone();
    let mut extra = Vec::new();
    let mut cv_poses: BTreeMap<String, PoseResult> = BTreeMap::new();
    if baselines {
        let o = DepthEvalOptions {
            data: data_root.clone(),
            sequences: seqs.clone(),
            cap: 50.0,
            crop: fogvo_metrics::depth::Crop::None,
            every,
        };
        let depth = eval::eval_row_mean_depth(
            &data_root,
            &base_cfg.data.train_sequences,
            &base_cfg.data.camera,
            &o,
        )
        .map(Outcome::Ok)
        .unwrap_or_else(|e| Outcome::Failed(format!("{e:#}")));
        extra.push(VariantResult {
            variant: "per-row-mean depth".into(),
            depth,
            pose: Outcome::NotApplicable,
            trajectory: BTreeMap::new(),
            seed: None,
        });
        let mut ates = BTreeMap::new();
        let mut err = None;
        for s in &seqs {
            match eval::eval_constant_velocity(
                &data_root,
                &base_cfg.data.train_sequences,
                &base_cfg.data.camera,
                s,
                &out.join("baselines").join("constant_velocity"),
            ) {
                Ok(r) => {
                    ates.insert(s.clone(), r.ate);
                    cv_poses.insert(s.clone(), r);
                }
                Err(e) => err = Some(format!("{e:#}")),
            }
        }
        extra.push(VariantResult {
            variant: "constant-velocity pose".into(),
            depth: Outcome::NotApplicable,
            pose: match err {
                Some(e) => Outcome::Failed(e),
                None => Outcome::Ok(ates),
            },
            trajectory: trajectories(&cv_poses),
            seed: None,
        });
    }
    // Plots: trajectories per test sequence (Fig. 5), depth panel (Fig. 3/4), training curves.
    let mut plot_files = Vec::new();
    for s in &seqs {
        let gt = evals
            .iter()
            .find_map(|e| e.poses.get(s).map(|p| p.gt_positions.clone()))
            .or_else(|| cv_poses.get(s).map(|p| p.gt_positions.clone()));
        let Some(gt) = gt else { continue };
        let mut preds: Vec<(String, Vec<[f64; 3]>)> = evals
            .iter()
            .filter_map(|e| {
                e.poses
                    .get(s)
                    .map(|p| (report::label(&e.result.variant), p.positions.clone()))
            })
            .collect();
        preds.extend(evals.iter().filter_map(|e| {
            e.refined
                .get(s)
                .map(|p| (refined_label(&e.result.variant), p.positions.clone()))
        }));
        if let Some(cv) = cv_poses.get(s) {
            preds.push(("constant velocity".into(), cv.positions.clone()));
        }
        let stem = out.join("plots").join(format!("trajectory_{s}"));
        match plots::trajectory_plot(
            &stem,
            &format!("Sequence {s}: trajectories (one least-squares scale each) vs ground truth"),
            &gt,
            &preds,
        ) {
            Ok(()) => plot_files.push(format!("plots/trajectory_{s}.png")),
            Err(e) => eprintln!("repro report: trajectory plot {s}: {e:#}"),
        }
    }
    match depth_panel_from(
        &evals,
        &data_root,
        &base_cfg,
        &out.join("plots").join("depth_panel"),
    ) {
        Ok(true) => plot_files.push("plots/depth_panel.png".into()),
        Ok(false) => {}
        Err(e) => eprintln!("repro report: depth panel: {e:#}"),
    }
    let mut curve_series = Vec::new();
    for rec in records {
        if let Ok(log) = read_jsonl(&rec.run_dir.join("log.jsonl")) {
            let pts: Vec<(f64, f64)> = log
                .iter()
                .filter_map(|v| {
                    Some((
                        v.get("step")?.as_f64()?,
                        v.get("losses")?.get("photometric_fwd")?.as_f64()?,
                    ))
                })
                .collect();
            if !pts.is_empty() {
                curve_series.push(Series {
                    name: report::label(&rec.variant),
                    points: pts,
                });
            }
            let stem = out
                .join("plots")
                .join(format!("training_curves_{}", rec.variant));
            if plots::training_curves(
                &stem,
                &format!("{}: training losses", report::label(&rec.variant)),
                &log,
                &train::CURVE_TERMS,
            )
            .is_ok()
            {
                plot_files.push(format!("plots/training_curves_{}.png", rec.variant));
            }
        }
    }
    if !curve_series.is_empty() {
        let stem = out.join("plots").join("photometric_forward");
        if plots::line_plot(
            &stem,
            "Forward-half photometric loss (Eq. 5) during training",
            "step",
            "L_p",
            &curve_series,
            false,
            true,
        )
        .is_ok()
        {
            plot_files.push("plots/photometric_forward.png".into());
        }
    }

    let mut context = String::new();
    let _ = write!(
        context,
        "Data: `{}` (test sequences {}), input {}x{}, snippets of {} frames, batch {}. Depth: cap 50 m, median scaling, no crop (synthetic ground truth is dense). Pose: SfMLearner 5-frame snippet ATE (m).",
        data_root.display(),
        seqs.join(", "),
        base_cfg.data.height,
        base_cfg.data.width,
        base_cfg.data.snippet_length,
        base_cfg.data.batch_size
    );
    let inputs = TableInputs {
        context: context.clone(),
        cap: 50.0,
        sequences: seqs.clone(),
        results: evals
            .iter()
            .map(|e| e.result.clone())
            .chain(flipped.iter().cloned())
            .chain(
                evals
                    .iter()
                    .filter(|e| !e.refined.is_empty())
                    .map(|e| VariantResult {
                        variant: refined_label(&e.result.variant),
                        depth: Outcome::NotApplicable,
                        pose: Outcome::Ok(
                            e.refined.iter().map(|(k, v)| (k.clone(), v.ate)).collect(),
                        ),
                        trajectory: trajectories(&e.refined),
                        seed: e.result.seed,
                    }),
            )
            .collect(),
        extra,
    };
    report::write_tables(out, &inputs)?;

    // report.md
    let mut md = String::new();
    let _ = writeln!(md, "# fogvo report\n");
    let _ = writeln!(md, "{context}\n");
    let _ = writeln!(
        md,
        "## Runs\n\n| variant | run folder | steps | train wall time (s) | frames/s | parameters | initialisation |\n|---|---|---|---|---|---|---|"
    );
    for (rec, e) in records.iter().zip(&evals) {
        // Training wall time: the sum over the run's completed training invocations (its log's `end`
        // events), so a resumed run, or one that was already complete, reports all of its training.
        let logged = read_jsonl(&rec.run_dir.join("log.jsonl")).ok().map(|l| {
            l.iter()
                .filter(|v| v.get("event").and_then(|e| e.as_str()) == Some("end"))
                .filter_map(|v| v.get("seconds").and_then(|x| x.as_f64()))
                .sum::<f64>()
        });
        let frames = e
            .cfg
            .as_ref()
            .map(|c| (c.data.batch_size * c.data.snippet_length) as f64);
        let (secs, fps) = match (&rec.train, logged, frames) {
            (Err(_), _, _) => ("failed".into(), "-".into()),
            (_, Some(t), Some(f)) if t > 0.0 => {
                (format!("{t:.0}"), format!("{:.1}", f * e.step as f64 / t))
            }
            (Ok(Some(t)), _, _) => (
                format!("{:.0}", t.seconds),
                format!("{:.1}", t.frames_per_second),
            ),
            _ => ("-".into(), "-".into()),
        };
        let init = read_jsonl(&rec.run_dir.join("log.jsonl"))
            .ok()
            .and_then(|l| l.iter().find(|v| v.get("init").is_some()).cloned())
            .and_then(|v| v.get("init").cloned())
            .map(|v| {
                v.as_array()
                    .map(|a| {
                        a.iter()
                            .filter_map(|p| {
                                Some(format!("{}: {}", p.get(0)?.as_str()?, p.get(1)?.as_str()?))
                            })
                            .collect::<Vec<_>>()
                            .join("; ")
                    })
                    .unwrap_or_default()
            })
            .unwrap_or_default();
        let params = run_parameters(&rec.run_dir);
        let _ = writeln!(
            md,
            "| {} | `{}` | {} | {secs} | {fps} | {params} | {init} |",
            report::label(&rec.variant),
            rec.run_dir.display(),
            e.step
        );
    }
    md.push('\n');
    if let Some(c) = &cfg0 {
        let pose = if c.method.pose_lstm {
            format!(
                "ResNet-{} + BiLSTM {}x{}",
                c.model.pose_layers, c.model.lstm_layers, c.model.lstm_hidden
            )
        } else {
            format!("ResNet-{} pose CNN (no LSTM)", c.model.pose_layers)
        };
        let _ = writeln!(
            md,
            "Nets of the first run: depth ResNet-{} (width {}), pose {pose}, discriminator width {}; Adam lr {}.\n",
            c.model.depth_layers, c.model.encoder_width, c.model.disc_width, c.optim.lr
        );
    }
    let tables = std::fs::read_to_string(out.join("tables.md")).unwrap_or_default();
    md.push_str(&tables.replacen("# Tables 1-4 (measured here)", "## Tables", 1));
    if baselines {
        let _ = writeln!(md, "\n## Trivial baselines\n");
        let _ = writeln!(
            md,
            "- *per-row-mean depth*: every test image is predicted as the mean ground-truth depth of each image row over the training frames (a road-scene prior that ignores the image)."
        );
        let _ = writeln!(
            md,
            "- *constant-velocity pose*: every frame-to-frame motion is the mean ground-truth motion of the training sequences (\"mean odometry\")."
        );
        let _ = writeln!(
            md,
            "\nBoth are scored with the same code and the same frames as the model. A model that learned something beats them; one that does not, does not.\n"
        );
        let _ = writeln!(
            md,
            "Inside a 5-frame snippet a car's motion is nearly constant, so after the snippet's least-squares scale constant velocity is a strong snippet-ATE baseline: on KITTI's real ground truth of 09 / 10 it scores 0.0323 / 0.0237 m (SfMLearner's \"Mean Odom.\" row: 0.032 on 09), and the embedded world drives those trajectories. The full-trajectory table (7-DoF aligned ATE, frame-to-frame RPE) shows where it drifts.\n"
        );
    }
    if refine > 0 {
        let _ = writeln!(md, "\n## Rotation refinement\n");
        let _ = writeln!(
            md,
            "Rows \"+ rotation refinement\" score the same networks with each frame-to-frame rotation refined at test time by {refine} iterations of direct photometric alignment (SSIM + L1, auto-masked, half resolution) of the next frame onto the current one through the depth network's depth; the translation stays the pose network's (`repro eval pose --refine {refine}`, docs/METHOD.md). It is a test-time optimisation on top of the trained networks, not part of the paper's method: the rows without it are the networks alone.\n"
        );
    }
    if settings.flip_average {
        let _ = writeln!(md, "\n## Flip averaging\n");
        let _ = writeln!(
            md,
            "Rows \"+ flip average\" score the same networks with every depth and every frame-to-frame motion averaged with the network's mirrored prediction on the horizontally flipped frames (disparities flipped back, motions mirrored by S T S with S = diag(-1, 1, 1); `repro eval pose --flip-average`, docs/METHOD.md). It costs a second forward pass at test time and is not part of the paper's method: the rows without it are the networks alone.\n"
        );
    }
    if !plot_files.is_empty() {
        let _ = writeln!(md, "## Plots\n");
        for p in &plot_files {
            let _ = writeln!(md, "![{p}]({p})\n");
        }
    }
    let _ = writeln!(
        md,
        "Trajectories: each prediction is multiplied by one least-squares scale onto the ground truth (monocular trajectories have no metric scale), with no rotation or translation alignment; the ATE numbers align each 5-frame snippet separately.\n"
    );
    write_atomic(&out.join("report.md"), md.as_bytes())?;
    eprintln!(
        "repro report: wrote {}/report.md, tables.md, tables.json",
        out.display()
    );
    print!("{tables}");
    Ok(())
}

/// Depth panel from the evaluated runs; returns whether one was written.
fn depth_panel_from(
    evals: &[Evaluated],
    data: &Path,
    cfg: &TrainConfig,
    stem: &Path,
) -> Result<bool> {
    let seq_name = cfg
        .data
        .test_sequences
        .first()
        .context("no test sequence")?;
    let seq = eval::seq::SequenceFiles::open(data, seq_name, &cfg.data.camera)?;
    let idx = seq.images.len() / 2;
    let (h, w) = (cfg.data.height, cfg.data.width);
    let name = seq.images[idx]
        .file_name()
        .context("frame name")?
        .to_owned();
    let img = eval::seq::load_image(&seq.images[idx], h, w)?;
    let mut rows = vec![(
        format!("input (sequence {seq_name}, frame {idx})"),
        rgb_of(&img)?,
    )];
    let to_view = |d: &fogvo_metrics::depth::DepthMap, bilinear: bool| -> Result<Vec<f32>> {
        let t = Tensor::from_slice(d.data()).view([1, 1, d.height() as i64, d.width() as i64]);
        let t = if bilinear {
            t.upsample_bilinear2d([h as i64, w as i64], false, None, None)
        } else {
            t.upsample_nearest2d([h as i64, w as i64], None, None)
        };
        Ok(Vec::<f32>::try_from(&t.contiguous().view([-1]))?)
    };
    let median = |v: &[f32]| -> f32 {
        let mut s: Vec<f32> = v
            .iter()
            .copied()
            .filter(|d| *d > 0.0 && d.is_finite())
            .collect();
        s.sort_by(f32::total_cmp);
        s.get(s.len() / 2).copied().unwrap_or(1.0)
    };
    let mut gt_median = None;
    // Colour range: 0 .. the 95th percentile of the ground truth's inverse depth.
    let mut near = 2.0f32;
    if let Some(dir) = &seq.depth_dir {
        let gt = to_view(
            &fogvo_metrics::depth::read_depth_png(&dir.join(&name))?,
            false,
        )?;
        gt_median = Some(median(&gt));
        let mut d: Vec<f32> = gt
            .iter()
            .copied()
            .filter(|d| *d > 0.0 && d.is_finite())
            .collect();
        d.sort_by(f32::total_cmp);
        if let Some(v) = d.get(d.len() / 20) {
            near = v.max(0.1);
        }
        rows.push((
            "ground truth (inverse depth; black = no value)".into(),
            inverse_depth_rgb(&gt, w as u32, h as u32, 1.0 / near),
        ));
    }
    let mut any = false;
    for e in evals {
        let Some(c) = &e.cfg else { continue };
        let p = PathBuf::from(&c.run.name)
            .join("depth")
            .join(seq_name)
            .join(&name);
        let Ok(pred) = fogvo_metrics::depth::read_depth_png(&p) else {
            continue;
        };
        let mut v = to_view(&pred, true)?;
        // Depth is scale-free: show it median-scaled to the ground truth, as it is evaluated.
        if let Some(gm) = gt_median {
            let s = gm / median(&v);
            v.iter_mut().for_each(|d| *d *= s);
        }
        rows.push((
            format!("{} (median-scaled)", report::label(&e.result.variant)),
            inverse_depth_rgb(&v, w as u32, h as u32, 1.0 / near),
        ));
        any = true;
    }
    if !any && gt_median.is_none() {
        return Ok(false);
    }
    plots::image_panels(
        stem,
        "Depth maps side by side (cf. the paper's Fig. 3 and 4)",
        &rows,
    )?;
    Ok(true)
}

/// The Runs table's parameter cell: each network of the run's latest checkpoint with its parameter
/// count ([`train::checkpoint::parameter_counts`]) and their sum, e.g. `depth 0.45M, pose 0.39M;
/// total 0.84M`; `-` when the run has no readable checkpoint.
fn run_parameters(run_dir: &Path) -> String {
    let counts = train::checkpoint::latest(&run_dir.join("checkpoints"))
        .ok()
        .flatten()
        .and_then(|(dir, _)| train::checkpoint::parameter_counts(&dir).ok());
    match counts {
        Some(c) if !c.is_empty() => {
            let total: u64 = c.iter().map(|(_, n)| n).sum();
            let nets: Vec<String> = c
                .iter()
                .map(|(net, n)| format!("{net} {}", millions(*n)))
                .collect();
            format!("{}; total {}", nets.join(", "), millions(total))
        }
        _ => "-".into(),
    }
}

/// `n` parameters in millions with two decimals (`448728` -> `0.45M`).
fn millions(n: u64) -> String {
    format!("{:.2}M", n as f64 / 1e6)
}
