//! The bad-input table of the `fogvo-eval` binary (a module of the binary's own tests).
//!
//! Each case runs the real command line in a child process (this test executable re-run with
//! [`CHILD_ENV`], which enters `run_cli` exactly as `main` does), with `RUST_BACKTRACE=1`, and asserts
//! the exit status, that stderr names the file, line or argument, and what is (not) written.

use std::path::{Path, PathBuf};
use std::process::Command;

use fogvo_metrics::depth::{DepthMap, write_depth_png};

/// Environment variable holding the child's arguments (a JSON-free `\x1f`-separated list).
const CHILD_ENV: &str = "FOGVO_EVAL_CHILD_ARGS";

/// The entry of the child process: does nothing unless [`CHILD_ENV`] is set (then it never returns).
#[test]
fn child_entry() {
    let Ok(args) = std::env::var(CHILD_ENV) else {
        return;
    };
    let argv = std::iter::once("fogvo-eval".to_string()).chain(
        args.split('\x1f')
            .filter(|a| !a.is_empty())
            .map(String::from),
    );
    std::process::exit(super::run_cli(argv));
}

/// What a child run gave.
struct Outcome {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

fn fogvo_eval(args: &[&str]) -> Outcome {
    let out = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "bad_input::child_entry", "--nocapture", "-q"])
        .args(["--test-threads", "1"])
        .env(CHILD_ENV, args.join("\x1f"))
        .env("RUST_BACKTRACE", "1")
        .output()
        .unwrap();
    Outcome {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// A curved trajectory of `n` frames (`x = 0.1 i^2`, `z = i` metres, no rotation) as KITTI lines.
fn line_poses(n: usize) -> String {
    (0..n)
        .map(|i| format!("1 0 0 {} 0 1 0 0 0 0 1 {i}\n", 0.1 * (i * i) as f64))
        .collect()
}

fn write(path: &Path, text: &str) -> PathBuf {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
    path.to_path_buf()
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// One row of the table.
struct Case {
    name: &'static str,
    args: Vec<String>,
    code: i32,
    /// Substrings stderr must contain.
    stderr: Vec<String>,
    /// Substrings stdout must contain.
    stdout: Vec<String>,
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

#[test]
fn bad_input_table() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let p = |rel: &str| d.join(rel).display().to_string();
    let gt = write(&d.join("gt.txt"), &line_poses(10));
    let good = write(&d.join("good.txt"), &line_poses(10));
    let lines: Vec<String> = line_poses(10).lines().map(String::from).collect();
    let mut bad_rot = lines.clone();
    bad_rot[3] = "2 0 0 0 0 2 0 0 0 0 2 3".into();
    write(&d.join("rot_doubled.txt"), &(bad_rot.join("\n") + "\n"));
    let mut reflect = lines.clone();
    reflect[4] = "1 0 0 0 0 1 0 0 0 0 -1 4".into();
    write(&d.join("reflection.txt"), &(reflect.join("\n") + "\n"));
    write(&d.join("short.txt"), &line_poses(3));
    write(
        &d.join("nan.txt"),
        "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 nan 0 0 0 0 1 0\n",
    );
    write(
        &d.join("word.txt"),
        "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 x 0 0 0 0 1 0\n",
    );
    write(
        &d.join("cols.txt"),
        "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n",
    );
    write(
        &d.join("beyond.txt"),
        "0 1 0 0 0 0 1 0 0 0 0 1 0\n12 1 0 0 0 0 1 0 0 0 0 1 0\n",
    );
    write(
        &d.join("repeat.txt"),
        "0 1 0 0 0 0 1 0 0 0 0 1 0\n0 1 0 0 0 0 1 0 0 0 0 1 0\n",
    );
    // snippets: 20 frames of ground truth, 5-frame snippets
    let poses20 = write(&d.join("poses20.txt"), &line_poses(20));
    let times20 = write(
        &d.join("times20.txt"),
        &(0..20)
            .map(|i| format!("{}\n", i as f64 * 0.1))
            .collect::<String>(),
    );
    let bad_times = write(&d.join("bad_times.txt"), "0\n0.1\nx\n");
    let few_times = write(&d.join("few_times.txt"), "0\n0.1\n0.2\n");
    let gt_snip = d.join("gt_snip");
    let r = fogvo_eval(&[
        "snippets",
        "--poses",
        poses20.to_str().unwrap(),
        "--times",
        times20.to_str().unwrap(),
        "--length",
        "5",
        "--out",
        gt_snip.to_str().unwrap(),
    ]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let gt_files = files_in(&gt_snip);
    assert!(gt_files.len() >= 5, "{gt_files:?}");
    // a prediction folder with 2 of the snippets, exact copies
    let pred_two = d.join("pred_two");
    std::fs::create_dir_all(&pred_two).unwrap();
    for f in &gt_files[..2] {
        std::fs::copy(gt_snip.join(f), pred_two.join(f)).unwrap();
    }
    // every snippet, one of them cut to 3 of its 5 lines
    let pred_short = d.join("pred_short");
    std::fs::create_dir_all(&pred_short).unwrap();
    for f in &gt_files {
        std::fs::copy(gt_snip.join(f), pred_short.join(f)).unwrap();
    }
    let cut: String = std::fs::read_to_string(gt_snip.join(&gt_files[1]))
        .unwrap()
        .lines()
        .take(3)
        .map(|l| format!("{l}\n"))
        .collect();
    write(&pred_short.join(&gt_files[1]), &cut);
    let pred_full = d.join("pred_full");
    std::fs::create_dir_all(&pred_full).unwrap();
    for f in &gt_files {
        std::fs::copy(gt_snip.join(f), pred_full.join(f)).unwrap();
    }
    // a killed writer's temporaries (of an earlier and of this build) must be ignored
    write(&pred_full.join(".000000.txt.4194321.part.txt"), "garbage");
    write(&pred_full.join(".000000.txt.tmp-4194321-0"), "garbage");
    let pred_orphan = d.join("pred_orphan");
    std::fs::create_dir_all(&pred_orphan).unwrap();
    write(
        &pred_orphan.join("999999.txt"),
        "0 0 0 0 0 0 0 1\n0.1 0 0 1 0 0 0 1\n",
    );
    // depth: two 16x8 maps, a leftover `.part.png`, a size mismatch and an 8-bit PNG
    let depth = |v: f32, w: usize| DepthMap::new(w, 8, vec![v; w * 8]).unwrap();
    let (gt_d, pred_d, bad_d) = (d.join("gt_d"), d.join("pred_d"), d.join("bad_d"));
    for name in ["0001.png", "0002.png"] {
        write_depth_png(
            &{
                std::fs::create_dir_all(&gt_d).unwrap();
                gt_d.join(name)
            },
            &depth(10.0, 16),
        )
        .unwrap();
        write_depth_png(
            &{
                std::fs::create_dir_all(&pred_d).unwrap();
                pred_d.join(name)
            },
            &depth(12.0, 16),
        )
        .unwrap();
    }
    write(&gt_d.join(".0003.png.4194321.part.png"), "torn");
    write(&pred_d.join(".0001.png.tmp-4194321-2"), "torn");
    std::fs::create_dir_all(&bad_d).unwrap();
    write_depth_png(&bad_d.join("0001.png"), &depth(12.0, 12)).unwrap();
    image::GrayImage::new(16, 8)
        .save(bad_d.join("0002.png"))
        .unwrap();

    let traj = |pred: &str, extra: &[&str]| {
        let mut v = s(&[
            "eval-traj",
            "--gt",
            gt.to_str().unwrap(),
            "--pred",
            &p(pred),
        ]);
        v.extend(s(extra));
        v
    };
    let snip = |pred: &Path, extra: &[&str]| {
        let mut v = s(&[
            "eval-snippets",
            "--gt",
            gt_snip.to_str().unwrap(),
            "--pred",
            pred.to_str().unwrap(),
        ]);
        v.extend(s(extra));
        v
    };
    let depth_args = |pred: &Path, extra: &[&str]| {
        let mut v = s(&[
            "eval-depth",
            "--gt",
            gt_d.to_str().unwrap(),
            "--pred",
            pred.to_str().unwrap(),
            "--crop",
            "none",
        ]);
        v.extend(s(extra));
        v
    };
    let n_gt = gt_files.len().to_string();
    let cases = vec![
        Case {
            name: "traj good",
            args: traj("good.txt", &[]),
            code: 0,
            stderr: vec![],
            stdout: s(&["ATE (m)"]),
        },
        Case {
            name: "traj missing gt",
            args: s(&[
                "eval-traj",
                "--gt",
                &p("none.txt"),
                "--pred",
                good.to_str().unwrap(),
            ]),
            code: 1,
            stderr: vec![p("none.txt")],
            stdout: vec![],
        },
        Case {
            name: "traj word",
            args: traj("word.txt", &[]),
            code: 1,
            stderr: vec![p("word.txt") + ":2: column 6"],
            stdout: vec![],
        },
        Case {
            name: "traj nan",
            args: traj("nan.txt", &[]),
            code: 1,
            stderr: vec![p("nan.txt") + ":2: column 6", "not finite".into()],
            stdout: vec![],
        },
        Case {
            name: "traj columns",
            args: traj("cols.txt", &[]),
            code: 1,
            stderr: vec![p("cols.txt") + ":2: expected 12"],
            stdout: vec![],
        },
        Case {
            name: "traj doubled rotation",
            args: traj("rot_doubled.txt", &[]),
            code: 1,
            stderr: vec![
                p("rot_doubled.txt") + ":4: the rotation is not a rotation matrix",
                "1e-3".into(),
            ],
            stdout: vec![],
        },
        Case {
            name: "traj reflection",
            args: traj("reflection.txt", &[]),
            code: 1,
            stderr: vec![p("reflection.txt") + ":5:", "det R".into()],
            stdout: vec![],
        },
        Case {
            name: "traj partial warns",
            args: traj("short.txt", &[]),
            code: 0,
            stderr: s(&["warning: partial evaluation", "3 of 10 ground-truth frames"]),
            stdout: s(&["ATE (m)"]),
        },
        Case {
            name: "traj partial strict",
            args: traj("short.txt", &["--strict"]),
            code: 1,
            stderr: s(&["partial evaluation refused (--strict)", "3 of 10"]),
            stdout: vec![],
        },
        Case {
            name: "traj frame beyond gt",
            args: traj("beyond.txt", &[]),
            code: 1,
            stderr: vec![p("beyond.txt") + ":2: predicted frame 12"],
            stdout: vec![],
        },
        Case {
            name: "traj repeated index",
            args: traj("repeat.txt", &[]),
            code: 1,
            stderr: vec![p("repeat.txt") + ":2: frame index 0 repeats"],
            stdout: vec![],
        },
        Case {
            name: "traj usage",
            args: s(&["eval-traj", "--gt", "a"]),
            code: 2,
            stderr: s(&["--pred"]),
            stdout: vec![],
        },
        Case {
            name: "snippets bad times",
            args: s(&[
                "snippets",
                "--poses",
                poses20.to_str().unwrap(),
                "--times",
                bad_times.to_str().unwrap(),
                "--out",
                &p("out_bad_times"),
            ]),
            code: 1,
            stderr: vec![bad_times.display().to_string() + ":3"],
            stdout: vec![],
        },
        Case {
            name: "snippets times count",
            args: s(&[
                "snippets",
                "--poses",
                poses20.to_str().unwrap(),
                "--times",
                few_times.to_str().unwrap(),
                "--out",
                &p("out_few_times"),
            ]),
            code: 1,
            stderr: vec![few_times.display().to_string()],
            stdout: vec![],
        },
        Case {
            name: "snippets zero length",
            args: s(&[
                "snippets",
                "--poses",
                poses20.to_str().unwrap(),
                "--times",
                times20.to_str().unwrap(),
                "--length",
                "1",
                "--out",
                &p("out_len1"),
            ]),
            code: 1,
            stderr: s(&["length"]),
            stdout: vec![],
        },
        Case {
            name: "eval-snippets full, temporaries ignored",
            args: snip(&pred_full, &["--strict"]),
            code: 0,
            stderr: vec![],
            stdout: vec![format!("({n_gt} snippets)")],
        },
        Case {
            name: "eval-snippets 2 of N warns",
            args: snip(&pred_two, &[]),
            code: 0,
            stderr: vec![format!("2 of {n_gt} ground-truth snippets predicted")],
            stdout: s(&["(2 snippets)"]),
        },
        Case {
            name: "eval-snippets 2 of N strict",
            args: snip(&pred_two, &["--strict"]),
            code: 1,
            stderr: vec![format!("2 of {n_gt}"), "refused".into()],
            stdout: vec![],
        },
        Case {
            name: "eval-snippets short warns",
            args: snip(&pred_short, &[]),
            code: 0,
            stderr: vec![format!("{} (3 of 5 frames)", gt_files[1])],
            stdout: vec![],
        },
        Case {
            name: "eval-snippets short strict",
            args: snip(&pred_short, &["--strict"]),
            code: 1,
            stderr: vec![format!("{} (3 of 5 frames)", gt_files[1]), "refused".into()],
            stdout: vec![],
        },
        Case {
            name: "eval-snippets orphan",
            args: snip(&pred_orphan, &[]),
            code: 1,
            stderr: s(&["999999.txt: no counterpart"]),
            stdout: vec![],
        },
        Case {
            name: "eval-depth good, temporaries ignored",
            args: depth_args(&pred_d, &[]),
            code: 0,
            stderr: vec![],
            stdout: s(&["(2 images"]),
        },
        Case {
            name: "eval-depth size",
            args: depth_args(&bad_d, &[]),
            code: 1,
            stderr: s(&["0001.png: size 12x8 differs"]),
            stdout: vec![],
        },
        Case {
            name: "eval-depth cap 0",
            args: depth_args(&pred_d, &["--cap", "0"]),
            code: 1,
            stderr: s(&["cap_m"]),
            stdout: vec![],
        },
        Case {
            name: "eval-depth cap nan",
            args: depth_args(&pred_d, &["--cap", "NaN"]),
            code: 1,
            stderr: s(&["cap_m"]),
            stdout: vec![],
        },
    ];
    let n = cases.len();
    for c in cases {
        let args: Vec<&str> = c.args.iter().map(String::as_str).collect();
        let r = fogvo_eval(&args);
        let ctx = format!(
            "case `{}`: stdout {:?} stderr {:?}",
            c.name, r.stdout, r.stderr
        );
        assert_eq!(r.code, Some(c.code), "{ctx}");
        for want in &c.stderr {
            assert!(
                r.stderr.contains(want.as_str()),
                "{ctx}: stderr lacks {want:?}"
            );
        }
        for want in &c.stdout {
            assert!(
                r.stdout.contains(want.as_str()),
                "{ctx}: stdout lacks {want:?}"
            );
        }
        // an ordinary error: one message line, no backtrace although RUST_BACKTRACE=1
        assert!(!r.stderr.to_lowercase().contains("backtrace"), "{ctx}");
        if c.code == 1 {
            assert!(r.stderr.contains("fogvo-eval: error: "), "{ctx}");
        }
    }
    assert_eq!(n, 25);
    // nothing partial written by the failed `snippets` runs
    for out in ["out_bad_times", "out_few_times", "out_len1"] {
        assert!(
            files_in(&d.join(out)).is_empty(),
            "{out}: {:?}",
            files_in(&d.join(out))
        );
    }
}
