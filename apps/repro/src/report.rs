//! The paper's Tables 1-4 from measured results, as `tables.md` and `tables.json`.
//!
//! Table 1 (depth, cap 50 m, seven metrics) and Table 3 (snippet ATE on 09 and 10, mean +- std) list
//! the five ablation variants in the paper's row order; a variant that failed is shown as failed.
//! Tables 2 and 4 print the complete method measured here beside the rows the paper reports for
//! SfMLearner, Vid2Depth, GeoNet and Zhan et al., which are quoted from the paper and were not run here,
//! and the comparison presets trained here ([`COMPARISON_ROWS`]: SfMLearner, Monodepth2, Vid2Depth
//! and Zhan et al. as configurations of the same trainer), marked "measured here".

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use crate::train::rundir::write_atomic;

/// The seven depth metrics and the image count (keys as `fogvo-eval eval-depth --json`).
pub type DepthScores = fogvo_metrics::depth::DepthSummary;

/// Snippet ATE of one sequence (metres, SfMLearner definition).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AteScore {
    /// Mean over snippets.
    pub mean: f64,
    /// Standard deviation over snippets.
    pub std: f64,
    /// Number of snippets.
    pub count: usize,
}

/// A measured value, or why there is none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome<T> {
    /// Measured.
    Ok(T),
    /// The variant failed (training or evaluation); the message says where.
    Failed(String),
    /// The method does not estimate this (a trivial depth baseline has no poses); its row is left out.
    NotApplicable,
}

/// Everything measured for one variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariantResult {
    /// Config name (`baseline`, `cycle`, `robust`, `multitask`, `complete`, or another).
    pub variant: String,
    /// Depth metrics on the test frames.
    pub depth: Outcome<DepthScores>,
    /// Snippet ATE per test sequence.
    pub pose: Outcome<BTreeMap<String, AteScore>>,
    /// Full-trajectory metrics per test sequence (kitti-odom-eval's definitions after a 7-DoF
    /// alignment), beyond the paper's tables; empty when not measured.
    #[serde(default)]
    pub trajectory: BTreeMap<String, TrajectoryMetrics>,
    /// The run's `[run] seed` (`None` for rows that are not a trained run, such as the trivial
    /// baselines, and in tables written before it was recorded); `repro seeds` pairs rows by it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
}

/// kitti-odom-eval's summary of a full trajectory.
pub type TrajectoryMetrics = fogvo_metrics::odometry::TrajectoryMetrics;

/// A row quoted from the paper.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct QuotedDepth {
    /// Method as the paper names it.
    pub method: &'static str,
    /// abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3.
    pub values: [f64; 7],
}

/// A pose row quoted from the paper: (mean, std) on 09 and 10.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct QuotedPose {
    /// Method as the paper names it.
    pub method: &'static str,
    /// Sequence 09 (mean, std), metres.
    pub seq09: (f64, f64),
    /// Sequence 10 (mean, std), metres.
    pub seq10: (f64, f64),
}

/// The paper's row order and labels of the ablation (Tables 1 and 3).
pub const ABLATION_ROWS: [(&str, &str); 5] = [
    ("baseline", "Baseline"),
    ("cycle", "Baseline with cycled GAN"),
    ("robust", "Baseline with robust cycled GAN"),
    (
        "multitask",
        "Baseline with multi-task learning aided depth estimation module",
    ),
    ("complete", "Proposed complete method"),
];

/// Table 1 as printed in the paper (for comparison only).
pub const PAPER_TABLE1: [QuotedDepth; 5] = [
    QuotedDepth {
        method: "Baseline",
        values: [0.205, 1.392, 6.545, 0.310, 0.559, 0.627, 0.648],
    },
    QuotedDepth {
        method: "Baseline with cycled GAN",
        values: [0.187, 1.279, 5.891, 0.283, 0.575, 0.639, 0.661],
    },
    QuotedDepth {
        method: "Baseline with robust cycled GAN",
        values: [0.174, 1.185, 5.565, 0.265, 0.594, 0.652, 0.667],
    },
    QuotedDepth {
        method: "Baseline with multi-task learning aided depth estimation module",
        values: [0.168, 1.126, 5.472, 0.257, 0.601, 0.659, 0.672],
    },
    QuotedDepth {
        method: "Proposed complete method",
        values: [0.136, 0.933, 4.647, 0.232, 0.635, 0.667, 0.682],
    },
];

