use std::path::{Path, PathBuf};

use clap::Parser;

use super::common::fixture;
use crate::cli::{EvalCommand, run_with_output};

#[derive(Parser, Debug)]
struct TestCli {
    #[command(subcommand)]
    command: EvalCommand,
}

fn parse(args: &[&str]) -> EvalCommand {
    let mut all = vec!["fogvo-eval"];
    all.extend_from_slice(args);
    TestCli::try_parse_from(all).unwrap().command
}

fn run_ok(args: &[&str]) -> String {
    let mut out = Vec::new();
    run_with_output(&parse(args), &mut out).unwrap();
    String::from_utf8(out).unwrap()
}

fn run_err(args: &[&str]) -> String {
    let mut out = Vec::new();
    let e = run_with_output(&parse(args), &mut out)
        .unwrap_err()
        .to_string();
    assert!(out.is_empty(), "nothing is printed on error");
    e
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

#[test]
fn eval_traj_json_keys_and_values() {
    let gt = s(&fixture("odometry/poses/09.txt"));
    let pred = s(&fixture("kitti_odom_eval_example_0/09.txt"));
    let text = run_ok(&[
        "eval-traj",
        "--gt",
        &gt,
        "--pred",
        &pred,
        "--align",
        "7dof",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let obj = v.as_object().unwrap();
    let keys: Vec<&str> = obj.keys().map(String::as_str).collect();
    assert_eq!(keys.len(), 5);
    for k in [
        "t_err_pct",
        "r_err_deg_per_100m",
        "ate_m",
        "rpe_m",
        "rpe_deg",
    ] {
        assert!(obj.contains_key(k), "{k} in {text}");
    }
    assert!((obj["t_err_pct"].as_f64().unwrap() - 2.884112511407129).abs() < 1e-9);
    assert!((obj["ate_m"].as_f64().unwrap() - 8.38661922878607).abs() < 1e-8);
    // Table form.
    let table = run_ok(&[
        "eval-traj",
        "--gt",
        &gt,
        "--pred",
        &pred,
        "--align",
        "scale_7dof",
    ]);
    assert!(
        table.contains("Translational error (%)        2.884113"),
        "{table}"
    );
    assert!(
        table.contains("alignment scale_7dof, 1589 predicted frames, 950 segments"),
        "{table}"
    );
    // Every alignment name parses.
    for a in ["7dof", "6dof", "scale", "scale_7dof", "none"] {
        run_ok(&[
            "eval-traj",
            "--gt",
            &gt,
            "--pred",
            &pred,
            "--align",
            a,
            "--json",
        ]);
    }
}

#[test]
fn eval_traj_bad_input_names_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let gt = s(&fixture("odometry/poses/10.txt"));
    let bad = dir.path().join("bad.txt");
    std::fs::write(&bad, "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n").unwrap();
    let e = run_err(&["eval-traj", "--gt", &gt, "--pred", &s(&bad), "--json"]);
    assert_eq!(
        e,
        format!(
            "{}:2: expected 12 (as on line 1) numbers, found 11",
            bad.display()
        )
    );
    std::fs::write(&bad, "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 nan 0 0 0 0 1 0\n").unwrap();
    let e = run_err(&["eval-traj", "--gt", &gt, "--pred", &s(&bad)]);
    assert!(
        e.ends_with("bad.txt:2: column 6: value \"nan\" is not finite"),
        "{e}"
    );
    let e = run_err(&["eval-traj", "--gt", "/no/such/gt.txt", "--pred", &s(&bad)]);
    assert!(e.starts_with("/no/such/gt.txt: "), "{e}");
}

#[test]
fn snippets_then_eval_snippets() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("gt5");
    let msg = run_ok(&[
        "snippets",
        "--poses",
        &s(&fixture("odometry/poses/10.txt")),
        "--times",
        &s(&fixture("odometry/times/10.txt")),
        "--length",
        "5",
        "--out",
        &s(&out),
    ]);
    assert!(msg.starts_with("wrote 1197 snippets of 5 frames"), "{msg}");
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 1197);
    // A prediction: the ground truth with every position doubled and jittered on the last frame.
    let pred = dir.path().join("pred");
    std::fs::create_dir_all(&pred).unwrap();
    for name in ["000000.txt", "000500.txt"] {
        let text = std::fs::read_to_string(out.join(name)).unwrap();
        let lines: Vec<String> = text
            .lines()
            .enumerate()
            .map(|(i, l)| {
                let mut v: Vec<f64> = l.split(' ').map(|t| t.parse().unwrap()).collect();
                for x in &mut v[1..4] {
                    *x *= 2.0;
                }
                if i == 4 {
                    v[1] += 0.3;
                }
                v.iter()
                    .map(|x| format!("{x}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .collect();
        std::fs::write(pred.join(name), lines.join("\n")).unwrap();
    }
    let text = run_ok(&[
        "eval-snippets",
        "--gt",
        &s(&out),
        "--pred",
        &s(&pred),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v.as_object().unwrap().len(), 3);
    assert_eq!(v["count"].as_u64(), Some(2));
    let mean = v["mean"].as_f64().unwrap();
    assert!(mean > 0.0 && mean < 0.1, "{text}");
    assert!(v["std"].as_f64().unwrap() >= 0.0);
    let table = run_ok(&["eval-snippets", "--gt", &s(&out), "--pred", &s(&pred)]);
    assert!(
        table.contains("(2 snippets)") && table.contains("mean (m)"),
        "{table}"
    );
    // Bad times file: error naming file and line, and no output directory is created.
    let bad_times = dir.path().join("times.txt");
    std::fs::write(&bad_times, "0\n0.1\nx\n").unwrap();
    let out2: PathBuf = dir.path().join("never");
    let e = run_err(&[
        "snippets",
        "--poses",
        &s(&fixture("odometry/poses/10.txt")),
        "--times",
        &s(&bad_times),
        "--out",
        &s(&out2),
    ]);
    assert!(
        e.ends_with("times.txt:3: column 1: cannot parse \"x\" as a number"),
        "{e}"
    );
    assert!(!out2.exists());
}

#[test]
fn eval_depth_json_and_flags() {
    use crate::depth::{DepthMap, write_depth_png};
    let dir = tempfile::tempdir().unwrap();
    let (g, p) = (dir.path().join("g"), dir.path().join("p"));
    std::fs::create_dir_all(&g).unwrap();
    std::fs::create_dir_all(&p).unwrap();
    let gt = DepthMap::new(4, 1, vec![2.0, 4.0, 8.0, 0.0]).unwrap();
    let pred = DepthMap::new(4, 1, vec![1.0, 2.0, 4.0, 3.0]).unwrap();
    write_depth_png(&g.join("a.png"), &gt).unwrap();
    write_depth_png(&p.join("a.png"), &pred).unwrap();
    let text = run_ok(&[
        "eval-depth",
        "--gt",
        &s(&g),
        "--pred",
        &s(&p),
        "--crop",
        "none",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let obj = v.as_object().unwrap();
    assert_eq!(obj.len(), 8);
    for k in [
        "abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3", "count",
    ] {
        assert!(obj.contains_key(k), "{k}");
    }
    // Median scaling makes pred exact (ratio 2).
    assert_eq!(v["abs_rel"].as_f64(), Some(0.0));
    assert_eq!(v["count"].as_u64(), Some(1));
    let text = run_ok(&[
        "eval-depth",
        "--gt",
        &s(&g),
        "--pred",
        &s(&p),
        "--crop",
        "none",
        "--no-median-scaling",
        "--cap",
        "80",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!((v["abs_rel"].as_f64().unwrap() - 0.5).abs() < 1e-12);
    let table = run_ok(&[
        "eval-depth",
        "--gt",
        &s(&g),
        "--pred",
        &s(&p),
        "--crop",
        "none",
    ]);
    assert!(
        table.contains("abs_rel") && table.contains("1 images"),
        "{table}"
    );
    // Garg crop on a 4x1 image leaves no row: the error names the image.
    let e = run_err(&["eval-depth", "--gt", &s(&g), "--pred", &s(&p)]);
    assert!(e.contains("a.png: no valid ground-truth pixel"), "{e}");
    // Size mismatch names both files.
    write_depth_png(
        &p.join("a.png"),
        &DepthMap::new(2, 2, vec![1.0; 4]).unwrap(),
    )
    .unwrap();
    let e = run_err(&[
        "eval-depth",
        "--gt",
        &s(&g),
        "--pred",
        &s(&p),
        "--crop",
        "none",
    ]);
    assert!(
        e.contains("p/a.png: size 2x2 differs from the ground truth") && e.contains("(4x1)"),
        "{e}"
    );
}

#[test]
fn defaults_follow_the_interface() {
    match parse(&["eval-depth", "--gt", "a", "--pred", "b"]) {
        EvalCommand::EvalDepth(a) => {
            assert_eq!(a.cap, 50.0);
            assert_eq!(a.crop, crate::depth::Crop::Garg);
            assert!(!a.no_median_scaling && !a.json);
        }
        other => panic!("{other:?}"),
    }
    match parse(&["snippets", "--poses", "p", "--times", "t", "--out", "o"]) {
        EvalCommand::Snippets(a) => assert_eq!(a.length, 5),
        other => panic!("{other:?}"),
    }
    let bad = TestCli::try_parse_from([
        "x",
        "eval-traj",
        "--gt",
        "a",
        "--pred",
        "b",
        "--align",
        "8dof",
    ]);
    assert!(bad.is_err());
}
