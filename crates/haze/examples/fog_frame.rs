//! Fogs a KITTI frame with the Foggy Cityscapes pipeline (`synthesize_fog`) and writes it as a PNG.
//!
//! The frame is `tests/data/kitti/raw_2011_09_26_drive_0001_f0000/0000000000.png` (1242x375, left
//! colour camera, calibration `P_rect_02`). It has no dense depth, so the depth is a stand-in: the
//! road plane of a camera `CAMERA_HEIGHT` above a flat road, `z = h fy / (v - cy)` below the horizon,
//! capped at `BACKDROP` metres, and `BACKDROP` above it. The transmission is not refined (`refine:
//! None`), so every number printed can be recomputed by hand from Eq. 2-3.
//!
//! Run: `cargo run --release -p fogvo-haze --example fog_frame [OUT.png]` (default: the system's temp
//! folder). What to check: `t` equals `exp(-beta l)` with the printed ray distance `l`, and each foggy
//! pixel equals `J t + A (1 - t)` with the printed airlight `A`; the dark channel's mean rises
//! with the fog.

use std::path::{Path, PathBuf};

use fogvo_haze::cpu::dark_channel;
use fogvo_haze::{BETA_DENSE, DCP_PATCH, FogParams, PlanarRgb, Plane, synthesize_fog};
use fogvo_warp::Intrinsics;
use tch::Kind;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// Height of KITTI's cameras above the road (m).
const CAMERA_HEIGHT: f32 = 1.65;
/// Depth of everything above the horizon and cap of the road plane (m).
const BACKDROP: f32 = 80.0;

fn main() -> Result<()> {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/kitti");
    let out = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("fogvo_fog_frame.png"));
    let calib = std::fs::read_to_string(data.join("raw_2011_09_26_calib/calib_cam_to_cam.txt"))?;
    let p: Vec<f64> = calib
        .lines()
        .find_map(|l| l.strip_prefix("P_rect_02:"))
        .ok_or("no P_rect_02 line")?
        .split_whitespace()
        .map(str::parse)
        .collect::<std::result::Result<_, _>>()?;
    let k = Intrinsics::from_kitti_projection(&p.try_into().map_err(|_| "P_rect_02: 12 numbers")?)?;

    // (3, H, W) u8 -> interleaved RGB bytes.
    let img =
        tch::vision::image::load(data.join("raw_2011_09_26_drive_0001_f0000/0000000000.png"))?;
    let (h, w) = (img.size()[1] as usize, img.size()[2] as usize);
    let rgb: Vec<u8> = Vec::<u8>::try_from(&img.permute([1, 2, 0]).contiguous().view([-1]))?;
    let clear = PlanarRgb::from_interleaved_u8(w, h, &rgb)?;
    let (fy, cy) = (k.fy as f32, k.cy as f32);
    let depth = Plane::from_fn(w, h, |_, v| {
        let below = v as f32 - cy;
        if below > 1.0 {
            (CAMERA_HEIGHT * fy / below).min(BACKDROP)
        } else {
            BACKDROP
        }
    })?;

    let mut params = FogParams::new(BETA_DENSE);
    params.refine = None;
    let fog = synthesize_fog(&clear, &depth, &k, &params)?;
    let a = fog.airlight;
    println!(
        "frame {w}x{h}, beta {BETA_DENSE} m^-1, airlight A = {a:?} (estimated from the clear frame)"
    );
    println!(
        "pixel (u, v)   depth d   ray l      t    exp(-beta l)   clear J (r)  foggy I (r)  J t + A (1 - t)"
    );
    for (u, v) in [(w / 2, h - 1), (w / 2, h - 60), (100, h - 40), (w / 2, 0)] {
        let d = depth.get(u, v).ok_or("pixel")?;
        let l = d
            * (k.fx.powi(2) + (u as f64 - k.cx).powi(2) + (v as f64 - k.cy).powi(2)).sqrt() as f32
            / k.fx as f32;
        let t = fog.transmission.get(u, v).ok_or("pixel")?;
        let j = clear.get(u, v).ok_or("pixel")?[0];
        let i = fog.foggy.get(u, v).ok_or("pixel")?[0];
        println!(
            "({u:4}, {v:3})  {d:8.3}  {l:7.3}  {t:.4}  {:.4}         {j:.4}       {i:.4}       {:.4}",
            (-BETA_DENSE * l).exp(),
            j * t + a[0] * (1.0 - t)
        );
    }
    let mean =
        |p: &Plane| p.data().iter().map(|&v| f64::from(v)).sum::<f64>() / p.data().len() as f64;
    println!(
        "dark channel ({DCP_PATCH}x{DCP_PATCH}) mean: clear {:.4}, foggy {:.4}",
        mean(&dark_channel(&clear, DCP_PATCH)?),
        mean(&dark_channel(&fog.foggy, DCP_PATCH)?)
    );
    // Back to a (3, H, W) u8 tensor for the PNG writer.
    let bytes = fog.foggy.to_interleaved_u8();
    let t = tch::Tensor::from_slice(&bytes)
        .view([h as i64, w as i64, 3])
        .permute([2, 0, 1])
        .to_kind(Kind::Uint8);
    tch::vision::image::save(&t, &out)?;
    println!("wrote {}", out.display());
    Ok(())
}
