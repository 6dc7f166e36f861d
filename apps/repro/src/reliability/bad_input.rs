//! The bad-input table of `repro`: every case of issue 17 and the good behaviours that already held.
//! Each row runs the command line through `run_cli_to` (what `main` runs) and asserts the exit
//! status, the file / line / key in stderr, the absence of a backtrace and what is (not) written.
//! Rows marked `child` run the real entry point in a child process with `RUST_BACKTRACE=1` (one of
//! each kind: train, eval, fog dataset and single-image, metrics, usage); `FOGVO_TEST_ALL_CHILD=1`
//! runs every row so (about a second each).

use std::path::{Path, PathBuf};

use super::{run, tiny_odometry, tree};

fn configs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

/// `configs/demo.toml` with the line starting `key =` replaced by `key = value` (exactly one).
fn demo_with(key: &str, value: &str) -> String {
    let text = std::fs::read_to_string(configs_dir().join("demo.toml")).unwrap();
    let mut hits = 0;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            if l.split('=').next().is_some_and(|k| k.trim() == key) {
                hits += 1;
                format!("{key} = {value}")
            } else {
                l.to_string()
            }
        })
        .collect();
    assert_eq!(hits, 1, "{key}");
    out.join("\n") + "\n"
}

/// One row.
struct Case {
    name: &'static str,
    args: Vec<String>,
    code: i32,
    /// Substrings stderr must hold.
    stderr: Vec<String>,
    /// Substrings stderr must not hold.
    not_stderr: Vec<&'static str>,
    /// Paths that must not exist afterwards.
    absent: Vec<PathBuf>,
    /// Run in a child process of the real entry point.
    child: bool,
}

