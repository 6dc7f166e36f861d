//! Data-pipeline tests on the real KITTI seq 06 fixture and on a tiny synthetic world.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use tch::{Kind, Tensor};

use super::*;
use crate::synth::{WorldConfig, generate_world};

fn seq06() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/kitti/odometry_seq06")
}

fn seq06_cfg() -> DatasetConfig {
    DatasetConfig {
        sequences: vec!["06".into()],
        camera: CameraId::Gray0,
        augment: None,
        ..DatasetConfig::default()
    }
}

/// A tiny world: 2 sequences x 8 frames at 64x208 (rendered once per test that needs it).
fn world() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let cfg = WorldConfig {
        sequences: 2,
        frames: 8,
        size: "64x208".parse().unwrap(),
        beta: 0.02,
        seed: 3,
        right: false,
        illumination: true,
    };
    generate_world(&cfg, dir.path(), false).unwrap();
    dir
}

fn world_cfg() -> DatasetConfig {
    DatasetConfig {
        sequences: vec!["00".into(), "01".into()],
        size: (64, 208),
        augment: None,
        load_depth: true,
        ..DatasetConfig::default()
    }
}

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).abs().max().double_value(&[])
}

#[test]
fn snippet_count_follows_length_stride_and_step() {
    let root = seq06();
    let count = |l, stride, step| {
        Dataset::open(
            &root,
            &DatasetConfig {
                snippet_len: l,
                stride,
                step,
                ..seq06_cfg()
            },
        )
        .unwrap()
        .len()
    };
    // N = 5 frames: floor((N - 1 - (L - 1) stride) / step) + 1.
    assert_eq!(count(3, 1, 1), 3);
    assert_eq!(count(3, 2, 1), 1);
    assert_eq!(count(2, 1, 2), 2);
    assert_eq!(count(5, 1, 1), 1);
    assert_eq!(count(1, 1, 1), 5);
    let ds = Dataset::open(
        &root,
        &DatasetConfig {
            snippet_len: 3,
            stride: 2,
            ..seq06_cfg()
        },
    )
    .unwrap();
    assert_eq!(ds.snippet_frames(0).unwrap(), ("06", vec![0, 2, 4]));
    assert!(matches!(
        ds.get(1),
        Err(DataError::Index { index: 1, len: 1 })
    ));
}

#[test]
fn real_frames_are_resized_with_scaled_intrinsics_and_gt_poses() {
    let ds = Dataset::open(&seq06(), &seq06_cfg()).unwrap();
    let s = ds.get(1).unwrap();
    assert_eq!(s.frames.size(), vec![3, 3, 128, 416]);
    assert_eq!(s.frame_indices, vec![1, 2, 3]);
    // calib.txt P0: fx = fy = 707.0912, cx = 601.8873, cy = 183.1104 at 1226x370.
    let (sx, sy) = (416.0 / 1226.0, 128.0 / 370.0);
    let k = s.intrinsics;
    // Centre-aligned resize: c' = s (c + 1/2) - 1/2 (fogvo_warp::Intrinsics::resized).
    let c = |c: f64, s: f64| s * (c + 0.5) - 0.5;
    assert!((k.fx - 707.0912 * sx).abs() < 1e-9 && (k.cx - c(601.8873, sx)).abs() < 1e-9);
    assert!((k.fy - 707.0912 * sy).abs() < 1e-9 && (k.cy - c(183.1104, sy)).abs() < 1e-9);
    // Gray frames are repeated to three channels, values in [0, 1], not constant.
    let f = &s.frames;
    assert_eq!(max_abs_diff(&f.select(1, 0), &f.select(1, 2)), 0.0);
    let (lo, hi) = (f.min().double_value(&[]), f.max().double_value(&[]));
    assert!(
        (0.0..0.2).contains(&lo) && (0.8..=1.0).contains(&hi),
        "range {lo}..{hi}"
    );
    // Poses are the first lines of the official 06.txt.
    let text = std::fs::read_to_string(seq06().join("poses/06.txt")).unwrap();
    let line2: Vec<f64> = text
        .lines()
        .nth(2)
        .unwrap()
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let poses = s.poses.unwrap();
    assert_eq!(poses.len(), 3);
    assert!(
        poses[1]
            .iter()
            .zip(&line2)
            .all(|(a, b)| (a - b).abs() < 1e-12)
    );
    // The resized frame equals an independent area-average-free bilinear check at one pixel: the
    // mean brightness is preserved by resizing within 1%.
    let full = image::open(seq06().join("sequences/06/image_0/000001.png"))
        .unwrap()
        .to_luma8();
    let full_mean =
        full.pixels().map(|p| f64::from(p[0])).sum::<f64>() / (full.len() as f64) / 255.0;
    let small_mean = f.get(0).mean(Kind::Float).double_value(&[]);
    assert!(
        (full_mean - small_mean).abs() < 0.01,
        "{full_mean} vs {small_mean}"
    );
}

