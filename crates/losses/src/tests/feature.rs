//! Zhan et al.'s feature reconstruction: known answers, masks, symmetry, errors.

use super::{CPU, pseudo, val};
use crate::*;
use proptest::prelude::*;
use tch::{Kind, Tensor};

#[test]
fn feature_loss_known_answer_and_masks() {
    // Channel 0 differs by 0.2, channel 1 by 0.6 everywhere: mean over channels 0.4.
    let t = Tensor::zeros([1, 2, 3, 4], (Kind::Double, CPU));
    let offset = Tensor::from_slice(&[0.2f64, -0.6]).view([1, 2, 1, 1]);
    let w = &t + &offset;
    assert!((val(&feature_reconstruction_loss(&w, &t, None).unwrap()) - 0.4).abs() < 1e-12);
    // A huge error at the one invalid pixel does not count.
    let bad = w.copy();
    let _ = bad.get(0).get(0).get(1).get(2).fill_(1.0e6);
    let valid = Tensor::ones([1, 1, 3, 4], (Kind::Double, CPU));
    let _ = valid.get(0).get(0).get(1).get(2).fill_(0.0);
    assert!(
        (val(&feature_reconstruction_loss(&bad, &t, Some(&valid)).unwrap()) - 0.4).abs() < 1e-12
    );
    // An all-zero mask: exactly 0, zero gradient.
    let p = pseudo(&[1, 2, 3, 4], 3, Kind::Float).set_requires_grad(true);
    let tf = pseudo(&[1, 2, 3, 4], 4, Kind::Float);
    let zero = Tensor::zeros([1, 1, 3, 4], (Kind::Float, CPU));
    let l = feature_reconstruction_loss(&p, &tf, Some(&zero)).unwrap();
    assert_eq!(val(&l), 0.0);
    l.backward();
    assert_eq!(val(&p.grad().abs().sum(Kind::Float)), 0.0);
    // Shape mismatch names the argument.
    let other = Tensor::zeros([1, 3, 3, 4], (Kind::Float, CPU));
    assert!(matches!(
        feature_reconstruction_loss(&other, &tf, None),
        Err(LossError::Shape { arg: "warped", .. })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]
    /// Zero for identical maps, symmetric, and equal to the plain mean |a - b| without a mask.
    #[test]
    fn feature_loss_is_a_symmetric_l1(seed in 0u64..1000, c in 1i64..5) {
        let a = pseudo(&[2, c, 4, 5], seed, Kind::Double);
        let b = pseudo(&[2, c, 4, 5], seed + 7, Kind::Double);
        prop_assert_eq!(val(&feature_reconstruction_loss(&a, &a, None).unwrap()), 0.0);
        let ab = val(&feature_reconstruction_loss(&a, &b, None).unwrap());
        let ba = val(&feature_reconstruction_loss(&b, &a, None).unwrap());
        prop_assert!((ab - ba).abs() < 1e-12);
        let plain = val(&(&a - &b).abs().mean(Kind::Double));
        prop_assert!((ab - plain).abs() < 1e-12);
        prop_assert!(ab > 0.0);
    }
}