/// Table 2's other methods, quoted from the paper (not run here).
pub const PAPER_TABLE2: [QuotedDepth; 5] = [
    QuotedDepth {
        method: "SfMLearner [16]",
        values: [0.397, 2.226, 7.823, 0.369, 0.467, 0.611, 0.652],
    },
    QuotedDepth {
        method: "Vid2Depth [30]",
        values: [0.227, 1.413, 6.575, 0.325, 0.544, 0.623, 0.647],
    },
    QuotedDepth {
        method: "GeoNet [17]",
        values: [0.213, 1.407, 6.552, 0.321, 0.549, 0.620, 0.642],
    },
    QuotedDepth {
        method: "Zhan et al. [13]",
        values: [0.210, 1.398, 6.551, 0.315, 0.555, 0.618, 0.637],
    },
    QuotedDepth {
        method: "Proposed complete method (paper)",
        values: [0.136, 0.933, 4.647, 0.232, 0.635, 0.667, 0.682],
    },
];

/// Table 3 as printed in the paper (for comparison only).
pub const PAPER_TABLE3: [QuotedPose; 5] = [
    QuotedPose {
        method: "Baseline",
        seq09: (0.025, 0.015),
        seq10: (0.028, 0.016),
    },
    QuotedPose {
        method: "Baseline with cycled GAN",
        seq09: (0.021, 0.010),
        seq10: (0.023, 0.015),
    },
    QuotedPose {
        method: "Baseline with robust cycled GAN",
        seq09: (0.018, 0.0085),
        seq10: (0.019, 0.010),
    },
    QuotedPose {
        method: "Baseline with multi-task learning aided depth estimation module",
        seq09: (0.016, 0.0075),
        seq10: (0.018, 0.0090),
    },
    QuotedPose {
        method: "Proposed complete method",
        seq09: (0.011, 0.0050),
        seq10: (0.013, 0.0060),
    },
];

/// Table 4's other methods, quoted from the paper (not run here).
pub const PAPER_TABLE4: [QuotedPose; 5] = [
    QuotedPose {
        method: "SfMLearner [16]",
        seq09: (0.040, 0.020),
        seq10: (0.042, 0.022),
    },
    QuotedPose {
        method: "Vid2Depth [30]",
        seq09: (0.029, 0.016),
        seq10: (0.030, 0.018),
    },
    QuotedPose {
        method: "GeoNet [17]",
        seq09: (0.028, 0.014),
        seq10: (0.029, 0.016),
    },
    QuotedPose {
        method: "Zhan et al. [13]",
        seq09: (0.027, 0.012),
        seq10: (0.028, 0.014),
    },
    QuotedPose {
        method: "Proposed complete method (paper)",
        seq09: (0.011, 0.0050),
        seq10: (0.013, 0.0060),
    },
];

/// Marker on every quoted row.
pub const QUOTED: &str = "quoted from the paper, not run here";

/// The comparison presets, configurations of the same trainer measured here (`configs/<name>.toml`):
/// (config name, label). Their rows go in Tables 2 and 4, marked as measured, next to the quoted ones.
pub const COMPARISON_ROWS: [(&str, &str); 5] = [
    ("sfmlearner", "SfMLearner [16]"),
    ("monodepth2", "Monodepth2 (Godard et al., ICCV 2019)"),
    ("vid2depth", "Vid2Depth [30]"),
    ("geonet", "GeoNet [17] (depth and pose of its rigid stage)"),
    ("zhan", "Zhan et al. [13]"),
];

