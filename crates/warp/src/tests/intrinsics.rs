use approx::assert_relative_eq;
use nalgebra::{Matrix3, Point3};
use proptest::prelude::*;
use tch::Device;

use super::{mat3, values};
use crate::{Intrinsics, WarpError, cpu};

/// `P2` of KITTI odometry sequence 00 (`calib.txt`).
const KITTI_00_P2: [f64; 12] = [
    7.188560000000e+02,
    0.0,
    6.071928000000e+02,
    4.538225000000e+01,
    0.0,
    7.188560000000e+02,
    1.852157000000e+02,
    -1.130887000000e-01,
    0.0,
    0.0,
    1.0,
    3.779761000000e-03,
];

#[test]
fn from_kitti_projection_reads_fx_fy_cx_cy() {
    let k = Intrinsics::from_kitti_projection(&KITTI_00_P2).unwrap();
    assert_eq!(k, Intrinsics::new(718.856, 718.856, 607.1928, 185.2157));
    let mut bad = KITTI_00_P2;
    bad[5] = 0.0;
    let err = Intrinsics::from_kitti_projection(&bad).unwrap_err();
    assert!(
        matches!(err, WarpError::InvalidValue { arg: "fy", .. }),
        "{err}"
    );
}

#[test]
fn resized_to_the_sfmlearner_resolution() {
    let k = Intrinsics::from_kitti_projection(&KITTI_00_P2).unwrap();
    let r = k.resized(1241, 376, 416, 128).unwrap();
    let (sx, sy) = (416.0 / 1241.0, 128.0 / 376.0);
    assert_relative_eq!(r.fx, 718.856 * sx, max_relative = 1e-15);
    assert_relative_eq!(r.cx, 607.1928 * sx, max_relative = 1e-15);
    assert_relative_eq!(r.fy, 718.856 * sy, max_relative = 1e-15);
    assert_relative_eq!(r.cy, 185.2157 * sy, max_relative = 1e-15);
    // Halving a pyramid level halves everything.
    let half = r.resized(416, 128, 208, 64).unwrap();
    assert_relative_eq!(half.fx, r.fx / 2.0, max_relative = 1e-15);
    assert_relative_eq!(half.cy, r.cy / 2.0, max_relative = 1e-15);
    assert!(matches!(
        k.resized(0, 376, 416, 128),
        Err(WarpError::InvalidValue { arg: "from_w", .. })
    ));
}

#[test]
fn tensor_holds_the_matrix_for_each_batch_item() {
    let k = Intrinsics::new(100.0, 120.0, 31.5, 15.5);
    let t = k.to_tensor(3, Device::Cpu);
    assert_eq!(t.size(), vec![3, 3, 3]);
    assert_eq!(t.kind(), tch::Kind::Float);
    for i in 0..3 {
        assert_eq!(mat3(&t, i), k.matrix());
    }
    let inv = k.inverse_tensor(2, Device::Cpu);
    assert_relative_eq!(mat3(&inv, 1), k.inverse_matrix(), epsilon = 1e-6);
    assert_eq!(values(&t.get(0).get(0)), vec![100.0, 0.0, 31.5]);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn inverse_is_the_inverse(fx in 10.0f64..2000.0, fy in 10.0f64..2000.0,
                              cx in -100.0f64..1000.0, cy in -100.0f64..1000.0) {
        let k = Intrinsics::new(fx, fy, cx, cy);
        prop_assert!((k.matrix() * k.inverse_matrix() - Matrix3::identity()).abs().max() < 1e-12);
        prop_assert!((k.inverse_matrix() - k.matrix().try_inverse().unwrap()).abs().max() < 1e-12);
    }

    #[test]
    fn mirrored_intrinsics_project_the_mirrored_point(
        x in -5.0f64..5.0, y in -2.0f64..2.0, z in 1.0f64..50.0, width in 2usize..2000,
    ) {
        let k = Intrinsics::new(718.856, 718.856, 607.1928, 185.2157);
        let m = k.mirrored(width);
        let (p, _) = cpu::project_point(&Point3::new(x, y, z), &k);
        let (q, _) = cpu::project_point(&Point3::new(-x, y, z), &m);
        // Pixel indices are small: exact in f64.
        let w = width as f64;
        prop_assert!((q.x - ((w - 1.0) - p.x)).abs() < 1e-9);
        prop_assert!((q.y - p.y).abs() < 1e-12);
        prop_assert_eq!(m.mirrored(width), k);
    }
}
