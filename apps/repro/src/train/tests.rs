//! Trainer tests on tiny inputs: one step of every variant, an overfitting run, exact resume, and
//! evaluation of a few-step checkpoint.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use tch::{Device, Tensor};

use super::config::{Grid, TrainConfig};
use super::cycle::Batch;
use super::data::SnippetDataset;
use super::{TrainArgs, Trainer};
use crate::synth::{ImageSize, WorldConfig, generate_world};

fn configs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

/// A variant's config shrunk to the demo's tiny nets on 64x64 inputs, batch 2.
fn tiny(variant: &str) -> TrainConfig {
    let mut cfg = TrainConfig::load(&configs_dir().join(format!("{variant}.toml"))).unwrap();
    let demo = TrainConfig::load(&configs_dir().join("demo.toml")).unwrap();
    cfg.model = demo.model.clone();
    cfg.data.height = 64;
    cfg.data.width = 64;
    cfg.data.batch_size = 2;
    cfg.data.augment = false;
    cfg.data.train_sequences = vec!["00".into()];
    cfg.data.test_sequences = vec!["01".into()];
    cfg.run.device = "cpu".into();
    cfg.run.steps = 2;
    cfg.run.checkpoint_every = 1;
    cfg.run.log_every = 1;
    cfg.run.sample_every = 1;
    cfg
}

/// libtorch's dropout draws from one process-wide generator that the trainer re-seeds every step:
/// tests that train, seed it or build nets (which seeds it per net) hold this lock so that parallel
/// tests do not interleave their draws.
static TORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

pub(crate) fn rng_lock() -> std::sync::MutexGuard<'static, ()> {
    TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner())
}

/// A tiny world under `dir/name`: 2 sequences x 10 frames at 64x64, with the right camera if `right`.
fn tiny_world(dir: &Path, name: &str, right: bool) -> PathBuf {
    let root = dir.join(name);
    let wc = WorldConfig {
        sequences: 2,
        frames: 10,
        size: ImageSize {
            height: 64,
            width: 64,
        },
        beta: 0.02,
        seed: 3,
        right,
        illumination: true,
    };
    generate_world(&wc, &root, false).unwrap();
    root
}

fn world(dir: &Path) -> PathBuf {
    tiny_world(dir, "world", false)
}

