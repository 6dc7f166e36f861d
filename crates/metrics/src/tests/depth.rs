use std::path::Path;

use proptest::prelude::*;
use rand::{Rng, SeedableRng};

use crate::depth::{
    Crop, CropWindow, DepthEvalConfig, DepthMap, depth_errors, encode_depth_png,
    evaluate_depth_dirs, mean_depth_errors, read_depth_png, write_depth_png,
};

fn cfg(cap: f64, crop: Crop, median: bool) -> DepthEvalConfig {
    DepthEvalConfig {
        cap_m: cap,
        crop,
        median_scaling: median,
    }
}

fn random_pair(w: usize, h: usize, seed: u64) -> (DepthMap, DepthMap) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut g = Vec::with_capacity(w * h);
    let mut p = Vec::with_capacity(w * h);
    for _ in 0..w * h {
        // A third of the pixels have no ground truth; some exceed the cap.
        let gt = if rng.gen_bool(0.33) {
            0.0
        } else {
            rng.gen_range(0.5f32..70.0)
        };
        g.push(gt);
        p.push(rng.gen_range(0.2f32..90.0));
    }
    (
        DepthMap::new(w, h, g).unwrap(),
        DepthMap::new(w, h, p).unwrap(),
    )
}

#[test]
fn crop_windows_match_numpy_truncation() {
    // numpy: (np.array([0.40810811*h, 0.99189189*h, 0.03594771*w, 0.96405229*w])).astype(np.int32)
    assert_eq!(
        Crop::Garg.window(375, 1242),
        CropWindow {
            top: 153,
            bottom: 371,
            left: 44,
            right: 1197
        }
    );
    assert_eq!(
        Crop::Garg.window(370, 1224),
        CropWindow {
            top: 151,
            bottom: 366,
            left: 43,
            right: 1180
        }
    );
    assert_eq!(
        Crop::Eigen.window(375, 1242),
        CropWindow {
            top: 124,
            bottom: 342,
            left: 44,
            right: 1197
        }
    );
    assert_eq!(
        Crop::None.window(10, 20),
        CropWindow {
            top: 0,
            bottom: 10,
            left: 0,
            right: 20
        }
    );
}

#[test]
fn known_answer_on_four_pixels() {
    // gt 2, 4, 8, 60 (60 > cap: invalid), pred 1, 4, 16, 1.
    let gt = DepthMap::new(4, 1, vec![2.0, 4.0, 8.0, 60.0]).unwrap();
    let pred = DepthMap::new(4, 1, vec![1.0, 4.0, 16.0, 1.0]).unwrap();
    let e = depth_errors(
        &gt,
        &pred,
        &cfg(50.0, Crop::None, false),
        Path::new("a.png"),
    )
    .unwrap();
    // |d|/gt: 0.5, 0, 1 -> 0.5; d^2/gt: 0.5, 0, 8 -> 17/6; rmse: sqrt((1+0+64)/3); log: ln2 each of two.
    assert!((e.abs_rel - 0.5).abs() < 1e-15);
    assert!((e.sq_rel - 8.5 / 3.0).abs() < 1e-14);
    assert!((e.rmse - (65.0f64 / 3.0).sqrt()).abs() < 1e-14);
    assert!((e.rmse_log - (2.0 * 2f64.ln().powi(2) / 3.0).sqrt()).abs() < 1e-14);
    assert!((e.a1 - 1.0 / 3.0).abs() < 1e-15);
    assert!((e.a2 - 1.0 / 3.0).abs() < 1e-15); // ratio 2 > 1.5625
    assert!((e.a3 - 1.0 / 3.0).abs() < 1e-15); // 1.25^3 = 1.953125 < 2
}