fn comparison_label(variant: &str) -> Option<&'static str> {
    COMPARISON_ROWS
        .iter()
        .find(|(k, _)| *k == variant)
        .map(|(_, l)| *l)
}

/// Suffix of the rows whose poses had their rotations refined at test time (`repro ablation
/// --refine-pose`).
pub const REFINED_SUFFIX: &str = " + rotation refinement";

/// Suffix of the rows scored with test-time flip averaging (`repro ablation --flip-average`).
pub const FLIP_SUFFIX: &str = " + flip average";

/// The comparison preset a refined row belongs to (`"vid2depth + rotation refinement"`).
fn refined_comparison(variant: &str) -> Option<&'static str> {
    variant
        .strip_suffix(REFINED_SUFFIX)
        .and_then(|v| COMPARISON_ROWS.iter().find(|(k, _)| *k == v))
        .map(|(k, _)| *k)
}

/// Label of a variant in the paper's words (the config name when it is not one of the five).
pub fn label(variant: &str) -> String {
    ABLATION_ROWS
        .iter()
        .find(|(k, _)| *k == variant)
        .map(|(_, l)| l.to_string())
        .unwrap_or_else(|| variant.to_string())
}

/// The inputs of the tables.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TableInputs {
    /// Where the numbers come from (data set, size, steps), printed under the tables.
    pub context: String,
    /// Depth cap in metres.
    pub cap: f64,
    /// Test sequences for Table 3 (paper: 09, 10).
    pub sequences: Vec<String>,
    /// Measured variants.
    pub results: Vec<VariantResult>,
    /// Extra measured rows (e.g. trivial baselines) printed below the ablation rows.
    pub extra: Vec<VariantResult>,
}

fn f3(x: f64) -> String {
    format!("{x:.3}")
}

/// The seven depth metrics in Table 1's column order: abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3.
pub fn depth_values(e: &fogvo_metrics::depth::DepthErrors) -> [f64; 7] {
    [e.abs_rel, e.sq_rel, e.rmse, e.rmse_log, e.a1, e.a2, e.a3]
}

fn depth_cells(d: &Outcome<DepthScores>) -> String {
    match d {
        Outcome::Ok(DepthScores { errors: e, .. }) => depth_values(e)
            .iter()
            .map(|v| f3(*v))
            .collect::<Vec<_>>()
            .join(" | "),
        Outcome::Failed(why) => {
            let mut cells = vec![format!(
                "failed: {}",
                why.replace('|', "/").replace('\n', " ")
            )];
            cells.extend(std::iter::repeat_n("-".to_string(), 6));
            cells.join(" | ")
        }
        Outcome::NotApplicable => ["-"; 7].join(" | "),
    }
}

fn pose_cell(p: &Outcome<BTreeMap<String, AteScore>>, seq: &str) -> String {
    match p {
        Outcome::Ok(m) => match m.get(seq) {
            Some(a) => format!("{:.4} ± {:.4}", a.mean, a.std),
            None => "not evaluated".into(),
        },
        Outcome::Failed(why) => format!("failed: {}", why.replace('|', "/").replace('\n', " ")),
        Outcome::NotApplicable => "-".into(),
    }
}

const DEPTH_HEADER: &str = "| Method | Cap | Abs Rel | Sq Rel | RMSE | RMSE log | δ < 1.25 | δ < 1.25² | δ < 1.25³ |\n|---|---|---|---|---|---|---|---|---|\n";