fn snapshot(stores: &[(&'static str, &tch::nn::VarStore)]) -> BTreeMap<String, Tensor> {
    let mut out = BTreeMap::new();
    for (net, vs) in stores {
        for (name, t) in vs.variables() {
            if t.requires_grad() {
                out.insert(format!("{net}/{name}"), t.detach().copy());
            }
        }
    }
    out
}

fn world_batch(root: &Path, cfg: &TrainConfig, step: u64) -> Batch {
    let mut ds = SnippetDataset::open(cfg, root).unwrap();
    ds.batch(step).unwrap()
}

#[test]
fn one_step_of_every_variant_updates_every_network_and_both_optimisers() {
    let _guard = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = world(dir.path());
    for variant in ["baseline", "cycle", "robust", "multitask", "complete"] {
        let cfg = tiny(variant);
        let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
        let before = snapshot(&t.nets.all_stores());
        // A zero-weight pose regressor (`[recipe] initial_pose`) passes no gradient to the layers
        // below it on the first step: every parameter moves by the second.
        let steps = if cfg.recipe.initial_pose.is_empty() {
            1
        } else {
            2
        };
        let mut losses = None;
        for step in 0..steps {
            let batch = world_batch(&root, &cfg, step);
            losses = Some(t.train_step(&batch).unwrap().0);
        }
        let losses = losses.unwrap();
        for (k, v) in &losses.values {
            assert!(v.is_finite(), "{variant}: {k} = {v}");
        }
        // The terms the variant enables, and only those.
        let has = |k: &str| losses.values.contains_key(k);
        // Collapse watch: shares in [0, 1]; a freshly initialised net gives a non-constant disparity.
        for k in ["disp_saturated", "disp_saturated_coarse"] {
            assert!((0.0..=1.0).contains(&losses.values[k]), "{variant}: {k}");
        }
        assert!(
            losses.values["disp_std"] > 0.0,
            "{variant}: constant disparity at init"
        );
        assert!(
            has("photometric") && has("smoothness") && has("gan") && has("d_loss"),
            "{variant}"
        );
        assert_eq!(has("cycle"), cfg.method.backward_half, "{variant}");
        assert_eq!(
            has("gradient") && has("perceptual"),
            cfg.method.robust_losses,
            "{variant}"
        );
        assert_eq!(
            has("rec") && has("aux"),
            cfg.method.multitask_depth,
            "{variant}"
        );
        // Both optimisers stepped once per step.
        assert_eq!(t.adam_g.step_count(), steps, "{variant}");
        assert_eq!(
            t.adam_d.as_ref().map(|a| a.step_count()),
            Some(steps),
            "{variant}"
        );
        // Every network's parameters moved.
        let after = snapshot(&t.nets.all_stores());
        let mut per_net: BTreeMap<String, (usize, usize, Vec<String>)> = BTreeMap::new();
        for (name, b) in &before {
            let a = &after[name];
            let net = name.split('/').next().unwrap().to_string();
            let e = per_net.entry(net).or_default();
            e.0 += 1;
            if (a - b).abs().max().double_value(&[]) > 0.0 {
                e.1 += 1;
            } else {
                e.2.push(name.clone());
            }
        }
        let expected: Vec<&str> = if cfg.method.multitask_depth {
            vec!["clear", "depth", "disc", "pose"]
        } else {
            vec!["depth", "disc", "pose"]
        };
        assert_eq!(
            per_net.keys().map(String::as_str).collect::<Vec<_>>(),
            expected,
            "{variant}"
        );
        for (net, (total, changed, unchanged)) in &per_net {
            assert_eq!(changed, total, "{variant}: {net}: unchanged {unchanged:?}");
        }
        // The backward half runs exactly when configured.
        let scales = cfg.model.scales;
        if cfg.method.backward_half {
            assert_eq!(
                (t.calls.backward_pose, t.calls.backward_warp),
                (steps as usize, scales * steps as usize),
                "{variant}"
            );
        } else {
            assert_eq!(
                (t.calls.backward_pose, t.calls.backward_warp),
                (0, 0),
                "{variant}"
            );
        }
    }
}

/// `[experimental] backward_gan`: with `false` the discriminator judges the forward half's
/// synthesised image alone (one generator term, one real/fake pair), while the backward half still
/// runs; with `forward_gan` also off none is built and no `d_loss` is logged.
#[test]
fn backward_gan_off_judges_the_forward_half_alone() {
    let _guard = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = world(dir.path());
    let judged = |forward_gan: bool, backward_gan: bool| {
        let mut cfg = tiny("cycle");
        cfg.method.forward_gan = forward_gan;
        cfg.experimental.backward_gan = backward_gan;
        let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
        let (losses, _) = t.train_step(&world_batch(&root, &cfg, 0)).unwrap();
        assert_eq!(t.calls.backward_pose, 1, "the backward half runs");
        let d = losses.values.get("d_loss").copied();
        assert_eq!(t.nets.disc.is_some(), forward_gan || backward_gan);
        (t.calls.discriminator, d.map(f64::is_finite))
    };
    // Per judged half: one generator call, then a real and a fake call in the discriminator's step.
    assert_eq!(judged(true, true), (6, Some(true)));
    assert_eq!(judged(true, false), (3, Some(true)));
    assert_eq!(judged(false, true), (3, Some(true)));
    assert_eq!(judged(false, false), (0, None));
}

#[test]
fn backward_half_waits_for_its_start_step() {
    let _guard = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = world(dir.path());
    let mut cfg = tiny("cycle");
    cfg.optim.backward_start_step = 1;
    let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    let (first, _) = t.train_step(&world_batch(&root, &cfg, 0)).unwrap();
    assert!(
        !first.values.contains_key("cycle"),
        "step 0 is forward only"
    );
    assert_eq!((t.calls.backward_pose, t.calls.backward_warp), (0, 0));
    let (second, _) = t.train_step(&world_batch(&root, &cfg, 1)).unwrap();
    assert!(second.values.contains_key("cycle") && second.values.contains_key("photometric_bwd"));
    assert_eq!(
        (t.calls.backward_pose, t.calls.backward_warp),
        (1, cfg.model.scales)
    );
}

#[test]
fn overfitting_one_snippet_lowers_the_photometric_loss() {
    let _guard = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = world(dir.path());
    // Plain photometric signal: no explainability mask (it scales the term it weights) and no GAN.
    let mut cfg = tiny("baseline");
    cfg.data.batch_size = 1;
    cfg.optim.lr = 1e-3;
    cfg.method.explainability_mask = false;
    cfg.loss.gan = 0.0;
    let batch = world_batch(&root, &cfg, 0);
    let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    let mut history = Vec::new();
    for _ in 0..100 {
        let (l, _) = t.train_step(&batch).unwrap();
        history.push(l.values["photometric_fwd"]);
    }
    let first: f64 = history[..5].iter().sum::<f64>() / 5.0;
    let last: f64 = history[95..].iter().sum::<f64>() / 5.0;
    assert!(
        last < 0.7 * first,
        "photometric loss {first:.4} -> {last:.4}: {history:?}"
    );
}

#[test]
fn resume_from_a_checkpoint_gives_the_same_next_step_losses() {
    let _guard = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = world(dir.path());
    let mut cfg = tiny("complete");
    cfg.data.augment = true; // augmentation is seeded per step, so it must resume exactly too
    let mut ds = SnippetDataset::open(&cfg, &root).unwrap();
    let batches: Vec<Batch> = (0..4).map(|s| ds.batch(s).unwrap()).collect();
    // Uninterrupted.
    let mut a = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    let mut straight = Vec::new();
    for b in &batches {
        straight.push(a.train_step(b).unwrap().0.values);
    }
    // Two steps, checkpoint, fresh process state, resume, two more.
    let ckpt = dir.path().join("ckpt");
    let mut b1 = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    let mut last = None;
    for b in &batches[..2] {
        last = Some(b1.train_step(b).unwrap().0);
    }
    b1.save(&ckpt, last.as_ref().unwrap()).unwrap();
    drop(b1);
    tch::manual_seed(12345); // a different global RNG state must not matter
    let mut b2 = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    assert_eq!(b2.resume(&ckpt).unwrap(), Some(2));
    for (i, b) in batches[2..].iter().enumerate() {
        let got = b2.train_step(b).unwrap().0.values;
        let want = &straight[2 + i];
        assert_eq!(
            got.keys().collect::<Vec<_>>(),
            want.keys().collect::<Vec<_>>()
        );
        for (k, v) in want {
            let g = got[k];
            assert!(
                (g - v).abs() <= 1e-6 * v.abs().max(1e-6),
                "step {}: {k}: resumed {g} vs straight {v}",
                3 + i
            );
        }
    }
    // The data source itself is step-deterministic.
    let mut ds2 = SnippetDataset::open(&cfg, &root).unwrap();
    let again = ds2.batch(3).unwrap();
    assert_eq!(
        (&again.frames - &batches[3].frames)
            .abs()
            .max()
            .double_value(&[]),
        0.0
    );
}

#[test]
fn eval_of_a_few_step_checkpoint_writes_well_formed_files_and_metrics() {
    let _guard = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = world(dir.path());
    let cfg = tiny("complete");
    let cfg_path = dir.path().join("tiny.toml");
    std::fs::write(&cfg_path, cfg.to_toml_string().unwrap()).unwrap();
    let run = dir.path().join("run");
    let args = TrainArgs {
        config: cfg_path,
        data: Some(root.clone()),
        out: Some(run.clone()),
        device: Some("cpu".into()),
        steps: Some(2),
        epochs: None,
        resume: false,
        weights: None,
        seed: None,
        quiet: true,
    };
    let summary = super::run(&args).unwrap();
    assert_eq!(summary.steps, 2);
    for f in [
        "config.toml",
        "log.jsonl",
        "checkpoints/latest.json",
        "plots/training_curves.png",
        "plots/training_curves.svg",
    ] {
        assert!(run.join(f).is_file(), "{f}");
    }
    assert!(
        run.join("samples/step-00000002/synthesised_fwd.png")
            .is_file()
    );
    assert!(run.join("samples/step-00000002/transmission.png").is_file());
    let log = super::rundir::read_jsonl(&run.join("log.jsonl")).unwrap();
    assert_eq!(log.iter().filter(|v| v.get("losses").is_some()).count(), 2);
    assert!(log[0]["init"].to_string().contains("random initialisation"));

    // The test-time path needs only the depth and pose files of the checkpoint.
    let latest = super::checkpoint::latest(&run.join("checkpoints"))
        .unwrap()
        .unwrap()
        .0;
    // Parameter counts read from the headers: the generator's networks hold exactly the variables
    // of its Adam's moments m and v, and the discriminator those of its own Adam.
    let counts: BTreeMap<String, u64> = super::checkpoint::parameter_counts(&latest)
        .unwrap()
        .into_iter()
        .collect();
    let moments = |file: &str| -> u64 {
        let tensors = Tensor::read_safetensors(latest.join(file)).unwrap();
        tensors.iter().map(|(_, t)| t.numel() as u64).sum::<u64>() / 2
    };
    assert_eq!(
        counts.keys().collect::<Vec<_>>(),
        ["clear", "depth", "disc", "pose"]
    );
    assert_eq!(
        counts["depth"] + counts["pose"] + counts["clear"],
        moments("adam_g.safetensors")
    );
    assert_eq!(counts["disc"], moments("adam_d.safetensors"));
    let bad = dir.path().join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("depth.safetensors"), 1000u64.to_le_bytes()).unwrap();
    let err = format!(
        "{:#}",
        super::checkpoint::parameter_counts(&bad).unwrap_err()
    );
    assert!(
        err.contains("depth.safetensors") && err.contains("header"),
        "{err}"
    );
    std::fs::remove_file(latest.join("clear.safetensors")).unwrap();
    std::fs::remove_file(latest.join("disc.safetensors")).unwrap();
    let model = crate::eval::Model::open(&run, Device::Cpu).unwrap();
    assert_eq!(model.step, 2);

    let out = dir.path().join("eval");
    let opts =
        crate::eval::depth_options(&model.cfg, Some(&root), "synthetic", 50.0, None, 1).unwrap();
    let d = crate::eval::eval_depth(&model, &opts, &out).unwrap();
    assert_eq!(d.count, 10);
    assert!(d.errors.abs_rel.is_finite() && d.errors.abs_rel > 0.0 && d.errors.rmse > 0.0);
    assert!(
        (0.0..=1.0).contains(&d.errors.a1)
            && d.errors.a1 <= d.errors.a2
            && d.errors.a2 <= d.errors.a3
    );
    let pngs = crate::eval::seq::list_files(&out.join("depth/01"), "png").unwrap();
    assert_eq!(pngs.len(), 10);
    let png = fogvo_metrics::depth::read_depth_png(&pngs[0]).unwrap();
    assert_eq!((png.width(), png.height()), (64, 64));

    let p = crate::eval::eval_pose_sequence(
        &model,
        &root,
        "01",
        &out.join("pose"),
        &crate::eval::refine::RefineOptions::new(0),
    )
    .unwrap();
    assert_eq!(p.ate.count, 10 - 4);
    assert!(p.ate.mean.is_finite() && p.ate.mean >= 0.0 && p.ate.std >= 0.0);
    let snippets = crate::eval::seq::list_files(&out.join("pose/01/pred_snippets"), "txt").unwrap();
    assert_eq!(snippets.len(), 6);
    let text = std::fs::read_to_string(&snippets[0]).unwrap();
    assert_eq!(text.lines().count(), 5);
    assert!(text.lines().all(|l| l.split_whitespace().count() == 8));
    let traj = fogvo_metrics::poses::read_kitti_poses(&out.join("pose/01.txt")).unwrap();
    assert_eq!(traj.len(), 10);
    assert_eq!(p.positions.len(), 10);

    // The trivial baselines are scored on the same frames.
    let rm =
        crate::eval::eval_row_mean_depth(&root, &["00".to_string()], "image_2", &opts).unwrap();
    assert_eq!(rm.count, 10);
    let cv = crate::eval::eval_constant_velocity(
        &root,
        &["00".to_string()],
        "image_2",
        "01",
        &out.join("cv"),
    )
    .unwrap();
    assert_eq!(cv.ate.count, 6);

    // `repro report --flip-average`: each run gets a second, flip-averaged row from RUN/eval_flip.
    // The measured rows of `repro report --flip-average --run RUN --out OUT`.
    let report_rows = |run: &Path, out: &Path| -> Vec<serde_json::Value> {
        crate::ablation::report_cmd(&crate::ablation::ReportArgs {
            runs: vec![run.to_path_buf()],
            data: Some(root.clone()),
            out: out.to_path_buf(),
            baselines: false,
            every: 1,
            refine_pose: 0,
            flip_average: true,
            device: "cpu".into(),
        })
        .unwrap();
        let js: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("tables.json")).unwrap())
                .unwrap();
        js["table1_table3_measured"].as_array().unwrap().clone()
    };
    let report_dir = dir.path().join("report");
    let rows = report_rows(&run, &report_dir);
    assert_eq!(rows.len(), 2, "{rows:?}");
    let (name, seed) = (model.cfg.run.name.clone(), model.cfg.run.seed);
    assert_eq!(rows[0]["variant"], name.as_str());
    let flip_row = format!(
        "{}{}",
        crate::report::label(&name),
        crate::report::FLIP_SUFFIX
    );
    assert_eq!(rows[1]["variant"], flip_row.as_str());
    // Both rows record the run's seed (`repro seeds` pairs rows by it).
    assert_eq!(rows[0]["seed"], model.cfg.run.seed);
    assert_eq!(rows[1]["seed"], model.cfg.run.seed);
    let abs_rel = |r: &serde_json::Value| r["depth"]["ok"]["abs_rel"].as_f64().unwrap();
    let (plain, flipped) = (abs_rel(&rows[0]), abs_rel(&rows[1]));
    assert!(flipped.is_finite() && flipped != plain, "{plain} {flipped}");
    let ate = |r: &serde_json::Value| r["pose"]["ok"]["01"]["mean"].as_f64().unwrap();
    assert!(ate(&rows[1]).is_finite() && ate(&rows[0]).is_finite());
    let flipped_pngs =
        crate::eval::seq::list_files(&run.join("eval_flip/depth/01"), "png").unwrap();
    assert_eq!(flipped_pngs.len(), 10);
    // Both rows come from one pass over the frames and one over the flipped frames, and equal the
    // scores of separate evaluations of the plain and the flip-averaged model.
    assert_eq!(abs_rel(&rows[0]), d.errors.abs_rel);
    assert_eq!(ate(&rows[0]), p.ate.mean);
    let flip_model = crate::eval::Model {
        flip_average: true,
        ..model
    };
    let separate = dir.path().join("eval_flip_separate");
    let d_flip = crate::eval::eval_depth(&flip_model, &opts, &separate).unwrap();
    let p_flip = crate::eval::eval_pose_sequence(
        &flip_model,
        &root,
        "01",
        &separate.join("pose"),
        &crate::eval::refine::RefineOptions::new(0),
    )
    .unwrap();
    assert_eq!(abs_rel(&rows[1]), d_flip.errors.abs_rel);
    assert_eq!(ate(&rows[1]), p_flip.ate.mean);
    let md = std::fs::read_to_string(report_dir.join("report.md")).unwrap();
    assert!(md.contains("## Flip averaging"), "{md}");

    // A run that cannot be loaded (a config, no checkpoint) gets both rows, failed, named and seeded.
    let empty = dir.path().join("no_checkpoint");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::copy(run.join("config.toml"), empty.join("config.toml")).unwrap();
    let rows = report_rows(&empty, &dir.path().join("report_failed"));
    assert_eq!(rows.len(), 2, "{rows:?}");
    assert_eq!(rows[0]["variant"], name.as_str());
    assert_eq!(rows[1]["variant"], flip_row.as_str());
    for r in &rows {
        assert_eq!(r["seed"], seed);
        let why = r["depth"]["failed"].as_str().unwrap();
        assert!(why.starts_with("loading:"), "{why}");
        assert_eq!(r["pose"]["failed"].as_str(), Some(why));
    }
}

