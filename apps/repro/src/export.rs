//! `repro export`: the depth and pose networks of a trained run as ONNX files, with a JSON sidecar,
//! for inference without fogvo or libtorch (ONNX Runtime, TensorRT, OpenCV DNN, ...).
//!
//! ```text
//! OUT/model.json               the sidecar: input size, normalisation, depth mapping, pose and
//!                              intrinsics conventions, architecture, the run and step exported
//! OUT/depth.onnx               image (B, 3, H, W) -> disparity, depth (B, 1, H, W)
//! OUT/pose.onnx                snippet (B, L, 3, H, W) -> poses (B, L-1, 6)
//! OUT/reference.safetensors    a probe input and repro's own outputs on it (image, disparity, depth,
//!                              snippet, poses), to check any runtime against
//! OUT/check.json               ONNX Runtime against the reference: max differences per output
//! ```
//!
//! The graphs come from a PyTorch mirror of the fogvo-nets modules (`scripts/export_onnx.py`,
//! embedded in this binary) that loads the run's safetensors by name and calls `torch.onnx.export`;
//! it runs in the project's Python (`--python`, else `FOGVO_PYTHON`, else `.venv/bin/python`). The
//! reference outputs are computed here, by the same code as `repro infer` (`eval::Model`), and the
//! export fails unless ONNX Runtime reproduces them to `--tolerance` (1e-4: disparity and poses
//! absolutely, depth relatively, since it spans 0.1..100 m).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{Context, Result, bail};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tch::{Device, Tensor};

use fogvo_nets::{
    DecoderConfig, EncoderConfig, EncoderDecoderConfig, IMAGENET_MEAN, IMAGENET_STD, PoseNetConfig,
};
use fogvo_warp::{MAX_DEPTH, MIN_DEPTH};

use crate::eval::seq::{list_files, load_image};
use crate::eval::{Model, SNIPPET_LENGTH};
use crate::fsutil::tmp_file_for;
use crate::train::checkpoint;
use crate::train::model::{DEPTH, POSE, pose_config};
use crate::train::rundir::{RunDir, write_atomic};

/// The exporter, run with the project's Python.
const EXPORT_SCRIPT: &str = include_str!("../../../scripts/export_onnx.py");
/// Version of the sidecar's layout.
pub const SIDECAR_FORMAT: u32 = 1;
/// Default agreement required between ONNX Runtime and repro.
pub const DEFAULT_TOLERANCE: f64 = 1e-4;
/// Frames in the random probe's depth batch (two, so that the dynamic batch is exercised).
const PROBE_BATCH: i64 = 2;
/// Lines of the exporter's stderr quoted when it fails.
const STDERR_LINES: usize = 20;
/// Seed of the random probe input.
const PROBE_SEED: u64 = 0x000f_090e;

/// `repro export` arguments.
#[derive(clap::Args, Debug)]
pub struct ExportArgs {
    /// Run directory; its latest checkpoint is exported.
    #[arg(long)]
    pub run: PathBuf,
    /// Output folder: depth.onnx, pose.onnx, model.json, reference.safetensors, check.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Frames (PNG or JPEG, sorted by name) for the reference check: the first two for depth, the first
    /// `--snippet-length` as a pose snippet. Default: a fixed random probe at the run's size.
    #[arg(long)]
    pub images: Option<PathBuf>,
    /// Frames per pose-graph input, L >= 2: fixed in the ONNX file, since the exporter unrolls the
    /// BiLSTM over the time steps (default: the 5-frame windows of `repro infer`).
    #[arg(long, default_value_t = SNIPPET_LENGTH)]
    pub snippet_length: usize,
    /// Python with torch, onnxscript and onnxruntime (default: $FOGVO_PYTHON, else .venv/bin/python).
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// Largest difference allowed between ONNX Runtime and repro (depth: relative).
    #[arg(long, default_value_t = DEFAULT_TOLERANCE)]
    pub tolerance: f64,
    /// Write the ONNX files without running ONNX Runtime on them.
    #[arg(long)]
    pub no_verify: bool,
}

