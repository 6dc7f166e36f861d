//! Tests of the KITTI readers on the real fixtures in `tests/data/kitti/`.

use super::calib::{CamToCam, KeyValues, OdometryCalib, read_velo_to_cam};
use super::images::{load_depth_png, load_rgb, save_depth_png};
use super::layout::{OdometrySequence, RawDrive};
use super::object::ObjectCalib;
use super::text::{read_poses, read_raw_timestamps, read_times};
use super::velodyne::{read_velodyne, sparse_depth};
use fogvo_haze::Plane;
use std::path::{Path, PathBuf};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/kitti")
}

fn object_dir() -> PathBuf {
    fixtures().join("object_000008")
}

#[test]
fn odometry_calib_times_poses_and_images() {
    let seq = OdometrySequence::open(&fixtures().join("odometry_seq06"), "06").unwrap();
    let calib = seq.calib().unwrap();
    let k = calib.intrinsics(0).unwrap();
    assert_eq!(
        (k.fx, k.fy, k.cx, k.cy),
        (707.0912, 707.0912, 601.8873, 183.1104)
    );
    let p1 = calib.projection(1).unwrap();
    let baseline = -p1[(0, 3)] / p1[(0, 0)];
    assert!((baseline - 0.537).abs() < 1e-3, "baseline {baseline}");
    assert!(calib.p[2].is_none() && calib.tr.is_none());
    let err = seq.velo_to_image(0).unwrap_err().to_string();
    assert!(err.contains("Tr"), "{err}");
    let times = seq.times().unwrap();
    assert_eq!(times, vec![0.0, 0.1044989, 0.2077935, 0.3116343, 0.415494]);
    let poses = seq.poses().unwrap();
    assert_eq!(poses.len(), 5);
    assert!((poses[0] - nalgebra::Matrix4::identity()).abs().max() < 1e-9);
    assert!((poses[2][(2, 3)] - 2.384181).abs() < 1e-12);
    assert_eq!(seq.cameras(), vec![0]);
    let frames = seq.frames(0).unwrap();
    assert_eq!(frames, ["000000", "000001", "000002", "000003", "000004"]);
    let img = load_rgb(&seq.image_path(0, "000000")).unwrap();
    assert_eq!((img.width(), img.height()), (1226, 370));
    // gray repeated to three channels, in [0, 1]
    assert_eq!(img.channel(0), img.channel(1));
    assert_eq!(img.channel(1), img.channel(2));
    let mean = img.channel(0).iter().sum::<f32>() / img.pixels() as f32;
    assert!(mean > 0.05 && mean < 0.95, "mean {mean}");
}

#[test]
fn reader_errors_name_the_file_and_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let calib = dir.path().join("calib.txt");
    std::fs::write(
        &calib,
        "P0: 1 0 0 0 0 1 0 0 0 0 1 0\nP1: 1 0 0 0 0 1 0 0 0 0 1\n",
    )
    .unwrap();
    let e = format!("{:#}", OdometryCalib::read(&calib).unwrap_err());
    assert!(
        e.contains("calib.txt") && e.contains("line 2") && e.contains("11 numbers"),
        "{e}"
    );
    std::fs::write(&calib, "P0: 1 0 0 0 0 1 x 0 0 0 1 0\n").unwrap();
    let e = format!("{:#}", OdometryCalib::read(&calib).unwrap_err());
    assert!(e.contains("line 1") && e.contains("P0"), "{e}");
    let poses = dir.path().join("00.txt");
    std::fs::write(&poses, "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n").unwrap();
    let e = format!("{:#}", read_poses(&poses).unwrap_err());
    assert!(
        e.contains("00.txt") && e.contains("line 2") && e.contains("11 numbers"),
        "{e}"
    );
    let times = dir.path().join("times.txt");
    std::fs::write(&times, "0\n0.1\nabc\n").unwrap();
    let e = format!("{:#}", read_times(&times).unwrap_err());
    assert!(e.contains("times.txt") && e.contains("line 3"), "{e}");
    let bin = dir.path().join("x.bin");
    std::fs::write(&bin, [0u8; 20]).unwrap();
    let e = format!("{:#}", read_velodyne(&bin).unwrap_err());
    assert!(e.contains("x.bin") && e.contains("20 bytes"), "{e}");
    let e = format!(
        "{:#}",
        load_rgb(&dir.path().join("missing.png")).unwrap_err()
    );
    assert!(e.contains("missing.png"), "{e}");
    let kv = KeyValues::parse(Path::new("k.txt"), "A: 1 2\n").unwrap();
    let e = format!("{:#}", kv.numbers("B", 2).unwrap_err());
    assert!(e.contains("k.txt") && e.contains("`B`"), "{e}");
}

