//! Tests of the synthetic world: exact road-plane depth, photo-consistency through fogvo-warp, layout.

use super::render::{PixelKind, RenderedFrame, render, render_aa};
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

/// Both antialiasing patterns are the stated filters of rays traced through the whole scene (the
/// corner and edge samples found by the one-surface shortcut are those rays' hits on nearly every
/// pixel), share the centre rays' depth, and differ little from each other.
#[test]
fn antialias_patterns_filter_fully_traced_rays() {
    let seq = 0;
    let (scene, traj) = build_kitti_sequence(3, seq, 40).unwrap();
    let cam = Camera::kitti_sequence(seq, 208, 64);
    let (w, h) = (cam.width, cam.height);
    let pose = traj.pose(30);
    let q = render_aa(&scene, &cam, &pose, Antialias::Quincunx);
    let t = render_aa(&scene, &cam, &pose, Antialias::Tent);
    assert_eq!(q.depth, t.depth);
    assert_eq!(q.kind, t.kind);
    // Colour of the ray through pixel coordinates (x, y), traced through the whole scene.
    let ray = |x: f64, y: f64| {
        let d = pose.rotate(Vec3::new(
            (x as f32 - cam.cx as f32) * (1.0 / cam.fx as f32),
            (y as f32 - cam.cy as f32) * (1.0 / cam.fy as f32),
            1.0,
        ));
        scene.colour(&scene.trace(pose.pos, d), d)
    };
    let (mut q_ok, mut t_ok, mut diff) = (0usize, 0usize, 0.0f64);
    for v in 0..h {
        for u in 0..w {
            let (x, y) = (u as f64, v as f64);
            let centre = ray(x, y);
            let mut eq = [0.0f64; 3];
            let mut et = [0.0f64; 3];
            for dy in [-0.5, 0.0, 0.5] {
                for dx in [-0.5, 0.0, 0.5] {
                    let c = if dx == 0.0 && dy == 0.0 {
                        centre
                    } else {
                        ray(x + dx, y + dy)
                    };
                    let wt =
                        (if dx == 0.0 { 0.5 } else { 0.25 }) * (if dy == 0.0 { 0.5 } else { 0.25 });
                    let wq = match (dx == 0.0, dy == 0.0) {
                        (true, true) => 0.5,
                        (false, false) => 0.125,
                        _ => 0.0,
                    };
                    for ch in 0..3 {
                        eq[ch] += wq * f64::from(c[ch]);
                        et[ch] += wt * f64::from(c[ch]);
                    }
                }
            }
            let i = v * w + u;
            let close = |img: &RenderedFrame, e: &[f64; 3]| {
                (0..3).all(|ch| {
                    (f64::from(img.rgb[ch * w * h + i]) - e[ch].clamp(0.0, 1.0)).abs() < 1e-5
                })
            };
            q_ok += usize::from(close(&q, &eq));
            t_ok += usize::from(close(&t, &et));
            diff += (0..3)
                .map(|ch| f64::from((q.rgb[ch * w * h + i] - t.rgb[ch * w * h + i]).abs()))
                .sum::<f64>();
        }
    }
    let n = w * h;
    assert!(
        q_ok * 100 >= 99 * n,
        "quincunx: {q_ok} of {n} pixels as traced"
    );
    assert!(t_ok * 100 >= 99 * n, "tent: {t_ok} of {n} pixels as traced");
    let mean = diff / (3 * n) as f64;
    assert!(mean > 0.0 && mean < 0.01, "mean |quincunx - tent| = {mean}");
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
    assert!(
        err.contains(SETTINGS) && err.contains("seed: 9 there, 10 requested"),
        "{err}"
    );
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

// ---------------------------------------------------------------------------------------------
// The world driven along KITTI's trajectories (`--trajectory kitti`).

fn kitti_cfg(sequences: Vec<usize>, frames: usize, size: &str) -> SynthConfig {
    SynthConfig {
        trajectory: Trajectory::Kitti,
        sequences,
        frames: Some(frames),
        size: size.parse().unwrap(),
        beta: 0.02,
        seed: 1,
        right: false,
        illumination: Illumination::Kitti,
        antialias: Antialias::default(),
        revision: WORLD_REVISION,
    }
}

fn parse_rows(text: &str) -> Vec<Vec<f64>> {
    text.lines()
        .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// Written poses and times are KITTI's GT (to 1e-6), calib.txt carries the K actually used, and that K
/// is the sequence's P2 through `fogvo_warp::Intrinsics::resized` (an independent computation).
#[test]
fn kitti_world_poses_times_and_calib_are_the_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = kitti_cfg(vec![3, 4], 5, "32x104");
    let m = generate(&cfg, dir.path(), false).unwrap();
    assert_eq!(m.sequences.len(), 2);
    for (seq, name) in [(3usize, "03"), (4, "04")] {
        let rows = parse_rows(
            &std::fs::read_to_string(dir.path().join(format!("poses/{name}.txt"))).unwrap(),
        );
        let gt = KittiTrajectory::load(seq, 5).unwrap();
        assert_eq!(rows.len(), 5);
        for (k, r) in rows.iter().enumerate() {
            assert_eq!(r.len(), 12, "{name} frame {k}");
            for (i, &v) in r.iter().enumerate().take(12) {
                let g = gt.poses[k][(i / 4, i % 4)];
                assert!(
                    (v - g).abs() <= 1e-6,
                    "{name} frame {k} entry {i}: {v} vs {g}"
                );
            }
        }
        // The GT of the official file, parsed independently of the embedding.
        let official = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join(format!("data/kitti_odometry/poses/{name}.txt")),
        )
        .unwrap();
        let off = parse_rows(&official);
        for (a, b) in rows.iter().zip(&off) {
            assert!(a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-6));
        }
        let times: Vec<f64> =
            std::fs::read_to_string(dir.path().join(format!("sequences/{name}/times.txt")))
                .unwrap()
                .lines()
                .map(|l| l.trim().parse().unwrap())
                .collect();
        assert_eq!(times.len(), 5);
        assert!(
            times
                .iter()
                .zip(&gt.times)
                .all(|(a, b)| (a - b).abs() <= 1e-9)
        );
        assert!(times[1] > 0.09 && times[1] < 0.11, "{times:?}");
        // calib: P2 = K of the sequence, resized with the centre-aligned map.
        let calib = std::fs::read_to_string(dir.path().join(format!("sequences/{name}/calib.txt")))
            .unwrap();
        let p2: Vec<f64> = calib.lines().find(|l| l.starts_with("P2:")).unwrap()[3..]
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect();
        let (f, cx, cy, w0, h0) = kitti::calib(seq);
        let want = fogvo_warp::Intrinsics::new(f, f, cx, cy)
            .resized(w0, h0, 104, 32)
            .unwrap();
        for (got, exp) in [
            (p2[0], want.fx),
            (p2[5], want.fy),
            (p2[2], want.cx),
            (p2[6], want.cy),
        ] {
            assert!((got - exp).abs() < 1e-9, "{name}: {got} vs {exp}");
        }
        let info = m.sequences.iter().find(|s| s.name == name).unwrap();
        assert!((info.intrinsics[2] - want.cx).abs() < 1e-9);
    }
    // 03 and 04 have different calibrations.
    assert_ne!(m.sequences[0].intrinsics, m.sequences[1].intrinsics);
    // --frames beyond a sequence's length renders it whole; the default is the whole sequence.
    assert_eq!(kitti_cfg(vec![4], 100_000, "32x104").frames_of(4), 271);
    assert_eq!(
        SynthConfig {
            frames: None,
            ..kitti_cfg(vec![0], 2, "32x104")
        }
        .frames_of(0),
        4541
    );
}