/// Sets one option of a config.
type SetOption = fn(&mut TrainConfig);

/// Options of `[recipe]` and `[model]` that change the view synthesis: each must change the loss it
/// acts on in one step (same nets, same batch) and keep every term finite.
#[test]
fn recipe_options_change_their_loss_and_stay_finite() {
    use super::recipe::{BatchNormMode, DepthUnit, Target};
    let _g = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = world(dir.path());
    let options: [(&str, &str, SetOption); 11] = [
        ("configs' defaults", "photometric_fwd", |c| {
            assert!(
                c.recipe.depth_unit == DepthUnit::Snippet
                    && c.recipe.target == Target::Centre
                    && c.recipe.auto_mask
                    && c.recipe.full_resolution_scales
                    && c.recipe.backward_pose_bn == BatchNormMode::Eval
                    && c.model.pyramid_grid == Grid::Stride
            )
        }),
        // Only the coarse scales' losses differ (scale 0 is full size either way).
        ("full_resolution_scales = false", "photometric_fwd", |c| {
            c.recipe.full_resolution_scales = false
        }),
        // Bounded is DESIGN.md's depth; image, batch and road are the other mean-normalised units.
        ("depth_unit = bounded", "photometric_fwd", |c| {
            c.recipe.depth_unit = DepthUnit::Bounded
        }),
        ("depth_unit = batch", "photometric_fwd", |c| {
            c.recipe.depth_unit = DepthUnit::Batch
        }),
        ("depth_unit = image", "photometric_fwd", |c| {
            c.recipe.depth_unit = DepthUnit::Image
        }),
        ("depth_unit = road", "photometric_fwd", |c| {
            c.recipe.depth_unit = DepthUnit::Road
        }),
        // Other decoders (the same weights) and other coarse images and intrinsics.
        ("pyramid_grid = centre", "photometric_fwd", |c| {
            c.model.pyramid_grid = Grid::Centre
        }),
        ("target = pair", "photometric_fwd", |c| {
            c.recipe.target = Target::Pair
        }),
        // Five frames: the centre frame from all four others, two of them through chained poses.
        ("snippet_length = 5", "photometric_fwd", |c| {
            c.data.snippet_length = 5
        }),
        ("auto_mask = false", "photometric_fwd", |c| {
            c.recipe.auto_mask = false
        }),
        // Train-mode batch norm changes only the backward half's pose pass.
        ("backward_pose_bn = train", "photometric_bwd", |c| {
            c.recipe.backward_pose_bn = BatchNormMode::Train
        }),
    ];
    let mut results = Vec::new();
    for (name, key, set) in options {
        let mut cfg = tiny("complete");
        set(&mut cfg);
        cfg.validate().unwrap();
        let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
        let batch = world_batch(&root, &cfg, 0);
        let (losses, _) = t.train_step(&batch).unwrap();
        for (k, v) in &losses.values {
            assert!(v.is_finite(), "{name}: {k} = {v}");
        }
        for k in [
            "pose_trans_fwd",
            "pose_rot_fwd",
            "pose_trans_bwd",
            "disp_mean_s3",
            "cycle",
        ] {
            assert!(
                losses.values[k].is_finite() && losses.values[k] >= 0.0,
                "{name}: {k}"
            );
        }
        if name == "configs' defaults" {
            let a = losses.values["auto_masked"];
            assert!(a > 0.0 && a < 1.0, "auto_masked {a}");
        }
        results.push((name, key, losses.values.clone()));
    }
    let base = &results[0].2;
    for (name, key, v) in &results[1..] {
        assert!(
            (v[*key] - base[*key]).abs() > 1e-6,
            "{name} changed nothing in {key}: {} vs {}",
            v[*key],
            base[*key]
        );
    }
}

