//! Eq. 11 gradient loss: operator, invariance to brightness offsets, masks.

use super::{CPU, max_abs_diff, pseudo, val};
use crate::*;
use proptest::prelude::*;
use tch::{Kind, Tensor};

#[test]
fn central_differences_of_a_ramp() {
    // I(v, u) = 0.1 u + 0.2 v: dx = 0.1, dy = 0.2 everywhere inside.
    let u = Tensor::arange(5, (Kind::Double, CPU)).view([1, 1, 1, 5]) * 0.1;
    let v = Tensor::arange(4, (Kind::Double, CPU)).view([1, 1, 4, 1]) * 0.2;
    let img = (u + v).repeat([1, 2, 1, 1]);
    let g = image_gradients(&img).unwrap();
    assert_eq!(g.dx.size(), vec![1, 2, 4, 3]);
    assert_eq!(g.dy.size(), vec![1, 2, 2, 5]);
    assert!(max_abs_diff(&g.dx, &g.dx.full_like(0.1)) < 1e-12);
    assert!(max_abs_diff(&g.dy, &g.dy.full_like(0.2)) < 1e-12);
    // Two ramps of different slope: L_gra = |0.1 - 0.3| + |0.2 - 0.2|.
    let other = (Tensor::arange(5, (Kind::Double, CPU)).view([1, 1, 1, 5]) * 0.3
        + Tensor::arange(4, (Kind::Double, CPU)).view([1, 1, 4, 1]) * 0.2)
        .repeat([1, 2, 1, 1]);
    assert!((val(&gradient_loss(&other, &img, None).unwrap()) - 0.2).abs() < 1e-12);
}

#[test]
fn gradient_loss_masks_and_errors() {
    let t = pseudo(&[1, 3, 5, 6], 1, Kind::Float);
    let p = pseudo(&[1, 3, 5, 6], 2, Kind::Float).set_requires_grad(true);
    let zero = Tensor::zeros([1, 1, 5, 6], (Kind::Float, CPU));
    let l = gradient_loss(&p, &t, Some(&zero)).unwrap();
    assert_eq!(val(&l), 0.0);
    l.backward();
    assert_eq!(val(&p.grad().abs().sum(Kind::Float)), 0.0);
    let small = Tensor::zeros([1, 3, 2, 6], (Kind::Float, CPU));
    assert!(matches!(
        gradient_loss(&small, &small, None),
        Err(LossError::Shape { arg: "target", .. })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn gradient_loss_ignores_brightness_offsets(seed in 0u64..10_000, c in -0.5f64..0.5, c2 in -0.5f64..0.5) {
        let t = pseudo(&[2, 3, 6, 7], seed, Kind::Double);
        let p = pseudo(&[2, 3, 6, 7], seed + 3, Kind::Double);
        let base = val(&gradient_loss(&p, &t, None).unwrap());
        // The same constant on both images.
        let both = val(&gradient_loss(&(&p + c), &(&t + c), None).unwrap());
        prop_assert!((base - both).abs() < 1e-12);
        // A per-image offset on the synthesised image only (a global brightness change).
        let offsets = Tensor::from_slice(&[c, c2]).view([2, 1, 1, 1]);
        let shifted = val(&gradient_loss(&(&p + &offsets), &t, None).unwrap());
        prop_assert!((base - shifted).abs() < 1e-12);
        prop_assert!(base > 0.0);
    }
}
