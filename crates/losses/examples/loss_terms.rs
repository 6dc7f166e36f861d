//! The photometric, SSIM, gradient and smoothness terms between a KITTI frame and changed copies
//! of it (`tests/data/kitti/raw_2011_09_26_drive_0001_f0000/0000000000.png`, resized to 128x416).
//!
//! Run: `cargo run --release -p fogvo-losses --example loss_terms [FRAME.png]`.
//!
//! What to check, row by row: the frame against itself gives 0 for every term; a brightness offset
//! of +0.1 (on the frame scaled into [0, 0.8], so nothing clips) gives an L1 of exactly 0.1, the
//! photometric loss `(1 - 0.85) 0.1 + 0.85 SSIM-term`, and a gradient loss of 0 (Eq. 11 ignores
//! offsets); a shift by 2 pixels moves every term above 0. The smoothness of a constant disparity is
//! 0 and does not change when the disparity is multiplied by 10 (it is mean-normalised).

use fogvo_losses::{
    PHOTOMETRIC_ALPHA, edge_aware_smoothness, gradient_loss, photometric_loss, ssim_loss,
};
use std::path::{Path, PathBuf};
use tch::{Kind, Tensor};

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// Training size of the paper's KITTI runs.
const HEIGHT: i64 = 128;
const WIDTH: i64 = 416;

fn main() -> Result<()> {
    let path = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../tests/data/kitti/raw_2011_09_26_drive_0001_f0000/0000000000.png")
        });
    let frame = tch::vision::image::load_and_resize(&path, WIDTH, HEIGHT)?; // (3, H, W) u8
    let target = (frame.to_kind(Kind::Float) / 255.0 * 0.8).unsqueeze(0); // [0, 0.8]

    let brighter = &target + 0.1;
    let shifted = target.roll([2], [3]);
    println!("target: {path:?} at {HEIGHT}x{WIDTH}, scaled into [0, 0.8]");
    println!(
        "{:<22} {:>9} {:>12} {:>9} {:>9}",
        "prediction", "L1", "photometric", "SSIM", "gradient"
    );
    for (name, pred) in [
        ("the target itself", &target),
        ("brightness + 0.1", &brighter),
        ("shifted by 2 px", &shifted),
    ] {
        let l1 = photometric_loss(pred, &target, None, 0.0)?.double_value(&[]);
        let pho = photometric_loss(pred, &target, None, PHOTOMETRIC_ALPHA)?.double_value(&[]);
        let ssim = ssim_loss(pred, &target, None)?.double_value(&[]);
        let grad = gradient_loss(pred, &target, None)?.double_value(&[]);
        println!("{name:<22} {l1:>9.5} {pho:>12.5} {ssim:>9.5} {grad:>9.5}");
    }
    let check = (1.0 - PHOTOMETRIC_ALPHA) * 0.1
        + PHOTOMETRIC_ALPHA * ssim_loss(&brighter, &target, None)?.double_value(&[]);
    println!(
        "  (1 - {PHOTOMETRIC_ALPHA}) 0.1 + {PHOTOMETRIC_ALPHA} SSIM for the brighter frame: {check:.5}"
    );

    let flat = Tensor::full([1, 1, HEIGHT, WIDTH], 0.3, (Kind::Float, tch::Device::Cpu));
    let luma = target.mean_dim(1, true, Kind::Float) + 0.05; // a disparity with the frame's edges
    println!("edge-aware smoothness (Eq. 6) of a disparity against the target:");
    for (name, disp) in [
        ("constant 0.3", flat),
        ("the frame's luminance", luma.shallow_clone()),
        ("10 x the luminance", &luma * 10.0),
    ] {
        let s = edge_aware_smoothness(&disp, &target, None)?.double_value(&[]);
        println!("  {name:<22} {s:.6}");
    }
    Ok(())
}
