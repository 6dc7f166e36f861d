//! Fault injection: `repro fog` (dataset mode) and a tiny `repro train` are SIGKILLed at fixed
//! points (`FOGVO_FAULT=POINT@K`, [`crate::fsutil::fault_point`]), including in the middle of a
//! checkpoint write and of a log line, then run again. The result must be the uninterrupted run's:
//! the same files with the same bytes (fog), the same final checkpoint tensors and per-step losses
//! (train), no temporary left, no log step repeated or missing, and no step lost beyond one
//! checkpoint interval.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;

use super::{Outcome, repro, temporaries, tiny_odometry, tree};

fn killed(r: &Outcome, point: &str) {
    assert_eq!(
        r.code, None,
        "{point}: the run was not killed\nstderr: {}",
        r.stderr
    );
}

fn ok(r: &Outcome, what: &str) {
    assert_eq!(r.code, Some(0), "{what}\nstderr: {}", r.stderr);
}

/// The fog points, one run each, every run resuming the one before: before the manifest is renamed
/// into place (nothing else exists yet), before the first frame (manifest and copies written), at
/// the third frame (two done), between the renames of a frame's files (image renamed, transmission
/// and airlight not). Each count is of that run's own hits.
pub const FOG_POINTS: [&str; 4] = [
    "write.staged@1",
    "fog.frame@1",
    "fog.frame@3",
    "write.between_renames@1",
];

/// The train points, one run each, every run resuming the one before (steps 4, a checkpoint every
/// 2): during the first checkpoint write (networks saved, optimisers not; no checkpoint exists), a
/// torn log line (step 3's), during the step-4 checkpoint write (`state.json` written, the folder
/// not renamed), after the step-4 folder's rename but before `latest.json`.
pub const TRAIN_POINTS: [&str; 4] = [
    "ckpt.nets@1",
    "log.torn@4",
    "ckpt.state@1",
    "ckpt.renamed@1",
];

fn manifest_without_counts(path: &Path) -> Value {
    let mut m: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    for k in ["processed_this_run", "skipped_already_done"] {
        m.as_object_mut().unwrap().remove(k);
    }
    m
}

#[test]
fn fog_killed_anywhere_then_rerun_gives_the_uninterrupted_tree() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (kitti, depth) = (d.join("kitti"), d.join("depth"));
    tiny_odometry(&kitti, &depth, 6);
    let args = |out: &Path| {
        vec![
            "fog".to_string(),
            "--kitti".into(),
            kitti.display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--depth".into(),
            depth.display().to_string(),
            "--beta".into(),
            "0.02".into(),
            "--jobs".into(),
            "1".into(),
        ]
    };
    let straight = d.join("straight");
    ok(&repro(&args(&straight), &[]), "uninterrupted fog");
    let want = tree(&straight);
    assert_eq!(want.len(), 6 * 3 + 3 + 1);
    let out = d.join("killed");
    let mut sizes = Vec::new();
    for point in FOG_POINTS {
        killed(
            &repro(&args(&out), &[(crate::fsutil::FAULT_ENV, point)]),
            point,
        );
        sizes.push(tree(&out).len() - temporaries(&out).len());
        if point.starts_with("write.") {
            assert!(
                !temporaries(&out).is_empty(),
                "{point}: no temporary left to clean"
            );
        }
    }
    // manifest staged only; + manifest and the 3 copies; + 2 frames; + one frame's image alone
    assert_eq!(sizes, vec![0, 4, 4 + 2 * 3, 4 + 2 * 3 + 1]);
    ok(&repro(&args(&out), &[]), "rerun after the kills");
    assert!(temporaries(&out).is_empty(), "{:?}", temporaries(&out));
    assert_eq!(tree(&out), want);
    for f in &want {
        if f.file_name().unwrap() == crate::fog::MANIFEST_NAME {
            let strip = |p: &Path| {
                let mut v = manifest_without_counts(p);
                v.as_object_mut().unwrap().remove("source");
                v
            };
            assert_eq!(strip(&out.join(f)), strip(&straight.join(f)));
            continue;
        }
        assert!(
            std::fs::read(out.join(f)).unwrap() == std::fs::read(straight.join(f)).unwrap(),
            "{} differs from the uninterrupted run",
            f.display()
        );
    }
}

/// Step numbers of the `{"step": N, "losses": ...}` lines of a log, in order.
fn logged_steps(log: &Path) -> Vec<u64> {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    text.lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v.get("losses").is_some())
        .filter_map(|v| v["step"].as_u64())
        .collect()
}

/// The step of the last run's start or resume event (torn lines skipped) is at most one checkpoint
/// interval (2) behind `last_logged`, the last step logged before the kill that preceded it.
fn started_within_one_interval(out: &Path, last_logged: u64, point: &str) {
    let text = std::fs::read_to_string(out.join("log.jsonl")).unwrap();
    let started = text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["event"] == "resume" || v["event"] == "start")
        .filter_map(|v| v["step"].as_u64())
        .next_back()
        .unwrap();
    assert!(
        started + 2 >= last_logged,
        "{point}: resumed at step {started}, {last_logged} steps had been logged"
    );
}

