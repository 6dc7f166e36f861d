//! Eq. 12 perceptual loss: identity extractor gives the MSE, masks, extractor errors.

use super::{CPU, pseudo, val};
use crate::*;
use tch::{Kind, TchError, Tensor};

struct Identity;
impl FeatureExtractor for Identity {
    fn features(&self, images: &Tensor) -> Result<Tensor, TchError> {
        Ok(images.shallow_clone())
    }
}

struct Failing;
impl FeatureExtractor for Failing {
    fn features(&self, _: &Tensor) -> Result<Tensor, TchError> {
        Err(TchError::Kind("no weights".to_string()))
    }
}

#[test]
fn identity_extractor_gives_the_mse() {
    let t = pseudo(&[2, 3, 5, 6], 1, Kind::Double);
    let p = pseudo(&[2, 3, 5, 6], 2, Kind::Double);
    let mse = val(&(&p - &t).square().mean(Kind::Double));
    assert!((val(&perceptual_loss(&Identity, &p, &t, None).unwrap()) - mse).abs() < 1e-12);
    let ones = Tensor::ones([2, 1, 5, 6], (Kind::Double, CPU));
    let masked = PerceptualLoss::new(Identity)
        .forward(&p, &t, Some(&ones))
        .unwrap();
    assert!((val(&masked) - mse).abs() < 1e-12);
    assert_eq!(val(&perceptual_loss(&Identity, &t, &t, None).unwrap()), 0.0);
    // Boxed trait objects and references are extractors too.
    let boxed: Box<dyn FeatureExtractor> = Box::new(Identity);
    let by_box = PerceptualLoss::new(boxed).forward(&p, &t, None).unwrap();
    let by_ref = PerceptualLoss::new(&Identity)
        .forward(&p, &t, None)
        .unwrap();
    assert!((val(&by_box) - mse).abs() < 1e-12 && (val(&by_ref) - mse).abs() < 1e-12);
}

#[test]
fn gradient_flows_through_the_extractor_and_zero_masks_stop_it() {
    let t = pseudo(&[1, 3, 4, 4], 3, Kind::Float);
    let p = pseudo(&[1, 3, 4, 4], 4, Kind::Float).set_requires_grad(true);
    let l = perceptual_loss(&Identity, &p, &t, None).unwrap();
    let g = Tensor::run_backward(&[&l], &[&p], false, false).remove(0);
    let want = (&p - &t) * (2.0 / 48.0);
    assert!(val(&(g - want).abs().max()) < 1e-7);
    let zero = Tensor::zeros([1, 1, 4, 4], (Kind::Float, CPU));
    let l = perceptual_loss(&Identity, &p, &t, Some(&zero)).unwrap();
    assert_eq!(val(&l), 0.0);
}

#[test]
fn perceptual_loss_reports_extractor_and_shape_errors() {
    let t = Tensor::zeros([1, 3, 4, 4], (Kind::Float, CPU));
    assert!(matches!(
        perceptual_loss(&Failing, &t, &t, None),
        Err(LossError::Extractor { arg: "pred", .. })
    ));
    let gray = Tensor::zeros([1, 1, 4, 4], (Kind::Float, CPU));
    assert!(matches!(
        perceptual_loss(&Identity, &gray, &gray, None),
        Err(LossError::Shape { arg: "target", .. })
    ));
}