/// A raw-layout tree around the real 2011_09_26 calibration, with two small generated frames.
pub(crate) fn raw_tree(root: &Path) -> PathBuf {
    let src = fixtures().join("raw_2011_09_26_calib");
    let date = root.join("2011_09_26");
    let cam = date.join("2011_09_26_drive_0001_sync").join("image_02");
    std::fs::create_dir_all(cam.join("data")).unwrap();
    for f in [
        "calib_cam_to_cam.txt",
        "calib_velo_to_cam.txt",
        "calib_imu_to_velo.txt",
    ] {
        std::fs::copy(src.join(f), date.join(f)).unwrap();
    }
    std::fs::copy(
        src.join("image_02_timestamps.txt"),
        cam.join("timestamps.txt"),
    )
    .unwrap();
    for i in 0..2u8 {
        let img = image::RgbImage::from_fn(64, 24, |x, y| {
            image::Rgb([(x * 4) as u8, (y * 10) as u8, 100 + i])
        });
        img.save(cam.join("data").join(format!("000000000{i}.png")))
            .unwrap();
    }
    date
}

#[test]
fn raw_layout_and_calibration() {
    let dir = tempfile::tempdir().unwrap();
    raw_tree(dir.path());
    let drives = RawDrive::list(dir.path()).unwrap();
    assert_eq!(drives.len(), 1);
    let d = &drives[0];
    assert_eq!(d.name, "2011_09_26_drive_0001_sync");
    assert_eq!(d.cameras(), vec![2]);
    assert_eq!(d.frames(2).unwrap(), ["0000000000", "0000000001"]);
    let c2c = d.cam_to_cam().unwrap();
    assert_eq!(c2c.size[2], (1242, 375));
    assert_eq!(c2c.p_rect[2][(0, 0)], 721.5377);
    assert_eq!(c2c.p_rect[2][(0, 3)], 44.85728);
    assert_eq!(c2c.r_rect[(0, 1)], 9.837760e-03);
    let k = d.intrinsics(2).unwrap();
    assert_eq!((k.fx, k.cx, k.cy), (721.5377, 609.5593, 172.854));
    let v2c = read_velo_to_cam(&d.date_dir.join("calib_velo_to_cam.txt")).unwrap();
    assert_eq!(v2c[(0, 0)], 7.533745e-03);
    assert_eq!(v2c[(2, 3)], -2.717806e-01);
    let ts = read_raw_timestamps(&d.dir().join("image_02").join("timestamps.txt")).unwrap();
    assert_eq!(ts.len(), 10);
    assert_eq!(ts[0], 0.0);
    assert!((ts[1] - 0.103123456).abs() < 1e-6, "{}", ts[1]);
    let img = load_rgb(&d.image_path(2, "0000000001")).unwrap();
    assert_eq!(
        img.get(10, 2).unwrap(),
        [40.0 / 255.0, 20.0 / 255.0, 101.0 / 255.0]
    );
    // the object frame's calibration is the same day's: P_rect_02 matches its P2
    let obj = ObjectCalib::read_json(&object_dir().join("000008_calib_from_pkl.json")).unwrap();
    assert!((c2c.p_rect[2] - obj.p2).abs().max() < 1e-4);
    let _ = CamToCam::read(&d.date_dir.join("calib_cam_to_cam.txt")).unwrap();
}

