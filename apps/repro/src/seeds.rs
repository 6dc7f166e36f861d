//! `repro seeds`: the paper's Tables 1 and 3 over several seeds, and the ordering of the variants
//! against a reference row, from the `tables.json` that `repro ablation` or `repro report` wrote for
//! each seed.
//!
//! Every row (a variant, or a variant's "+ flip average" / "+ rotation refinement" row) gets the mean
//! and the sample standard deviation over the seeds that measured it,
//! `mean = (1/n) sum_i x_i`, `std = sqrt(sum_i (x_i - mean)^2 / (n - 1))`. The ordering compares each row
//! with the reference row of the same kind (`baseline`, or `Baseline + flip average` for a flip row)
//! seed by seed: `d_s = x_s(row) - x_s(reference)` over the seeds both measured, reported as the mean
//! and sample standard deviation of `d_s`, beside how many seeds have `d_s <= 0` (the row at least as
//! good; for the δ accuracies, where higher is better, the sign is turned). Rows are paired by the
//! `seed` each row records; tables written before rows recorded it are paired through the run's
//! config when the run folder sits beside the `tables.json` (`repro ablation`'s layout).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::Deserialize;

use crate::fsutil::write_atomic;
use crate::report::{self, ABLATION_ROWS, FLIP_SUFFIX, Outcome, REFINED_SUFFIX, VariantResult};
use crate::train::config::TrainConfig;

/// `repro seeds` arguments.
#[derive(clap::Args, Debug)]
pub struct SeedsArgs {
    /// The `tables.json` of one seed's `repro ablation` or `repro report`, or the folder holding it
    /// (repeat the flag: one per seed; a file may hold several variants).
    #[arg(long = "tables", required = true)]
    pub tables: Vec<PathBuf>,
    /// Output folder for `seeds.md` and `seeds.json`.
    #[arg(long)]
    pub out: PathBuf,
    /// The config name of the row every other row is compared with.
    #[arg(long, default_value = "baseline")]
    pub reference: String,
}

/// The depth metrics in Table 1's order ([`report::depth_values`]): (key, column title, higher is better).
const DEPTH_METRICS: [(&str, &str, bool); 7] = [
    ("abs_rel", "Abs Rel", false),
    ("sq_rel", "Sq Rel", false),
    ("rmse", "RMSE", false),
    ("rmse_log", "RMSE log", false),
    ("a1", "δ < 1.25", true),
    ("a2", "δ < 1.25²", true),
    ("a3", "δ < 1.25³", true),
];

/// The part of a `tables.json` that this command reads.
#[derive(Debug, Deserialize)]
struct TablesFile {
    cap_m: f64,
    sequences: Vec<String>,
    table1_table3_measured: Vec<VariantResult>,
    #[serde(default)]
    trivial_baselines: Vec<VariantResult>,
}

/// One seed's values of one row: metric name -> value (`abs_rel`..`a3`, `ate_<seq>`).
#[derive(Debug, Clone, PartialEq)]
struct Sample {
    file: PathBuf,
    seed: Option<u64>,
    values: BTreeMap<String, f64>,
    failed: Option<String>,
}