fn losses_by_step(log: &Path) -> BTreeMap<u64, Value> {
    crate::train::rundir::read_jsonl(log)
        .unwrap()
        .into_iter()
        .filter(|v| v.get("losses").is_some())
        .map(|v| (v["step"].as_u64().unwrap(), v["losses"].clone()))
        .collect()
}

fn tensors(dir: &Path) -> BTreeMap<String, tch::Tensor> {
    let mut out = BTreeMap::new();
    for f in crate::fsutil::list_files(dir, "safetensors").unwrap() {
        let file = f.file_name().unwrap().to_string_lossy().into_owned();
        for (name, t) in tch::Tensor::read_safetensors(&f).unwrap() {
            out.insert(format!("{file}/{name}"), t);
        }
    }
    out
}

fn tiny_config(dir: &Path) -> PathBuf {
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let mut cfg = crate::train::config::TrainConfig::load(&configs.join("demo.toml")).unwrap();
    // the demo's tiny nets with the baseline's modules (depth, pose, discriminator): every kind of
    // checkpoint file, at a third of the complete method's step time
    let baseline = crate::train::config::TrainConfig::load(&configs.join("baseline.toml")).unwrap();
    cfg = cfg.with_variant(&baseline);
    cfg.data.height = 64;
    cfg.data.width = 64;
    cfg.data.batch_size = 2;
    cfg.data.augment = false;
    cfg.data.train_sequences = vec!["00".into()];
    cfg.data.test_sequences = vec!["01".into()];
    cfg.run.device = "cpu".into();
    cfg.run.steps = 4;
    cfg.run.checkpoint_every = 2;
    cfg.run.log_every = 1;
    cfg.run.sample_every = 2;
    cfg.run.threads = 1;
    cfg.optim.backward_start_step = 0;
    let path = dir.join("tiny.toml");
    std::fs::write(&path, cfg.to_toml_string().unwrap()).unwrap();
    path
}

#[test]
fn train_killed_anywhere_then_resumed_loses_and_repeats_no_step() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let world = d.join("world");
    let wc = crate::synth::WorldConfig {
        sequences: 2,
        frames: 10,
        size: crate::synth::ImageSize {
            height: 64,
            width: 64,
        },
        beta: 0.02,
        seed: 3,
        right: false,
        illumination: true,
    };
    crate::synth::generate_world(&wc, &world, false).unwrap();
    let cfg = tiny_config(d);
    let args = |out: &Path, resume: bool| {
        let mut v = vec![
            "train".to_string(),
            "--config".into(),
            cfg.display().to_string(),
            "--data".into(),
            world.display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--quiet".into(),
        ];
        if resume {
            v.push("--resume".into());
        }
        v
    };
    let straight = d.join("straight");
    ok(&repro(&args(&straight, false), &[]), "uninterrupted train");
    let want_losses = losses_by_step(&straight.join("log.jsonl"));
    assert_eq!(
        want_losses.keys().copied().collect::<Vec<_>>(),
        vec![1, 2, 3, 4]
    );
    let want = tensors(&straight.join("checkpoints/step-00000004"));
    assert!(!want.is_empty());
    let out = d.join("killed");
    let mut prev: Option<u64> = None;
    for (i, point) in TRAIN_POINTS.iter().enumerate() {
        killed(
            &repro(&args(&out, i > 0), &[(crate::fsutil::FAULT_ENV, point)]),
            point,
        );
        if let Some(p) = prev {
            started_within_one_interval(&out, p, point);
        }
        if point.starts_with("ckpt.") && !point.starts_with("ckpt.renamed") {
            assert!(
                !temporaries(&out).is_empty(),
                "{point}: no temporary left to clean"
            );
        }
        prev = Some(
            logged_steps(&out.join("log.jsonl"))
                .last()
                .copied()
                .unwrap_or(0),
        );
    }
    ok(&repro(&args(&out, true), &[]), "the last resume");
    started_within_one_interval(&out, prev.unwrap_or(0), "the last resume");
    // every step logged exactly once, in order
    let log = crate::train::rundir::read_jsonl(&out.join("log.jsonl")).unwrap();
    assert_eq!(logged_steps(&out.join("log.jsonl")), vec![1, 2, 3, 4]);
    let events: Vec<(String, u64)> = log
        .iter()
        .filter_map(|v| Some((v["event"].as_str()?.to_string(), v["step"].as_u64()?)))
        .collect();
    assert!(temporaries(&out).is_empty(), "{:?}", temporaries(&out));
    let latest: Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("checkpoints/latest.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(latest["step"], 4);
    assert_eq!(
        events.last().map(|e| e.0.as_str()),
        Some("end"),
        "{events:?}"
    );
    // the same losses and the same final tensors (networks and both Adam states) as the
    // uninterrupted run, bit for bit
    assert_eq!(losses_by_step(&out.join("log.jsonl")), want_losses);
    let got = tensors(&out.join("checkpoints/step-00000004"));
    assert_eq!(
        got.keys().collect::<Vec<_>>(),
        want.keys().collect::<Vec<_>>()
    );
    for (k, t) in &want {
        assert!(got[k].equal(t), "{k} differs from the uninterrupted run");
    }
}
