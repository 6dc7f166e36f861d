//! Reconstructs KITTI odometry frame 1 of sequence 06 from frame 0 with the ground-truth pose
//! (`tests/data/kitti/odometry_seq06`, 1226x370 grayscale), through `fogvo_warp::reconstruct`.
//!
//! KITTI odometry has no depth for these frames, so the depth is the road plane's: a camera at
//! `CAMERA_HEIGHT` above a flat road sees row `v` below the horizon at `z = h fy / (v - cy)`. The error
//! is measured on the road below the car's bonnet line, in the middle half of the columns, where that
//! depth holds. Run: `cargo run --release -p fogvo-warp --example reconstruct_kitti [FIXTURE_DIR]`.
//!
//! What to check: the mean absolute error with the ground-truth pose is about half the error with no
//! motion (frame 0 as it is), and scaling the translation, the error is smallest near the known
//! motion (scale 1; the flat-road depth is only approximate, so not exactly there).

use std::path::{Path, PathBuf};

use fogvo_warp::{Intrinsics, reconstruct};
use tch::{Device, Kind, Tensor};

/// Height of KITTI's cameras above the road (m), from the recording platform's description.
const CAMERA_HEIGHT: f64 = 1.65;
/// Depth given to the rows above the horizon (not scored), m.
const FAR: f64 = 1000.0;
/// First scored row below the principal point (px): the near road, below distant objects.
const ROAD_ROWS_BELOW_HORIZON: i64 = 60;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// The numbers after `label` on a line of a KITTI calibration file.
fn calib_row(text: &str, label: &str) -> Result<[f64; 12]> {
    let line = text
        .lines()
        .find_map(|l| l.strip_prefix(label))
        .ok_or_else(|| format!("no {label} line"))?;
    let v: Vec<f64> = line
        .split_whitespace()
        .map(str::parse)
        .collect::<std::result::Result<_, _>>()?;
    v.try_into()
        .map_err(|_| format!("{label} needs 12 numbers").into())
}

/// Camera-to-world poses (4x4, row-major) of a KITTI poses file.
fn poses(text: &str) -> Result<Vec<[f64; 16]>> {
    text.lines()
        .map(|l| {
            let v: Vec<f64> = l
                .split_whitespace()
                .map(str::parse)
                .collect::<std::result::Result<_, _>>()?;
            let mut m = [0.0; 16];
            m[..12].copy_from_slice(v.get(..12).ok_or("a pose line needs 12 numbers")?);
            m[15] = 1.0;
            Ok(m)
        })
        .collect()
}

/// A grayscale PNG as (1, 1, H, W) in [0, 1].
fn load_gray(path: &Path) -> Result<Tensor> {
    let img = tch::vision::image::load(path)?; // (C, H, W) u8
    let gray = img.to_kind(Kind::Float).mean_dim(0, true, Kind::Float) / 255.0;
    Ok(gray.unsqueeze(0))
}

fn main() -> Result<()> {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/kitti/odometry_seq06")
        });
    let seq = dir.join("sequences/06");
    let k = Intrinsics::from_kitti_projection(&calib_row(
        &std::fs::read_to_string(seq.join("calib.txt"))?,
        "P0:",
    )?)?;
    let p = poses(&std::fs::read_to_string(dir.join("poses/06.txt"))?)?;
    let src = load_gray(&seq.join("image_0/000000.png"))?; // I_src: frame 0
    let tgt = load_gray(&seq.join("image_0/000001.png"))?; // I_tgt: frame 1
    let (h, w) = (tgt.size()[2], tgt.size()[3]);

    // T_src_tgt = inv(P_src) P_tgt maps frame-1 points into frame 0.
    let to_t = |m: &[f64; 16]| Tensor::from_slice(m).view([4, 4]);
    let t_src_tgt = to_t(&p[0]).inverse().matmul(&to_t(&p[1]));
    println!(
        "K: fx {:.2} fy {:.2} cx {:.2} cy {:.2}; ground-truth motion of frame 1 in frame 0: t = {:?} m",
        k.fx,
        k.fy,
        k.cx,
        k.cy,
        Vec::<f64>::try_from(t_src_tgt.narrow(0, 0, 3).select(1, 3))?
    );

    // Road-plane depth z(v) = h fy / (v - cy) below the horizon.
    let v = Tensor::arange(h, (Kind::Double, Device::Cpu)).view([1, 1, h, 1]);
    let below = (&v - k.cy).clamp_min(1e-6);
    let plane = (below.reciprocal() * (CAMERA_HEIGHT * k.fy)).clamp_max(FAR);
    let depth = plane
        .where_self(&v.gt(k.cy + 1.0), &Tensor::from(FAR).to_kind(Kind::Double))
        .expand([1, 1, h, w], false)
        .contiguous();

    let road_top = k.cy as i64 + ROAD_ROWS_BELOW_HORIZON;
    let road = |x: &Tensor| x.narrow(2, road_top, h - road_top).narrow(3, w / 4, w / 2);
    let error = |t: &Tensor| -> Result<f64> {
        let rec = reconstruct(&src, &depth, &t.unsqueeze(0), &k.to_tensor(1, Device::Cpu))?;
        let e = (road(&rec.warped) - road(&tgt)).abs();
        let valid = road(&rec.valid);
        Ok(((e * &valid).sum(Kind::Double) / valid.sum(Kind::Double)).double_value(&[]))
    };

    println!(
        "mean |I_tgt - I_rec| on the road (rows {road_top}..{h}, columns {}..{}):",
        w / 4,
        3 * w / 4
    );
    let identity = Tensor::eye(4, (Kind::Double, Device::Cpu));
    println!("  no motion (frame 0 as is):  {:.4}", error(&identity)?);
    println!("  ground-truth pose:          {:.4}", error(&t_src_tgt)?);
    println!(
        "  inverted pose:              {:.4}",
        error(&t_src_tgt.inverse())?
    );
    println!("translation scaled by s (rotation kept):");
    for s in [0.0, 0.5, 0.8, 1.0, 1.2, 1.5, 2.0] {
        let t = t_src_tgt.copy();
        let _ = t.narrow(0, 0, 3).narrow(1, 3, 1).g_mul_scalar_(s);
        println!("  s = {s:.1}: {:.4}", error(&t)?);
    }
    Ok(())
}