/// The centre target of a 5-frame snippet takes every other frame as a source, nearest first, with
/// the pair transforms chained: known answer on pure translations `t_i = (i + 1, 0, 0)` of pair i.
#[test]
fn centre_target_chains_the_pair_poses_of_far_sources() {
    use super::cycle::{Arrangement, source_transforms};
    use super::recipe::Target;
    let arr = Arrangement::new(Target::Centre, 5);
    assert_eq!((arr.first, arr.count), (2, 1));
    assert_eq!(arr.sources, vec![1, 3, 0, 4]);
    let pairs: Vec<Tensor> = (0..4)
        .map(|i| {
            let mut m = [0.0f32; 16];
            for d in 0..4 {
                m[d * 5] = 1.0;
            }
            m[3] = (i + 1) as f32;
            Tensor::from_slice(&m).view([4, 4])
        })
        .collect();
    let t_pairs = Tensor::stack(&pairs, 0).unsqueeze(0);
    let tx: Vec<f64> = source_transforms(&arr, &t_pairs)
        .unwrap()
        .iter()
        .map(|t| t.double_value(&[0, 0, 3]))
        .collect();
    // T_{1,2} = T(p_1)^-1, T_{3,2} = T(p_2), T_{0,2} = (T(p_1) T(p_0))^-1, T_{4,2} = T(p_3) T(p_2).
    assert_eq!(tx, vec![-2.0, 3.0, -3.0, 7.0]);
    // Three frames keep monodepth2's two neighbours.
    let arr3 = Arrangement::new(Target::Centre, 3);
    assert_eq!(arr3.sources, vec![0, 2]);
}

/// `depth_unit = "learned"`: the level head starts at zero, so the first step's losses are the
/// snippet unit's; the step moves the head off zero, the level is logged, a checkpoint keeps it,
/// and the evaluation's refinement depth carries its `exp`.
#[test]
fn learned_depth_level_starts_as_the_snippet_unit_and_learns() {
    use super::recipe::DepthUnit;
    let _g = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = world(dir.path());
    let mut losses = Vec::new();
    let mut learned = None;
    for unit in [DepthUnit::Snippet, DepthUnit::Learned] {
        let mut cfg = tiny("baseline");
        cfg.recipe.depth_unit = unit;
        let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
        assert_eq!(t.nets.generator.level.is_some(), unit == DepthUnit::Learned);
        let batch = world_batch(&root, &cfg, 0);
        let (l, _) = t.train_step(&batch).unwrap();
        losses.push(l.values.clone());
        if unit == DepthUnit::Learned {
            learned = Some((t, cfg, batch));
        }
    }
    let (snippet, level) = (&losses[0], &losses[1]);
    for k in ["photometric_fwd", "smoothness", "pose_trans_fwd"] {
        assert!(
            (snippet[k] - level[k]).abs() <= 1e-6 * snippet[k].abs().max(1e-3),
            "{k}: {} vs {}",
            snippet[k],
            level[k]
        );
    }
    // Zero at the start of the step, so the logged mean level is 0 and its spread 0.
    assert!(level["depth_level"].abs() < 1e-9 && level["depth_level_std"].abs() < 1e-9);
    assert!(!snippet.contains_key("depth_level"));
    let (mut t, cfg, batch) = learned.unwrap();
    let w = variable(&t.nets.generator.depth_vs, "level.weight");
    assert!(
        w.abs().max().double_value(&[]) > 1e-6,
        "the head did not move"
    );
    let (l2, _) = t.train_step(&batch).unwrap();
    assert!(
        l2.values["depth_level"].abs() > 1e-7,
        "{}",
        l2.values["depth_level"]
    );
    // A checkpoint holds the head: fresh nets loaded from it give the same level.
    let saved = t.save(&dir.path().join("ck"), &l2).unwrap();
    let mut fresh = super::model::InferenceNets::new(&cfg, Device::Cpu).unwrap();
    fresh.load_trained(&saved).unwrap();
    let x = batch.frames.select(1, 0);
    let deepest = t.nets.generator.depth.deepest_features(&x).unwrap();
    let (a, b) = (
        t.nets.generator.depth_level(&deepest).unwrap(),
        fresh.depth_level(&deepest).unwrap(),
    );
    assert!((a - &b).abs().max().double_value(&[]) < 1e-7);
    // The refinement's depth: the snippet unit times exp of the window's mean level.
    let depth = Tensor::ones([2, 1, 4, 4], (tch::Kind::Float, Device::Cpu)) * 5.0;
    let lv = Tensor::from_slice(&[0.2f32, 0.4]).view([2, 1]);
    let mut recipe = cfg.recipe.clone();
    let plain = crate::eval::refine::unit_depths(&depth, None, &recipe, 2).unwrap();
    recipe.depth_unit = DepthUnit::Learned;
    let with = crate::eval::refine::unit_depths(&depth, Some(&lv), &recipe, 2).unwrap();
    let ratio = (with / plain).mean(tch::Kind::Float).double_value(&[]);
    assert!((ratio - 0.3f64.exp()).abs() < 1e-5, "{ratio}");
}