fn strs(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn check(c: &Case) {
    let r = run(&c.args, c.child);
    let ctx = format!(
        "case `{}`: code {:?}\nstderr: {}\nstdout: {}",
        c.name, r.code, r.stderr, r.stdout
    );
    assert_eq!(r.code, Some(c.code), "{ctx}");
    for want in &c.stderr {
        assert!(
            r.stderr.contains(want.as_str()),
            "{ctx}\nstderr lacks {want:?}"
        );
    }
    for bad in &c.not_stderr {
        assert!(!r.stderr.contains(bad), "{ctx}\nstderr holds {bad:?}");
    }
    // ordinary errors: the message chain on one line, never a backtrace (RUST_BACKTRACE=1 is set)
    assert!(!r.stderr.contains("Stack backtrace"), "{ctx}");
    assert!(!r.stderr.contains("stack backtrace"), "{ctx}");
    if c.code == 1 {
        assert!(r.stderr.contains("repro: error: "), "{ctx}");
    }
    for p in &c.absent {
        assert!(
            !p.exists(),
            "{ctx}\n{} was written: {:?}",
            p.display(),
            tree(p)
        );
    }
}

#[test]
fn bad_input_table() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ds = |p: &Path| p.display().to_string();
    // --- train: every config error fails in validation, before OUT is created
    let mut cases = Vec::new();
    let train_cases: [(&'static str, &str, &str, &str, &[&'static str]); 13] = [
        (
            "optim.lr = nan",
            "lr",
            "nan",
            "optim.lr must be a finite number > 0, got NaN",
            &[],
        ),
        ("optim.lr = -inf", "lr", "-inf", "optim.lr must be", &[]),
        (
            "optim.beta2 = 1",
            "beta2",
            "1.0",
            "optim.beta2 must be in [0, 1)",
            &[],
        ),
        (
            "model.lstm_hidden = 0",
            "lstm_hidden",
            "0",
            "model.lstm_hidden must be >= 1, got 0",
            &["hidden_size"],
        ),
        (
            "model.encoder_width = 0",
            "encoder_width",
            "0",
            "model.encoder_width must be >= 1, got 0",
            &["base_width"],
        ),
        (
            "haze.omega = inf",
            "omega",
            "inf",
            "haze.omega must be in (0, 1]",
            &[],
        ),
        (
            "loss.cycle = -1",
            "cycle",
            "-1.0",
            "loss.cycle must be a finite number >= 0",
            &[],
        ),
        (
            "model.dropout = nan",
            "dropout",
            "nan",
            "model.dropout must be in [0, 1)",
            &[],
        ),
        (
            "optim.lr_decay_at = [1.5]",
            "lr_decay_at",
            "[1.5]",
            "optim.lr_decay_at entries must be fractions of run.steps in (0, 1), got 1.5",
            &[],
        ),
        (
            "optim.pose_lr_decay_at = [1.0]",
            "pose_lr_decay_at",
            "[1.0]",
            "optim.pose_lr_decay_at entries must be fractions of run.steps in (0, 1), got 1",
            &[],
        ),
        (
            "optim.lr_decay = 0",
            "lr_decay",
            "0.0",
            "optim.lr_decay must be in (0, 1]",
            &[],
        ),
        (
            "optim.ema = 1",
            "ema",
            "1.0",
            "optim.ema must be in [0, 1)",
            &[],
        ),
        (
            "unknown key (good before)",
            "photometric",
            "1.0\nphotometrik = 1.0",
            "photometrik",
            &[],
        ),
    ];
    for (i, (name, key, value, msg, not)) in train_cases.into_iter().enumerate() {
        let cfg = d.join(format!("bad{i}.toml"));
        std::fs::write(&cfg, demo_with(key, value)).unwrap();
        let out = d.join(format!("run{i}"));
        cases.push(Case {
            name,
            args: strs(&[
                "train",
                "--config",
                &ds(&cfg),
                "--data",
                &ds(&d.join("no-data")),
                "--out",
                &ds(&out),
                "--device",
                "cpu",
            ]),
            code: 1,
            stderr: vec![format!("in config {}", cfg.display()), msg.to_string()],
            not_stderr: not.to_vec(),
            absent: vec![out],
            child: i == 0 || i == 3,
        });
    }
    let good_cfg = d.join("good.toml");
    std::fs::write(&good_cfg, demo_with("steps", "2")).unwrap();
    cases.push(Case {
        name: "train --steps 0",
        args: strs(&[
            "train",
            "--config",
            &ds(&good_cfg),
            "--steps",
            "0",
            "--out",
            &ds(&d.join("run_s0")),
        ]),
        code: 1,
        stderr: strs(&["run.steps must be >= 1"]),
        not_stderr: vec![],
        absent: vec![d.join("run_s0")],
        child: false,
    });
    cases.push(Case {
        name: "train missing data (good before)",
        args: strs(&[
            "train",
            "--config",
            &ds(&good_cfg),
            "--data",
            &ds(&d.join("no-data")),
            "--out",
            &ds(&d.join("run_nd")),
            "--device",
            "cpu",
        ]),
        code: 1,
        stderr: vec![ds(&d.join("no-data"))],
        not_stderr: vec![],
        absent: vec![d.join("run_nd/config.toml")],
        child: false,
    });
    cases.push(Case {
        name: "train missing config (good before)",
        args: strs(&["train", "--config", &ds(&d.join("none.toml"))]),
        code: 1,
        stderr: vec![ds(&d.join("none.toml"))],
        not_stderr: vec![],
        absent: vec![],
        child: false,
    });
    // --- eval depth: the cap and --every are refused before the run is even opened
    let eval_out = d.join("eval_out");
    for (name, extra, msg) in [
        ("eval depth --cap 0", ["--cap", "0"], "--cap 0"),
        ("eval depth --cap nan", ["--cap", "NaN"], "--cap NaN"),
        (
            "eval depth --every 0",
            ["--every", "0"],
            "--every 0: must be >= 1",
        ),
    ] {
        let mut args = strs(&[
            "eval",
            "depth",
            "--run",
            &ds(&d.join("no-run")),
            "--out",
            &ds(&eval_out),
        ]);
        args.extend(strs(&extra));
        cases.push(Case {
            name,
            args,
            code: 1,
            stderr: vec![msg.into()],
            not_stderr: vec![],
            absent: vec![eval_out.clone()],
            child: name.ends_with("--cap 0"),
        });
    }
    cases.push(Case {
        name: "eval depth: not a run (good before)",
        args: strs(&[
            "eval",
            "depth",
            "--run",
            &ds(&d.join("no-run")),
            "--out",
            &ds(&eval_out),
            "--device",
            "cpu",
        ]),
        code: 1,
        stderr: vec![ds(&d.join("no-run"))],
        not_stderr: vec![],
        absent: vec![eval_out.clone()],
        child: false,
    });
    // --- fog, dataset mode: everything is checked before the first output file
    let kitti = d.join("kitti");
    let depth = d.join("depth");
    tiny_odometry(&kitti, &depth, 3);
    let fog = |out: &Path, extra: &[&str]| {
        let mut v = strs(&[
            "fog",
            "--kitti",
            &ds(&kitti),
            "--out",
            &ds(out),
            "--jobs",
            "1",
        ]);
        v.extend(strs(extra));
        v
    };
    let fog_out = d.join("fog_out");
    cases.push(Case {
        name: "fog --depth not a folder",
        args: fog(&fog_out, &["--depth", &ds(&d.join("no-depth"))]),
        code: 1,
        stderr: vec![format!(
            "--depth {}: not a folder",
            d.join("no-depth").display()
        )],
        not_stderr: vec![],
        absent: vec![fog_out.clone()],
        child: false,
    });
    let holey = d.join("holey_depth");
    std::fs::create_dir_all(holey.join("sequences/00/image_2")).unwrap();
    std::fs::copy(
        depth.join("sequences/00/image_2/000000.png"),
        holey.join("sequences/00/image_2/000000.png"),
    )
    .unwrap();
    cases.push(Case {
        name: "fog: one frame without depth",
        args: fog(&fog_out, &["--depth", &ds(&holey)]),
        code: 1,
        stderr: vec![format!(
            "{}: no depth input",
            holey.join("sequences/00/image_2/000001.png").display()
        )],
        not_stderr: vec![],
        absent: vec![fog_out.clone()],
        child: true,
    });
    cases.push(Case {
        name: "fog: velodyne without scans",
        args: fog(&fog_out, &["--depth", "velodyne"]),
        code: 1,
        stderr: strs(&["calib.txt"]),
        not_stderr: vec![],
        absent: vec![fog_out.clone()],
        child: false,
    });
    let bad_calib = d.join("kitti_bad_calib");
    tiny_odometry(&bad_calib, &d.join("depth_bc"), 2);
    std::fs::write(
        bad_calib.join("sequences/00/calib.txt"),
        "P0: 1 2 3\nP2: 40 0 24 0 0 40 16 0 0 0 1\n",
    )
    .unwrap();
    cases.push(Case {
        name: "fog: bad calib",
        args: strs(&[
            "fog",
            "--kitti",
            &ds(&bad_calib),
            "--out",
            &ds(&fog_out),
            "--depth",
            &ds(&d.join("depth_bc")),
        ]),
        code: 1,
        stderr: vec![
            format!("{}", bad_calib.join("sequences/00/calib.txt").display()),
            "line 1".into(),
        ],
        not_stderr: vec![],
        absent: vec![fog_out.clone()],
        child: false,
    });
    cases.push(Case {
        name: "fog --beta -1 (good before)",
        args: fog(&fog_out, &["--depth", &ds(&depth), "--beta=-1"]),
        code: 1,
        stderr: strs(&["--beta -1"]),
        not_stderr: vec![],
        absent: vec![fog_out.clone()],
        child: false,
    });
    cases.push(Case {
        name: "fog --airlight with 2 numbers (good before)",
        args: fog(&fog_out, &["--depth", &ds(&depth), "--airlight", "0.5,0.5"]),
        code: 1,
        stderr: strs(&["--airlight: expected r,g,b"]),
        not_stderr: vec![],
        absent: vec![fog_out.clone()],
        child: false,
    });
    // --- fog, single-image mode: an output that cannot be written leaves none of the others
    let single = d.join("single/foggy.png");
    std::fs::write(d.join("a-file"), b"x").unwrap();
    let img = kitti.join("sequences/00/image_2/000000.png");
    let dep = depth.join("sequences/00/image_2/000000.png");
    cases.push(Case {
        name: "fog single --save-depth unwritable",
        args: strs(&[
            "fog",
            "--image",
            &ds(&img),
            "--depth",
            &ds(&dep),
            "--intrinsics",
            "40,40,24,16",
            "--out",
            &ds(&single),
            "--save-depth",
            &ds(&d.join("a-file/depth.png")),
        ]),
        code: 1,
        stderr: vec![ds(&d.join("a-file"))],
        not_stderr: vec![],
        absent: vec![single.clone()],
        child: true,
    });
    cases.push(Case {
        name: "fog single: no intrinsics (good before)",
        args: strs(&[
            "fog",
            "--image",
            &ds(&img),
            "--depth",
            &ds(&dep),
            "--out",
            &ds(&single),
        ]),
        code: 1,
        stderr: strs(&["--intrinsics"]),
        not_stderr: vec![],
        absent: vec![single.clone()],
        child: false,
    });
    cases.push(Case {
        name: "fog: neither mode (good before)",
        args: strs(&["fog", "--out", &ds(&single)]),
        code: 1,
        stderr: strs(&["give either --kitti"]),
        not_stderr: vec![],
        absent: vec![single.clone()],
        child: false,
    });
    // --- the metrics subcommands through repro
    let gt = d.join("gt.txt");
    let rows: String = (0..6)
        .map(|i| format!("1 0 0 {} 0 1 0 0 0 0 1 {i}\n", (i * i) as f64 * 0.1))
        .collect();
    std::fs::write(&gt, &rows).unwrap();
    let doubled = d.join("doubled.txt");
    std::fs::write(
        &doubled,
        rows.replacen("1 0 0 0.4 0 1 0 0 0 0 1 2", "2 0 0 0.4 0 2 0 0 0 0 2 2", 1),
    )
    .unwrap();
    cases.push(Case {
        name: "repro eval-traj doubled rotation",
        args: strs(&["eval-traj", "--gt", &ds(&gt), "--pred", &ds(&doubled)]),
        code: 1,
        stderr: vec![format!(
            "{}:3: the rotation is not a rotation matrix",
            doubled.display()
        )],
        not_stderr: vec![],
        absent: vec![],
        child: true,
    });
    cases.push(Case {
        name: "usage error: --beta without a value (good before)",
        args: strs(&["fog", "--out", &ds(&fog_out), "--beta"]),
        code: 2,
        stderr: strs(&["--beta"]),
        not_stderr: vec![],
        absent: vec![fog_out.clone()],
        child: true,
    });
    let n = cases.len();
    // the rows are independent: four at a time
    for chunk in cases.chunks(4) {
        std::thread::scope(|s| {
            for c in chunk {
                s.spawn(|| check(c));
            }
        });
    }
    assert_eq!(n, 31, "rows of the table (docs/RELIABILITY.md counts them)");

    // --- the good paths these refusals must not break, and the repeated-run refusals
    let ok = run(
        &fog(&fog_out, &["--depth", &ds(&depth), "--beta", "0.02"]),
        false,
    );
    assert_eq!(ok.code, Some(0), "{}", ok.stderr);
    let manifest = std::fs::read(fog_out.join(crate::fog::MANIFEST_NAME)).unwrap();
    let files = tree(&fog_out);
    assert_eq!(files.len(), 3 * 3 + 3 + 1, "{files:?}");
    // another beta over a finished tree: refused naming both values; nothing changes
    let r = run(
        &fog(&fog_out, &["--depth", &ds(&depth), "--beta", "0.005"]),
        true,
    );
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert!(
        r.stderr
            .contains("beta_per_m: recorded 0.02, this run 0.005")
            && r.stderr.contains(crate::fog::MANIFEST_NAME),
        "{}",
        r.stderr
    );
    assert_eq!(
        std::fs::read(fog_out.join(crate::fog::MANIFEST_NAME)).unwrap(),
        manifest
    );
    // another airlight too
    let r = run(
        &fog(
            &fog_out,
            &[
                "--depth",
                &ds(&depth),
                "--beta",
                "0.02",
                "--airlight",
                "0.9,0.9,0.9",
            ],
        ),
        false,
    );
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert!(r.stderr.contains("airlight: recorded"), "{}", r.stderr);
    // the same settings again: "0 new", the manifest says complete
    let again = run(
        &fog(&fog_out, &["--depth", &ds(&depth), "--beta", "0.02"]),
        false,
    );
    assert_eq!(again.code, Some(0), "{}", again.stderr);
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(fog_out.join(crate::fog::MANIFEST_NAME)).unwrap())
            .unwrap();
    assert_eq!(
        (
            m["processed_this_run"].as_u64(),
            m["skipped_already_done"].as_u64(),
            m["complete"].as_bool()
        ),
        (Some(0), Some(3), Some(true))
    );
    // finished frames without a manifest (a tree of an earlier build killed mid-run): refused
    std::fs::remove_file(fog_out.join(crate::fog::MANIFEST_NAME)).unwrap();
    let r = run(
        &fog(&fog_out, &["--depth", &ds(&depth), "--beta", "0.005"]),
        false,
    );
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert!(
        r.stderr
            .contains("3 frames are already fogged but there is no"),
        "{}",
        r.stderr
    );
    // single-image mode writes all its outputs when it can
    let r = run(
        &strs(&[
            "fog",
            "--image",
            &ds(&img),
            "--depth",
            &ds(&dep),
            "--intrinsics",
            "40,40,24,16",
            "--out",
            &ds(&single),
            "--save-depth",
            &ds(&d.join("single/depth.png")),
        ]),
        false,
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert_eq!(
        tree(&d.join("single")),
        vec![PathBuf::from("depth.png"), PathBuf::from("foggy.png")]
    );
}