#[test]
fn flip_mirrors_frames_intrinsics_and_poses() {
    let flip_only = Augment {
        flip_prob: 1.0,
        jitter_prob: 0.0,
        ..Augment::default()
    };
    let ds = Dataset::open(
        &seq06(),
        &DatasetConfig {
            augment: Some(flip_only),
            ..seq06_cfg()
        },
    )
    .unwrap();
    let plain = ds.get(0).unwrap();
    let flipped = ds.get_augmented(0, 42).unwrap();
    assert!(flipped.flipped && !plain.flipped);
    assert_eq!(max_abs_diff(&flipped.frames, &plain.frames.flip([3])), 0.0);
    let (k, kf) = (plain.intrinsics, flipped.intrinsics);
    assert!((kf.cx - (415.0 - k.cx)).abs() < 1e-12 && kf.fx == k.fx && kf.cy == k.cy);
    let (p, pf) = (plain.poses.unwrap(), flipped.poses.unwrap());
    for (a, b) in p.iter().zip(&pf) {
        assert_eq!(mirror_pose(b), *a);
        // x translation negated, y and z kept; R_xy, R_xz, R_yx, R_zx negated.
        assert_eq!((b[3], b[7], b[11]), (-a[3], a[7], a[11]));
        assert_eq!(
            (b[1], b[2], b[4], b[8], b[5]),
            (-a[1], -a[2], -a[4], -a[8], a[5])
        );
    }
}

/// On the synthetic world: the flipped snippet, warped with the flipped depth, the mirrored intrinsics
/// and the mirrored GT relative pose (`S T S`), is as photo-consistent as the original: the documented
/// consequences of a flip are the right ones.
#[test]
fn flip_is_geometrically_consistent_on_the_world() {
    let dir = world();
    let cfg = DatasetConfig {
        image_dir: Some("image_2_clear".into()),
        snippet_len: 2,
        augment: Some(Augment {
            flip_prob: 1.0,
            jitter_prob: 0.0,
            ..Augment::default()
        }),
        ..world_cfg()
    };
    let ds = Dataset::open(dir.path(), &cfg).unwrap();
    let err = |s: &Snippet| {
        let p = s.poses.as_ref().unwrap();
        let m = |v: &[f64; 12]| {
            let v = *v;
            nalgebra::Matrix4::from_fn(|r, c| {
                if r < 3 {
                    v[r * 4 + c]
                } else if c == 3 {
                    1.0
                } else {
                    0.0
                }
            })
        };
        let t = m(&p[1]).try_inverse().unwrap() * m(&p[0]); // T_src_tgt, src = frame 1, tgt = frame 0
        let rows: Vec<f32> = (0..16).map(|i| t[(i / 4, i % 4)] as f32).collect();
        let t = Tensor::from_slice(&rows).view([1, 4, 4]);
        let depth = s.depth.as_ref().unwrap().get(0).unsqueeze(0);
        let depth = depth.where_self(&depth.gt(0.0), &Tensor::from(1.0e4f32));
        let k = s.intrinsics.to_tensor(1, tch::Device::Cpu);
        let rec = fogvo_warp::reconstruct(&s.frames.get(1).unsqueeze(0), &depth, &t, &k).unwrap();
        let v = rec.valid.to_kind(Kind::Float);
        let e = ((&rec.warped - s.frames.get(0).unsqueeze(0))
            .abs()
            .mean_dim(1, true, Kind::Float)
            * &v)
            .sum(Kind::Float)
            .double_value(&[]);
        e / v.sum(Kind::Float).double_value(&[])
    };
    for i in [1usize, 4, 9] {
        let plain = ds.get(i).unwrap();
        let flipped = ds.get_augmented(i, 7).unwrap();
        let (e0, e1) = (err(&plain), err(&flipped));
        assert!(
            e0 < 0.04 && (e1 - e0).abs() < 0.005,
            "snippet {i}: plain {e0}, flipped {e1}"
        );
    }
}

