//! The evaluation subcommands shared by the `fogvo-eval` binary and `repro`
//! (`eval-traj`, `snippets`, `eval-snippets`, `eval-depth`).
//!
//! Each prints a readable table, or with `--json` one JSON object whose keys are part of the interface.
//! Bad input is a [`CliError`] whose message names the file and line; nothing is written on error, and
//! every output file is written atomically. Poses must hold rotations (orthonormal to
//! [`ROTATION_TOLERANCE`], det +1). A prediction that covers only part of the ground truth is scored
//! with a warning on stderr giving the counts, or refused with `--strict`.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use serde::Serialize;

use crate::MetricsError;
use crate::depth::{Crop, DEFAULT_DEPTH_CAP_M, DepthEvalConfig, evaluate_depth_dirs};
use crate::odometry::{Alignment, evaluate_trajectory};
use crate::poses::{ROTATION_TOLERANCE, read_kitti_poses, read_times};
use crate::snippets::{
    DEFAULT_SNIPPET_LENGTH, evaluate_snippet_dirs_with_coverage, sfmlearner_gt_snippets,
    write_snippets,
};

/// The evaluation subcommands.
#[derive(Subcommand, Debug, Clone, PartialEq)]
pub enum EvalCommand {
    /// KITTI odometry metrics of a full trajectory (kitti-odom-eval's definitions): t_err, r_err, ATE, RPE.
    EvalTraj(EvalTrajArgs),
    /// Writes SfMLearner ground-truth pose snippets from full KITTI poses and times.txt.
    Snippets(SnippetsArgs),
    /// SfMLearner snippet ATE (mean, std) of a directory of predicted snippets.
    EvalSnippets(EvalSnippetsArgs),
    /// Depth errors (AbsRel, SqRel, RMSE, RMSE log, a1..a3) of KITTI 16-bit depth PNGs.
    EvalDepth(EvalDepthArgs),
}

