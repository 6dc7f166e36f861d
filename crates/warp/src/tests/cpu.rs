use nalgebra::Point3;

use crate::Intrinsics;
use crate::cpu::{self, Image};

#[test]
fn bilinear_sampling_known_answers() {
    // 1 channel, 2 x 3: [[0, 1, 2], [10, 11, 12]].
    let img = Image::new(1, 2, 3, vec![0.0, 1.0, 2.0, 10.0, 11.0, 12.0]).unwrap();
    assert_eq!(img.get(0, 1, 2), Some(12.0));
    assert_eq!(img.get(0, 2, 0), None);
    assert_eq!(img.sample_bilinear_border(1, 0.0, 0.0), None);
    assert_eq!(img.sample_bilinear_border(0, 0.5, 0.5), Some(5.5));
    assert_eq!(img.sample_bilinear_border(0, 2.0, 1.0), Some(12.0));
    assert_eq!(img.sample_bilinear_border(0, 1.25, 0.0), Some(1.25));
    // Border padding clamps the coordinates.
    assert_eq!(img.sample_bilinear_border(0, -3.0, 0.25), Some(2.5));
    assert_eq!(img.sample_bilinear_border(0, 7.0, 9.0), Some(12.0));
}

#[test]
fn backproject_project_round_trip_and_behind_camera() {
    let k = Intrinsics::new(718.856, 718.856, 607.1928, 185.2157);
    let p = cpu::backproject_point(100.0, 50.0, 12.5, &k);
    assert_eq!(p.z, 12.5);
    let (pix, z) = cpu::project_point(&p, &k);
    assert!((pix.x - 100.0).abs() < 1e-9 && (pix.y - 50.0).abs() < 1e-9 && z == 12.5);
    let (_, z) = cpu::project_point(&Point3::new(1.0, 1.0, -2.0), &k);
    assert_eq!(z, -2.0);
}

#[test]
fn cpu_reconstruct_identity_and_points_behind_camera() {
    let data: Vec<f32> = (0..2 * 3 * 4).map(|i| i as f32 / 24.0).collect();
    let src = Image::new(2, 3, 4, data).unwrap();
    let depth = Image::new(1, 3, 4, vec![2.0; 12]).unwrap();
    let k = Intrinsics::new(4.0, 4.0, 1.5, 1.0);
    let id = cpu::reconstruct(&src, &depth, &nalgebra::Matrix4::identity(), &k).unwrap();
    assert_eq!(id.warped, src);
    assert!(id.valid.iter().all(|&v| v));
    // The source camera 5 m in front of a plane at 2 m: every point is behind it.
    let mut t = nalgebra::Matrix4::identity();
    t[(2, 3)] = -5.0;
    let behind = cpu::reconstruct(&src, &depth, &t, &k).unwrap();
    assert!(behind.valid.iter().all(|&v| !v));
}