#[test]
fn world_dataset_has_depth_and_matches_the_manifest_intrinsics() {
    let dir = world();
    let ds = Dataset::open(dir.path(), &world_cfg()).unwrap();
    assert_eq!(ds.len(), 2 * 6);
    let s = ds.get(7).unwrap();
    assert_eq!(s.sequence, "01");
    assert_eq!(s.frames.size(), vec![3, 3, 64, 208]);
    let depth = s.depth.unwrap();
    assert_eq!(depth.size(), vec![3, 1, 64, 208]);
    // Bottom-centre pixel sees the road: z = fy h / (v - cy).
    let cam = crate::synth::Camera::kitti_scaled(208, 64);
    let z = depth.double_value(&[0, 0, 63, 104]);
    let expect = cam.fy * 1.65 / (63.0 - cam.cy);
    assert!((z - expect).abs() < 1.0 / 256.0, "{z} vs {expect}");
    assert!((s.intrinsics.fx - cam.fx).abs() < 1e-9 && (s.intrinsics.cy - cam.cy).abs() < 1e-9);
    // Resizing to half size halves the focal lengths; the centre moves by the half-pixel map.
    let half = Dataset::open(
        dir.path(),
        &DatasetConfig {
            size: (32, 104),
            ..world_cfg()
        },
    )
    .unwrap();
    let kh = half.get(0).unwrap().intrinsics;
    assert!(
        (kh.fx - cam.fx / 2.0).abs() < 1e-9 && (kh.cy - ((cam.cy + 0.5) / 2.0 - 0.5)).abs() < 1e-9
    );
}

#[test]
fn loader_order_is_deterministic_for_a_seed_and_independent_of_workers() {
    let dir = world();
    let cfg = DatasetConfig {
        augment: Some(Augment::default()),
        cache: true,
        ..world_cfg()
    };
    let ds = Arc::new(Dataset::open(dir.path(), &cfg).unwrap());
    let lc = LoaderConfig {
        batch: 5,
        shuffle: true,
        seed: 11,
        workers: 1,
        queue: 2,
        drop_last: false,
    };
    let a = Loader::new(ds.clone(), lc).unwrap();
    let b = Loader::new(
        ds.clone(),
        LoaderConfig {
            workers: 3,
            queue: 1,
            ..lc
        },
    )
    .unwrap();
    let c = Loader::new(ds.clone(), LoaderConfig { seed: 12, ..lc }).unwrap();
    assert_eq!(a.batches_per_epoch(), 3);
    let ba: Vec<Batch> = a.epoch(0).map(|r| r.unwrap()).collect();
    let bb: Vec<Batch> = b.epoch(0).map(|r| r.unwrap()).collect();
    assert_eq!(ba.len(), 3);
    assert_eq!(ba[2].indices.len(), 2);
    let mut seen: Vec<usize> = ba.iter().flat_map(|x| x.indices.clone()).collect();
    seen.sort();
    assert_eq!(seen, (0..12).collect::<Vec<_>>());
    for (x, y) in ba.iter().zip(&bb) {
        assert_eq!(x.indices, y.indices);
        assert_eq!(x.flipped, y.flipped);
        assert_eq!(max_abs_diff(&x.frames, &y.frames), 0.0);
        assert_eq!(max_abs_diff(&x.k, &y.k), 0.0);
    }
    assert_eq!(ba[0].frames.size(), vec![5, 3, 3, 64, 208]);
    assert_eq!(ba[0].k.size(), vec![5, 3, 3]);
    assert_eq!(ba[0].depth.as_ref().unwrap().size(), vec![5, 3, 1, 64, 208]);
    assert_eq!(ba[0].poses.as_ref().unwrap().size(), vec![5, 3, 4, 4]);
    // Flipped snippets carry the mirrored cx in K.
    for (j, &fl) in ba[0].flipped.iter().enumerate() {
        let cx = ba[0].k.double_value(&[j as i64, 0, 2]);
        let base = ds
            .intrinsics(if ba[0].indices[j] < 6 { "00" } else { "01" })
            .unwrap()
            .cx;
        let want = if fl { 207.0 - base } else { base };
        assert!((cx - want).abs() < 1e-3, "cx {cx} vs {want}");
    }
    // Another seed, another epoch: another order; the same epoch again: the same batches.
    let oc: Vec<usize> = c.epoch(0).flat_map(|r| r.unwrap().indices).collect();
    let oa: Vec<usize> = ba.iter().flat_map(|x| x.indices.clone()).collect();
    assert_ne!(oa, oc);
    assert_ne!(a.order(0), a.order(1));
    let again = a.batch(0, 1).unwrap();
    assert_eq!(again.indices, ba[1].indices);
    assert_eq!(max_abs_diff(&again.frames, &ba[1].frames), 0.0);
    // Resuming mid-epoch gives the remaining batches; dropping an iterator early stops the workers.
    let rest: Vec<Batch> = a.epoch_from(0, 2).map(|r| r.unwrap()).collect();
    assert_eq!(rest.len(), 1);
    assert_eq!(rest[0].indices, ba[2].indices);
    let mut it = b.epoch(1);
    assert!(it.next().unwrap().is_ok());
    drop(it);
}