/// A copy of the variable of `vs` whose name ends with `suffix`.
fn variable(vs: &tch::nn::VarStore, suffix: &str) -> Tensor {
    let vars = vs.variables();
    let (_, w) = vars
        .iter()
        .find(|(k, _)| k.ends_with(suffix))
        .unwrap_or_else(|| panic!("no variable *{suffix}"));
    w.copy()
}

/// A copy of the pose net's variable whose name ends with `suffix`.
fn pose_weight(t: &Trainer, suffix: &str) -> Tensor {
    variable(&t.nets.generator.pose_vs, suffix)
}

/// The `vid2depth` preset computes Vid2Depth's L_3D; the rotation teacher, the rotation scale and the
/// flow features train; the yaw watch reads the world's ground truth.
#[test]
fn vid2depth_preset_and_pose_options_take_a_finite_step() {
    let _g = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = world(dir.path());
    let cfg = tiny("vid2depth");
    cfg.validate().unwrap();
    let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    let batch = world_batch(&root, &cfg, 0);
    let (l, _) = t.train_step(&batch).unwrap();
    let icp = l.values["icp"];
    assert!(icp.is_finite() && icp > 0.0, "icp {icp}");
    assert!(!l.values.contains_key("teacher"));

    let mut cfg = tiny("complete");
    cfg.loss.teacher = 0.1;
    cfg.model.rotation_scale = 0.1;
    cfg.model.pose_flow_features = true;
    cfg.validate().unwrap();
    let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    let batch = world_batch(&root, &cfg, 0);
    let (l, _) = t.train_step(&batch).unwrap();
    for k in ["teacher", "yaw_gt_abs", "yaw_err_net", "yaw_err_teacher"] {
        let v = l.values[k];
        assert!(v.is_finite() && v >= 0.0, "{k} = {v}");
    }
    assert!(!l.values.contains_key("icp"));
    // The zero-weight regressor predicts no yaw at the first step: its error is the true yaw.
    assert!((l.values["yaw_err_net"] - l.values["yaw_gt_abs"]).abs() < 1e-6);

    // A rotation warm-up [2, 2]: two steps with the gate at 0 leave the regressor's rotation rows
    // at their zero start while its translation rows move; the third step moves the rotation.
    cfg.recipe.rotation_warmup = vec![2, 2];
    cfg.validate().unwrap();
    let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    let rows = |t: &Trainer| {
        let w = pose_weight(t, "regressor.weight");
        let max = |r: i64| w.narrow(0, r, 3).abs().max().double_value(&[]);
        (max(0), max(3))
    };
    assert_eq!(rows(&t), (0.0, 0.0));
    for step in 0..2 {
        let (l, _) = t.train_step(&world_batch(&root, &cfg, step)).unwrap();
        assert_eq!(l.values["rot_gate"], 0.0);
    }
    let (rot, trans) = rows(&t);
    assert!(
        rot == 0.0 && trans > 0.0,
        "rotation rows {rot}, translation rows {trans}"
    );
    let (l, _) = t.train_step(&world_batch(&root, &cfg, 2)).unwrap();
    assert_eq!(l.values["rot_gate"], 1.0);
    assert!(rows(&t).0 > 0.0);
}

/// `[experimental] pose_depth_features`: the complete method steps with the pose net reading the depth
/// net's depth, with either backward pose input; the depth columns of the pose net's first layer
/// train; and the test-time path (depth computed inside, evaluation mode) gives exactly the poses
/// of the same depth handed in.
#[test]
fn pose_depth_features_train_and_match_at_test_time() {
    use super::recipe::BackwardPoseInput;
    let _g = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = world(dir.path());
    for input in [BackwardPoseInput::Pair, BackwardPoseInput::Snippet] {
        let mut cfg = tiny("complete");
        cfg.experimental.pose_depth_features = true;
        cfg.recipe.backward_pose_input = input;
        cfg.validate().unwrap();
        let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
        let fc1 = |t: &Trainer| pose_weight(t, "fc1.weight");
        let before = fc1(&t);
        // Two steps: the zero-weight regressor of `initial_pose` passes no gradient back at the first.
        let mut last = None;
        for step in 0..2 {
            last = Some(t.train_step(&world_batch(&root, &cfg, step)).unwrap().0);
        }
        let (l, batch) = (last.unwrap(), world_batch(&root, &cfg, 0));
        for k in ["photometric", "cycle"] {
            assert!(l.values[k].is_finite(), "{input:?}: {k} = {}", l.values[k]);
        }
        let (cols, d) = (before.size()[1], fogvo_nets::DEPTH_FEATURES);
        let moved = (fc1(&t).narrow(1, cols - d, d) - before.narrow(1, cols - d, d))
            .abs()
            .max()
            .double_value(&[]);
        assert!(moved > 0.0, "{input:?}: the depth columns did not train");

        let g = &t.nets.generator;
        let s = batch.frames.size();
        let flat = batch.frames.reshape([s[0] * s[1], 3, s[3], s[4]]);
        let (given, inside) = tch::no_grad(|| {
            let disp = g.depth.disparities(&flat).unwrap();
            (
                g.poses(&cfg, &batch.frames, Some(&disp[0]), false, false)
                    .unwrap()
                    .poses,
                g.poses(&cfg, &batch.frames, None, false, false)
                    .unwrap()
                    .poses,
            )
        });
        assert_eq!((given - inside).abs().max().double_value(&[]), 0.0);
    }
}

/// The tiny world of [`world`] with the right camera (`repro synth --right`).
fn stereo_world(dir: &Path) -> PathBuf {
    tiny_world(dir, "stereo-world", true)
}