/// Renders the four tables as Markdown.
pub fn tables_markdown(inp: &TableInputs) -> String {
    let cap = format!("{:.0}m", inp.cap);
    let mut md = String::new();
    let find = |v: &str| inp.results.iter().find(|r| r.variant == v);
    let ordered: Vec<&VariantResult> = {
        let mut rows: Vec<&VariantResult> =
            ABLATION_ROWS.iter().filter_map(|(k, _)| find(k)).collect();
        rows.extend(inp.results.iter().filter(|r| {
            !ABLATION_ROWS.iter().any(|(k, _)| *k == r.variant)
                && comparison_label(&r.variant).is_none()
                && refined_comparison(&r.variant).is_none()
        }));
        rows
    };
    let comparisons: Vec<(&str, &VariantResult)> = COMPARISON_ROWS
        .iter()
        .filter_map(|(k, l)| find(k).map(|r| (*l, r)))
        .collect();
    let _ = writeln!(md, "# Tables 1-4 (measured here)\n\n{}\n", inp.context);
    let _ = writeln!(
        md,
        "## Table 1. Depth estimation, ablation (capped at {cap})\n"
    );
    md.push_str(DEPTH_HEADER);
    for r in ordered.iter().filter(|r| r.depth != Outcome::NotApplicable) {
        let _ = writeln!(
            md,
            "| {} | {cap} | {} |",
            label(&r.variant),
            depth_cells(&r.depth)
        );
    }
    for r in inp
        .extra
        .iter()
        .filter(|r| r.depth != Outcome::NotApplicable)
    {
        let _ = writeln!(
            md,
            "| {} (trivial baseline) | {cap} | {} |",
            r.variant,
            depth_cells(&r.depth)
        );
    }
    md.push('\n');

    let _ = writeln!(
        md,
        "## Table 2. Depth estimation by different methods (capped at {cap})\n"
    );
    md.push_str(DEPTH_HEADER);
    for q in PAPER_TABLE2.iter().take(4) {
        let cells: Vec<String> = q.values.iter().map(|v| f3(*v)).collect();
        let _ = writeln!(
            md,
            "| {} ({QUOTED}) | 50m | {} |",
            q.method,
            cells.join(" | ")
        );
    }
    for (l, r) in &comparisons {
        let _ = writeln!(
            md,
            "| {l} (measured here, configs/{}.toml) | {cap} | {} |",
            r.variant,
            depth_cells(&r.depth)
        );
    }
    match find("complete") {
        Some(r) => {
            let _ = writeln!(
                md,
                "| Proposed complete method (measured here) | {cap} | {} |",
                depth_cells(&r.depth)
            );
        }
        None => {
            let _ = writeln!(
                md,
                "| Proposed complete method (measured here) | {cap} | not run | - | - | - | - | - | - |"
            );
        }
    }
    md.push('\n');

    let seqs = &inp.sequences;
    let pose_header = |md: &mut String| {
        let _ = write!(md, "| Method |");
        for s in seqs {
            let _ = write!(md, " ATE on sequence {s} (m) |");
        }
        let _ = write!(md, "\n|---|");
        for _ in seqs {
            md.push_str("---|");
        }
        md.push('\n');
    };
    let _ = writeln!(
        md,
        "## Table 3. Pose estimation, ablation (5-frame snippet ATE, mean ± std)\n"
    );
    pose_header(&mut md);
    for r in &ordered {
        let cells: Vec<String> = seqs.iter().map(|s| pose_cell(&r.pose, s)).collect();
        let _ = writeln!(md, "| {} | {} |", label(&r.variant), cells.join(" | "));
    }
    for r in inp
        .extra
        .iter()
        .filter(|r| r.pose != Outcome::NotApplicable)
    {
        let cells: Vec<String> = seqs.iter().map(|s| pose_cell(&r.pose, s)).collect();
        let _ = writeln!(
            md,
            "| {} (trivial baseline) | {} |",
            r.variant,
            cells.join(" | ")
        );
    }
    md.push('\n');

    let _ = writeln!(
        md,
        "## Table 4. Pose estimation by different methods (5-frame snippet ATE, mean ± std)\n"
    );
    let _ = writeln!(
        md,
        "| Method | ATE on sequence 09 (m) | ATE on sequence 10 (m) |\n|---|---|---|"
    );
    for q in PAPER_TABLE4.iter().take(4) {
        let _ = writeln!(
            md,
            "| {} ({QUOTED}) | {:.3} ± {:.3} | {:.3} ± {:.3} |",
            q.method, q.seq09.0, q.seq09.1, q.seq10.0, q.seq10.1
        );
    }
    for (l, r) in &comparisons {
        let cells: Vec<String> = ["09", "10"].iter().map(|s| pose_cell(&r.pose, s)).collect();
        let _ = writeln!(
            md,
            "| {l} (measured here, configs/{}.toml) | {} |",
            r.variant,
            cells.join(" | ")
        );
        if let Some(refined) = inp
            .results
            .iter()
            .find(|x| refined_comparison(&x.variant) == Some(r.variant.as_str()))
        {
            let cells: Vec<String> = ["09", "10"]
                .iter()
                .map(|s| pose_cell(&refined.pose, s))
                .collect();
            let _ = writeln!(
                md,
                "| {l} (measured here, configs/{}.toml){REFINED_SUFFIX} | {} |",
                r.variant,
                cells.join(" | ")
            );
        }
    }
    let row = match find("complete") {
        Some(r) => ["09", "10"]
            .iter()
            .map(|s| pose_cell(&r.pose, s))
            .collect::<Vec<_>>()
            .join(" | "),
        None => "not run | not run".into(),
    };
    let _ = writeln!(md, "| Proposed complete method (measured here) | {row} |\n");

    trajectory_table(&mut md, &ordered, &inp.extra, seqs);

    let _ = writeln!(
        md,
        "## For comparison: the paper's own Tables 1 and 3 (foggy KITTI, {QUOTED})\n"
    );
    md.push_str(DEPTH_HEADER);
    for q in &PAPER_TABLE1 {
        let cells: Vec<String> = q.values.iter().map(|v| f3(*v)).collect();
        let _ = writeln!(md, "| {} | 50m | {} |", q.method, cells.join(" | "));
    }
    let _ = writeln!(
        md,
        "\n| Method | ATE on sequence 09 (m) | ATE on sequence 10 (m) |\n|---|---|---|"
    );
    for q in &PAPER_TABLE3 {
        let _ = writeln!(
            md,
            "| {} | {} ± {} | {} ± {} |",
            q.method, q.seq09.0, q.seq09.1, q.seq10.0, q.seq10.1
        );
    }
    md
}