#[test]
fn jitter_is_shared_by_the_frames_of_a_snippet() {
    let dir = world();
    let jitter_only = Augment {
        flip_prob: 0.0,
        jitter_prob: 1.0,
        ..Augment::default()
    };
    let ds = Dataset::open(
        dir.path(),
        &DatasetConfig {
            augment: Some(jitter_only),
            ..world_cfg()
        },
    )
    .unwrap();
    let plain = ds.get(2).unwrap();
    let a = ds.get_augmented(2, 5).unwrap();
    let b = ds.get_augmented(2, 5).unwrap();
    assert_eq!(max_abs_diff(&a.frames, &b.frames), 0.0);
    assert!(max_abs_diff(&a.frames, &plain.frames) > 0.01);
    // Brightness-only jitter scales every frame by the same factor (below saturation).
    let mut rng = <ChaCha8Rng as SeedableRng>::seed_from_u64(1);
    let bright = Augment {
        brightness: 0.3,
        contrast: 0.0,
        saturation: 0.0,
        hue: 0.0,
        ..jitter_only
    };
    let j = bright.draw_jitter(&mut rng).unwrap();
    let mut img = vec![0.2f32, 0.4, 0.1, 0.3, 0.5, 0.25];
    j.apply(&mut img, 2);
    for (o, v) in img.iter().zip([0.2f32, 0.4, 0.1, 0.3, 0.5, 0.25]) {
        assert!((o - (v * j.brightness).min(1.0)).abs() < 1e-6);
    }
}

fn copy_tree(src: &Path, dst: &Path) {
    for e in std::fs::read_dir(src).unwrap() {
        let e = e.unwrap();
        let to = dst.join(e.file_name());
        if e.path().is_dir() {
            std::fs::create_dir_all(&to).unwrap();
            copy_tree(&e.path(), &to);
        } else {
            std::fs::copy(e.path(), &to).unwrap();
        }
    }
}

