//! Eq. 7-9 LSGAN: zeros at the targets, gradient signs, both half-cycles.

use super::{CPU, pseudo, val};
use crate::*;
use tch::{Kind, Tensor};

#[test]
fn discriminator_loss_is_zero_exactly_at_real_one_fake_zero() {
    let ones = Tensor::ones([4, 1], (Kind::Float, CPU));
    let zeros = Tensor::zeros([4, 1], (Kind::Float, CPU));
    assert_eq!(val(&lsgan_discriminator_loss(&ones, &zeros).unwrap()), 0.0);
    assert_eq!(val(&lsgan_generator_loss(&ones).unwrap()), 0.0);
    // Swapped: each term is 1.
    assert_eq!(val(&lsgan_discriminator_loss(&zeros, &ones).unwrap()), 2.0);
    assert_eq!(val(&lsgan_generator_loss(&zeros).unwrap()), 1.0);
}

#[test]
fn gradients_push_scores_towards_their_labels() {
    let real = (pseudo(&[6, 1], 1, Kind::Double) * 0.8).set_requires_grad(true); // below 1
    let fake = (pseudo(&[6, 1], 2, Kind::Double) * 0.8 + 0.1).set_requires_grad(true); // above 0, below 1
    let l = lsgan_discriminator_loss(&real, &fake).unwrap();
    let g = Tensor::run_backward(&[&l], &[&real, &fake], false, false);
    // Descending the loss raises D(real) (gradient < 0) and lowers D(fake) (gradient > 0).
    assert!(val(&g[0].max()) < 0.0);
    assert!(val(&g[1].min()) > 0.0);
    let lg = lsgan_generator_loss(&fake).unwrap();
    let gg = Tensor::run_backward(&[&lg], &[&fake], false, false);
    // The generator wants D(fake) up towards 1.
    assert!(val(&gg[0].max()) < 0.0);
}

#[test]
fn both_half_cycles_sum_per_eq_9() {
    let r1 = pseudo(&[3, 1], 3, Kind::Double);
    let f1 = pseudo(&[3, 1], 4, Kind::Double);
    let r2 = pseudo(&[3, 1], 5, Kind::Double);
    let f2 = pseudo(&[3, 1], 6, Kind::Double);
    let gan = LsganLoss::default();
    let d = val(&gan.discriminator(&[(&r1, &f1), (&r2, &f2)]).unwrap());
    let want_d = val(&lsgan_discriminator_loss(&r1, &f1).unwrap())
        + val(&lsgan_discriminator_loss(&r2, &f2).unwrap());
    assert!((d - want_d).abs() < 1e-12);
    let g = val(&gan.generator(&[&f1, &f2]).unwrap());
    let want_g =
        val(&lsgan_generator_loss(&f1).unwrap()) + val(&lsgan_generator_loss(&f2).unwrap());
    assert!((g - want_g).abs() < 1e-12);
    assert!(matches!(gan.generator(&[]), Err(LossError::Empty { .. })));
    let empty = Tensor::zeros([0, 1], (Kind::Double, CPU));
    assert!(matches!(
        lsgan_generator_loss(&empty),
        Err(LossError::Shape { arg: "d_fake", .. })
    ));
    let float = Tensor::zeros([3, 1], (Kind::Float, CPU));
    assert!(matches!(
        lsgan_discriminator_loss(&r1, &float),
        Err(LossError::Kind { arg: "d_fake", .. })
    ));
}