/// Beyond the paper: full test trajectories (chained from non-overlapping 5-frame windows) after a
/// 7-DoF Umeyama alignment: ATE (RMSE of positions) and the mean frame-to-frame RPE, translation and
/// rotation. Left out when no row has trajectory metrics.
fn trajectory_table(
    md: &mut String,
    ordered: &[&VariantResult],
    extra: &[VariantResult],
    seqs: &[String],
) {
    let rows: Vec<(String, &VariantResult)> = ordered
        .iter()
        .map(|r| (label(&r.variant), *r))
        .chain(
            extra
                .iter()
                .filter(|r| r.pose != Outcome::NotApplicable)
                .map(|r| (format!("{} (trivial baseline)", r.variant), r)),
        )
        .filter(|(_, r)| !r.trajectory.is_empty())
        .collect();
    if rows.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "## Beyond the paper: full test trajectories (7-DoF aligned; ATE RMSE, mean frame-to-frame RPE)\n"
    );
    let _ = write!(md, "| Method |");
    for s in seqs {
        let _ = write!(md, " {s}: ATE (m) | {s}: RPE (m) | {s}: RPE (deg) |");
    }
    let _ = write!(md, "\n|---|");
    for _ in seqs {
        md.push_str("---|---|---|");
    }
    md.push('\n');
    for (name, r) in rows {
        let _ = write!(md, "| {name} |");
        for s in seqs {
            match r.trajectory.get(s) {
                Some(t) => {
                    let _ = write!(md, " {:.3} | {:.4} | {:.4} |", t.ate_m, t.rpe_m, t.rpe_deg);
                }
                None => md.push_str(" - | - | - |"),
            }
        }
        md.push('\n');
    }
    md.push('\n');
}

