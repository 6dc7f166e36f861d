//! Parity with PyTorch itself: torchvision ResNet-18/50 and VGG-16 `features`, and torch.nn.LSTM,
//! built by `scripts/nets_parity.py` with a fixed seed and random weights (no download).

use super::max_abs_diff;
use crate::weights::{LoadOptions, load_safetensors, read_safetensors};
use crate::{
    BiLstm, EncoderConfig, IMAGENET_MEAN, IMAGENET_STD, LstmConfig, NetsError, ResNetEncoder,
    Vgg16Features, VggConfig,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use tch::{Device, Tensor, nn::VarStore};

/// The tolerance the issue asks for.
const TOL: f64 = 1e-4;

fn python() -> String {
    std::env::var("FOGVO_PYTHON")
        .ok()
        .or_else(|| option_env!("FOGVO_PYTHON").map(String::from))
        .expect("FOGVO_PYTHON must point at the project's Python (set by .cargo/config.toml; run `make setup`)")
}

/// Runs the reference script once into a temporary folder.
fn reference() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/nets_parity.py");
    let out = Command::new(python())
        .arg(&script)
        .arg(dir.path())
        .output()
        .expect("running FOGVO_PYTHON");
    assert!(
        out.status.success(),
        "nets_parity.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let path = dir.path().to_path_buf();
    (dir, path)
}

fn io(dir: &Path, net: &str) -> BTreeMap<String, Tensor> {
    read_safetensors(&dir.join(format!("{net}_io.safetensors"))).unwrap()
}

/// RGB in [0, 1] from the ImageNet-normalised `x`.
fn denormalise(x: &Tensor) -> Tensor {
    let mean = Tensor::from_slice(&IMAGENET_MEAN.map(|m| m as f32)).view([1, 3, 1, 1]);
    let std = Tensor::from_slice(&IMAGENET_STD.map(|s| s as f32)).view([1, 3, 1, 1]);
    x * std + mean
}

fn check_resnet(dir: &Path, net: &str, layers: usize) {
    let mut vs = VarStore::new(Device::Cpu);
    let enc = ResNetEncoder::new(
        &vs.root(),
        &EncoderConfig {
            layers,
            in_frames: 1,
            base_width: 64,
        },
    )
    .unwrap();
    let file = dir.join(format!("{net}.safetensors"));
    let report = load_safetensors(
        &mut vs,
        &file,
        &LoadOptions {
            strict: true,
            ..LoadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(
        report.unexpected,
        vec!["fc.bias".to_string(), "fc.weight".to_string()],
        "{net}"
    );
    assert!(report.missing.is_empty() && report.expanded.is_empty());
    let io = io(dir, net);
    let x = &io["input"];
    let _g = tch::no_grad_guard();
    let feats = enc.forward_normalised(x, false).unwrap();
    let from_rgb = enc.forward_t(&denormalise(x), false).unwrap();
    for i in 0..5 {
        let reference = &io[&format!("f{i}")];
        let d = max_abs_diff(&feats[i], reference);
        eprintln!(
            "{net} f{i}: max |diff| {d:.2e}, max |ref| {:.2e}",
            reference.abs().max().double_value(&[])
        );
        assert!(d < TOL, "{net} feature {i}: max |diff| {d}");
        // forward_t re-normalises an f32 round trip of the input (x * std + mean): the ~1e-7 input
        // change grows through the random deep net, so this path is checked relative to the magnitude.
        let scale = reference.abs().max().double_value(&[]).max(1.0);
        let d = max_abs_diff(&from_rgb[i], reference);
        assert!(
            d < TOL * scale,
            "{net} feature {i} via forward_t: max |diff| {d}, max |ref| {scale}"
        );
    }
    assert!(
        feats[4].abs().mean(None).double_value(&[]) > 1e-3,
        "degenerate reference"
    );
}

/// The two-frame encoder loaded with conv1 repeated and halved sees `[x, x]` as `x`.
fn check_two_frame(dir: &Path, net: &str, layers: usize) {
    let file = dir.join(format!("{net}.safetensors"));
    let io = io(dir, net);
    let x = &io["input"];
    let _g = tch::no_grad_guard();
    let mut vs2 = VarStore::new(Device::Cpu);
    let enc2 = ResNetEncoder::new(
        &vs2.root(),
        &EncoderConfig {
            layers,
            in_frames: 2,
            base_width: 64,
        },
    )
    .unwrap();
    let plain = LoadOptions {
        strict: true,
        ..LoadOptions::default()
    };
    match load_safetensors(&mut vs2, &file, &plain) {
        Err(NetsError::WeightShape {
            name,
            expected,
            found,
            ..
        }) => {
            assert_eq!(name, "conv1.weight");
            assert_eq!((expected, found), (vec![64, 6, 7, 7], vec![64, 3, 7, 7]));
        }
        other => panic!("expected a shape mismatch on conv1, got {other:?}"),
    }
    let report = load_safetensors(&mut vs2, &file, &LoadOptions::torchvision_encoder("")).unwrap();
    assert_eq!(report.expanded, vec!["conv1.weight".to_string()]);
    let rgb = denormalise(x);
    let feats2 = enc2
        .forward_t(&Tensor::cat(&[&rgb, &rgb], 1), false)
        .unwrap();
    for i in 0..5 {
        let reference = &io[&format!("f{i}")];
        let scale = reference.abs().max().double_value(&[]).max(1.0);
        let d = max_abs_diff(&feats2[i], reference);
        assert!(
            d < TOL * scale,
            "{net} two-frame feature {i}: max |diff| {d}, max |ref| {scale}"
        );
    }
}

fn check_vgg(dir: &Path) {
    let io = io(dir, "vgg16");
    let x = &io["input"];
    let _g = tch::no_grad_guard();
    for layer in [crate::RELU1_2, crate::RELU5_1, crate::VGG16_LAST] {
        let mut vs = VarStore::new(Device::Cpu);
        let vgg = Vgg16Features::new(
            &vs.root(),
            &VggConfig {
                output_layer: layer,
                base_width: 64,
            },
        )
        .unwrap();
        let report = load_safetensors(
            &mut vs,
            &dir.join("vgg16.safetensors"),
            &LoadOptions {
                strict: true,
                ..LoadOptions::default()
            },
        )
        .unwrap();
        assert_eq!(report.missing.len(), 0);
        let reference = &io[&format!("out_{layer}")];
        let d = max_abs_diff(&vgg.forward_normalised(x).unwrap(), reference);
        assert!(d < TOL, "vgg16 features[{layer}]: max |diff| {d}");
        let d = max_abs_diff(&vgg.forward(&denormalise(x)).unwrap(), reference);
        assert!(
            d < TOL,
            "vgg16 features[{layer}] via forward: max |diff| {d}"
        );
    }
}

fn check_lstm(dir: &Path) {
    let mut vs = VarStore::new(Device::Cpu);
    let cfg = LstmConfig {
        input_size: 10,
        hidden_size: 7,
        num_layers: 2,
        bidirectional: true,
        dropout: 0.0,
    };
    let lstm = BiLstm::new(&vs.root(), &cfg).unwrap();
    let report = load_safetensors(
        &mut vs,
        &dir.join("lstm.safetensors"),
        &LoadOptions {
            strict: true,
            ..LoadOptions::default()
        },
    )
    .unwrap();
    assert!(report.unexpected.is_empty(), "{report}");
    assert_eq!(report.loaded.len(), 16);
    let io = io(dir, "lstm");
    let y = lstm.forward_t(&io["input"], false).unwrap();
    let d = max_abs_diff(&y, &io["output"]);
    assert!(d < TOL, "BiLSTM: max |diff| {d}");
}

#[test]
fn matches_pytorch_resnets_vgg_and_lstm() {
    let (_keep, dir) = reference();
    check_resnet(&dir, "resnet18", 18);
    check_two_frame(&dir, "resnet18", 18);
    check_resnet(&dir, "resnet50", 50);
    check_vgg(&dir);
    check_lstm(&dir);
    // Strict loading of a file without the network's names fails and names the file.
    let mut vs = VarStore::new(Device::Cpu);
    ResNetEncoder::new(&vs.root(), &EncoderConfig::tiny()).unwrap();
    let err = load_safetensors(
        &mut vs,
        &dir.join("lstm.safetensors"),
        &LoadOptions {
            strict: true,
            ..LoadOptions::default()
        },
    );
    assert!(matches!(err, Err(NetsError::MissingWeights { .. })));
    // A narrower network fails on the first mismatching shape instead of loading garbage.
    let err = load_safetensors(
        &mut vs,
        &dir.join("resnet18.safetensors"),
        &LoadOptions::default(),
    );
    assert!(matches!(err, Err(NetsError::WeightShape { .. })), "{err:?}");
}