#[test]
fn median_scaling_and_clamping() {
    // Median scaling: ratio = median(2,4,8) / median(1,2,4) = 2 -> exact prediction.
    let gt = DepthMap::new(3, 1, vec![2.0, 4.0, 8.0]).unwrap();
    let pred = DepthMap::new(3, 1, vec![1.0, 2.0, 4.0]).unwrap();
    let e = depth_errors(&gt, &pred, &cfg(50.0, Crop::None, true), Path::new("m.png")).unwrap();
    assert!(e.abs_rel < 1e-15 && e.rmse < 1e-15 && e.a1 == 1.0);
    // Clamping: a prediction of 1000 m counts as the cap 50 m.
    let gt = DepthMap::new(1, 1, vec![40.0]).unwrap();
    let pred = DepthMap::new(1, 1, vec![1000.0]).unwrap();
    let e = depth_errors(
        &gt,
        &pred,
        &cfg(50.0, Crop::None, false),
        Path::new("c.png"),
    )
    .unwrap();
    assert!((e.abs_rel - 0.25).abs() < 1e-15);
    // Even count: the median is the mean of the middle values (numpy.median).
    let gt = DepthMap::new(4, 1, vec![1.0, 2.0, 3.0, 10.0]).unwrap();
    let pred = DepthMap::new(4, 1, vec![1.0, 1.0, 1.0, 1.0]).unwrap();
    let e = depth_errors(&gt, &pred, &cfg(50.0, Crop::None, true), Path::new("e.png")).unwrap();
    // ratio 2.5: pred 2.5 everywhere; abs_rel = (1.5 + 0.25 + 1/6 + 0.75) / 4.
    assert!(
        (e.abs_rel - (1.5 + 0.25 + 0.5 / 3.0 + 0.75) / 4.0).abs() < 1e-15,
        "{e:?}"
    );
}

