//! Eq. 6 smoothness: constant disparity, scale invariance, edge awareness, masks, errors.

use super::{CPU, pseudo, val};
use crate::*;
use proptest::prelude::*;
use tch::{Kind, Tensor};

#[test]
fn constant_disparity_has_zero_smoothness() {
    let img = pseudo(&[2, 3, 6, 8], 1, Kind::Double);
    let d = Tensor::full([2, 1, 6, 8], 0.37, (Kind::Double, CPU));
    assert_eq!(val(&edge_aware_smoothness(&d, &img, None).unwrap()), 0.0);
}

#[test]
fn known_answer_for_a_step_on_a_flat_image() {
    // Disparity 1 on the left 2 columns, 3 on the right 2 (mean 2, normalised 0.5 / 1.5): one x-step of
    // 1.0 per row among 3 x-differences per row; no y-differences; flat image (weight e^0 = 1).
    let d = Tensor::from_slice(&[1.0f64, 1.0, 3.0, 3.0])
        .view([1, 1, 1, 4])
        .repeat([1, 1, 2, 1]);
    let img = Tensor::full([1, 3, 2, 4], 0.5, (Kind::Double, CPU));
    let l = val(&edge_aware_smoothness(&d, &img, None).unwrap());
    let want = (2.0 / (2.0 + DISPARITY_MEAN_EPS)) / 3.0;
    assert!((l - want).abs() < 1e-12, "{l} vs {want}");
    let raw = val(&SmoothnessLoss { normalize: false }
        .forward(&d, &img, None)
        .unwrap());
    assert!((raw - 2.0 / 3.0).abs() < 1e-12);
}

#[test]
fn a_depth_step_costs_less_across_an_image_edge_than_on_a_flat_image() {
    let (h, w) = (6i64, 8i64);
    let d = Tensor::full([1, 1, h, w], 0.2, (Kind::Double, CPU));
    let _ = d.narrow(3, w / 2, w / 2).fill_(0.6);
    let flat = Tensor::full([1, 3, h, w], 0.5, (Kind::Double, CPU));
    let edge = Tensor::full([1, 3, h, w], 0.1, (Kind::Double, CPU));
    let _ = edge.narrow(3, w / 2, w / 2).fill_(0.9);
    let on_flat = val(&edge_aware_smoothness(&d, &flat, None).unwrap());
    let on_edge = val(&edge_aware_smoothness(&d, &edge, None).unwrap());
    assert!(on_edge < on_flat, "edge {on_edge} flat {on_flat}");
    // Exactly by the factor e^{-0.8} (the only disparity step sits on the image edge).
    assert!((on_edge / on_flat - (-0.8f64).exp()).abs() < 1e-12);
}

#[test]
fn masks_select_differences_whose_both_pixels_are_valid() {
    let d = pseudo(&[1, 1, 5, 6], 2, Kind::Double) + 0.1;
    let img = pseudo(&[1, 3, 5, 6], 3, Kind::Double);
    let ones = Tensor::ones([1, 1, 5, 6], (Kind::Double, CPU));
    let a = val(&edge_aware_smoothness(&d, &img, None).unwrap());
    let b = val(&edge_aware_smoothness(&d, &img, Some(&ones)).unwrap());
    assert!((a - b).abs() < 1e-12);
    let zero = ones.zeros_like();
    let dg = d.set_requires_grad(true);
    let l = edge_aware_smoothness(&dg, &img, Some(&zero)).unwrap();
    assert_eq!(val(&l), 0.0);
    l.backward();
    assert_eq!(val(&dg.grad().abs().sum(Kind::Double)), 0.0);
}

#[test]
fn smoothness_rejects_bad_shapes() {
    let img = Tensor::zeros([1, 3, 4, 4], (Kind::Float, CPU));
    let d3 = Tensor::zeros([1, 3, 4, 4], (Kind::Float, CPU));
    let dd = Tensor::zeros([1, 1, 4, 4], (Kind::Double, CPU));
    assert!(matches!(
        edge_aware_smoothness(&d3, &img, None),
        Err(LossError::Shape {
            arg: "disparity",
            ..
        })
    ));
    assert!(matches!(
        edge_aware_smoothness(&dd, &img, None),
        Err(LossError::Kind {
            arg: "disparity",
            ..
        })
    ));
    assert_eq!(smoothness_scale_weight(0), 1.0);
    assert_eq!(smoothness_scale_weight(3), 0.125);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn smoothness_is_invariant_to_scaling_the_disparity(seed in 0u64..10_000, scale in 0.01f64..100.0) {
        let d = pseudo(&[2, 1, 5, 7], seed, Kind::Double) + 0.05;
        let img = pseudo(&[2, 3, 5, 7], seed + 1, Kind::Double);
        let a = val(&edge_aware_smoothness(&d, &img, None).unwrap());
        let b = val(&edge_aware_smoothness(&(&d * scale), &img, None).unwrap());
        prop_assert!(a > 0.0);
        prop_assert!((a - b).abs() <= 1e-5 * a, "{} vs {}", a, b);
    }
}

#[test]
fn second_order_smoothness_known_answers() {
    let (h, w) = (5i64, 7i64);
    let u = Tensor::arange(w, (Kind::Double, CPU))
        .view([1, 1, 1, w])
        .expand([1, 1, h, w], false);
    let v = Tensor::arange(h, (Kind::Double, CPU))
        .view([1, 1, h, 1])
        .expand([1, 1, h, w], false);
    // An affine disparity (a plane) costs nothing.
    let plane = &u * 0.03 - &v * 0.02 + 0.5;
    assert!(val(&second_order_smoothness(&plane).unwrap()).abs() < 1e-12);
    // d = a u^2: dxx = 2a everywhere, every other second difference 0.
    let a = 0.01;
    let quad = &u * &u * a;
    let l = val(&second_order_smoothness(&quad).unwrap());
    assert!((l - 2.0 * a).abs() < 1e-12, "{l}");
    // d = b u v: dxy = dyx = b, dxx = dyy = 0.
    let b = 0.004;
    let l = val(&second_order_smoothness(&(&u * &v * b)).unwrap());
    assert!((l - 2.0 * b).abs() < 1e-12, "{l}");
    assert!(second_order_smoothness(&Tensor::zeros([1, 2, 5, 5], (Kind::Double, CPU))).is_err());
    assert!(second_order_smoothness(&Tensor::zeros([1, 1, 2, 5], (Kind::Double, CPU))).is_err());
}