/// Mean and sample standard deviation (`None` for one value) of `xs`.
fn mean_std(xs: &[f64]) -> (f64, Option<f64>) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let std = (xs.len() > 1)
        .then(|| (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    (mean, std)
}

/// A row's values by metric name (empty for a part that failed or does not apply).
fn row_values(r: &VariantResult) -> BTreeMap<String, f64> {
    let mut v = BTreeMap::new();
    if let Outcome::Ok(d) = &r.depth {
        for ((k, _, _), x) in DEPTH_METRICS.iter().zip(report::depth_values(&d.errors)) {
            v.insert(k.to_string(), x);
        }
    }
    if let Outcome::Ok(p) = &r.pose {
        for (s, a) in p {
            v.insert(format!("ate_{s}"), a.mean);
        }
    }
    v
}

/// Why a row has no numbers, if it failed.
fn row_failure(r: &VariantResult) -> Option<String> {
    match (&r.depth, &r.pose) {
        (Outcome::Failed(e), _) | (_, Outcome::Failed(e)) => Some(e.clone()),
        _ => None,
    }
}

/// The config name behind a row name ("Proposed complete method + flip average" -> "complete"),
/// and the row's suffix.
fn split_row(variant: &str) -> (String, &'static str) {
    for suffix in [FLIP_SUFFIX, REFINED_SUFFIX] {
        if let Some(base) = variant.strip_suffix(suffix) {
            let name = ABLATION_ROWS
                .iter()
                .find(|(_, l)| *l == base)
                .map(|(k, _)| k.to_string())
                .unwrap_or_else(|| base.to_string());
            return (name, suffix);
        }
    }
    (variant.to_string(), "")
}

/// The row's seed: recorded in the row, or read from `<dir>/<config name>/config.toml` beside the
/// tables (`repro ablation`'s layout).
fn seed_of(r: &VariantResult, dir: &Path) -> Option<u64> {
    r.seed.or_else(|| {
        let (name, _) = split_row(&r.variant);
        TrainConfig::of_run(&dir.join(name))
            .ok()
            .map(|c| c.run.seed)
    })
}

/// Everything read from the files: rows in first-seen order, the trivial baselines, the test setup.
struct Collected {
    rows: Vec<(String, Vec<Sample>)>,
    trivial: Vec<(String, BTreeMap<String, f64>)>,
    sequences: Vec<String>,
    cap: f64,
}

fn tables_path(p: &Path) -> PathBuf {
    if p.is_dir() {
        p.join("tables.json")
    } else {
        p.to_path_buf()
    }
}

/// Reads every file and checks that they measured the same test: the same sequences, cap and
/// trivial-baseline scores (which depend only on the test frames), and no seed twice for a row.
fn collect(paths: &[PathBuf]) -> Result<Collected> {
    let mut c = Collected {
        rows: Vec::new(),
        trivial: Vec::new(),
        sequences: Vec::new(),
        cap: 0.0,
    };
    let mut first: Option<PathBuf> = None;
    let mut trivial_from: Option<PathBuf> = None;
    for given in paths {
        let path = tables_path(given);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {} (--tables)", path.display()))?;
        let t: TablesFile = serde_json::from_str(&text).with_context(|| {
            format!(
                "{} is not a tables.json of repro ablation or repro report",
                path.display()
            )
        })?;
        match &first {
            None => {
                (c.sequences, c.cap) = (t.sequences.clone(), t.cap_m);
                first = Some(path.clone());
            }
            Some(f) if t.sequences != c.sequences || t.cap_m != c.cap => bail!(
                "{} has test sequences {:?} and cap {} m, {} has {:?} and {} m: the seeds must be scored on the same test",
                path.display(),
                t.sequences,
                t.cap_m,
                f.display(),
                c.sequences,
                c.cap
            ),
            Some(_) => {}
        }
        let trivial: Vec<_> = t
            .trivial_baselines
            .iter()
            .map(|r| (r.variant.clone(), row_values(r)))
            .collect();
        if !trivial.is_empty() {
            match &trivial_from {
                None => {
                    c.trivial = trivial;
                    trivial_from = Some(path.clone());
                }
                Some(f) => check_same_trivial(&c.trivial, &trivial, f, &path)?,
            }
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        for r in &t.table1_table3_measured {
            let sample = Sample {
                file: path.clone(),
                seed: seed_of(r, dir),
                values: row_values(r),
                failed: row_failure(r),
            };
            let at = match c.rows.iter().position(|(v, _)| *v == r.variant) {
                Some(i) => i,
                None => {
                    c.rows.push((r.variant.clone(), Vec::new()));
                    c.rows.len() - 1
                }
            };
            let samples = &mut c.rows[at].1;
            if let Some(dup) = samples
                .iter()
                .find(|s| s.seed.is_some() && s.seed == sample.seed)
            {
                bail!(
                    "row {:?} has seed {} in both {} and {}: give each seed once",
                    r.variant,
                    sample.seed.unwrap_or_default(),
                    dup.file.display(),
                    path.display()
                );
            }
            samples.push(sample);
        }
    }
    Ok(c)
}

fn check_same_trivial(
    a: &[(String, BTreeMap<String, f64>)],
    b: &[(String, BTreeMap<String, f64>)],
    fa: &Path,
    fb: &Path,
) -> Result<()> {
    for (name, va) in a {
        let Some((_, vb)) = b.iter().find(|(n, _)| n == name) else {
            continue;
        };
        for (k, x) in va {
            if let Some(y) = vb.get(k)
                && (x - y).abs() > 1e-9 * x.abs().max(1e-9)
            {
                bail!(
                    "{name} scores {k} = {x} in {} but {y} in {}: the seeds were scored on different test frames",
                    fa.display(),
                    fb.display()
                );
            }
        }
    }
    Ok(())
}

/// The metric keys of the tables: the depth metrics, then `ate_<seq>`.
fn metric_keys(sequences: &[String]) -> Vec<Metric> {
    DEPTH_METRICS
        .iter()
        .map(|(k, t, hi)| (k.to_string(), t.to_string(), *hi))
        .chain(
            sequences
                .iter()
                .map(|s| (format!("ate_{s}"), format!("ATE {s}"), false)),
        )
        .collect()
}

/// The values of `key` over the samples that have it, with their seeds.
fn values_of<'a>(
    samples: &'a [Sample],
    key: &'a str,
) -> impl Iterator<Item = (Option<u64>, f64)> + 'a {
    samples
        .iter()
        .filter_map(move |s| s.values.get(key).map(|x| (s.seed, *x)))
}

