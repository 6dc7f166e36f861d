//! Tests of the synthetic world: exact road-plane depth, photo-consistency through fogvo-warp, layout.

use super::render::{PixelKind, RenderedFrame, render};
use super::*;
use crate::synth::geom::Vec3;

fn small_cam() -> Camera {
    Camera::kitti_scaled(208, 64)
}

/// Depth of a level camera at height h over the plane Y = 0: z = fy h / (v - cy), for rows below the
/// horizon, whatever the heading and position.
#[test]
fn depth_is_exact_on_road_plane_pixels() {
    let (scene, path) = build_sequence(7, 0, 60);
    let cam = Camera::kitti_scaled(416, 128);
    let mut checked = 0;
    for k in [0, 25, 59] {
        let f = render(&scene, &cam, &path.pose(k));
        for v in 0..cam.height {
            for u in 0..cam.width {
                let i = v * cam.width + u;
                if f.kind[i] != PixelKind::Ground {
                    continue;
                }
                let expect = cam.fy * f64::from(CAMERA_HEIGHT) / (v as f64 - cam.cy);
                let got = f64::from(f.depth[i]);
                assert!(expect > 0.0, "ground above the horizon at v={v}");
                assert!(
                    (got - expect).abs() <= 1e-5 * expect.max(1.0),
                    "frame {k} ({u},{v}): {got} vs {expect}"
                );
                checked += 1;
            }
        }
    }
    // The road fills the lower part of the image.
    assert!(checked > 3 * 416 * 30, "only {checked} ground pixels");
}

/// Everything is textured but the sky: in every 8x8 block of object or ground pixels the colour varies.
#[test]
fn surfaces_are_textured_except_the_sky() {
    let (scene, path) = build_sequence(1, 2, 10);
    let cam = Camera::kitti_scaled(416, 128);
    let f = render(&scene, &cam, &path.pose(5));
    let (w, h) = (cam.width, cam.height);
    let (mut blocks, mut flat) = (0, 0);
    for by in (0..h - 8).step_by(8) {
        for bx in (0..w - 8).step_by(8) {
            let mut vals = Vec::new();
            let mut sky = false;
            for y in by..by + 8 {
                for x in bx..bx + 8 {
                    sky |= f.kind[y * w + x] == PixelKind::Sky;
                    vals.push(
                        f.rgb[y * w + x] + f.rgb[w * h + y * w + x] + f.rgb[2 * w * h + y * w + x],
                    );
                }
            }
            if sky {
                continue;
            }
            blocks += 1;
            let m = vals.iter().sum::<f32>() / vals.len() as f32;
            let var = vals.iter().map(|v| (v - m).powi(2)).sum::<f32>() / vals.len() as f32;
            if var.sqrt() < 0.01 {
                flat += 1;
            }
        }
    }
    assert!(blocks > 500);
    assert!(
        flat * 50 < blocks,
        "{flat} of {blocks} 8x8 blocks are untextured"
    );
}