/// Frames sampled across all 11 sequences (evenly, plus each sequence's sharpest turns): depth >= 1 m
/// on at least 99.9 % of the pixels and no NaN, i.e. the camera is never inside or against geometry.
#[test]
fn kitti_camera_is_never_inside_geometry() {
    let (w, h) = (156, 48);
    let mut frames_checked = 0;
    let mut worst = 1.0f64;
    for seq in 0..kitti::KITTI_SEQUENCES {
        let n = kitti::FRAMES[seq];
        let (scene, traj) = build_kitti_sequence(5, seq, n).unwrap();
        let cam = Camera::kitti_sequence(seq, w, h);
        // Heading change per frame, to add the sharpest turns.
        let yaw = |k: usize| {
            let m = &traj.poses[k];
            m[(0, 2)].atan2(m[(2, 2)])
        };
        let mut turns: Vec<(f64, usize)> = (1..n)
            .map(|k| {
                let d = (yaw(k) - yaw(k - 1) + std::f64::consts::PI)
                    .rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                (d.abs(), k)
            })
            .collect();
        turns.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut ks: Vec<usize> = (0..24).map(|i| i * (n - 1) / 23).collect();
        ks.extend(turns.iter().take(6).map(|t| t.1));
        for k in ks {
            let f = render(&scene, &cam, &traj.pose(k));
            assert!(
                f.depth.iter().all(|d| !d.is_nan()),
                "{seq:02}/{k}: NaN depth"
            );
            assert!(
                f.rgb.iter().all(|v| v.is_finite()),
                "{seq:02}/{k}: non-finite colour"
            );
            let near = f.depth.iter().filter(|&&d| d < 1.0).count();
            let ok = 1.0 - near as f64 / f.depth.len() as f64;
            worst = worst.min(ok);
            let near_ground = (0..f.depth.len())
                .filter(|&i| f.depth[i] < 1.0 && f.kind[i] == PixelKind::Ground)
                .count();
            let p = traj.pose(k).pos;
            assert!(
                ok >= 0.999,
                "{seq:02}/{k}: only {ok} of the pixels at >= 1 m ({near} near, {near_ground} on the ground; camera at {p:?}, ground below at Y {:?})",
                scene.ground_height(p.x, p.z)
            );
            frames_checked += 1;
        }
    }
    eprintln!("{frames_checked} frames, worst fraction at >= 1 m: {worst}");
    assert!(frames_checked >= 300);
}