/// Parity with monodepth2's `compute_errors` in numpy (FOGVO_PYTHON) on random 64x40 maps.
#[test]
fn matches_numpy_monodepth2_evaluation() {
    let python = std::env::var("FOGVO_PYTHON").expect("FOGVO_PYTHON (set by .cargo/config.toml)");
    let (w, h) = (64, 40);
    let dir = tempfile::tempdir().unwrap();
    let mut ours = Vec::new();
    for seed in 0..3u64 {
        let (g, p) = random_pair(w, h, seed);
        let fmt = |m: &DepthMap| {
            m.data()
                .iter()
                .map(|v| format!("{:e}", f64::from(*v)))
                .collect::<Vec<_>>()
                .join(" ")
        };
        std::fs::write(dir.path().join(format!("gt{seed}.txt")), fmt(&g)).unwrap();
        std::fs::write(dir.path().join(format!("pred{seed}.txt")), fmt(&p)).unwrap();
        ours.push(depth_errors(&g, &p, &cfg(50.0, Crop::Garg, true), Path::new("r.png")).unwrap());
    }
    let mean = mean_depth_errors(&ours).unwrap();
    let script = format!(
        r#"
import numpy as np
W, H, D = {w}, {h}, r"{d}"
res = []
for s in range(3):
    gt = np.loadtxt(f"{{D}}/gt{{s}}.txt").reshape(H, W)
    pred = np.loadtxt(f"{{D}}/pred{{s}}.txt").reshape(H, W)
    mask = np.logical_and(gt > 1e-3, gt < 50)
    crop = np.array([0.40810811 * H, 0.99189189 * H, 0.03594771 * W, 0.96405229 * W]).astype(np.int32)
    cm = np.zeros(mask.shape); cm[crop[0]:crop[1], crop[2]:crop[3]] = 1
    mask = np.logical_and(mask, cm)
    g = gt[mask]; p = pred[mask]
    p = p * (np.median(g) / np.median(p))
    p[p < 1e-3] = 1e-3; p[p > 50] = 50
    th = np.maximum(g / p, p / g)
    res.append([np.mean(np.abs(g - p) / g), np.mean((g - p) ** 2 / g), np.sqrt(np.mean((g - p) ** 2)),
                np.sqrt(np.mean((np.log(g) - np.log(p)) ** 2)), (th < 1.25).mean(), (th < 1.25 ** 2).mean(),
                (th < 1.25 ** 3).mean()])
print(" ".join(repr(float(v)) for v in np.mean(np.array(res), axis=0)))
"#,
        d = dir.path().display()
    );
    let out = std::process::Command::new(&python)
        .arg("-c")
        .arg(script)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let want: Vec<f64> = String::from_utf8(out.stdout)
        .unwrap()
        .split_whitespace()
        .map(|t| t.parse().unwrap())
        .collect();
    let e = &mean.errors;
    let got = [e.abs_rel, e.sq_rel, e.rmse, e.rmse_log, e.a1, e.a2, e.a3];
    for (k, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!(
            (g - w).abs() <= 1e-12 * w.abs().max(1.0),
            "metric {k}: {g} vs numpy {w}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Metrics are zero for pred == gt, and median scaling makes them invariant to scaling pred.
    #[test]
    fn invariants(seed in 0u64..1000, s in 0.05f64..20.0) {
        let (g, p) = random_pair(24, 16, seed);
        let c = cfg(50.0, Crop::None, true);
        let exact = depth_errors(&g, &g, &c, Path::new("g.png")).unwrap();
        prop_assert!(exact.abs_rel == 0.0 && exact.sq_rel == 0.0 && exact.rmse == 0.0 && exact.rmse_log == 0.0);
        prop_assert!(exact.a1 == 1.0 && exact.a2 == 1.0 && exact.a3 == 1.0);
        let base = depth_errors(&g, &p, &c, Path::new("p.png")).unwrap();
        let scaled = DepthMap::new(24, 16, p.data().iter().map(|v| (f64::from(*v) * s) as f32).collect()).unwrap();
        let other = depth_errors(&g, &scaled, &c, Path::new("s.png")).unwrap();
        prop_assert!((base.abs_rel - other.abs_rel).abs() < 1e-5 * base.abs_rel.max(1e-3));
        prop_assert!((base.rmse - other.rmse).abs() < 1e-5 * base.rmse.max(1e-3));
        prop_assert!((base.rmse_log - other.rmse_log).abs() < 1e-5 * base.rmse_log.max(1e-3));
    }
}

#[test]
fn no_valid_pixel_and_size_mismatch_name_the_image() {
    let gt = DepthMap::new(2, 2, vec![0.0, 0.0, 70.0, 0.0]).unwrap();
    let e = depth_errors(
        &gt,
        &gt,
        &cfg(50.0, Crop::None, true),
        Path::new("gt/0001.png"),
    )
    .unwrap_err()
    .to_string();
    assert_eq!(
        e,
        "gt/0001.png: no valid ground-truth pixel (0.001 < gt < 50 m inside the crop)"
    );
    let small = DepthMap::new(1, 2, vec![1.0, 1.0]).unwrap();
    let e = depth_errors(
        &gt,
        &small,
        &cfg(50.0, Crop::None, true),
        Path::new("x.png"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("size 1x2 differs") && e.contains("(2x2)"), "{e}");
    assert!(DepthMap::new(3, 3, vec![0.0; 4]).is_err());
}

#[test]
fn png_round_trip_and_directories() {
    let dir = tempfile::tempdir().unwrap();
    let (gt_dir, pred_dir) = (dir.path().join("gt"), dir.path().join("pred"));
    std::fs::create_dir_all(&gt_dir).unwrap();
    std::fs::create_dir_all(&pred_dir).unwrap();
    let mut per_image = Vec::new();
    for i in 0..3u64 {
        let (g, p) = random_pair(50, 30, 100 + i);
        // Quantise as the PNG will (1/256 m) so the direct computation sees the same values.
        let q = |m: &DepthMap| {
            DepthMap::new(
                50,
                30,
                m.data()
                    .iter()
                    .map(|v| ((f64::from(*v) * 256.0).round() / 256.0) as f32)
                    .collect(),
            )
            .unwrap()
        };
        let (g, p) = (q(&g), q(&p));
        write_depth_png(&gt_dir.join(format!("{i:04}.png")), &g).unwrap();
        write_depth_png(&pred_dir.join(format!("{i:04}.png")), &p).unwrap();
        let back = read_depth_png(&gt_dir.join(format!("{i:04}.png"))).unwrap();
        assert_eq!(back, g);
        per_image
            .push(depth_errors(&g, &p, &cfg(50.0, Crop::Eigen, true), Path::new("x")).unwrap());
    }
    let want = mean_depth_errors(&per_image).unwrap();
    let got = evaluate_depth_dirs(&gt_dir, &pred_dir, &cfg(50.0, Crop::Eigen, true)).unwrap();
    assert_eq!(got, want);
    assert_eq!(got.count, 3);
    // An 8-bit PNG is not a KITTI depth map.
    let eight = image::GrayImage::from_pixel(4, 4, image::Luma([7u8]));
    eight.save(pred_dir.join("0001.png")).unwrap();
    let e = evaluate_depth_dirs(&gt_dir, &pred_dir, &cfg(50.0, Crop::Eigen, true))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("pred/0001.png: not a 16-bit grayscale KITTI depth PNG"),
        "{e}"
    );
    // A missing prediction names the ground-truth file.
    std::fs::remove_file(pred_dir.join("0001.png")).unwrap();
    let e = evaluate_depth_dirs(&gt_dir, &pred_dir, &cfg(50.0, Crop::Eigen, true))
        .unwrap_err()
        .to_string();
    assert!(e.contains("gt/0001.png: no counterpart"), "{e}");
    // Depth beyond the 16-bit range cannot be written.
    let far = DepthMap::new(1, 1, vec![300.0]).unwrap();
    assert!(encode_depth_png(&far, Path::new("far.png")).is_err());
}
