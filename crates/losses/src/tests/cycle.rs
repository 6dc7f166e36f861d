//! Eq. 10 pose cycle: zero iff equal, symmetric, known answer, finite gradient at equality.

use super::{CPU, pseudo, val};
use crate::*;
use proptest::prelude::*;
use tch::{Kind, Tensor};

#[test]
fn cycle_loss_is_the_mean_l2_distance() {
    let a = Tensor::from_slice(&[
        0.0f64, 0.0, 0.0, 3.0, 4.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    ])
    .view([2, 6]);
    let b = Tensor::zeros([2, 6], (Kind::Double, CPU));
    assert!((val(&pose_cycle_loss(&a, &b).unwrap()) - 3.0).abs() < 1e-12);
}

#[test]
fn gradient_at_equal_poses_is_zero_not_nan() {
    let a = pseudo(&[3, 6], 1, Kind::Double).set_requires_grad(true);
    let b = a.detach().copy();
    let l = pose_cycle_loss(&a, &b).unwrap();
    assert_eq!(val(&l), 0.0);
    l.backward();
    assert_eq!(val(&a.grad().abs().sum(Kind::Double)), 0.0);
}

#[test]
fn cycle_loss_rejects_non_pose_shapes() {
    let a = Tensor::zeros([2, 5], (Kind::Float, CPU));
    let b = Tensor::zeros([2, 6], (Kind::Float, CPU));
    let c = Tensor::zeros([3, 6], (Kind::Float, CPU));
    assert!(matches!(
        pose_cycle_loss(&a, &a),
        Err(LossError::Shape {
            arg: "p_forward",
            ..
        })
    ));
    assert!(matches!(
        pose_cycle_loss(&b, &c),
        Err(LossError::Shape {
            arg: "p_backward",
            ..
        })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn cycle_loss_is_symmetric_and_zero_iff_equal(seed in 0u64..10_000, n in 1i64..5, eps in 1e-4f64..1.0) {
        let a = pseudo(&[2, n, 6], seed, Kind::Double) - 0.5;
        let b = pseudo(&[2, n, 6], seed + 5, Kind::Double) - 0.5;
        let ab = val(&pose_cycle_loss(&a, &b).unwrap());
        let ba = val(&pose_cycle_loss(&b, &a).unwrap());
        prop_assert!((ab - ba).abs() < 1e-12);
        prop_assert_eq!(val(&pose_cycle_loss(&a, &a).unwrap()), 0.0);
        let c = &a + eps;
        prop_assert!(val(&pose_cycle_loss(&a, &c).unwrap()) > 0.0);
    }
}
