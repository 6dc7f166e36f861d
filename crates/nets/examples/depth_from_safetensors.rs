//! Saves a depth network's weights to safetensors, loads them by name into a fresh network, and runs
//! depth on a KITTI frame (`tests/data/kitti/raw_2011_09_26_drive_0001_f0000/0000000000.png`,
//! resized to 96x320).
//!
//! The weights are random (no trained model ships with the crate); a `depth.safetensors` of a `repro`
//! run loads the same way, into the network its config describes.
//!
//! Run: `cargo run --release -p fogvo-nets --example depth_from_safetensors`.
//!
//! What to check: the load report lists every parameter and batch-norm statistic as loaded, none
//! missing or unexpected; the reloaded network gives exactly the saved one's output (difference 0,
//! where before loading it differed); the disparity lies in (0, 1) and the depth,
//! `1 / (1/100 + (1/0.1 - 1/100) s)`, in (0.1, 100) m.

use std::path::Path;

use fogvo_nets::{DepthNet, EncoderDecoderConfig, LoadOptions, load_safetensors, save_safetensors};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// Depth range of the disparity-to-depth mapping (monodepth2's).
const MIN_DEPTH: f64 = 0.1;
const MAX_DEPTH: f64 = 100.0;
/// Input size (multiples of 32).
const HEIGHT: i64 = 96;
const WIDTH: i64 = 320;

/// (min, mean, max) of a tensor.
fn stats(t: &Tensor) -> (f64, f64, f64) {
    (
        t.min().double_value(&[]),
        t.mean(Kind::Double).double_value(&[]),
        t.max().double_value(&[]),
    )
}

fn main() -> Result<()> {
    let config = EncoderDecoderConfig::tiny();
    let frame_path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/kitti/raw_2011_09_26_drive_0001_f0000/0000000000.png");
    let frame = tch::vision::image::load_and_resize(&frame_path, WIDTH, HEIGHT)?;
    let image = (frame.to_kind(Kind::Float) / 255.0).unsqueeze(0); // (1, 3, H, W) in [0, 1]

    // A network from seed 0, its weights saved by name (`encoder.conv1.weight`, `decoder.head_0.bias`, ...).
    tch::manual_seed(0);
    let vs = VarStore::new(Device::Cpu);
    let saved = DepthNet::new(&vs.root(), &config)?;
    let file = std::env::temp_dir().join(format!(
        "fogvo_depth_example_{}.safetensors",
        std::process::id()
    ));
    save_safetensors(&vs, &file)?;
    let before = tch::no_grad(|| saved.forward_t(&image, false))?;
    println!(
        "saved {} tensors to {}",
        vs.variables().len(),
        file.display()
    );

    // A fresh network from seed 1: other weights until the file is loaded into it.
    tch::manual_seed(1);
    let mut fresh_vs = VarStore::new(Device::Cpu);
    let fresh = DepthNet::new(&fresh_vs.root(), &config)?;
    let random = tch::no_grad(|| fresh.forward_t(&image, false))?;
    let options = LoadOptions {
        strict: true,
        ..LoadOptions::default()
    };
    let report = load_safetensors(&mut fresh_vs, &file, &options)?;
    std::fs::remove_file(&file)?;
    println!("loaded: {report}");
    let after = tch::no_grad(|| fresh.forward_t(&image, false))?;
    let diff = |a: &Tensor, b: &Tensor| (a - b).abs().max().double_value(&[]);
    println!(
        "max |saved - fresh| disparity: {:.3e} before loading, {:.3e} after",
        diff(&before[0], &random[0]),
        diff(&before[0], &after[0])
    );

    let s = &after[0]; // scale 0: (1, 1, H, W)
    let depth = (s * (1.0 / MIN_DEPTH - 1.0 / MAX_DEPTH) + 1.0 / MAX_DEPTH).reciprocal();
    let (lo, mean, hi) = stats(s);
    println!(
        "disparity {:?}: min {lo:.4}, mean {mean:.4}, max {hi:.4}",
        s.size()
    );
    let (lo, mean, hi) = stats(&depth);
    println!("depth (m): min {lo:.3}, mean {mean:.3}, max {hi:.3}");
    println!(
        "scales: {:?}",
        after.iter().map(|d| d.size()).collect::<Vec<_>>()
    );
    Ok(())
}