/// Arguments of `eval-traj`.
#[derive(Args, Debug, Clone, PartialEq)]
pub struct EvalTrajArgs {
    /// Ground-truth KITTI pose file (12 numbers per line, frames 0..N).
    #[arg(long)]
    pub gt: PathBuf,
    /// Predicted KITTI pose file (12 numbers, or 13 with a leading frame index).
    #[arg(long)]
    pub pred: PathBuf,
    /// Alignment before evaluation.
    #[arg(long, value_enum, default_value = "7dof")]
    pub align: Alignment,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Refuse a prediction that covers only part of the ground-truth frames (else: a warning with
    /// the counts on stderr).
    #[arg(long)]
    pub strict: bool,
}

/// Arguments of `snippets`.
#[derive(Args, Debug, Clone, PartialEq)]
pub struct SnippetsArgs {
    /// Full KITTI ground-truth poses of one sequence.
    #[arg(long)]
    pub poses: PathBuf,
    /// The sequence's times.txt (one timestamp per pose).
    #[arg(long)]
    pub times: PathBuf,
    /// Frames per snippet.
    #[arg(long, default_value_t = DEFAULT_SNIPPET_LENGTH)]
    pub length: usize,
    /// Output directory (created if missing); files are named %06d.txt after their first frame.
    #[arg(long)]
    pub out: PathBuf,
}

/// Arguments of `eval-snippets`.
#[derive(Args, Debug, Clone, PartialEq)]
pub struct EvalSnippetsArgs {
    /// Directory of ground-truth snippets.
    #[arg(long)]
    pub gt: PathBuf,
    /// Directory of predicted snippets (same file names).
    #[arg(long)]
    pub pred: PathBuf,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Refuse predictions that cover only part of the ground truth (missing snippets, or snippets
    /// with fewer frames than their ground truth); else a warning with the counts on stderr.
    #[arg(long)]
    pub strict: bool,
}

/// Arguments of `eval-depth`.
#[derive(Args, Debug, Clone, PartialEq)]
pub struct EvalDepthArgs {
    /// Directory of ground-truth KITTI depth PNGs.
    #[arg(long)]
    pub gt: PathBuf,
    /// Directory of predicted KITTI depth PNGs (same file names and sizes).
    #[arg(long)]
    pub pred: PathBuf,
    /// Depth cap (m): valid ground truth is 1e-3 < gt < cap, predictions are clamped to [1e-3, cap].
    #[arg(long, default_value_t = DEFAULT_DEPTH_CAP_M)]
    pub cap: f64,
    /// Evaluation crop.
    #[arg(long, value_enum, default_value = "garg")]
    pub crop: Crop,
    /// Do not scale each prediction by median(gt) / median(pred).
    #[arg(long)]
    pub no_median_scaling: bool,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Why a subcommand failed.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Bad input or a failed computation (the message names the file and line).
    #[error(transparent)]
    Metrics(#[from] MetricsError),
    /// The report could not be written to the output stream.
    #[error("cannot write the report: {0}")]
    Output(#[from] std::io::Error),
    /// The report could not be encoded as JSON.
    #[error("cannot encode the report as JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// Runs one subcommand, printing its report on standard output.
pub fn run(cmd: &EvalCommand) -> Result<(), CliError> {
    let stdout = std::io::stdout();
    let mut lock = stdout.lock();
    run_with_output(cmd, &mut lock)
}

fn print_json<T: Serialize>(out: &mut dyn Write, value: &T) -> Result<(), CliError> {
    serde_json::to_writer_pretty(&mut *out, value)?;
    writeln!(out)?;
    Ok(())
}

fn opt(v: Option<f64>) -> String {
    v.map_or_else(
        || "n/a (no 100 m segment)".to_string(),
        |x| format!("{x:.6}"),
    )
}

/// A partial evaluation: refused under `--strict`, else reported on stderr with the counts.
fn partial(what: String, detail: String, strict: bool) -> Result<(), CliError> {
    if strict {
        return Err(MetricsError::Partial { what, detail }.into());
    }
    eprintln!("warning: partial evaluation of {what}: {detail} (--strict refuses this)");
    Ok(())
}

/// Runs one subcommand, writing its report to `out` (the report is computed fully before anything is written).
pub fn run_with_output(cmd: &EvalCommand, out: &mut dyn Write) -> Result<(), CliError> {
    match cmd {
        EvalCommand::EvalTraj(a) => {
            let gt = read_kitti_poses(&a.gt)?;
            let pred = read_kitti_poses(&a.pred)?;
            gt.check_rotations(ROTATION_TOLERANCE)?;
            pred.check_rotations(ROTATION_TOLERANCE)?;
            let ev = evaluate_trajectory(&gt, &pred, a.align)?;
            if pred.len() < gt.len() {
                partial(
                    format!("{} vs {}", a.pred.display(), a.gt.display()),
                    format!(
                        "{} of {} ground-truth frames have a predicted pose",
                        pred.len(),
                        gt.len()
                    ),
                    a.strict,
                )?;
            }
            if a.json {
                print_json(out, &ev.metrics)?;
            } else {
                let m = &ev.metrics;
                writeln!(
                    out,
                    "{} vs {} (alignment {}, {} predicted frames, {} segments, {} RPE pairs)",
                    a.pred.display(),
                    a.gt.display(),
                    a.align,
                    ev.frames,
                    ev.segments.len(),
                    ev.rpe_pairs
                )?;
                writeln!(
                    out,
                    "  {:<30} {}",
                    "Translational error (%)",
                    opt(m.t_err_pct)
                )?;
                writeln!(
                    out,
                    "  {:<30} {}",
                    "Rotational error (deg/100m)",
                    opt(m.r_err_deg_per_100m)
                )?;
                writeln!(out, "  {:<30} {:.6}", "ATE (m)", m.ate_m)?;
                writeln!(out, "  {:<30} {:.6}", "RPE (m)", m.rpe_m)?;
                writeln!(out, "  {:<30} {:.6}", "RPE (deg)", m.rpe_deg)?;
            }
        }
        EvalCommand::Snippets(a) => {
            let poses = read_kitti_poses(&a.poses)?;
            let times = read_times(&a.times)?;
            let snippets = sfmlearner_gt_snippets(&poses, &times, &a.times, a.length)?;
            let n = write_snippets(&a.out, &snippets)?;
            writeln!(
                out,
                "wrote {n} snippets of {} frames to {}",
                a.length,
                a.out.display()
            )?;
        }
        EvalCommand::EvalSnippets(a) => {
            let (s, coverage) = evaluate_snippet_dirs_with_coverage(&a.gt, &a.pred)?;
            if !coverage.is_complete() {
                partial(
                    format!("{} vs {}", a.pred.display(), a.gt.display()),
                    coverage.describe(),
                    a.strict,
                )?;
            }
            if a.json {
                print_json(out, &s)?;
            } else {
                writeln!(
                    out,
                    "snippet ATE of {} vs {} ({} snippets)",
                    a.pred.display(),
                    a.gt.display(),
                    s.count
                )?;
                writeln!(out, "  {:<10} {:.6}", "mean (m)", s.mean)?;
                writeln!(out, "  {:<10} {:.6}", "std (m)", s.std)?;
            }
        }
        EvalCommand::EvalDepth(a) => {
            let config = DepthEvalConfig {
                cap_m: a.cap,
                crop: a.crop,
                median_scaling: !a.no_median_scaling,
            };
            let s = evaluate_depth_dirs(&a.gt, &a.pred, &config)?;
            if a.json {
                print_json(out, &s)?;
            } else {
                let e = &s.errors;
                writeln!(
                    out,
                    "depth errors of {} vs {} ({} images, cap {} m, crop {:?}, median scaling {})",
                    a.pred.display(),
                    a.gt.display(),
                    s.count,
                    a.cap,
                    a.crop,
                    if config.median_scaling { "on" } else { "off" }
                )?;
                writeln!(
                    out,
                    "  {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
                    "abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3"
                )?;
                writeln!(
                    out,
                    "  {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4}",
                    e.abs_rel, e.sq_rel, e.rmse, e.rmse_log, e.a1, e.a2, e.a3
                )?;
            }
        }
    }
    Ok(())
}