/// `tables.json`: the measured results plus the quoted rows, each marked.
pub fn tables_json(inp: &TableInputs) -> serde_json::Value {
    let quoted_depth: Vec<_> = PAPER_TABLE2
        .iter()
        .take(4)
        .map(|q| {
            serde_json::json!({"method": q.method, "source": QUOTED, "abs_rel": q.values[0], "sq_rel": q.values[1],
                "rmse": q.values[2], "rmse_log": q.values[3], "a1": q.values[4], "a2": q.values[5], "a3": q.values[6]})
        })
        .collect();
    let quoted_pose: Vec<_> = PAPER_TABLE4
        .iter()
        .take(4)
        .map(|q| {
            serde_json::json!({"method": q.method, "source": QUOTED,
                "09": {"mean": q.seq09.0, "std": q.seq09.1}, "10": {"mean": q.seq10.0, "std": q.seq10.1}})
        })
        .collect();
    let order: Vec<&str> = ABLATION_ROWS.iter().map(|(k, _)| *k).collect();
    serde_json::json!({
        "context": inp.context,
        "cap_m": inp.cap,
        "sequences": inp.sequences,
        "row_order": order,
        "table1_table3_measured": inp.results,
        "trivial_baselines": inp.extra,
        "table2_quoted": quoted_depth,
        "table4_quoted": quoted_pose,
        "paper_table1": PAPER_TABLE1,
        "paper_table3": PAPER_TABLE3,
    })
}

