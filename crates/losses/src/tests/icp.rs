//! ICP (Vid2Depth's 3D loss): known transforms recovered, noise and outliers, invariants, errors.

use proptest::prelude::*;
use tch::{Kind, Tensor};

use super::pseudo;
use crate::{IcpOptions, LossError, icp, icp_loss};

/// A rigid transform (1, 4, 4) f64 of a rotation `angle` about the unit axis `axis` and translation `t`.
fn rigid(axis: [f64; 3], angle: f64, t: [f64; 3]) -> Tensor {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let (x, y, z) = (axis[0] / n, axis[1] / n, axis[2] / n);
    let (c, s) = (angle.cos(), angle.sin());
    let v = 1.0 - c;
    let m = [
        c + x * x * v,
        x * y * v - z * s,
        x * z * v + y * s,
        t[0],
        y * x * v + z * s,
        c + y * y * v,
        y * z * v - x * s,
        t[1],
        z * x * v - y * s,
        z * y * v + x * s,
        c + z * z * v,
        t[2],
        0.0,
        0.0,
        0.0,
        1.0,
    ];
    Tensor::from_slice(&m).view([1, 4, 4])
}

fn moved(t: &Tensor, p: &Tensor) -> Tensor {
    let r = t.narrow(1, 0, 3).narrow(2, 0, 3);
    p.matmul(&r.transpose(1, 2)) + t.narrow(1, 0, 3).narrow(2, 3, 1).transpose(1, 2)
}

/// 300 points spread over a 4 x 2 x 6 box, f64.
fn cloud(seed: u64) -> Tensor {
    let u = pseudo(&[1, 300, 3], seed, Kind::Double);
    u * Tensor::from_slice(&[4.0f64, 2.0, 6.0]).view([1, 1, 3])
        + Tensor::from_slice(&[-2.0f64, -1.0, 3.0]).view([1, 1, 3])
}

fn max_abs(t: &Tensor) -> f64 {
    t.abs().max().double_value(&[])
}

#[test]
fn recovers_a_known_transform_exactly_without_noise() {
    let p = cloud(1);
    let truth = rigid([0.2, 1.0, 0.1], 3f64.to_radians(), [0.05, -0.02, 0.1]);
    let q = moved(&truth, &p);
    let o = IcpOptions {
        iterations: 30,
        max_distance: 1.0,
    };
    let r = icp(&p, &q, &o).unwrap();
    assert!(
        max_abs(&(&r.transform - &truth)) < 1e-5,
        "{}",
        max_abs(&(&r.transform - &truth))
    );
    assert!(max_abs(&r.residuals) < 1e-5);
    assert_eq!(r.inliers.sum(Kind::Double).double_value(&[]), 300.0);
}

#[test]
fn recovers_a_transform_within_bounds_with_noise_and_outliers() {
    let p = cloud(2);
    let truth = rigid([0.0, 1.0, 0.0], 2f64.to_radians(), [0.1, 0.0, 0.05]);
    // Gaussian-like noise of about 5 mm (sum of uniforms), and 10% of the target points replaced by
    // far outliers.
    let noise = (pseudo(&[1, 300, 3], 3, Kind::Double) + pseudo(&[1, 300, 3], 4, Kind::Double)
        - 1.0)
        * 0.012;
    let q = moved(&truth, &p) + noise;
    let outliers = pseudo(&[1, 30, 3], 5, Kind::Double) * 20.0 + 10.0;
    let q = Tensor::cat(&[q.narrow(1, 0, 270), outliers], 1);
    let o = IcpOptions {
        iterations: 30,
        max_distance: 0.3,
    };
    let r = icp(&p, &q, &o).unwrap();
    let rot_err = max_abs(
        &(r.transform.narrow(1, 0, 3).narrow(2, 0, 3) - truth.narrow(1, 0, 3).narrow(2, 0, 3)),
    );
    let tr_err = max_abs(
        &(r.transform.narrow(1, 0, 3).narrow(2, 3, 1) - truth.narrow(1, 0, 3).narrow(2, 3, 1)),
    );
    // Stated bounds: rotation entries within 2e-3 (about 0.1 degrees), translation within 1 cm.
    assert!(rot_err < 2e-3, "rotation error {rot_err}");
    assert!(tr_err < 1e-2, "translation error {tr_err}");
    // Every one of the 270 true partners is an inlier; some of the 30 source points whose partners
    // were replaced find another point within 0.3 (the cloud's spacing is about 0.5), not all do.
    let inl = r.inliers.sum(Kind::Double).double_value(&[]);
    assert!((270.0..300.0).contains(&inl), "inliers {inl}");
}

#[test]
fn loss_is_zero_for_coinciding_clouds_and_grows_with_a_motion() {
    let p = cloud(6);
    let o = IcpOptions::default();
    let zero = icp_loss(&p, &p, &o).unwrap().double_value(&[]);
    assert!(zero.abs() < 1e-9, "{zero}");
    let q = moved(
        &rigid([0.0, 1.0, 0.0], 1f64.to_radians(), [0.05, 0.0, 0.0]),
        &p,
    );
    let l = icp_loss(&p, &q, &o).unwrap().double_value(&[]);
    assert!(l > 1e-3, "{l}");
}

#[test]
fn gradient_reaches_the_source_points() {
    let p = cloud(7).set_requires_grad(true);
    let q = moved(
        &rigid([1.0, 0.0, 0.0], 1f64.to_radians(), [0.0, 0.02, 0.03]),
        &p.detach(),
    );
    let l = icp_loss(&p, &q, &IcpOptions::default()).unwrap();
    l.backward();
    let g = p.grad();
    assert!(g.defined() && g.isfinite().all().int64_value(&[]) == 1);
    assert!(max_abs(&g) > 0.0);
}

#[test]
fn bad_arguments_are_typed_errors() {
    let p = cloud(8);
    let o = IcpOptions::default();
    let flat = Tensor::zeros([1, 300, 2], (Kind::Double, tch::Device::Cpu));
    assert!(matches!(
        icp(&flat, &p, &o),
        Err(LossError::Shape { arg: "source", .. })
    ));
    let other_b = Tensor::cat(&[&p, &p], 0);
    assert!(matches!(
        icp(&p, &other_b, &o),
        Err(LossError::Shape { arg: "target", .. })
    ));
    let f32p = p.to_kind(Kind::Float);
    assert!(matches!(
        icp(&p, &f32p, &o),
        Err(LossError::Kind { arg: "target", .. })
    ));
    let bad = IcpOptions {
        max_distance: f64::NAN,
        ..o
    };
    assert!(matches!(
        icp(&p, &p, &bad),
        Err(LossError::Parameter {
            name: "max_distance",
            ..
        })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]
    /// ICP of a cloud onto a rigidly moved copy returns that motion, for small random motions.
    #[test]
    fn icp_inverts_small_random_motions(seed in 0u64..1000, ax in -1.0f64..1.0, ay in 0.2f64..1.0, deg in -2.0f64..2.0, tx in -0.05f64..0.05, tz in -0.05f64..0.05) {
        let p = cloud(100 + seed);
        let truth = rigid([ax, ay, 0.1], deg.to_radians(), [tx, 0.01, tz]);
        let q = moved(&truth, &p);
        let r = icp(&p, &q, &IcpOptions { iterations: 30, max_distance: 1.0 }).unwrap();
        prop_assert!(max_abs(&(&r.transform - &truth)) < 1e-5);
    }
}
