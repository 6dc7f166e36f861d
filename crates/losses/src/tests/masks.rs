//! masked_mean: weighting, all-zero masks, NaN outside the mask, errors.

use super::{CPU, pseudo, val};
use crate::*;
use tch::{Kind, Tensor};

#[test]
fn masked_mean_weights_by_the_mask_and_broadcasts_channels() {
    let v = pseudo(&[2, 3, 4, 5], 1, Kind::Double);
    let m = pseudo(&[2, 1, 4, 5], 2, Kind::Double);
    let got = val(&masked_mean(&v, Some(&m)).unwrap());
    let me = m.expand_as(&v);
    let want = val(&((&v * &me).sum(Kind::Double) / me.sum(Kind::Double)));
    assert!((got - want).abs() < 1e-12);
    assert!((val(&masked_mean(&v, None).unwrap()) - val(&v.mean(Kind::Double))).abs() < 1e-12);
}

#[test]
fn nan_outside_the_mask_does_not_leak() {
    let v = Tensor::from_slice(&[1.0f32, f32::NAN, 3.0, f32::INFINITY])
        .view([1, 1, 2, 2])
        .set_requires_grad(true);
    let m = Tensor::from_slice(&[1.0f32, 0.0, 1.0, 0.0]).view([1, 1, 2, 2]);
    let l = masked_mean(&v, Some(&m)).unwrap();
    assert_eq!(val(&l), 2.0);
    l.backward();
    let g = v.grad();
    assert_eq!(
        Vec::<f32>::try_from(g.reshape([-1])).unwrap(),
        vec![0.5, 0.0, 0.5, 0.0]
    );
    let wrong = Tensor::ones([1, 1, 2, 3], (Kind::Float, CPU));
    assert!(matches!(
        masked_mean(&v, Some(&wrong)),
        Err(LossError::Shape { arg: "mask", .. })
    ));
}