/// Writes `tables.md` and `tables.json` into `dir` (atomically).
pub fn write_tables(dir: &Path, inp: &TableInputs) -> Result<()> {
    write_atomic(&dir.join("tables.md"), tables_markdown(inp).as_bytes())?;
    write_atomic(
        &dir.join("tables.json"),
        serde_json::to_string_pretty(&tables_json(inp))?.as_bytes(),
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scores(x: f64) -> DepthScores {
        DepthScores {
            errors: fogvo_metrics::depth::DepthErrors {
                abs_rel: x,
                sq_rel: 1.0,
                rmse: 2.0,
                rmse_log: 0.3,
                a1: 0.5,
                a2: 0.6,
                a3: 0.7,
            },
            count: 3,
        }
    }

    #[test]
    fn comparison_presets_are_measured_rows_of_tables_2_and_4_only() {
        let pose = BTreeMap::from([(
            "09".to_string(),
            AteScore {
                mean: 0.0211,
                std: 0.0101,
                count: 5,
            },
        )]);
        let inp = TableInputs {
            context: "test".into(),
            cap: 50.0,
            sequences: vec!["09".into()],
            results: vec![
                VariantResult {
                    variant: "monodepth2".into(),
                    depth: Outcome::Ok(scores(0.222)),
                    pose: Outcome::Ok(pose.clone()),
                    trajectory: BTreeMap::new(),
                    seed: None,
                },
                // Its refined poses (`--refine-pose`) follow it in Table 4, not in Table 3.
                VariantResult {
                    variant: format!("monodepth2{REFINED_SUFFIX}"),
                    depth: Outcome::NotApplicable,
                    pose: Outcome::Ok(BTreeMap::from([(
                        "09".to_string(),
                        AteScore {
                            mean: 0.0177,
                            std: 0.0088,
                            count: 5,
                        },
                    )])),
                    trajectory: BTreeMap::new(),
                    seed: None,
                },
            ],
            extra: vec![],
        };
        let md = tables_markdown(&inp);
        let t2 = md
            .split("## Table 2")
            .nth(1)
            .unwrap()
            .split("## Table 3")
            .next()
            .unwrap();
        assert!(
            t2.contains("| Monodepth2 (Godard et al., ICCV 2019) (measured here, configs/monodepth2.toml) | 50m | 0.222 |"),
            "{t2}"
        );
        let t4 = md.split("## Table 4").nth(1).unwrap();
        assert!(
            t4.contains(
                "(measured here, configs/monodepth2.toml) | 0.0211 ± 0.0101 | not evaluated |"
            ),
            "{t4}"
        );
        let t1 = md.split("## Table 2").next().unwrap();
        let t3 = md
            .split("## Table 3")
            .nth(1)
            .unwrap()
            .split("## Table 4")
            .next()
            .unwrap();
        assert!(
            t4.contains(
                "(measured here, configs/monodepth2.toml) + rotation refinement | 0.0177 ± 0.0088 |"
            ),
            "{t4}"
        );
        assert!(
            !t1.contains("0.222") && !t3.contains("0.0211") && !t3.contains("0.0177"),
            "not an ablation row"
        );
    }

    #[test]
    fn failed_variant_is_shown_as_failed_and_rows_follow_the_paper_order() {
        let mut pose = BTreeMap::new();
        pose.insert(
            "09".to_string(),
            AteScore {
                mean: 0.0123,
                std: 0.0045,
                count: 10,
            },
        );
        let inp = TableInputs {
            context: "test".into(),
            cap: 50.0,
            sequences: vec!["09".into(), "10".into()],
            results: vec![
                VariantResult {
                    variant: "complete".into(),
                    depth: Outcome::Ok(scores(0.111)),
                    pose: Outcome::Ok(pose),
                    trajectory: BTreeMap::from([(
                        "09".to_string(),
                        TrajectoryMetrics {
                            t_err_pct: None,
                            r_err_deg_per_100m: None,
                            ate_m: 1.25,
                            rpe_m: 0.5,
                            rpe_deg: 0.125,
                        },
                    )]),
                    seed: Some(3),
                },
                VariantResult {
                    variant: "baseline".into(),
                    depth: Outcome::Failed("non-finite L_p at step 3".into()),
                    pose: Outcome::Failed("non-finite L_p at step 3".into()),
                    trajectory: BTreeMap::new(),
                    seed: None,
                },
            ],
            extra: vec![VariantResult {
                variant: "constant-velocity pose".into(),
                depth: Outcome::NotApplicable,
                pose: Outcome::Ok(BTreeMap::from([(
                    "09".to_string(),
                    AteScore {
                        mean: 0.5,
                        std: 0.25,
                        count: 3,
                    },
                )])),
                trajectory: BTreeMap::new(),
                seed: None,
            }],
        };
        let md = tables_markdown(&inp);
        let t3 = md.split("## Table 3").nth(1).unwrap();
        assert!(
            t3.contains(
                "| constant-velocity pose (trivial baseline) | 0.5000 ± 0.2500 | not evaluated |"
            ),
            "{t3}"
        );
        assert!(
            !md.split("## Table 2")
                .next()
                .unwrap()
                .contains("constant-velocity"),
            "not-applicable rows are left out"
        );
        let t1 = md.split("## Table 2").next().unwrap();
        let b = t1.find("| Baseline |").unwrap();
        let c = t1.find("| Proposed complete method |").unwrap();
        assert!(b < c, "paper order");
        assert!(t1.contains("failed: non-finite L_p at step 3"));
        assert!(t1.contains("0.111"));
        assert!(md.contains("0.0123 ± 0.0045"));
        assert!(md.contains("| 10 |") || md.contains("not evaluated"));
        assert!(md.contains(&format!("SfMLearner [16] ({QUOTED}) | 50m | 0.397")));
        assert!(md.contains(&format!("Zhan et al. [13] ({QUOTED}) | 0.027 ± 0.012")));
        let traj = md
            .split("## Beyond the paper: full test trajectories")
            .nth(1)
            .unwrap();
        let traj = traj.split("## ").next().unwrap();
        assert!(
            traj.contains("| Proposed complete method | 1.250 | 0.5000 | 0.1250 | - | - | - |"),
            "{traj}"
        );
        assert!(
            !traj.contains("| Baseline |"),
            "rows without trajectories are left out"
        );
        let js = tables_json(&inp);
        assert_eq!(
            js["table1_table3_measured"][1]["depth"]["failed"],
            "non-finite L_p at step 3"
        );
        assert_eq!(js["table2_quoted"][0]["source"], QUOTED);
    }
}