fn stat_json(xs: &[f64]) -> serde_json::Value {
    let (m, s) = mean_std(xs);
    serde_json::json!({"mean": m, "std": s, "n": xs.len()})
}

fn cell(xs: &[f64], digits: usize) -> String {
    match mean_std(xs) {
        (_, _) if xs.is_empty() => "-".into(),
        (m, Some(s)) => format!("{m:.digits$} ± {s:.digits$}"),
        (m, None) => format!("{m:.digits$} (one seed)"),
    }
}

fn seeds_cell(samples: &[Sample]) -> String {
    let mut known: Vec<u64> = samples.iter().filter_map(|s| s.seed).collect();
    known.sort_unstable();
    let unknown = samples.iter().filter(|s| s.seed.is_none()).count();
    let failed = samples.iter().filter(|s| s.failed.is_some()).count();
    let mut out = seed_list(&known);
    if unknown > 0 {
        let _ = write!(
            out,
            "{}{unknown} unknown",
            if out.is_empty() { "" } else { "; " }
        );
    }
    if failed > 0 {
        let _ = write!(out, " ({failed} failed)");
    }
    out
}

/// The reference row of `row` (the same kind of row of the reference config), if present.
fn reference_of<'a>(
    row: &str,
    reference: &str,
    rows: &'a [(String, Vec<Sample>)],
) -> Option<&'a (String, Vec<Sample>)> {
    let (_, suffix) = split_row(row);
    let key = if suffix.is_empty() {
        reference.to_string()
    } else {
        format!("{}{suffix}", report::label(reference))
    };
    rows.iter().find(|(v, _)| *v == key && v != row)
}

/// Seed-paired differences `row - reference` of `key` (turned for higher-is-better metrics).
fn paired(a: &[Sample], b: &[Sample], key: &str, higher_better: bool) -> Vec<(u64, f64)> {
    let sign = if higher_better { -1.0 } else { 1.0 };
    let mut d: Vec<(u64, f64)> = values_of(a, key)
        .filter_map(|(s, x)| {
            let s = s?;
            values_of(b, key)
                .find(|(t, _)| *t == Some(s))
                .map(|(_, y)| (s, sign * (x - y)))
        })
        .collect();
    d.sort_by_key(|(s, _)| *s);
    d
}