/// The `zhan` preset: one step on a stereo world gives finite, positive stereo and feature terms
/// and moves the depth and pose nets; with flips (the swapped stereo pairs) it still steps.
#[test]
fn zhan_preset_takes_a_finite_step_with_stereo_and_feature_terms() {
    let _g = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = stereo_world(dir.path());
    let mut cfg = tiny("zhan");
    cfg.validate().unwrap();
    let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    let before = snapshot(&t.nets.all_stores());
    let mut last = None;
    for step in 0..2 {
        let batch = world_batch(&root, &cfg, step);
        assert_eq!(
            batch.right_frames.as_ref().unwrap().size(),
            batch.frames.size()
        );
        let (l, _) = t.train_step(&batch).unwrap();
        for k in ["stereo", "feature", "photometric", "smoothness"] {
            let v = l.values[k];
            assert!(v.is_finite() && v > 0.0, "step {step}: {k} = {v}");
        }
        for k in ["icp", "gan", "cycle", "mask_reg"] {
            assert!(!l.values.contains_key(k), "{k} computed");
        }
        last = Some(l);
    }
    let after = snapshot(&t.nets.all_stores());
    for net in ["depth", "pose"] {
        let moved = before
            .iter()
            .filter(|(k, _)| k.starts_with(&format!("{net}/")))
            .any(|(k, v)| (v - &after[k]).abs().max().double_value(&[]) > 0.0);
        assert!(moved, "{net} did not move");
    }
    // The stereo term is computed only with its weight; without right images it is an error
    // caught by the config check.
    let l = last.unwrap();
    assert!(l.values["g_total"] > l.values["stereo"]);
    cfg.data.augment = true;
    let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    let mut flipped = 0;
    for step in 0..4 {
        let mut ds = SnippetDataset::open(&cfg, &root).unwrap();
        let batch = ds.batch(step).unwrap();
        let (l, _) = t.train_step(&batch).unwrap();
        assert!(l.values["stereo"].is_finite() && l.values["feature"].is_finite());
        flipped += ds.flipped_in(step);
    }
    assert!(flipped > 0, "no flipped snippet in 4 augmented batches");
    let mut no_right = cfg.clone();
    no_right.data.stereo = false;
    let err = format!("{:#}", no_right.validate().unwrap_err());
    assert!(err.contains("data.stereo = true"), "{err}");
}

/// A known-answer check of the stereo term's machinery (`stereo_transforms` + the temporal terms'
/// pixel loss, `half_cycle`): with the world's true depth (in `stereo_unit`s) and baseline, the
/// right image reconstructs the left one better than with no baseline or twice the baseline.
#[test]
fn stereo_term_is_lowest_with_the_true_baseline() {
    use super::cycle::{half_loss, stereo_transforms};
    use super::half::{HalfScale, half_cycle};
    use crate::data::{Dataset, DatasetConfig};
    let dir = tempfile::tempdir().unwrap();
    let root = stereo_world(dir.path());
    let cfg = tiny("zhan");
    let ds = Dataset::open(
        &root,
        &DatasetConfig {
            sequences: vec!["00".into()],
            size: (64, 64),
            augment: None,
            load_depth: true,
            stereo: true,
            ..DatasetConfig::default()
        },
    )
    .unwrap();
    let s = ds.get(0).unwrap();
    let l = s.frames.size()[0];
    let unit = cfg.loss.stereo_unit;
    let depth = s.depth.as_ref().unwrap();
    let depth = depth.where_self(&depth.gt(0.0), &Tensor::from(1.0e4f32)) / unit;
    let k = s
        .intrinsics
        .to_tensor(1, Device::Cpu)
        .expand([l, 3, 3], false)
        .contiguous();
    let scale = HalfScale {
        target: s.frames.shallow_clone(),
        depth,
        k,
        sources: vec![s.right_frames.as_ref().unwrap().shallow_clone()],
        masks: vec![None],
    };
    let b = s.baseline.unwrap() as f32;
    let loss = |baseline: f32| {
        let t = stereo_transforms(&Tensor::from_slice(&[baseline]), l, unit, tch::Kind::Float);
        let out = half_cycle(
            &half_loss(&cfg, fogvo_losses::SourceReduction::Mean),
            &[t],
            std::slice::from_ref(&scale),
        )
        .unwrap();
        out.photometric.double_value(&[])
    };
    let (right, none, double) = (loss(b), loss(0.0), loss(2.0 * b));
    eprintln!("stereo term: {right:.4} at b, {none:.4} at 0, {double:.4} at 2b");
    assert!(
        right > 0.0 && right * 1.5 < none && right * 1.2 < double,
        "stereo term {right} at the true baseline, {none} at 0, {double} at 2b"
    );
}