#[test]
fn object_velodyne_projects_inside_the_image_with_the_documented_range() {
    let obj = ObjectCalib::read_json(&object_dir().join("000008_calib_from_pkl.json")).unwrap();
    assert_eq!(obj.size, (1242, 375));
    let pts = read_velodyne(&object_dir().join("000008.bin")).unwrap();
    assert_eq!(pts.len(), 17_238);
    let d = sparse_depth(&pts, &obj.velo_to_image(), 1242, 375).unwrap();
    let valid: Vec<f32> = d.data().iter().copied().filter(|&v| v > 0.0).collect();
    let (lo, hi) = valid
        .iter()
        .fold((f32::INFINITY, 0.0f32), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(lo > 2.5 && lo < 2.7, "min depth {lo}");
    assert!(hi > 76.0 && hi < 76.7, "max depth {hi}");
    // nearly every point lands on its own pixel (a few share one, a few fall on the -1 border)
    assert!(
        valid.len() > 15_000 && valid.len() <= 17_238,
        "{} pixels",
        valid.len()
    );
}

#[test]
fn sparse_depth_matches_a_numpy_generate_depth_map() {
    // monodepth2's generate_depth_map steps in NumPy, on the real object frame
    let py = std::env::var("FOGVO_PYTHON").unwrap_or_else(|_| ".venv/bin/python".into());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("depth.f32");
    let script = r#"
import json, sys, numpy as np
d = sys.argv[1]
c = json.load(open(d + "/000008_calib_from_pkl.json"))
P = np.array(c["CAM2_cam2img"])[:3]
R = np.array(c["R0_rect"])
T = np.array(c["Tr_velo_to_cam"])
M = P @ R @ T
velo = np.fromfile(d + "/000008.bin", dtype=np.float32).reshape(-1, 4)
velo[:, 3] = 1.0
velo = velo[velo[:, 0] >= 0, :]
im = (M @ velo.T).T
im[:, :2] = im[:, :2] / im[:, 2][..., None]
im[:, 0] = np.round(im[:, 0]) - 1
im[:, 1] = np.round(im[:, 1]) - 1
ok = (im[:, 0] >= 0) & (im[:, 1] >= 0) & (im[:, 0] < 1242) & (im[:, 1] < 375)
im = im[ok, :]
depth = np.zeros((375, 1242))
x = im[:, 0].astype(int); y = im[:, 1].astype(int)
depth[y, x] = im[:, 2]
inds = y * 1242 + x
u, cnt = np.unique(inds, return_counts=True)
for dd in u[cnt > 1]:
    pts = np.where(inds == dd)[0]
    depth[y[pts[0]], x[pts[0]]] = im[pts, 2].min()
depth[depth < 0] = 0
depth.astype(np.float32).tofile(sys.argv[2])
"#;
    let status = std::process::Command::new(&py)
        .args([
            "-c",
            script,
            object_dir().to_str().unwrap(),
            out.to_str().unwrap(),
        ])
        .status()
        .unwrap_or_else(|e| panic!("cannot run {py}: {e}"));
    assert!(status.success());
    let bytes = std::fs::read(&out).unwrap();
    let reference: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let obj = ObjectCalib::read_json(&object_dir().join("000008_calib_from_pkl.json")).unwrap();
    let pts = read_velodyne(&object_dir().join("000008.bin")).unwrap();
    let d = sparse_depth(&pts, &obj.velo_to_image(), 1242, 375).unwrap();
    assert_eq!(reference.len(), d.data().len());
    let mut mismatched = 0;
    for (a, b) in reference.iter().zip(d.data()) {
        if (a - b).abs() > 1e-4 {
            mismatched += 1;
        }
    }
    assert_eq!(mismatched, 0);
    assert!(reference.iter().filter(|&&v| v > 0.0).count() > 15_000);
}

#[test]
fn kitti_depth_png_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("d.png");
    let depth = Plane::from_fn(40, 10, |x, y| {
        if (x + y) % 3 == 0 {
            0.0
        } else {
            0.5 + x as f32 * 1.7 + y as f32
        }
    })
    .unwrap();
    save_depth_png(&p, &depth).unwrap();
    let img = image::open(&p).unwrap();
    assert_eq!(img.color(), image::ColorType::L16);
    assert_eq!(
        img.to_luma16().get_pixel(1, 0)[0],
        ((0.5f32 + 1.7) * 256.0).round() as u16
    );
    let back = load_depth_png(&p).unwrap();
    for (a, b) in depth.data().iter().zip(back.data()) {
        assert!((a - b).abs() <= 0.5 / 256.0 + 1e-6, "{a} vs {b}");
        assert_eq!(*a == 0.0, *b == 0.0);
    }
    // nothing but the final file in the folder: the temporary name was renamed away
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("d.png")]);
    // a failing writer leaves nothing behind
    let q = dir.path().join("e.png");
    assert!(super::atomic_write(&q, |_| anyhow::bail!("boom")).is_err());
    assert!(!q.exists());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}