/// The warp check of the grid world on the KITTI-driven one: for sampled pairs (straight and turning),
/// frame t+1 warped into t with the rendered depth and the true relative pose has a lower photometric
/// error than with +-0.5 degrees of heading or +-10 % of translation, on most pairs.
#[test]
fn kitti_true_relative_pose_beats_perturbed_ones() {
    let cam_size = (416, 128);
    let mut pairs = 0;
    let mut wins = 0;
    for (seq, ks) in [
        (0usize, [100usize, 1300, 2500]),
        (9, [50, 700, 1400]),
        (5, [400, 1500, 2600]),
    ] {
        let n = kitti::FRAMES[seq];
        let (scene, traj) = build_kitti_sequence(2, seq, n).unwrap();
        let cam = Camera::kitti_sequence(seq, cam_size.0, cam_size.1);
        let k_t = cam.intrinsics().to_tensor(1, tch::Device::Cpu);
        let poses: Vec<[[f64; 4]; 4]> = traj
            .poses
            .iter()
            .map(|m| std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)])))
            .collect();
        for &t in &ks {
            let tgt = render(&scene, &cam, &traj.pose(t));
            let src = render(&scene, &cam, &traj.pose(t + 1));
            let truth = relative_pose(&poses[t + 1], &poses[t]);
            let err = |pose: &tch::Tensor| {
                let rec =
                    fogvo_warp::reconstruct(&image_tensor(&src), &depth_tensor(&tgt), pose, &k_t)
                        .unwrap();
                masked_l1(&rec.warped, &image_tensor(&tgt), &rec.valid).0
            };
            let e_true = err(&truth);
            let mut e_other = Vec::new();
            for yaw_deg in [-0.5f64, 0.5] {
                let (s, c) = yaw_deg.to_radians().sin_cos();
                let r = tch::Tensor::from_slice(&[
                    c as f32, 0.0, s as f32, 0.0, 0.0, 1.0, 0.0, 0.0, -s as f32, 0.0, c as f32,
                    0.0, 0.0, 0.0, 0.0, 1.0,
                ])
                .view([1, 4, 4]);
                e_other.push(err(&r.matmul(&truth)));
            }
            for scale in [0.9f64, 1.1] {
                let p = truth.copy();
                let tr = p.narrow(1, 0, 3).narrow(2, 3, 1) * scale;
                let q = p.copy();
                q.narrow(1, 0, 3).narrow(2, 3, 1).copy_(&tr);
                e_other.push(err(&q));
            }
            let best_other = e_other.iter().copied().fold(f64::INFINITY, f64::min);
            eprintln!("{seq:02}/{t}: true {e_true:.4}, perturbed {e_other:.4?}");
            pairs += 1;
            if e_true < best_other {
                wins += 1;
            }
        }
    }
    assert!(
        wins * 10 >= pairs * 8,
        "true pose best on only {wins} of {pairs} pairs"
    );
}