/// A metric: (key, column title, higher is better).
type Metric = (String, String, bool);

/// The headline metrics (AbsRel and the ATEs), which the ratios and the ordering report.
fn is_headline((k, _, _): &Metric) -> bool {
    k == "abs_rel" || k.starts_with("ate_")
}

/// "0, 1, 2".
fn seed_list<'a>(seeds: impl IntoIterator<Item = &'a u64>) -> String {
    seeds
        .into_iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The values of `key` over the samples that have it.
fn xs(samples: &[Sample], key: &str) -> Vec<f64> {
    values_of(samples, key).map(|(_, x)| x).collect()
}

/// One table over seeds: a row per row name that has any of `keys`, each cell mean ± std.
fn table_md(md: &mut String, title: &str, c: &Collected, keys: &[Metric], digits: usize) {
    let _ = write!(md, "\n## {title}\n\n| Method | seeds |");
    for (_, t, _) in keys {
        let _ = write!(md, " {t} |");
    }
    let _ = writeln!(md, "\n|---|---|{}", "---|".repeat(keys.len()));
    let has_any = |s: &[Sample]| {
        s.iter()
            .any(|x| keys.iter().any(|(k, _, _)| x.values.contains_key(k)))
    };
    for (row, samples) in c.rows.iter().filter(|(_, s)| has_any(s)) {
        let _ = write!(md, "| {} | {} |", report::label(row), seeds_cell(samples));
        for (k, _, _) in keys {
            let _ = write!(md, " {} |", cell(&xs(samples, k), digits));
        }
        md.push('\n');
    }
}

/// Each row's mean as a multiple of the trivial baselines' score (per-row prior, constant velocity).
fn ratios_md(md: &mut String, c: &Collected, keys: &[Metric]) {
    let trivial_of = |k: &str| c.trivial.iter().find_map(|(_, v)| v.get(k).copied());
    let ratio_keys: Vec<_> = keys
        .iter()
        .filter(|m| is_headline(m))
        .filter_map(|(k, t, _)| trivial_of(k).map(|x| (k, t, x)))
        .collect();
    if ratio_keys.is_empty() {
        return;
    }
    let _ = write!(
        md,
        "\n## Against the trivial baselines (mean over seeds / trivial score)\n\n| Method |"
    );
    for (_, t, x) in &ratio_keys {
        let _ = write!(md, " {t} (trivial {x:.4}) |");
    }
    let _ = writeln!(md, "\n|---|{}", "---|".repeat(ratio_keys.len()));
    for (row, samples) in &c.rows {
        let _ = write!(md, "| {} |", report::label(row));
        for (k, _, x) in &ratio_keys {
            let v = xs(samples, k);
            let _ = match v.is_empty() {
                true => write!(md, " - |"),
                false => write!(md, " {:.2}x |", mean_std(&v).0 / x),
            };
        }
        md.push('\n');
    }
}

/// One row against its reference, seed by seed: its Markdown cells and its JSON entry.
fn ordering_row(
    row: &str,
    samples: &[Sample],
    (ref_row, ref_samples): (&str, &[Sample]),
    keys: &[&Metric],
) -> (String, serde_json::Value) {
    let mut seeds = std::collections::BTreeSet::new();
    let mut cells = String::new();
    let mut js = serde_json::Map::new();
    for (k, t, hi) in keys {
        let d = paired(samples, ref_samples, k, *hi);
        if d.is_empty() {
            cells.push_str(" - | - |");
            continue;
        }
        seeds.extend(d.iter().map(|(s, _)| *s));
        let diffs: Vec<f64> = d.iter().map(|(_, x)| *x).collect();
        let better = diffs.iter().filter(|x| **x <= 0.0).count();
        let digits = if k.starts_with("ate_") { 4 } else { 3 };
        let _ = write!(
            cells,
            " {} | {better} of {} |",
            signed(&diffs, digits),
            diffs.len()
        );
        js.insert(
            k.clone(),
            serde_json::json!({"diff": stat_json(&diffs), "at_least_as_good": better, "title": t}),
        );
    }
    let paired_seeds = match seeds.is_empty() {
        true => "none (seeds unknown)".to_string(),
        false => seed_list(&seeds),
    };
    let md = format!(
        "| {} | {} | {paired_seeds} |{cells}\n",
        report::label(row),
        report::label(ref_row)
    );
    let json =
        serde_json::json!({"row": row, "reference": ref_row, "paired_seeds": seeds, "metrics": js});
    (md, json)
}

/// The ordering section: every row that has a reference row, against it.
fn ordering_md(
    md: &mut String,
    c: &Collected,
    keys: &[Metric],
    reference: &str,
) -> Vec<serde_json::Value> {
    let keys: Vec<&Metric> = keys.iter().filter(|m| is_headline(m)).collect();
    let _ = writeln!(
        md,
        "\n## Ordering against {} (paired by seed)\n\nΔ = row − reference over the seeds both measured (mean ± sample std of the per-seed differences); negative is better. \"at least as good\" counts the seeds with Δ ≤ 0.\n",
        report::label(reference)
    );
    let pairs: Vec<_> = c
        .rows
        .iter()
        .filter_map(|(row, s)| reference_of(row, reference, &c.rows).map(|r| (row, s, r)))
        .collect();
    if pairs.is_empty() {
        let _ = writeln!(
            md,
            "No row has a reference row here (`{reference}`, or its \"+ flip average\" / \"+ rotation refinement\" row): nothing to order. `--reference` names another config."
        );
        return Vec::new();
    }
    let _ = write!(md, "| Method | reference | paired seeds |");
    for (_, t, _) in &keys {
        let _ = write!(md, " Δ {t} | at least as good ({t}) |");
    }
    let _ = writeln!(md, "\n|---|---|---|{}", "---|---|".repeat(keys.len()));
    let mut out = Vec::new();
    for (row, samples, (ref_row, ref_samples)) in pairs {
        let (line, json) = ordering_row(row, samples, (ref_row, ref_samples), &keys);
        md.push_str(&line);
        out.push(json);
    }
    out
}

/// `seeds.json`: every row's statistics, the trivial baselines and the ordering.
fn seeds_json(
    a: &SeedsArgs,
    c: &Collected,
    keys: &[Metric],
    ordering: Vec<serde_json::Value>,
) -> serde_json::Value {
    let rows: Vec<_> = c
        .rows
        .iter()
        .map(|(row, samples)| {
            let stats: serde_json::Map<_, _> = keys
                .iter()
                .filter(|(k, _, _)| !xs(samples, k).is_empty())
                .map(|(k, _, _)| (k.clone(), stat_json(&xs(samples, k))))
                .collect();
            serde_json::json!({
                "row": row,
                "label": report::label(row),
                "seeds": samples.iter().map(|s| s.seed).collect::<Vec<_>>(),
                "files": samples.iter().map(|s| s.file.display().to_string()).collect::<Vec<_>>(),
                "failed": samples.iter().filter_map(|s| s.failed.clone()).collect::<Vec<_>>(),
                "stats": stats,
            })
        })
        .collect();
    serde_json::json!({
        "tables": a.tables.iter().map(|p| tables_path(p).display().to_string()).collect::<Vec<_>>(),
        "sequences": c.sequences,
        "cap_m": c.cap,
        "reference": a.reference,
        "rows": rows,
        "trivial_baselines": c.trivial.iter().map(|(n, v)| serde_json::json!({"row": n, "values": v})).collect::<Vec<_>>(),
        "ordering": ordering,
    })
}

/// Writes `seeds.md` and `seeds.json` into `a.out`; returns the Markdown.
pub fn run(a: &SeedsArgs) -> Result<String> {
    let c = collect(&a.tables)?;
    let keys = metric_keys(&c.sequences);
    let files: Vec<_> = a
        .tables
        .iter()
        .map(|p| format!("`{}`", tables_path(p).display()))
        .collect();
    let mut md = format!(
        "# Over seeds\n\nFrom {} tables ({}). Test sequences {}, depth cap {} m. Each cell is the mean ± the sample standard deviation (n − 1) over the seeds that measured the row.\n",
        a.tables.len(),
        files.join(", "),
        c.sequences.join(", "),
        c.cap
    );
    table_md(&mut md, "Table 1 over seeds (depth)", &c, &keys[..7], 3);
    table_md(
        &mut md,
        "Table 3 over seeds (5-frame snippet ATE, m)",
        &c,
        &keys[7..],
        4,
    );
    ratios_md(&mut md, &c, &keys);
    let ordering = ordering_md(&mut md, &c, &keys, &a.reference);
    let json = seeds_json(a, &c, &keys, ordering);
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    write_atomic(&a.out.join("seeds.md"), md.as_bytes())?;
    write_atomic(
        &a.out.join("seeds.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    Ok(md)
}

/// "+0.0063 ± 0.0040" (one difference: "+0.0063").
fn signed(xs: &[f64], digits: usize) -> String {
    match mean_std(xs) {
        (m, Some(s)) => format!("{m:+.digits$} ± {s:.digits$}"),
        (m, None) => format!("{m:+.digits$}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::{AteScore, DepthScores, TableInputs};
    use crate::train::rundir::RunDir;

    fn row(variant: &str, seed: Option<u64>, abs_rel: f64, ate: [f64; 2]) -> VariantResult {
        VariantResult {
            variant: variant.into(),
            depth: Outcome::Ok(DepthScores {
                errors: fogvo_metrics::depth::DepthErrors {
                    abs_rel,
                    sq_rel: 1.0,
                    rmse: 2.0,
                    rmse_log: 0.3,
                    a1: 0.5 + abs_rel,
                    a2: 0.8,
                    a3: 0.9,
                },
                count: 7,
            }),
            pose: Outcome::Ok(BTreeMap::from([
                (
                    "09".to_string(),
                    AteScore {
                        mean: ate[0],
                        std: 0.01,
                        count: 3,
                    },
                ),
                (
                    "10".to_string(),
                    AteScore {
                        mean: ate[1],
                        std: 0.01,
                        count: 3,
                    },
                ),
            ])),
            trajectory: BTreeMap::new(),
            seed,
        }
    }

    fn write(dir: &Path, name: &str, results: Vec<VariantResult>, cv: Option<f64>) -> PathBuf {
        let extra = cv
            .map(|x| {
                vec![VariantResult {
                    variant: "constant-velocity pose".into(),
                    depth: Outcome::NotApplicable,
                    pose: Outcome::Ok(BTreeMap::from([
                        (
                            "09".to_string(),
                            AteScore {
                                mean: x,
                                std: 0.02,
                                count: 3,
                            },
                        ),
                        (
                            "10".to_string(),
                            AteScore {
                                mean: 0.0237,
                                std: 0.02,
                                count: 3,
                            },
                        ),
                    ])),
                    trajectory: BTreeMap::new(),
                    seed: None,
                }]
            })
            .unwrap_or_default();
        let inp = TableInputs {
            context: "test".into(),
            cap: 50.0,
            sequences: vec!["09".into(), "10".into()],
            results,
            extra,
        };
        let d = dir.join(name);
        std::fs::create_dir_all(&d).unwrap();
        report::write_tables(&d, &inp).unwrap();
        d
    }

    #[test]
    fn mean_std_is_the_sample_statistic() {
        let (m, s) = mean_std(&[0.262, 0.248, 0.245]);
        assert!((m - 0.251_666_666_666_666_7).abs() < 1e-12);
        // Python's statistics.stdev([0.262, 0.248, 0.245]) (n - 1 in the denominator).
        assert!(
            (s.unwrap() - 0.009_073_771_725_877_474).abs() < 1e-15,
            "{s:?}"
        );
        assert_eq!(mean_std(&[0.3]), (0.3, None));
    }

    /// Three seeds of a baseline and a complete method (one of them in the same file as a
    /// baseline), with flip rows: the means, the stds, the seed-paired differences and the counts.
    #[test]
    fn seeds_tables_pair_rows_by_seed_and_compare_like_rows() {
        let dir = tempfile::tempdir().unwrap();
        let flip = |v: &str| format!("{}{FLIP_SUFFIX}", report::label(v));
        let t: Vec<PathBuf> = vec![
            write(
                dir.path(),
                "b0",
                vec![
                    row("baseline", Some(0), 0.26, [0.018, 0.015]),
                    row(&flip("baseline"), Some(0), 0.25, [0.017, 0.014]),
                ],
                Some(0.0323),
            ),
            write(
                dir.path(),
                "b1",
                vec![row("baseline", Some(1), 0.24, [0.020, 0.016])],
                None,
            ),
            // Seed 2 of both in one file; the complete rows of seeds 0 and 1 in their own files.
            write(
                dir.path(),
                "x2",
                vec![
                    row("complete", Some(2), 0.25, [0.028, 0.020]),
                    row("baseline", Some(2), 0.25, [0.019, 0.015]),
                ],
                Some(0.0323),
            ),
            write(
                dir.path(),
                "c0",
                vec![
                    row("complete", Some(0), 0.31, [0.021, 0.016]),
                    row(&flip("complete"), Some(0), 0.30, [0.020, 0.0145]),
                ],
                None,
            ),
            write(
                dir.path(),
                "c1",
                vec![row("complete", Some(1), 0.25, [0.027, 0.019])],
                None,
            ),
        ];
        let out = dir.path().join("out");
        let md = run(&SeedsArgs {
            tables: t,
            out: out.clone(),
            reference: "baseline".into(),
        })
        .unwrap();
        let j: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("seeds.json")).unwrap()).unwrap();
        let rows = j["rows"].as_array().unwrap();
        let base = rows.iter().find(|r| r["row"] == "baseline").unwrap();
        assert_eq!(base["stats"]["ate_09"]["n"], 3);
        assert!((base["stats"]["ate_09"]["mean"].as_f64().unwrap() - 0.019).abs() < 1e-12);
        assert!((base["stats"]["ate_09"]["std"].as_f64().unwrap() - 0.001).abs() < 1e-12);
        let ord = j["ordering"].as_array().unwrap();
        let comp = ord.iter().find(|o| o["row"] == "complete").unwrap();
        assert_eq!(comp["reference"], "baseline");
        assert_eq!(comp["paired_seeds"], serde_json::json!([0, 1, 2]));
        // ATE 09 differences: +0.003, +0.007, +0.009 (mean 0.006 1/3, std 0.00306), none at least as good.
        let d09 = &comp["metrics"]["ate_09"];
        assert!(
            (d09["diff"]["mean"].as_f64().unwrap() - 0.019 / 3.0).abs() < 1e-12,
            "{d09}"
        );
        assert!(
            (d09["diff"]["std"].as_f64().unwrap() - (0.0000186666666f64 / 2.0).sqrt()).abs() < 1e-6,
            "{d09}"
        );
        assert_eq!(d09["at_least_as_good"], 0);
        // AbsRel differences: +0.05, +0.01, 0.0: one seed at least as good.
        assert_eq!(comp["metrics"]["abs_rel"]["at_least_as_good"], 1);
        // The flip row of the complete method is compared with the baseline's flip row (seed 0 only).
        let cf = ord.iter().find(|o| o["row"] == flip("complete")).unwrap();
        assert_eq!(cf["reference"], flip("baseline"));
        assert_eq!(cf["paired_seeds"], serde_json::json!([0]));
        assert!((cf["metrics"]["ate_10"]["diff"]["mean"].as_f64().unwrap() - 0.0005).abs() < 1e-12);
        assert!(
            md.contains("| Proposed complete method | 0, 1, 2 | 0.270 ± 0.035 |"),
            "{md}"
        );
        assert!(
            md.contains("| Baseline | 0, 1, 2 | 0.0190 ± 0.0010 | 0.0153 ± 0.0006 |"),
            "{md}"
        );
        // ATE 09 against constant velocity (0.0323): 0.019 / 0.0323 = 0.59x.
        assert!(
            md.contains("ATE 09 (trivial 0.0323)") && md.contains("| Baseline | 0.59x |"),
            "{md}"
        );
        assert!(md.contains("| +0.0063 ± 0.0031 | 0 of 3 |"), "{md}");
        // A reference that no table has: the tables, and a line instead of an ordering.
        let md = run(&SeedsArgs {
            tables: vec![dir.path().join("c0"), dir.path().join("c1")],
            out: out.clone(),
            reference: "cycle".into(),
        })
        .unwrap();
        assert!(
            md.contains("| Proposed complete method | 0, 1 | 0.280 ± 0.042 |"),
            "{md}"
        );
        assert!(
            md.contains("nothing to order") && !md.contains("| Method | reference |"),
            "{md}"
        );
    }

    #[test]
    fn seeds_refuses_duplicates_other_tests_and_unreadable_files() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let a = write(
            dir.path(),
            "a",
            vec![row("baseline", Some(0), 0.26, [0.018, 0.015])],
            Some(0.0323),
        );
        let b = write(
            dir.path(),
            "b",
            vec![row("baseline", Some(0), 0.25, [0.019, 0.016])],
            None,
        );
        let go = |t: Vec<PathBuf>| {
            run(&SeedsArgs {
                tables: t,
                out: out.clone(),
                reference: "baseline".into(),
            })
            .unwrap_err()
            .to_string()
        };
        let e = go(vec![a.clone(), b.clone()]);
        assert!(
            e.contains("seed 0") && e.contains("give each seed once"),
            "{e}"
        );
        let c = write(
            dir.path(),
            "c",
            vec![row("baseline", Some(1), 0.25, [0.019, 0.016])],
            Some(0.0318),
        );
        let e = go(vec![a.clone(), c]);
        assert!(
            e.contains("different test frames") && e.contains("0.0318"),
            "{e}"
        );
        std::fs::write(dir.path().join("bad.json"), "{\"cap_m\": 50}").unwrap();
        let e = format!(
            "{:#}",
            run(&SeedsArgs {
                tables: vec![a.clone(), dir.path().join("bad.json")],
                out: out.clone(),
                reference: "baseline".into()
            })
            .unwrap_err()
        );
        assert!(
            e.contains("bad.json") && e.contains("not a tables.json"),
            "{e}"
        );
        let e = format!(
            "{:#}",
            run(&SeedsArgs {
                tables: vec![dir.path().join("none")],
                out,
                reference: "baseline".into()
            })
            .unwrap_err()
        );
        assert!(e.contains("none/tables.json") || e.contains("none"), "{e}");
        assert!(
            !dir.path().join("out").join("seeds.md").exists(),
            "nothing written on an error"
        );
    }

    /// Tables written before rows recorded their seed: the seed comes from the run folder beside them.
    #[test]
    fn seed_of_an_old_row_comes_from_the_run_config_beside_the_tables() {
        let dir = tempfile::tempdir().unwrap();
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let mut cfg = TrainConfig::load(&configs.join("baseline.toml")).unwrap();
        cfg.run.seed = 7;
        let run = dir.path().join("baseline");
        std::fs::create_dir_all(&run).unwrap();
        let rd = RunDir::create(&run).unwrap();
        write_atomic(&rd.config(), cfg.to_toml_string().unwrap().as_bytes()).unwrap();
        let r = row(&format!("Baseline{FLIP_SUFFIX}"), None, 0.2, [0.01, 0.01]);
        assert_eq!(seed_of(&r, dir.path()), Some(7));
        assert_eq!(
            seed_of(&row("baseline", None, 0.2, [0.01, 0.01]), dir.path()),
            Some(7)
        );
        assert_eq!(
            seed_of(&row("complete", None, 0.2, [0.01, 0.01]), dir.path()),
            None
        );
    }
}
