use approx::assert_relative_eq;
use nalgebra::{Matrix3, Point3};
use proptest::prelude::*;
use tch::{Device, Kind, Tensor};

use super::{mat3, values};
use crate::{Intrinsics, WarpError, cpu, resize_intrinsics};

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
    assert_relative_eq!(r.cx, (607.1928 + 0.5) * sx - 0.5, max_relative = 1e-15);
    assert_relative_eq!(r.fy, 718.856 * sy, max_relative = 1e-15);
    assert_relative_eq!(r.cy, (185.2157 + 0.5) * sy - 0.5, max_relative = 1e-15);
    // A pyramid level halves the focal lengths and moves the centre by the half-pixel map.
    let half = r.resized(416, 128, 208, 64).unwrap();
    assert_relative_eq!(half.fx, r.fx / 2.0, max_relative = 1e-15);
    assert_relative_eq!(half.cy, (r.cy + 0.5) / 2.0 - 0.5, max_relative = 1e-15);
    // The same size is the identity; 8x down puts the centre 0.4375 px left of cx / 8.
    assert_eq!(r.resized(416, 128, 416, 128).unwrap(), r);
    let eighth = r.resized(416, 128, 52, 16).unwrap();
    assert_relative_eq!(r.cx / 8.0 - eighth.cx, 0.4375, max_relative = 1e-12);
    assert!(matches!(
        k.resized(0, 376, 416, 128),
        Err(WarpError::InvalidValue { arg: "from_w", .. })
    ));
}

#[test]
fn batched_resize_matches_the_scalar_one_and_checks_its_shape() {
    let ks = [
        Intrinsics::new(718.856, 718.856, 607.1928, 185.2157),
        Intrinsics::new(707.0912, 707.0912, 601.8873, 183.1104),
    ];
    let t = Tensor::cat(
        &[
            ks[0].to_tensor(1, Device::Cpu),
            ks[1].to_tensor(1, Device::Cpu),
        ],
        0,
    )
    .to_kind(Kind::Double);
    let r = resize_intrinsics(&t, 1241, 376, 52, 16).unwrap();
    for (b, k) in ks.iter().enumerate() {
        let want = k.resized(1241, 376, 52, 16).unwrap().matrix();
        let got = mat3(&r, b as i64);
        assert!((got - want).abs().max() < 1e-4, "item {b}: {got} vs {want}");
    }
    assert!(matches!(
        resize_intrinsics(&t.narrow(1, 0, 2), 1241, 376, 52, 16),
        Err(WarpError::Shape { arg: "k", .. })
    ));
    assert!(matches!(
        resize_intrinsics(&t, 1241, 376, 0, 16),
        Err(WarpError::InvalidValue { arg: "to_w", .. })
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

    #[test]
    fn resizing_keeps_the_image_centre_and_the_projection_map(
        w in 2usize..2000, h in 2usize..1000, w2 in 2usize..2000, h2 in 2usize..1000,
        x in -5.0f64..5.0, y in -2.0f64..2.0, z in 1.0f64..50.0,
    ) {
        let (wf, hf, w2f, h2f) = (w as f64, h as f64, w2 as f64, h2 as f64);
        let k = Intrinsics::new(0.58 * wf, 1.9 * hf, (wf - 1.0) / 2.0, (hf - 1.0) / 2.0);
        let r = k.resized(w, h, w2, h2).unwrap();
        prop_assert!((r.cx - (w2f - 1.0) / 2.0).abs() < 1e-9 && (r.cy - (h2f - 1.0) / 2.0).abs() < 1e-9);
        // Any point projects to the centre-aligned image of its old projection.
        let k = Intrinsics::new(718.856, 718.856, 607.1928, 185.2157);
        let r = k.resized(w, h, w2, h2).unwrap();
        let (p, _) = cpu::project_point(&Point3::new(x, y, z), &k);
        let (q, _) = cpu::project_point(&Point3::new(x, y, z), &r);
        prop_assert!((q.x - ((p.x + 0.5) * w2f / wf - 0.5)).abs() < 1e-9);
        prop_assert!((q.y - ((p.y + 0.5) * h2f / hf - 0.5)).abs() < 1e-9);
    }
}