/// The brightness statistic of issue 14 on clear frames: in [0.01, 0.04] with `kitti` illumination,
/// above 0.1 with `hard`; and, as a reference, on the real KITTI frames of tests/data.
#[test]
fn brightness_statistic_is_kitti_like_by_default_and_large_when_hard() {
    let (scene, traj) = build_kitti_sequence(0, 6, 61).unwrap();
    let cam = Camera::kitti_sequence(6, 208, 64);
    let frames: Vec<fogvo_haze::PlanarRgb> = (0..61)
        .map(|k| {
            let f = render(&scene, &cam, &traj.pose(k));
            fogvo_haze::PlanarRgb::new(f.width, f.height, f.rgb).unwrap()
        })
        .collect();
    let stat = |mode: Illumination| {
        let plan = illum::SequenceIllumination::new(mode, 0, 6, 61);
        let means: Vec<f64> = frames
            .iter()
            .enumerate()
            .map(|(k, f)| {
                let lit = plan.apply(f.clone(), k).unwrap();
                let n = (3 * lit.pixels()) as f64;
                (0..3)
                    .map(|c| lit.channel(c).iter().map(|&v| f64::from(v)).sum::<f64>())
                    .sum::<f64>()
                    / n
            })
            .collect();
        illum::log_brightness_ratio_std(&means).unwrap()
    };
    let (kitti, hard, none) = (
        stat(Illumination::Kitti),
        stat(Illumination::Hard),
        stat(Illumination::None),
    );
    eprintln!("brightness statistic: kitti {kitti:.4}, hard {hard:.4}, none {none:.4}");
    assert!((0.01..=0.04).contains(&kitti), "kitti {kitti}");
    assert!(hard > 0.1, "hard {hard}");
    assert!(none < kitti, "none {none} vs kitti {kitti}");
    // Real KITTI: odometry 06 frames 0-4 in tests/data.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/kitti/odometry_seq06/sequences/06/image_0");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let means: Vec<f64> = files
        .iter()
        .map(|p| illum::mean_brightness(p).unwrap())
        .collect();
    let real = illum::log_brightness_ratio_std(&means).unwrap();
    eprintln!("real KITTI 06 frames 0-{}: {real:.4}", means.len() - 1);
    assert!((0.01..=0.04).contains(&real), "real {real}");
}

/// Deterministic rendering; the settings are recorded before any frame; a resume with other settings is
/// refused naming both values; stale temporary files of a killed run are removed.
#[test]
fn kitti_world_is_deterministic_and_refuses_a_resume_with_other_settings() {
    let cfg = kitti_cfg(vec![10], 3, "32x104");
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    generate(&cfg, a.path(), false).unwrap();
    // A killed run: settings and one frame written, a temporary file left behind.
    std::fs::create_dir_all(b.path().join("sequences/10/depth")).unwrap();
    std::fs::write(
        b.path().join(SETTINGS),
        serde_json::to_string(&cfg).unwrap(),
    )
    .unwrap();
    let stale = b.path().join("sequences/10/depth/000002.png.tmp");
    std::fs::write(&stale, b"partial").unwrap();
    let other = SynthConfig {
        seed: 2,
        ..cfg.clone()
    };
    let err = generate(&other, b.path(), false).unwrap_err().to_string();
    assert!(
        err.contains(SETTINGS) && err.contains("seed: 1 there, 2 requested"),
        "{err}"
    );
    let others = [
        (
            SynthConfig {
                illumination: Illumination::Hard,
                ..cfg.clone()
            },
            "illumination: \"kitti\" there, \"hard\" requested",
        ),
        (
            SynthConfig {
                antialias: Antialias::Tent,
                ..cfg.clone()
            },
            "antialias: \"quincunx\" there, \"tent\" requested",
        ),
    ];
    for (other, says) in &others {
        let err = generate(other, b.path(), false).unwrap_err().to_string();
        assert!(err.contains(says), "{err}");
    }
    // A revision-2 folder (no antialiasing setting: the tent) resumes as `--antialias tent` and is
    // refused as the quincunx default, naming the setting.
    let rev2 = tempfile::tempdir().unwrap();
    let tent = SynthConfig {
        antialias: Antialias::Tent,
        ..cfg.clone()
    };
    let mut settings = serde_json::to_value(&tent).unwrap();
    let o = settings.as_object_mut().unwrap();
    o.remove("antialias");
    o.insert("revision".into(), serde_json::json!(2));
    std::fs::write(rev2.path().join(SETTINGS), settings.to_string()).unwrap();
    let err = generate(&cfg, rev2.path(), false).unwrap_err().to_string();
    assert!(
        err.contains("antialias: \"tent\" there, \"quincunx\" requested"),
        "{err}"
    );
    generate(&tent, rev2.path(), false).unwrap();
    let written: SynthConfig =
        serde_json::from_str(&std::fs::read_to_string(rev2.path().join(SETTINGS)).unwrap())
            .unwrap();
    assert_eq!(written, tent);
    // A folder an older generator wrote (settings without a revision) is refused too, naming it.
    let old = tempfile::tempdir().unwrap();
    let mut settings = serde_json::to_value(&cfg).unwrap();
    settings.as_object_mut().unwrap().remove("revision");
    std::fs::write(old.path().join(SETTINGS), settings.to_string()).unwrap();
    let err = generate(&cfg, old.path(), false).unwrap_err().to_string();
    assert!(
        err.contains(&format!("revision: null there, {WORLD_REVISION} requested")),
        "{err}"
    );
    // Nothing was written by the refused runs.
    assert!(!b.path().join("poses").exists());
    assert!(!old.path().join("poses").exists());
    generate(&cfg, b.path(), false).unwrap();
    assert!(!stale.exists(), "stale temporary file kept");
    for f in [
        "sequences/10/image_2/000002.png",
        "sequences/10/image_2_clear/000000.png",
        "sequences/10/depth/000001.png",
        "poses/10.txt",
        "sequences/10/times.txt",
        "sequences/10/calib.txt",
    ] {
        assert_eq!(
            std::fs::read(a.path().join(f)).unwrap(),
            std::fs::read(b.path().join(f)).unwrap(),
            "{f}"
        );
    }
    // Another seed renders another scene.
    let c = tempfile::tempdir().unwrap();
    generate(&other, c.path(), false).unwrap();
    assert_ne!(
        std::fs::read(a.path().join("sequences/10/image_2_clear/000000.png")).unwrap(),
        std::fs::read(c.path().join("sequences/10/image_2_clear/000000.png")).unwrap()
    );
}