#[test]
fn rendering_is_deterministic_and_seed_dependent() {
    let cam = small_cam();
    let (s1, p1) = build_sequence(3, 1, 20);
    let (s2, p2) = build_sequence(3, 1, 20);
    let a = render(&s1, &cam, &p1.pose(10));
    let b = render(&s2, &cam, &p2.pose(10));
    assert_eq!(a.rgb, b.rgb);
    assert_eq!(a.depth, b.depth);
    let (s3, p3) = build_sequence(4, 1, 20);
    let c = render(&s3, &cam, &p3.pose(10));
    assert_ne!(a.rgb, c.rgb);
    // A ray straight ahead from the camera at 1.65 m hits something or the sky, never the ground.
    let hit = s1.trace(
        Vec3::new(0.0, -CAMERA_HEIGHT, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
    );
    assert!(!matches!(hit.surface, scene::Surface::Ground(_)));
}

/// Camera-from-camera transform `T_src_tgt = inv(P_src) P_tgt` of two KITTI poses, as a (1, 4, 4) tensor.
fn relative_pose(p_src: &[[f64; 4]; 4], p_tgt: &[[f64; 4]; 4]) -> tch::Tensor {
    let src = nalgebra::Matrix4::from_fn(|r, c| p_src[r][c]);
    let tgt = nalgebra::Matrix4::from_fn(|r, c| p_tgt[r][c]);
    let t = src.try_inverse().unwrap() * tgt;
    let rows: Vec<f32> = (0..16).map(|i| t[(i / 4, i % 4)] as f32).collect();
    tch::Tensor::from_slice(&rows).view([1, 4, 4])
}

fn image_tensor(f: &RenderedFrame) -> tch::Tensor {
    tch::Tensor::from_slice(&f.rgb).view([1, 3, f.height as i64, f.width as i64])
}

/// Depth for warping: sky at a great distance (its pixels move by rotation only).
fn depth_tensor(f: &RenderedFrame) -> tch::Tensor {
    let d: Vec<f32> = f
        .depth
        .iter()
        .map(|&d| if d.is_finite() { d } else { 1.0e4 })
        .collect();
    tch::Tensor::from_slice(&d).view([1, 1, f.height as i64, f.width as i64])
}

/// Mean absolute photometric error over valid pixels and the valid fraction.
fn masked_l1(a: &tch::Tensor, b: &tch::Tensor, valid: &tch::Tensor) -> (f64, f64) {
    let v = valid.to_kind(tch::Kind::Float);
    let err = ((a - b).abs().mean_dim(1, true, tch::Kind::Float) * &v)
        .sum(tch::Kind::Float)
        .double_value(&[]);
    let n = v.sum(tch::Kind::Float).double_value(&[]);
    (err / n.max(1.0), n / v.numel() as f64)
}

/// Renderer, poses and warp agree: frame t+1 warped into frame t with the rendered depth of t and the GT
/// relative pose reproduces frame t (small error on valid pixels; much larger without the motion).
#[test]
fn reprojection_of_next_frame_reproduces_the_clear_image() {
    let (scene, path) = build_sequence(5, 0, 200);
    let cam = Camera::kitti_scaled(416, 128);
    let poses = writer::kitti_poses(&path);
    let k = cam.intrinsics().to_tensor(1, tch::Device::Cpu);
    let mut checked = 0;
    for t in [10usize, 60, 120, 180] {
        let tgt = render(&scene, &cam, &path.pose(t));
        let src = render(&scene, &cam, &path.pose(t + 1));
        let t_src_tgt = relative_pose(&poses[t + 1], &poses[t]);
        let rec = fogvo_warp::reconstruct(&image_tensor(&src), &depth_tensor(&tgt), &t_src_tgt, &k)
            .unwrap();
        let (err, frac) = masked_l1(&rec.warped, &image_tensor(&tgt), &rec.valid);
        let (err_static, _) = masked_l1(&image_tensor(&src), &image_tensor(&tgt), &rec.valid);
        eprintln!(
            "frame {t}: warp error {err:.4}, no-motion error {err_static:.4}, valid {frac:.2}"
        );
        assert!(frac > 0.5, "frame {t}: only {frac} of the pixels valid");
        assert!(err < 0.025, "frame {t}: photometric error {err}");
        assert!(
            err * 2.5 < err_static,
            "frame {t}: warp error {err} vs no-motion error {err_static}"
        );
        checked += 1;
    }
    assert_eq!(checked, 4);
}

#[test]
fn world_is_written_in_kitti_layout_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = WorldConfig {
        sequences: 2,
        frames: 4,
        size: "32x104".parse().unwrap(),
        beta: 0.02,
        seed: 9,
        right: true,
        illumination: true,
    };
    let m = generate_world(&cfg, dir.path(), false).unwrap();
    assert_eq!(m.sequences.len(), 2);
    let seq = dir.path().join("sequences/01");
    for sub in ["image_2", "image_2_clear", "depth", "image_3"] {
        let n = std::fs::read_dir(seq.join(sub)).unwrap().count();
        assert_eq!(n, 4, "{sub}");
    }
    let depth = image::open(seq.join("depth/000002.png")).unwrap();
    assert_eq!(depth.color(), image::ColorType::L16);
    let rgb = image::open(seq.join("image_2/000000.png")).unwrap();
    assert_eq!((rgb.width(), rgb.height()), (104, 32));
    // calib: P2 = K [I | 0], P3 with -fx b.
    let calib = std::fs::read_to_string(seq.join("calib.txt")).unwrap();
    let p3: Vec<f64> = calib.lines().find(|l| l.starts_with("P3:")).unwrap()[3..]
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let cam = Camera::kitti_scaled(104, 32);
    assert!((p3[0] - cam.fx).abs() < 1e-9 && (p3[3] + cam.fx * STEREO_BASELINE).abs() < 1e-9);
    assert!(calib.contains("\nTr: "));
    // poses: identity first, 12 numbers per line, one per frame; steps within 0.5..1.5 m.
    let poses = std::fs::read_to_string(dir.path().join("poses/01.txt")).unwrap();
    let rows: Vec<Vec<f64>> = poses
        .lines()
        .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 4);
    assert!(rows.iter().all(|r| r.len() == 12));
    let ident = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    assert!(
        rows[0]
            .iter()
            .zip(ident)
            .all(|(a, b)| (a - b).abs() < 1e-12)
    );
    for w in rows.windows(2) {
        let step = ((w[1][3] - w[0][3]).powi(2)
            + (w[1][7] - w[0][7]).powi(2)
            + (w[1][11] - w[0][11]).powi(2))
        .sqrt();
        assert!((0.49..=1.5).contains(&step), "step {step}");
        assert!((w[1][7] - w[0][7]).abs() < 1e-9, "camera height changed");
    }
    let times = std::fs::read_to_string(seq.join("times.txt")).unwrap();
    assert_eq!(times.lines().count(), 4);
    // Deterministic: a second world with the same seed is byte-identical; a rerun resumes (no error).
    let dir2 = tempfile::tempdir().unwrap();
    generate_world(&cfg, dir2.path(), false).unwrap();
    for f in [
        "sequences/00/image_2/000003.png",
        "sequences/01/depth/000001.png",
        "poses/00.txt",
    ] {
        assert_eq!(
            std::fs::read(dir.path().join(f)).unwrap(),
            std::fs::read(dir2.path().join(f)).unwrap(),
            "{f}"
        );
    }
    generate_world(&cfg, dir.path(), false).unwrap();
    let other = WorldConfig { seed: 10, ..cfg };
    let err = generate_world(&other, dir.path(), false)
        .unwrap_err()
        .to_string();
    assert!(err.contains(SETTINGS) && err.contains("seed: 9 there, 10 requested"), "{err}");
    // Fog darkens contrast: the foggy image differs from the clear one.
    assert_ne!(
        std::fs::read(seq.join("image_2/000000.png")).unwrap(),
        std::fs::read(seq.join("image_2_clear/000000.png")).unwrap()
    );
}

/// The depth PNG stores round(256 d), 0 for sky.
#[test]
fn depth_png_round_trips_to_a_256th_of_a_metre() {
    let d = [1.0f32, 12.3456, f32::INFINITY, 300.0];
    let bytes = writer::depth_png(4, 1, &d).unwrap();
    let img = image::load_from_memory(&bytes).unwrap().to_luma16();
    let got: Vec<u16> = img.pixels().map(|p| p[0]).collect();
    assert_eq!(got, vec![256, (12.3456f32 * 256.0).round() as u16, 0, 0]);
}

#[test]
fn numbers_are_written_in_kitti_format() {
    assert_eq!(writer::sci(718.856, 12), "7.188560000000e+02");
    assert_eq!(writer::sci(0.0, 12), "0.000000000000e+00");
    assert_eq!(writer::sci(-5.985e-8, 3), "-5.985e-08");
    assert_eq!(writer::sci(0.1, 6), "1.000000e-01");
}