/// The input both graphs take.
#[derive(Debug, Serialize)]
struct InputSpec {
    height: usize,
    width: usize,
    layout: &'static str,
    colour: &'static str,
    range: [f64; 2],
    resize: &'static str,
    normalisation: &'static str,
    mean: [f64; 3],
    std: [f64; 3],
}

/// The depth graph and the architecture the mirror builds.
#[derive(Debug, Serialize)]
struct DepthSpec {
    file: &'static str,
    input: &'static str,
    outputs: [&'static str; 2],
    multitask: bool,
    encoder: EncoderConfig,
    decoder: DecoderConfig,
    min_depth: f64,
    max_depth: f64,
    mapping: &'static str,
    scale: &'static str,
    weights: PathBuf,
}

/// The pose graph and the architecture the mirror builds.
#[derive(Debug, Serialize)]
struct PoseSpec {
    file: &'static str,
    input: &'static str,
    outputs: [&'static str; 1],
    #[serde(flatten)]
    net: PoseNetConfig,
    snippet_length: usize,
    training_snippet_length: usize,
    convention: &'static str,
    weights: PathBuf,
}

/// The camera the run was trained for: the graphs take no intrinsics.
#[derive(Debug, Serialize)]
struct IntrinsicsSpec {
    used_by_graphs: bool,
    camera: String,
    convention: &'static str,
}

/// Where the exported weights come from.
#[derive(Debug, Serialize)]
struct SourceSpec {
    run: PathBuf,
    variant: String,
    step: u64,
    checkpoint: PathBuf,
    fogvo: &'static str,
}

/// `model.json`.
#[derive(Debug, Serialize)]
struct Sidecar {
    format: u32,
    source: SourceSpec,
    input: InputSpec,
    depth: DepthSpec,
    pose: PoseSpec,
    intrinsics: IntrinsicsSpec,
}

fn sidecar(model: &Model, run: &Path, checkpoint: &Path, length: usize) -> Result<Sidecar> {
    let cfg = &model.cfg;
    let m = &cfg.model;
    let channels: [i64; 5] = m
        .decoder_channels
        .clone()
        .try_into()
        .map_err(|_| anyhow::anyhow!("model.decoder_channels of the run needs 5 entries"))?;
    let depth_net = EncoderDecoderConfig {
        encoder: EncoderConfig {
            layers: m.depth_layers,
            in_frames: 1,
            base_width: m.encoder_width,
        },
        decoder: DecoderConfig {
            channels,
            out_channels: 1,
            use_skips: true,
            upsample: m.pyramid_grid.upsample(),
        },
    };
    let (h, w) = model.size();
    Ok(Sidecar {
        format: SIDECAR_FORMAT,
        source: SourceSpec {
            run: run.to_path_buf(),
            variant: cfg.run.name.clone(),
            step: model.step,
            checkpoint: checkpoint.to_path_buf(),
            fogvo: env!("CARGO_PKG_VERSION"),
        },
        input: InputSpec {
            height: h,
            width: w,
            layout: "NCHW float32",
            colour: "RGB",
            range: [0.0, 1.0],
            resize: "the frame resized to width x height with a triangle (bilinear, antialiased when \
                     shrinking) filter, as repro infer does; PIL's Image.BILINEAR is the same filter",
            normalisation: "inside the graphs: x' = (x - mean) / std per channel (ImageNet statistics)",
            mean: IMAGENET_MEAN,
            std: IMAGENET_STD,
        },
        depth: DepthSpec {
            file: "depth.onnx",
            input: "image (B, 3, H, W)",
            outputs: ["disparity (B, 1, H, W)", "depth (B, 1, H, W)"],
            multitask: cfg.method.multitask_depth,
            encoder: depth_net.encoder,
            decoder: depth_net.decoder,
            min_depth: MIN_DEPTH,
            max_depth: MAX_DEPTH,
            mapping: "depth = 1 / (1/max_depth + (1/min_depth - 1/max_depth) * disparity), disparity \
                      the sigmoid output of the finest scale",
            scale: "monocular: depth is known up to one factor per image; KITTI evaluation multiplies \
                    it by median(ground truth) / median(prediction)",
            weights: checkpoint.join(format!("{DEPTH}.safetensors")),
        },
        pose: PoseSpec {
            file: "pose.onnx",
            input: "snippet (B, L, 3, H, W), L = snippet_length consecutive frames",
            outputs: ["poses (B, L-1, 6)"],
            net: pose_config(cfg)?,
            snippet_length: length,
            training_snippet_length: cfg.data.snippet_length,
            convention: "[wx, wy, wz, tx, ty, tz] per consecutive pair (frame i, frame i+1): axis-angle \
                         rotation in radians and translation (up to the depth's scale); the matrix \
                         T = [[R(w), t], [0, 1]] (R by Rodrigues) maps points of frame i into frame i+1, \
                         so the camera-to-first-frame poses are P_0 = I, P_{i+1} = P_i T_i^-1 (repro infer \
                         uses windows of 5 frames)",
            weights: checkpoint.join(format!("{POSE}.safetensors")),
        },
        intrinsics: IntrinsicsSpec {
            used_by_graphs: false,
            camera: cfg.data.camera.clone(),
            convention: "the nets were trained with the camera's K scaled to the input size: \
                         fx' = fx W'/W, fy' = fy H'/H, cx' = (cx + 1/2) W'/W - 1/2, \
                         cy' = (cy + 1/2) H'/H - 1/2 (integer pixel centres); depth is along the \
                         optical axis, x right, y down, z forward",
        },
    })
}

/// The probe input: `(image (2, 3, H, W), snippet (B, L, 3, H, W))`, from `images` (B = 1) or
/// random (B = 2).
fn probe(images: Option<&Path>, h: usize, w: usize, length: usize) -> Result<(Tensor, Tensor)> {
    match images {
        Some(dir) => {
            let mut files = list_files(dir, "png")?;
            files.extend(list_files(dir, "jpg")?);
            files.sort();
            if files.len() < length {
                bail!(
                    "{}: the reference check needs --snippet-length = {length} PNG or JPEG frames, found {}",
                    dir.display(),
                    files.len()
                );
            }
            let frames: Vec<Tensor> = files
                .iter()
                .take(length)
                .map(|f| load_image(f, h, w))
                .collect::<Result<_>>()?;
            let snippet = Tensor::stack(&frames, 0);
            Ok((snippet.narrow(0, 0, 2), snippet.unsqueeze(0)))
        }
        None => {
            let mut rng = ChaCha8Rng::seed_from_u64(PROBE_SEED);
            let mut uniform =
                |n: usize| -> Vec<f32> { (0..n).map(|_| rng.r#gen::<f32>()).collect() };
            let (hi, wi) = (h as i64, w as i64);
            let image = Tensor::from_slice(&uniform(PROBE_BATCH as usize * 3 * h * w)).view([
                PROBE_BATCH,
                3,
                hi,
                wi,
            ]);
            let len = length as i64;
            let snippet = Tensor::from_slice(&uniform(PROBE_BATCH as usize * length * 3 * h * w))
                .view([PROBE_BATCH, len, 3, hi, wi]);
            Ok((image, snippet))
        }
    }
}

/// repro's outputs on the probe, by the code paths of `repro infer`.
fn reference(model: &Model, image: &Tensor, snippet: &Tensor) -> Result<Vec<(String, Tensor)>> {
    let depth = model.depth(image)?;
    let (disparity, poses) = tch::no_grad(|| -> Result<(Tensor, Tensor)> {
        let disp = model
            .nets
            .depth
            .disparities(&image.to_device(model.device))?;
        let poses = model
            .nets
            .pose
            .forward_t(&snippet.to_device(model.device), false)?
            .poses;
        Ok((disp[0].to_device(Device::Cpu), poses.to_device(Device::Cpu)))
    })?;
    Ok([
        ("image", image.shallow_clone()),
        ("disparity", disparity),
        ("depth", depth),
        ("snippet", snippet.shallow_clone()),
        ("poses", poses),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.contiguous()))
    .collect())
}

/// The Python that runs the exporter: `--python`, else `$FOGVO_PYTHON`, else `.venv/bin/python`.
fn python(explicit: Option<&Path>) -> PathBuf {
    if let Some(p) = explicit {
        return p.to_path_buf();
    }
    if let Some(p) = std::env::var_os("FOGVO_PYTHON").filter(|p| !p.is_empty()) {
        return PathBuf::from(p);
    }
    let venv = PathBuf::from(".venv/bin/python");
    if venv.is_file() {
        venv
    } else {
        PathBuf::from("python3")
    }
}

/// What `check.json` says (written by the exporter).
#[derive(Debug, serde::Deserialize)]
pub struct CheckReport {
    /// Whether every output agreed to the tolerance (true without verification).
    pub ok: bool,
    /// Per output: `max_abs`, `max_rel`, `max_value`, `ok`.
    #[serde(default)]
    pub outputs: serde_json::Map<String, serde_json::Value>,
}

/// Runs `repro export`; returns the check report.
pub fn run(a: &ExportArgs) -> Result<CheckReport> {
    if !(a.tolerance.is_finite() && a.tolerance > 0.0) {
        bail!("--tolerance {}: needs a positive number", a.tolerance);
    }
    if a.snippet_length < 2 {
        bail!(
            "--snippet-length {}: the pose net needs at least 2 frames",
            a.snippet_length
        );
    }
    let rd = RunDir::open(&a.run)?;
    let (ckpt, _) = checkpoint::latest(&rd.checkpoints())?
        .with_context(|| format!("{} has no checkpoint yet", rd.checkpoints().display()))?;
    let model = Model::open(&a.run, Device::Cpu)?;
    if model.cfg.experimental.pose_depth_features {
        bail!(
            "{}: its pose net reads the depth net's depth ([experimental] pose_depth_features = true), \
             which the ONNX pose graph does not take as an input; export a run without it",
            a.run.display()
        );
    }
    let run_abs =
        std::path::absolute(&a.run).with_context(|| format!("resolving {}", a.run.display()))?;
    let ckpt_abs =
        std::path::absolute(&ckpt).with_context(|| format!("resolving {}", ckpt.display()))?;
    let spec = sidecar(&model, &run_abs, &ckpt_abs, a.snippet_length)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;

    let (h, w) = model.size();
    let (image, snippet) = probe(a.images.as_deref(), h, w, a.snippet_length)?;
    let named = reference(&model, &image, &snippet)?;
    let ref_path = a.out.join("reference.safetensors");
    let tmp = tmp_file_for(&ref_path);
    Tensor::write_safetensors(&named, &tmp)
        .with_context(|| format!("writing {}", ref_path.display()))?;
    std::fs::rename(&tmp, &ref_path)
        .with_context(|| format!("renaming {} -> {}", tmp.display(), ref_path.display()))?;
    let spec_path = a.out.join("model.json");
    write_atomic(&spec_path, serde_json::to_string_pretty(&spec)?.as_bytes())?;

    let py = python(a.python.as_deref());
    let mut cmd = Command::new(&py);
    cmd.arg("-")
        .arg("--spec")
        .arg(&spec_path)
        .arg("--tolerance")
        .arg(a.tolerance.to_string())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if a.no_verify {
        cmd.arg("--no-verify");
    }
    let mut child = cmd
        .spawn()
        .with_context(|| format!("starting {} (set --python or FOGVO_PYTHON)", py.display()))?;
    {
        use std::io::Write;
        let mut stdin = child.stdin.take().context("the exporter's stdin")?;
        stdin
            .write_all(EXPORT_SCRIPT.as_bytes())
            .with_context(|| format!("sending the exporter to {}", py.display()))?;
    }
    let out = child
        .wait_with_output()
        .with_context(|| format!("running {}", py.display()))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let last = stdout.lines().last().unwrap_or_default();
    let report: Option<CheckReport> = serde_json::from_str(last).ok();
    match (out.status.code(), report) {
        (Some(0), Some(r)) | (Some(1), Some(r)) => {
            write_atomic(&a.out.join("check.json"), format!("{last}\n").as_bytes())?;
            if !r.ok {
                bail!(
                    "ONNX Runtime differs from repro by more than {} (see {}): {}",
                    a.tolerance,
                    a.out.join("check.json").display(),
                    serde_json::Value::Object(r.outputs.clone())
                );
            }
            Ok(r)
        }
        (code, _) => {
            // The end of the exporter's stderr holds its error (a traceback, or `export_onnx.py: error: ...`).
            let lines: Vec<&str> = stderr.lines().collect();
            let tail = lines[lines.len().saturating_sub(STDERR_LINES)..].join("\n");
            bail!(
                "the ONNX exporter ({} - < scripts/export_onnx.py) failed with status {}:\n{tail}",
                py.display(),
                code.map_or("none (killed)".to_string(), |c| c.to_string()),
            )
        }
    }
}

/// Prints what [`run`] wrote.
pub fn report(a: &ExportArgs, r: &CheckReport) {
    println!(
        "wrote {}/depth.onnx, pose.onnx, model.json, reference.safetensors",
        a.out.display()
    );
    if a.no_verify {
        println!("not verified (--no-verify)");
        return;
    }
    for (name, v) in &r.outputs {
        println!(
            "  {name}: max |ONNX Runtime - repro| = {:.3e} (relative {:.3e})",
            v["max_abs"].as_f64().unwrap_or(f64::NAN),
            v["max_rel"].as_f64().unwrap_or(f64::NAN)
        );
    }
    println!("ONNX Runtime agrees with repro to {}", a.tolerance);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{ImageSize, WorldConfig, generate_world};
    use crate::train::config::{Grid, TrainConfig};
    use crate::train::{TrainArgs, run as train_run};

    fn configs_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
    }

    /// Trains `cfg` for one step on `world` into `dir/name`.
    fn tiny_run(dir: &Path, world: &Path, name: &str, cfg: &TrainConfig) -> PathBuf {
        let cfg_path = dir.join(format!("{name}.toml"));
        std::fs::write(&cfg_path, cfg.to_toml_string().unwrap()).unwrap();
        let run = dir.join(name);
        let args = TrainArgs {
            config: cfg_path,
            data: Some(world.to_path_buf()),
            out: Some(run.clone()),
            device: Some("cpu".into()),
            steps: Some(1),
            epochs: None,
            resume: false,
            weights: None,
            seed: None,
            quiet: true,
        };
        assert_eq!(train_run(&args).unwrap().steps, 1);
        run
    }

    /// The demo's tiny networks at 64x64 on sequences 00 (train) and 01 (test).
    fn tiny(variant: &str) -> TrainConfig {
        let mut cfg = TrainConfig::load(&configs_dir().join(format!("{variant}.toml"))).unwrap();
        cfg.model = TrainConfig::load(&configs_dir().join("demo.toml"))
            .unwrap()
            .model;
        cfg.data.height = 64;
        cfg.data.width = 64;
        cfg.data.batch_size = 2;
        cfg.data.augment = false;
        cfg.data.train_sequences = vec!["00".into()];
        cfg.data.test_sequences = vec!["01".into()];
        cfg.run.checkpoint_every = 1;
        cfg.run.sample_every = 0;
        cfg
    }

    fn export_args(run: &Path, out: &Path, images: Option<PathBuf>) -> ExportArgs {
        ExportArgs {
            run: run.to_path_buf(),
            out: out.to_path_buf(),
            images,
            snippet_length: SNIPPET_LENGTH,
            python: None,
            tolerance: DEFAULT_TOLERANCE,
            no_verify: false,
        }
    }

    /// Both depth modules (multi-task with the stride grid's aligned up-sampling and masks; plain with
    /// monodepth2's nearest up-sampling and no masks) and both pose nets (with and without the flow
    /// features and rotation scale) exported, then run in ONNX Runtime on frames of
    /// the world and on the random probe: every output within 1e-4 of repro's.
    #[test]
    fn exported_nets_match_repro_in_onnx_runtime() {
        let _guard = crate::train::tests::rng_lock();
        let dir = tempfile::tempdir().unwrap();
        let world = dir.path().join("world");
        let wc = WorldConfig {
            sequences: 2,
            frames: 6,
            size: ImageSize {
                height: 64,
                width: 64,
            },
            beta: 0.02,
            seed: 5,
            right: false,
            illumination: true,
        };
        generate_world(&wc, &world, false).unwrap();

        let mut complete = tiny("complete");
        assert_eq!(complete.model.pyramid_grid, Grid::Stride);
        // The demo's pose net with its flow features and rotation scale, from random weights (the
        // zero-weight regressor of `initial_pose` would hide the features from the poses).
        assert!(complete.model.pose_flow_features && complete.model.rotation_scale == 1.0);
        complete.recipe.initial_pose = Vec::new();
        let mut baseline = tiny("baseline");
        baseline.model.pyramid_grid = Grid::Centre;
        baseline.model.pose_flow_features = false;
        baseline.model.rotation_scale = 0.0;
        baseline.method.explainability_mask = false;
        let frames = world.join("sequences/01/image_2");
        for (name, cfg, images) in [
            ("complete", &complete, Some(frames.clone())),
            ("baseline", &baseline, None),
        ] {
            let run = tiny_run(dir.path(), &world, name, cfg);
            let out = dir.path().join(format!("{name}-onnx"));
            let report = super::run(&export_args(&run, &out, images.clone())).unwrap();
            assert!(report.ok, "{name}: {:?}", report.outputs);
            for output in ["disparity", "depth", "poses"] {
                let v = &report.outputs[output];
                let (abs, max) = (
                    v["max_abs"].as_f64().unwrap(),
                    v["max_value"].as_f64().unwrap(),
                );
                let err = if output == "depth" {
                    v["max_rel"].as_f64().unwrap()
                } else {
                    abs
                };
                assert!(err <= DEFAULT_TOLERANCE, "{name}/{output}: {v}");
                assert!(max > 0.0, "{name}/{output}: the reference is not all zeros");
            }
            let spec: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(out.join("model.json")).unwrap())
                    .unwrap();
            assert_eq!(spec["input"]["height"], 64);
            assert_eq!(spec["depth"]["multitask"], cfg.method.multitask_depth);
            assert_eq!(
                spec["pose"]["predict_masks"],
                cfg.method.explainability_mask
            );
            assert_eq!(spec["source"]["step"], 1);
            for f in ["depth.onnx", "pose.onnx", "check.json"] {
                assert!(
                    std::fs::metadata(out.join(f)).unwrap().len() > 0,
                    "{name}: {f}"
                );
            }
            // The reference holds the probe: world frames (N = 2, one 5-frame snippet) or the
            // random batch of two.
            let reference = Tensor::read_safetensors(out.join("reference.safetensors")).unwrap();
            let shape = |k: &str| reference.iter().find(|(n, _)| n == k).unwrap().1.size();
            let b = if images.is_some() { 1 } else { PROBE_BATCH };
            assert_eq!(shape("image"), [2, 3, 64, 64]);
            assert_eq!(shape("depth"), [2, 1, 64, 64]);
            assert_eq!(shape("snippet"), [b, 5, 3, 64, 64]);
            assert_eq!(shape("poses"), [b, 4, 6]);
        }
    }

    #[test]
    fn export_errors_name_the_run_and_the_argument() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let err = super::run(&export_args(dir.path(), &out, None)).unwrap_err();
        assert!(err.to_string().contains("no config.toml"), "{err}");

        std::fs::write(
            dir.path().join("config.toml"),
            tiny("baseline").to_toml_string().unwrap(),
        )
        .unwrap();
        std::fs::create_dir_all(dir.path().join("checkpoints")).unwrap();
        let err = super::run(&export_args(dir.path(), &out, None)).unwrap_err();
        assert!(err.to_string().contains("has no checkpoint yet"), "{err}");

        let mut a = export_args(dir.path(), &out, None);
        a.tolerance = -1.0;
        let err = super::run(&a).unwrap_err();
        assert!(err.to_string().contains("--tolerance -1"), "{err}");
        let mut a = export_args(dir.path(), &out, None);
        a.snippet_length = 1;
        let err = super::run(&a).unwrap_err();
        assert!(err.to_string().contains("--snippet-length 1"), "{err}");
        assert!(!out.exists(), "nothing written on error");
    }
}