#[derive(clap::Parser, Debug)]
struct ArgsHarness {
    #[command(flatten)]
    a: SynthArgs,
}

fn parse_args(extra: &[&str]) -> Result<SynthConfig, String> {
    use clap::Parser;
    let mut argv = vec!["repro-synth", "--out", "/nonexistent/never-written"];
    argv.extend_from_slice(extra);
    let args = ArgsHarness::try_parse_from(argv).map_err(|e| e.to_string())?;
    SynthConfig::from_args(&args.a).map_err(|e| e.to_string())
}

/// Sizes and counts are bounded before anything is allocated or written; the message names the flag.
#[test]
fn synth_arguments_are_bounded_and_parsed() {
    let e = parse_args(&["--size", "100000x100000"]).unwrap_err();
    assert!(e.contains("--size") && e.contains("at most"), "{e}");
    let e = parse_args(&[
        "--trajectory",
        "grid",
        "--sequences",
        "1000000",
        "--frames",
        "1000000",
    ])
    .unwrap_err();
    assert!(e.contains("--sequences"), "{e}");
    let e = parse_args(&["--trajectory", "grid", "--frames", "1000000"]).unwrap_err();
    assert!(e.contains("--frames"), "{e}");
    let e = parse_args(&["--sequences", "12"]).unwrap_err();
    assert!(e.contains("--sequences"), "{e}");
    let e = parse_args(&["--sequences", "00,11"]).unwrap_err();
    assert!(e.contains("--sequences") && e.contains("11"), "{e}");
    assert!(!Path::new("/nonexistent/never-written").exists());
    // Defaults: kitti, all of 00-10, KITTI-like illumination; a count keeps its meaning; lists.
    let d = parse_args(&[]).unwrap();
    assert_eq!(d.trajectory, Trajectory::Kitti);
    assert_eq!(d.sequences, (0..11).collect::<Vec<_>>());
    assert_eq!((d.frames, d.illumination), (None, Illumination::Kitti));
    assert_eq!(
        parse_args(&["--sequences", "3"]).unwrap().sequences,
        vec![0, 1, 2]
    );
    assert_eq!(
        parse_args(&["--sequences", "00,09,10"]).unwrap().sequences,
        vec![0, 9, 10]
    );
    assert_eq!(
        parse_args(&["--sequences", "05"]).unwrap().sequences,
        vec![5]
    );
    assert_eq!(
        parse_args(&["--sequences", "10,"]).unwrap().sequences,
        vec![10]
    );
    assert_eq!(
        parse_args(&["--no-illumination"]).unwrap().illumination,
        Illumination::None
    );
    assert_eq!(
        parse_args(&["--illumination", "hard"])
            .unwrap()
            .illumination,
        Illumination::Hard
    );
    assert!(parse_args(&["--sequences", "09,x"]).is_err());
}