/// Every variable (trainable or not: batch-norm statistics too) of some stores.
fn all_variables(stores: &[(&'static str, &tch::nn::VarStore)]) -> BTreeMap<String, Tensor> {
    let mut out = BTreeMap::new();
    for (net, vs) in stores {
        for (name, t) in vs.variables() {
            out.insert(format!("{net}/{name}"), t.detach().copy());
        }
    }
    out
}

fn changed(a: &BTreeMap<String, Tensor>, b: &BTreeMap<String, Tensor>) -> Vec<String> {
    a.iter()
        .filter(|(k, v)| (*v - &b[*k]).abs().max().double_value(&[]) > 0.0)
        .map(|(k, _)| k.clone())
        .collect()
}

/// The `geonet` preset with its second stage: one rigid step, then stage-2 steps that train only
/// ResFlowNet. At the start of stage 2 the full flow is the rigid flow (zero residual heads), so
/// its warp is the rigid warp; depth and pose (batch-norm statistics included) do not change while
/// the flow net does; the flow diagnostic is finite and starts with full = rigid; a checkpoint at
/// the stage boundary resumes into the same stage-2 steps.
#[test]
fn geonet_second_stage_trains_only_the_flow_net_and_resumes_across_the_boundary() {
    let _g = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = world(dir.path());
    let mut cfg = tiny("geonet");
    assert!(
        cfg.flow.enabled(),
        "configs/geonet.toml runs the second stage"
    );
    cfg.run.steps = 1;
    cfg.flow.steps = 2;
    cfg.flow.epe_snippets = 2;
    cfg.validate().unwrap();
    let batches: Vec<Batch> = (0..3).map(|s| world_batch(&root, &cfg, s)).collect();
    let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    let (l, _) = t.train_step(&batches[0]).unwrap();
    assert!(
        !l.values.contains_key("flow_warp"),
        "stage 1 is the rigid training"
    );
    assert!(t.in_flow_stage());

    // Full flow = rigid flow before any stage-2 step, at every scale.
    let (_, net) = t.nets.flow.as_ref().unwrap();
    let scales = super::flow::flow_forward(&cfg, &t.nets, net, &batches[1], false).unwrap();
    assert_eq!(scales.len(), 4);
    for sc in &scales {
        assert_eq!((&sc.full - &sc.rigid).abs().max().double_value(&[]), 0.0);
        assert!(sc.rigid.abs().max().double_value(&[]) > 0.0);
    }
    let probe = super::curve::FlowProbe::load(&cfg, &root).unwrap().unwrap();
    let epe0 = probe.measure(&cfg, &t.nets).unwrap().unwrap();
    assert!(epe0.rigid.is_finite() && epe0.rigid > 0.0, "{epe0:?}");
    assert_eq!(epe0.rigid, epe0.full);

    let frozen = all_variables(&[
        ("depth", &t.nets.generator.depth_vs),
        ("pose", &t.nets.generator.pose_vs),
    ]);
    let flow_before = all_variables(&[("flow", &t.nets.flow.as_ref().unwrap().0)]);
    let ckpt = dir.path().join("ckpt");
    t.save(&ckpt, &l).unwrap();
    let mut straight = Vec::new();
    for b in &batches[1..] {
        straight.push(t.train_step(b).unwrap().0.values);
    }
    let first = &straight[0];
    assert_eq!(first["stage"], 2.0);
    for k in [
        "flow_warp",
        "flow_smoothness",
        "flow_consistency",
        "f_total",
        "f_grad_norm",
    ] {
        assert!(
            first[k].is_finite() && first[k] >= 0.0,
            "{k} = {}",
            first[k]
        );
    }
    assert!(first["flow_warp"] > 0.0 && first["f_grad_norm"] > 0.0);
    assert!((0.0..=1.0).contains(&first["flow_noc"]));
    // The first stage-2 loss is computed at the zero residual: the full warp is the rigid warp.
    assert_eq!(first["flow_residual_px"], 0.0);
    assert_eq!(
        first["flow_photometric_full"],
        first["flow_photometric_rigid"]
    );
    let after = all_variables(&[
        ("depth", &t.nets.generator.depth_vs),
        ("pose", &t.nets.generator.pose_vs),
    ]);
    assert!(
        changed(&frozen, &after).is_empty(),
        "{:?}",
        changed(&frozen, &after)
    );
    let flow_after = all_variables(&[("flow", &t.nets.flow.as_ref().unwrap().0)]);
    let moved = changed(&flow_before, &flow_after);
    assert!(moved.iter().any(|k| k.contains("head_0")), "{moved:?}");
    assert!(moved.iter().any(|k| k.contains("encoder")), "{moved:?}");
    assert!(straight[1]["flow_residual_px"] > 0.0);
    let epe = probe.measure(&cfg, &t.nets).unwrap().unwrap();
    assert!(epe.full.is_finite() && epe.full != epe.rigid, "{epe:?}");
    assert_eq!(epe.rigid, epe0.rigid, "the rigid flow is frozen");

    // Resume at the stage boundary: the checkpoint carries the flow net, and the same steps follow.
    let latest = super::checkpoint::latest(&ckpt).unwrap().unwrap().0;
    assert!(latest.join("flow.safetensors").is_file());
    assert!(latest.join("adam_f.safetensors").is_file());
    let mut r = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    assert_eq!(r.resume(&ckpt).unwrap(), Some(1));
    for (b, want) in batches[1..].iter().zip(&straight) {
        let got = r.train_step(b).unwrap().0.values;
        for (k, v) in want {
            assert!(
                (got[k] - v).abs() <= 1e-6 * v.abs().max(1e-6),
                "{k}: {} vs {v}",
                got[k]
            );
        }
    }
    // A rigid checkpoint written without [flow] starts the second stage with a fresh flow net.
    let mut rigid_cfg = cfg.clone();
    rigid_cfg.flow.steps = 0;
    let mut rigid = Trainer::new(&rigid_cfg, Device::Cpu, None).unwrap();
    let (l, _) = rigid.train_step(&batches[0]).unwrap();
    let ckpt2 = dir.path().join("ckpt-rigid");
    rigid.save(&ckpt2, &l).unwrap();
    let mut r2 = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    assert_eq!(r2.resume(&ckpt2).unwrap(), Some(1));
    let got = r2.train_step(&batches[1]).unwrap().0.values;
    assert!((got["f_total"] - first["f_total"]).abs() <= 1e-6 * first["f_total"].abs());
}

#[test]
fn cycle_gradient_backward_holds_the_forward_pose_fixed() {
    use super::cycle::cycle_term;
    use super::recipe::CycleGradient;
    let opts = (tch::Kind::Float, Device::Cpu);
    for mode in [CycleGradient::Both, CycleGradient::Backward] {
        let p_f = Tensor::from_slice(&[0.01f32, 0.0, 0.0, 0.0, 0.0, -0.5])
            .view([1, 6])
            .set_requires_grad(true);
        let p_b = Tensor::zeros([1, 6], opts).set_requires_grad(true);
        let l = cycle_term(&p_f, &p_b, mode).unwrap();
        // || p_f - p_b || of the example: sqrt(0.01^2 + 0.5^2), the same value in both modes.
        let want = (0.01f64 * 0.01 + 0.25).sqrt();
        assert!((l.double_value(&[]) - want).abs() < 1e-6, "{mode:?}");
        l.backward();
        let gb = p_b.grad().abs().sum(tch::Kind::Float).double_value(&[]);
        assert!(gb > 0.9, "{mode:?}: p_b gets L_cyc's gradient, |g| = {gb}");
        let gf = p_f.grad();
        let gf = if gf.defined() {
            gf.abs().sum(tch::Kind::Float).double_value(&[])
        } else {
            0.0
        };
        match mode {
            CycleGradient::Both => assert!(gf > 0.9, "p_f gets the gradient too, |g| = {gf}"),
            CycleGradient::Backward => assert_eq!(gf, 0.0, "p_f is held fixed"),
        }
    }
}

#[test]
fn gradient_share_keeps_the_value_and_scales_the_gradient() {
    use super::cycle::gradient_share;
    for w in [0.0, 0.3, 1.0] {
        let t = Tensor::from_slice(&[0.5f32, -2.0, 3.0]).set_requires_grad(true);
        let s = gradient_share(&t, w);
        let value: Vec<f32> = Vec::try_from(&s.detach()).unwrap();
        assert_eq!(value, vec![0.5, -2.0, 3.0], "w = {w}");
        // d/dt sum(s^2) = 2 t w.
        s.square().sum(tch::Kind::Float).backward();
        let g: Vec<f32> = Vec::try_from(&t.grad()).unwrap();
        for (gi, ti) in g.iter().zip([0.5f32, -2.0, 3.0]) {
            let want = 2.0 * ti * w as f32;
            assert!((gi - want).abs() < 1e-6, "w = {w}: {gi} vs {want}");
        }
    }
    let mut cfg = tiny("complete");
    cfg.experimental.backward_pose_grad = 1.5;
    let err = format!("{:#}", cfg.validate().unwrap_err());
    assert!(err.contains("experimental.backward_pose_grad"), "{err}");
}

/// With a pose CNN (no BiLSTM) and the backward pass's batch norm in eval mode, each pair's pose
/// depends on that pair alone, so `backward_pose_input = "snippet"` must give the backward half
/// exactly the poses, masks and losses of `"pair"`: a check of which pair of which snippet it
/// reads, for the centre target (one synthesised frame) and the pair target (one per pair). With
/// the BiLSTM the two inputs differ. The second step is compared: at the first, the pose net's
/// zero-weight last layer gives every pair the initial pose whatever it sees.
#[test]
fn backward_pose_snippet_equals_pair_for_a_pose_cnn() {
    use super::recipe::{BackwardPoseInput, BatchNormMode, Target};
    let _g = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = world(dir.path());
    let run = |lstm: bool, target: Target, input: BackwardPoseInput| {
        let mut cfg = tiny("complete");
        cfg.method.pose_lstm = lstm;
        cfg.recipe.backward_pose_bn = BatchNormMode::Eval;
        cfg.recipe.target = target;
        cfg.recipe.backward_pose_input = input;
        cfg.validate().unwrap();
        let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
        t.train_step(&world_batch(&root, &cfg, 0)).unwrap();
        t.train_step(&world_batch(&root, &cfg, 1)).unwrap().0.values
    };
    let keys = [
        "photometric_bwd",
        "pose_trans_bwd",
        "pose_rot_bwd",
        "cycle",
        "mask_reg",
    ];
    for target in [Target::Centre, Target::Pair] {
        let pair = run(false, target, BackwardPoseInput::Pair);
        let snippet = run(false, target, BackwardPoseInput::Snippet);
        for k in keys {
            let (a, b) = (pair[k], snippet[k]);
            assert!(a.is_finite() && a > 0.0, "{target:?} {k} = {a}");
            assert!(
                (a - b).abs() <= 1e-5 * a.abs(),
                "{target:?} {k}: pair {a} vs snippet {b}"
            );
        }
    }
    let pair = run(true, Target::Centre, BackwardPoseInput::Pair);
    let snippet = run(true, Target::Centre, BackwardPoseInput::Snippet);
    let k = "pose_rot_bwd";
    assert!(
        (pair[k] - snippet[k]).abs() > 1e-6 * pair[k].abs(),
        "the BiLSTM over the snippet changed nothing: {} vs {}",
        pair[k],
        snippet[k]
    );
}

/// `[experimental] pose_width`: the pose encoder alone gets the width (its stem convolution's output
/// channels), the depth encoder keeps `[model] encoder_width`, and the complete method steps; a
/// negative width is refused, naming the key.
#[test]
fn pose_width_widens_only_the_pose_encoder() {
    let _g = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = world(dir.path());
    let mut cfg = tiny("complete");
    cfg.experimental.pose_width = 2 * cfg.model.encoder_width;
    cfg.validate().unwrap();
    let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    let stem = |vs: &tch::nn::VarStore| variable(vs, "encoder.conv1.weight").size()[0];
    assert_eq!(stem(&t.nets.generator.pose_vs), 2 * cfg.model.encoder_width);
    assert_eq!(stem(&t.nets.generator.depth_vs), cfg.model.encoder_width);
    let (l, _) = t.train_step(&world_batch(&root, &cfg, 0)).unwrap();
    assert!(l.values["g_total"].is_finite());
    cfg.experimental.pose_width = -1;
    let err = cfg.validate().unwrap_err().to_string();
    assert!(err.contains("experimental.pose_width"), "{err}");
}

/// `[optim] ema`: after every step each float variable of depth and pose (batch norm's running
/// statistics included) is `γ_t w̄ + (1 - γ_t) w` of the previous average and the new weights, with
/// `γ_t = min(γ, (1 + t) / (10 + t))`; integer buffers equal the trained ones. A checkpoint carries the
/// averages, evaluation loads them and `--resume` restores both the trained weights and the averages,
/// so the next step's averages match an uninterrupted run's.
#[test]
fn weight_average_follows_its_update_and_survives_a_checkpoint() {
    let _guard = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let root = world(dir.path());
    let mut cfg = tiny("baseline");
    cfg.optim.ema = 0.9;
    let mut ds = SnippetDataset::open(&cfg, &root).unwrap();
    let batches: Vec<Batch> = (0..3).map(|s| ds.batch(s).unwrap()).collect();
    let mut t = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    let stores = |n: &super::model::InferenceNets| {
        all_variables(&[("depth", &n.depth_vs), ("pose", &n.pose_vs)])
    };
    assert!(changed(&stores(&t.nets.generator), &stores(t.evaluated())).is_empty());
    let mut last = None;
    for (step, b) in batches[..2].iter().enumerate() {
        let before = stores(t.evaluated());
        last = Some(t.train_step(b).unwrap().0);
        let (trained, avg) = (stores(&t.nets.generator), stores(t.evaluated()));
        let g = t.ema.as_ref().unwrap().decay_at(step as u64);
        assert_eq!(g, 0.9f64.min((1.0 + step as f64) / (10.0 + step as f64)));
        let mut floats = 0;
        for (k, a) in &avg {
            let want = if a.is_floating_point() {
                floats += 1;
                &before[k] * g + &trained[k] * (1.0 - g)
            } else {
                trained[k].shallow_clone()
            };
            let err = (a - &want).abs().max().double_value(&[]);
            assert!(err <= 1e-6, "step {step}: {k} off by {err}");
        }
        assert!(floats > 100, "{floats} float variables");
        // The average lags the trained weights.
        assert!(
            changed(&trained, &avg)
                .iter()
                .any(|k| k.contains("encoder"))
        );
    }
    let ckpt = dir.path().join("ckpt");
    let saved = t.save(&ckpt, last.as_ref().unwrap()).unwrap();
    for f in ["depth_ema", "pose_ema", "depth", "pose"] {
        assert!(saved.join(format!("{f}.safetensors")).is_file(), "{f}");
    }
    let counts = super::checkpoint::parameter_counts(&saved).unwrap();
    assert!(
        counts.iter().all(|(n, _)| !n.ends_with("_ema")),
        "{counts:?}"
    );
    // Evaluation reads the averages.
    let mut eval = super::model::InferenceNets::new(&cfg, Device::Cpu).unwrap();
    eval.load_checkpoint(&saved).unwrap();
    assert!(changed(&stores(t.evaluated()), &stores(&eval)).is_empty());
    // Resume restores the trained weights and the averages; the next step matches.
    t.train_step(&batches[2]).unwrap();
    let mut r = Trainer::new(&cfg, Device::Cpu, None).unwrap();
    assert_eq!(r.resume(&ckpt).unwrap(), Some(2));
    r.train_step(&batches[2]).unwrap();
    for (a, b) in [
        (stores(&t.nets.generator), stores(&r.nets.generator)),
        (stores(t.evaluated()), stores(r.evaluated())),
    ] {
        for (k, v) in &a {
            let err = (v - &b[k]).abs().max().double_value(&[]);
            assert!(err <= 1e-5, "{k}: resumed off by {err}");
        }
    }
}
