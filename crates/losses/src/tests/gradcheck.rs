//! Finite-difference gradient checks (Kind::Double) for SSIM, smoothness and the gradient loss.

use super::pseudo;
use crate::*;
use tch::{Kind, Tensor};

/// Central finite differences of the scalar `f` at `x` against autograd, on every element.
fn grad_check(f: impl Fn(&Tensor) -> Tensor, x: &Tensor) {
    const H: f64 = 1e-6;
    const TOL: f64 = 1e-6;
    let xv = x.detach().set_requires_grad(true);
    let y = f(&xv);
    let g = Tensor::run_backward(&[&y], &[&xv], false, false).remove(0);
    let flat = x.detach().reshape([-1]);
    let gflat = g.reshape([-1]);
    let n = flat.size()[0];
    let mut worst = 0.0f64;
    for i in 0..n {
        let plus = flat.copy();
        let _ = plus.get(i).fill_(flat.double_value(&[i]) + H);
        let minus = flat.copy();
        let _ = minus.get(i).fill_(flat.double_value(&[i]) - H);
        let fd = (f(&plus.view(x.size().as_slice())).double_value(&[])
            - f(&minus.view(x.size().as_slice())).double_value(&[]))
            / (2.0 * H);
        let ad = gflat.double_value(&[i]);
        worst = worst.max((fd - ad).abs() / (1.0 + ad.abs()));
    }
    assert!(
        worst < TOL,
        "finite differences disagree with autograd: worst {worst:e}"
    );
    assert!(
        gflat.abs().sum(Kind::Double).double_value(&[]) > 0.0,
        "gradient is identically zero"
    );
}

#[test]
fn ssim_loss_gradient_matches_finite_differences() {
    let y = pseudo(&[1, 2, 5, 6], 1, Kind::Double);
    let x = (pseudo(&[1, 2, 5, 6], 2, Kind::Double) * 0.5 + &y * 0.5).detach();
    grad_check(|x| ssim_loss(x, &y, None).unwrap(), &x);
}

#[test]
fn ssim_loss_masked_gradient_matches_finite_differences() {
    let y = pseudo(&[1, 1, 5, 5], 3, Kind::Double);
    let x = pseudo(&[1, 1, 5, 5], 4, Kind::Double);
    let m = pseudo(&[1, 1, 5, 5], 5, Kind::Double)
        .gt(0.3)
        .to_kind(Kind::Double);
    grad_check(|x| ssim_loss(x, &y, Some(&m)).unwrap(), &x);
}

#[test]
fn smoothness_gradient_matches_finite_differences() {
    let img = pseudo(&[1, 3, 5, 6], 6, Kind::Double);
    let d = pseudo(&[1, 1, 5, 6], 7, Kind::Double) * 0.5 + 0.1;
    grad_check(|d| edge_aware_smoothness(d, &img, None).unwrap(), &d);
}

#[test]
fn gradient_loss_gradient_matches_finite_differences() {
    let t = pseudo(&[1, 2, 5, 6], 8, Kind::Double);
    let p = pseudo(&[1, 2, 5, 6], 9, Kind::Double);
    let m = pseudo(&[1, 1, 5, 6], 10, Kind::Double)
        .gt(0.2)
        .to_kind(Kind::Double);
    grad_check(|p| gradient_loss(p, &t, Some(&m)).unwrap(), &p);
}

#[test]
fn pixel_loss_gradient_matches_finite_differences() {
    let t = pseudo(&[1, 3, 5, 5], 11, Kind::Double);
    let p = pseudo(&[1, 3, 5, 5], 12, Kind::Double);
    let e = pseudo(&[1, 1, 5, 5], 13, Kind::Double) * 0.8 + 0.1;
    grad_check(
        |p| {
            let view = SourceView {
                warped: p,
                valid: None,
                explainability: Some(&e),
                identity: None,
            };
            pixel_loss(
                &t,
                &[view],
                PHOTOMETRIC_ALPHA,
                MASK_REG_WEIGHT,
                SourceReduction::Mean,
            )
            .unwrap()
        },
        &p,
    );
}