/// The mean-odometry ("constant velocity") baseline on the FULL GT of 09 / 10, with the project's own
/// baseline and snippet code on the embedded poses: 0.0323 / 0.0237 m (issue 14). No rendering: the
/// frames are empty placeholder files (the baseline reads only their count).
#[test]
fn mean_odometry_snippet_ate_on_kitti_09_10() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    std::fs::create_dir_all(root.join("poses")).unwrap();
    for seq in 0..kitti::KITTI_SEQUENCES {
        let name = sequence_name(seq);
        std::fs::write(
            root.join(format!("poses/{name}.txt")),
            kitti::POSES_TXT[seq],
        )
        .unwrap();
        let sdir = root.join("sequences").join(&name);
        std::fs::create_dir_all(sdir.join("image_2")).unwrap();
        std::fs::write(sdir.join("times.txt"), kitti::TIMES_TXT[seq]).unwrap();
        let n = if seq >= 9 { kitti::FRAMES[seq] } else { 1 };
        for k in 0..n {
            std::fs::write(sdir.join(format!("image_2/{k:06}.png")), b"").unwrap();
        }
    }
    let train: Vec<String> = (0..9).map(sequence_name).collect();
    for (name, want) in [("09", 0.0323), ("10", 0.0237)] {
        let r = crate::eval::eval_constant_velocity(
            &root,
            &train,
            "image_2",
            name,
            &dir.path().join("out"),
        )
        .unwrap();
        eprintln!(
            "mean odometry {name}: snippet ATE {:.5} +- {:.5} ({} snippets)",
            r.ate.mean, r.ate.std, r.ate.count
        );
        assert!(
            (r.ate.mean - want).abs() < 5e-5,
            "{name}: {} vs {want}",
            r.ate.mean
        );
    }
}

/// Every frame of all 11 sequences: the camera is never lower than [`CAMERA_HEIGHT`] (less the
/// ground's 5 cm tolerance) above the ground under it, and rides within 0.35 m of it wherever no other
/// pass of the GT (over 100 frames away) runs within 10 m of it (two and a half ground cells) on a road more than 0.3 m lower: there
/// a static ground cannot carry both, and the upper camera rides higher (GT drift, e.g. 08's frames
/// 75-240 over frames 1637-1808, metres lower). Before the ground took camera lines, ramps and the
/// extensions into account, 09's frames 30-83 rode up to 8.8 m high over the straight road beyond
/// its last frame.
#[test]
fn kitti_camera_rides_at_its_height_above_the_ground() {
    let (mut frames, mut drift_frames) = (0, 0);
    let mut off = 0usize;
    for seq in 0..kitti::KITTI_SEQUENCES {
        let n = kitti::FRAMES[seq];
        let (scene, traj) = build_kitti_sequence(5, seq, n).unwrap();
        let pos: Vec<Vec3> = (0..n).map(|k| traj.pose(k).pos).collect();
        for (k, p) in pos.iter().enumerate() {
            let h = scene.ground_height(p.x, p.z) - p.y;
            assert!(
                h >= CAMERA_HEIGHT - 0.051,
                "{seq:02}/{k}: camera {h} m above the ground"
            );
            // The GT climbing steeper than 15 % over +-5 frames (08's first 65 frames rise 11 m over
            // 16 m): a 4 m ground grid cannot follow it.
            let (a, b) = (pos[k.saturating_sub(5)], pos[(k + 5).min(n - 1)]);
            let steep = (a.y - b.y).abs() > 0.15 * (a.x - b.x).hypot(a.z - b.z).max(1.0);
            let drift = steep
                || pos.iter().enumerate().any(|(j, q)| {
                    j.abs_diff(k) > 100 && (q.x - p.x).hypot(q.z - p.z) < 10.0 && q.y - p.y > 0.3
                });
            if drift {
                drift_frames += 1;
            } else {
                assert!(
                    (h - CAMERA_HEIGHT).abs() <= 0.35,
                    "{seq:02}/{k}: camera {h} m above the ground, no lower pass within 10 m"
                );
                off += usize::from((h - CAMERA_HEIGHT).abs() > 0.2);
            }
            frames += 1;
        }
    }
    assert_eq!(frames, 23_201);
    eprintln!(
        "{drift_frames} of {frames} frames over a lower pass or on a steep GT; {off} others off by > 0.2 m"
    );
    assert!(drift_frames < frames / 8 && off < frames / 500);
}