#[test]
fn errors_name_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    copy_tree(&seq06(), tmp.path());
    let root = tmp.path();
    let img_dir = root.join("sequences/06/image_0");
    // Fewer frames than L.
    let e = Dataset::open(
        root,
        &DatasetConfig {
            snippet_len: 6,
            ..seq06_cfg()
        },
    )
    .unwrap_err();
    assert!(matches!(
        e,
        DataError::TooFewFrames {
            frames: 5,
            needed: 6,
            ..
        }
    ));
    assert!(
        e.to_string().contains(&img_dir.display().to_string()),
        "{e}"
    );
    // A missing sequence or camera folder.
    let e = Dataset::open(
        root,
        &DatasetConfig {
            sequences: vec!["07".into()],
            ..seq06_cfg()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("sequences/07"), "{e}");
    let e = Dataset::open(
        root,
        &DatasetConfig {
            camera: CameraId::Left,
            ..seq06_cfg()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("image_2"), "{e}");
    // A corrupt PNG, found when the frame is read.
    let ds = Dataset::open(
        root,
        &DatasetConfig {
            cache: false,
            ..seq06_cfg()
        },
    )
    .unwrap();
    std::fs::write(img_dir.join("000003.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
    let e = ds.get(1).unwrap_err();
    assert!(
        matches!(e, DataError::Image { .. }) && e.to_string().contains("000003.png"),
        "{e}"
    );
    // A frame deleted after indexing.
    std::fs::copy(
        seq06().join("sequences/06/image_0/000003.png"),
        img_dir.join("000003.png"),
    )
    .unwrap();
    std::fs::remove_file(img_dir.join("000004.png")).unwrap();
    let e = ds.get(2).unwrap_err();
    assert!(
        matches!(e, DataError::MissingFrame { .. }) && e.to_string().contains("000004.png"),
        "{e}"
    );
    // Poses whose count differs from the images (4 images now, 5 poses).
    let e = Dataset::open(
        root,
        &DatasetConfig {
            snippet_len: 2,
            ..seq06_cfg()
        },
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            DataError::PoseCount {
                poses: 5,
                images: 4,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("poses/06.txt"), "{e}");
    // A broken pose line names the file and the line.
    std::fs::write(root.join("poses/06.txt"), "1 0 0 0 0 1 0 0 0 0 1\n").unwrap();
    let e = Dataset::open(
        root,
        &DatasetConfig {
            snippet_len: 2,
            ..seq06_cfg()
        },
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("06.txt") && e.to_string().contains("line 1"),
        "{e}"
    );
}

/// Issue 16's stereo check (the `zhan` preset's left-right warp needs it): the world's right image
/// (`image_3`, `repro synth --right`) warped into the left camera with the true baseline
/// (`T_right_left = [I | (-0.54 m, 0, 0)]`) and the left camera's true depth reproduces the left image,
/// by the same margin over the unwarped right image as the temporal warp test of the world.
#[test]
fn stereo_warp_with_the_true_baseline_reconstructs_the_left_image() {
    let dir = stereo_world();
    let ds = Dataset::open(dir.path(), &stereo_cfg()).unwrap();
    let b = crate::synth::STEREO_BASELINE as f32;
    for i in 0..ds.len() {
        let s = ds.get(i).unwrap();
        let (right, depth) = (s.right_frames.as_ref().unwrap(), s.depth.as_ref().unwrap());
        let err = |tx: f32| stereo_warp_error(&s.frames, right, depth, &s.intrinsics, tx);
        // At tx = 0 the warp is the identity: the unwarped right image, every pixel valid.
        let ((warped, valid), (unwarped, _)) = (err(-b), err(0.0));
        eprintln!("pair {i}: stereo warp {warped:.4}, unwarped {unwarped:.4}, valid {valid:.2}");
        assert!(valid > 0.7, "pair {i}: valid share {valid}");
        assert!(
            warped < 0.025 && warped * 2.5 < unwarped,
            "pair {i}: stereo warp error {warped}, unwarped {unwarped}"
        );
    }
}

/// A tiny stereo world (`repro synth --right`): 1 sequence x 4 frames at 64x208.
fn stereo_world() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let wc = WorldConfig {
        sequences: 1,
        frames: 4,
        size: "64x208".parse().unwrap(),
        beta: 0.02,
        seed: 5,
        right: true,
        illumination: true,
    };
    generate_world(&wc, dir.path(), false).unwrap();
    dir
}

fn stereo_cfg() -> DatasetConfig {
    DatasetConfig {
        sequences: vec!["00".into()],
        snippet_len: 2,
        stereo: true,
        ..world_cfg()
    }
}

/// Mean L1 over the valid pixels of frame 0 of `src` warped into frame 0 of `tgt` with `tgt`'s
/// depth `depth` (L, 1, H, W) and `T_src_tgt = [I | (tx, 0, 0)]`, and the share of valid pixels.
fn stereo_warp_error(
    tgt: &Tensor,
    src: &Tensor,
    depth: &Tensor,
    k: &Intrinsics,
    tx: f32,
) -> (f64, f64) {
    let t = Tensor::from_slice(&[
        1.0f32, 0.0, 0.0, tx, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
    ])
    .view([1, 4, 4]);
    let depth = depth.get(0).unsqueeze(0);
    let depth = depth.where_self(&depth.gt(0.0), &Tensor::from(1.0e4f32));
    let k = k.to_tensor(1, tch::Device::Cpu);
    let (tgt, src) = (tgt.get(0).unsqueeze(0), src.get(0).unsqueeze(0));
    let rec = fogvo_warp::reconstruct(&src, &depth, &t, &k).unwrap();
    let v = rec.valid.to_kind(Kind::Float);
    let err = ((&rec.warped - &tgt).abs().mean_dim(1, true, Kind::Float) * &v)
        .sum(Kind::Float)
        .double_value(&[])
        / v.sum(Kind::Float).double_value(&[]);
    (err, v.mean(Kind::Float).double_value(&[]))
}

/// `stereo = true` reads image_3 beside the left frames with the calib's baseline; a flipped stereo
/// snippet is the mirrored right image as the left view and the mirrored left as the right, and the
/// stereo warp with the same `+b` baseline still reconstructs it.
#[test]
fn stereo_snippets_carry_the_right_images_and_flips_swap_them() {
    let dir = stereo_world();
    let ds = Dataset::open(dir.path(), &stereo_cfg()).unwrap();
    let plain = ds.get(0).unwrap();
    let b = plain.baseline.unwrap();
    assert!(
        (b - crate::synth::STEREO_BASELINE).abs() < 1e-9,
        "baseline {b}"
    );
    let right = plain.right_frames.as_ref().unwrap();
    assert_eq!(right.size(), plain.frames.size());
    // The right image is image_3's frame, read as a left camera folder would be.
    let image3 = Dataset::open(
        dir.path(),
        &DatasetConfig {
            image_dir: Some("image_3".into()),
            stereo: false,
            ..stereo_cfg()
        },
    )
    .unwrap();
    assert_eq!(max_abs_diff(right, &image3.get(0).unwrap().frames), 0.0);
    let depth = plain.depth.as_ref().unwrap();
    let err = |tx: f32| stereo_warp_error(&plain.frames, right, depth, &plain.intrinsics, tx).0;
    let (true_b, no_b) = (err(-b as f32), err(0.0));
    eprintln!("stereo warp: {true_b:.4} at the baseline, {no_b:.4} at 0");
    assert!(
        true_b * 2.5 < no_b,
        "stereo error {true_b} vs {no_b} at b = 0"
    );

    let flipping = Dataset::open(
        dir.path(),
        &DatasetConfig {
            augment: Some(Augment {
                flip_prob: 1.0,
                jitter_prob: 0.0,
                ..Augment::default()
            }),
            ..stereo_cfg()
        },
    )
    .unwrap();
    let f = flipping.get_augmented(0, 7).unwrap();
    assert!(f.flipped);
    let flip = |t: &Tensor| t.flip([3]);
    assert_eq!(max_abs_diff(&f.frames, &flip(right)), 0.0);
    assert_eq!(
        max_abs_diff(f.right_frames.as_ref().unwrap(), &flip(&plain.frames)),
        0.0
    );
    // The depth of a flipped stereo snippet would be the new right view's: it is dropped.
    assert!(f.depth.is_none());
    // The new right view (the mirrored left camera) has the mirrored left depth, and the new left
    // view is at -b from it: warping the new left into the new right checks the swapped geometry.
    let right_depth = flip(depth);
    let f_right = f.right_frames.as_ref().unwrap();
    let err = |tx: f32| stereo_warp_error(f_right, &f.frames, &right_depth, &f.intrinsics, tx).0;
    let (true_b, no_b, wrong_side) = (err(b as f32), err(0.0), err(-b as f32));
    eprintln!("flipped stereo warp: {true_b:.4} at +b, {no_b:.4} at 0, {wrong_side:.4} at -b");
    assert!(
        true_b * 2.5 < no_b && true_b * 2.5 < wrong_side,
        "flipped: stereo error {true_b} vs {no_b} at b = 0, {wrong_side} at -b"
    );
}

/// `stereo = true` without the right images names the folder, or the first missing file.
#[test]
fn stereo_without_image_3_is_an_error_naming_it() {
    let dir = world();
    let err = Dataset::open(
        dir.path(),
        &DatasetConfig {
            stereo: true,
            ..world_cfg()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("image_3") && err.contains("no such folder") && err.contains("stereo"),
        "{err}"
    );
    let dir = stereo_world();
    let gone = dir.path().join("sequences/00/image_3/000002.png");
    assert!(gone.is_file(), "{}", gone.display());
    std::fs::remove_file(&gone).unwrap();
    let err = Dataset::open(dir.path(), &stereo_cfg())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("image_3/000002.png") && err.contains("missing frame"),
        "{err}"
    );
}
