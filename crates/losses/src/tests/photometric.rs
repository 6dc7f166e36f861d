//! Eq. 5 pixel loss: zero iff equal, grows with noise, L1 special case, views, masks, errors.

use super::{CPU, max_abs_diff, pseudo, val};
use crate::*;
use proptest::prelude::*;
use tch::{Kind, Tensor};

#[test]
fn photometric_loss_with_alpha_zero_is_the_l1() {
    let t = pseudo(&[2, 3, 6, 7], 1, Kind::Double);
    let p = pseudo(&[2, 3, 6, 7], 2, Kind::Double);
    let l1 = val(&(&p - &t).abs().mean(Kind::Double));
    assert!((val(&photometric_loss(&p, &t, None, 0.0).unwrap()) - l1).abs() < 1e-12);
    // The same through Eq. 5 with M = 1 (no mask) and a = 0, and without regulariser.
    let v = SourceView::new(&p);
    let l = pixel_loss(&t, &[v], 0.0, MASK_REG_WEIGHT, SourceReduction::Mean).unwrap();
    assert!((val(&l) - l1).abs() < 1e-12);
    // M = 1 as a tensor: L_reg(1) = 0, so still the L1.
    let ones = Tensor::ones([2, 1, 6, 7], (Kind::Double, CPU));
    let v = SourceView {
        warped: &p,
        valid: None,
        explainability: Some(&ones),
        identity: None,
    };
    let l = pixel_loss(&t, &[v], 0.0, MASK_REG_WEIGHT, SourceReduction::Min).unwrap();
    assert!((val(&l) - l1).abs() < 1e-12);
}

#[test]
fn photometric_error_map_is_the_weighted_sum_of_l1_and_dssim() {
    let t = pseudo(&[1, 3, 5, 6], 3, Kind::Double);
    let p = pseudo(&[1, 3, 5, 6], 4, Kind::Double);
    let a = 0.3;
    let want = (&p - &t).abs().mean_dim(&[1i64][..], true, Kind::Double) * (1.0 - a)
        + ssim_dissimilarity(&p, &t)
            .unwrap()
            .mean_dim(&[1i64][..], true, Kind::Double)
            * a;
    let got = photometric_error_map(&p, &t, a).unwrap();
    assert_eq!(got.size(), vec![1, 1, 5, 6]);
    assert!(max_abs_diff(&got, &want) < 1e-12);
}

#[test]
fn explainability_mask_weights_and_regulariser() {
    let t = pseudo(&[1, 3, 5, 6], 5, Kind::Double);
    let p = pseudo(&[1, 3, 5, 6], 6, Kind::Double);
    let half = Tensor::full([1, 1, 5, 6], 0.5, (Kind::Double, CPU));
    let view = SourceView {
        warped: &p,
        valid: None,
        explainability: Some(&half),
        identity: None,
    };
    let terms = PixelLoss::default().terms(&t, &[view]).unwrap();
    let plain = val(&photometric_loss(&p, &t, None, PHOTOMETRIC_ALPHA).unwrap());
    assert!((val(&terms.photometric) - 0.5 * plain).abs() < 1e-12);
    assert!((val(&terms.mask_reg) - 2f64.ln()).abs() < 1e-12);
    assert!((val(&terms.total) - (0.5 * plain + MASK_REG_WEIGHT * 2f64.ln())).abs() < 1e-12);
    // L_reg at M = 0 stays finite (clamped log) and its gradient is finite.
    let zero = Tensor::zeros([1, 1, 2, 2], (Kind::Double, CPU)).set_requires_grad(true);
    let r = explainability_regularization(&zero).unwrap();
    assert!((val(&r) + MASK_LOG_EPS.ln()).abs() < 1e-9);
    r.backward();
    assert!(val(&zero.grad().isfinite().all().to_kind(Kind::Double)) == 1.0);
}

#[test]
fn per_pixel_minimum_picks_the_better_view_and_skips_unseen_pixels() {
    let t = pseudo(&[1, 3, 4, 6], 7, Kind::Double);
    let good = &t + 0.01;
    let bad = (&t + 0.3).clamp(0.0, 1.0);
    // The good view is valid only on the left half; on the right only the bad view counts.
    let left = Tensor::zeros([1, 1, 4, 6], (Kind::Double, CPU));
    let _ = left.narrow(3, 0, 3).fill_(1.0);
    let views = [
        SourceView {
            warped: &good,
            valid: Some(&left),
            explainability: None,
            identity: None,
        },
        SourceView::new(&bad),
    ];
    let got = val(&pixel_loss(&t, &views, PHOTOMETRIC_ALPHA, 0.0, SourceReduction::Min).unwrap());
    let eg = photometric_error_map(&good, &t, PHOTOMETRIC_ALPHA).unwrap();
    let eb = photometric_error_map(&bad, &t, PHOTOMETRIC_ALPHA).unwrap();
    let best = eg.minimum(&eb).where_self(&left.gt(0.5), &eb);
    assert!((got - val(&best.mean(Kind::Double))).abs() < 1e-12);
    // The mean reduction averages the per-view masked means.
    let mean = val(&pixel_loss(&t, &views, PHOTOMETRIC_ALPHA, 0.0, SourceReduction::Mean).unwrap());
    let want = 0.5
        * (val(&photometric_loss(&good, &t, Some(&left), PHOTOMETRIC_ALPHA).unwrap())
            + val(&photometric_loss(&bad, &t, None, PHOTOMETRIC_ALPHA).unwrap()));
    assert!((mean - want).abs() < 1e-12);
}

#[test]
fn all_zero_validity_gives_zero_loss_and_zero_gradient() {
    let t = pseudo(&[1, 3, 4, 5], 8, Kind::Float);
    let p = pseudo(&[1, 3, 4, 5], 9, Kind::Float).set_requires_grad(true);
    let e = (pseudo(&[1, 1, 4, 5], 10, Kind::Float) * 0.5 + 0.25).set_requires_grad(true);
    let zero = Tensor::zeros([1, 1, 4, 5], (Kind::Float, CPU));
    for reduction in [SourceReduction::Mean, SourceReduction::Min] {
        let v = SourceView {
            warped: &p,
            valid: Some(&zero),
            explainability: None,
            identity: None,
        };
        let l = pixel_loss(&t, &[v], PHOTOMETRIC_ALPHA, MASK_REG_WEIGHT, reduction).unwrap();
        assert_eq!(val(&l), 0.0, "{reduction:?}");
        let g = Tensor::run_backward(&[&l], &[&p], false, false).remove(0);
        assert_eq!(val(&g.abs().sum(Kind::Float)), 0.0, "{reduction:?}");
        // With an explainability mask only L_reg remains, and no gradient reaches the image.
        let v = SourceView {
            warped: &p,
            valid: Some(&zero),
            explainability: Some(&e),
            identity: None,
        };
        let terms = PixelLoss {
            reduction,
            ..PixelLoss::default()
        }
        .terms(&t, &[v])
        .unwrap();
        assert_eq!(val(&terms.photometric), 0.0);
        let g = Tensor::run_backward(&[&terms.photometric], &[&p, &e], false, false);
        assert_eq!(
            val(&(g[0].abs().sum(Kind::Float) + g[1].abs().sum(Kind::Float))),
            0.0
        );
    }
}

#[test]
fn nan_in_a_reconstruction_outside_the_valid_pixels_does_not_reach_the_value() {
    let t = pseudo(&[1, 3, 4, 5], 8, Kind::Float);
    let p = pseudo(&[1, 3, 4, 5], 9, Kind::Float);
    let _ = p.narrow(3, 0, 1).fill_(f64::NAN);
    let zero = Tensor::zeros([1, 1, 4, 5], (Kind::Float, CPU));
    for reduction in [SourceReduction::Mean, SourceReduction::Min] {
        let v = SourceView {
            warped: &p,
            valid: Some(&zero),
            explainability: None,
            identity: None,
        };
        let l = pixel_loss(&t, &[v], PHOTOMETRIC_ALPHA, MASK_REG_WEIGHT, reduction).unwrap();
        assert_eq!(val(&l), 0.0, "{reduction:?}");
    }
}

#[test]
fn pixel_loss_rejects_bad_arguments() {
    let t = Tensor::zeros([1, 3, 4, 4], (Kind::Float, CPU));
    let p = Tensor::zeros([1, 3, 4, 5], (Kind::Float, CPU));
    let l = PixelLoss::default();
    assert!(matches!(
        l.forward(&t, &[]),
        Err(LossError::Empty { arg: "views", .. })
    ));
    assert!(matches!(
        l.forward(&t, &[SourceView::new(&p)]),
        Err(LossError::Shape { arg: "pred", .. })
    ));
    let e = Tensor::zeros([1, 3, 4, 4], (Kind::Float, CPU));
    let v = SourceView {
        warped: &t,
        valid: None,
        explainability: Some(&e),
        identity: None,
    };
    assert!(matches!(
        l.forward(&t, &[v]),
        Err(LossError::Shape {
            arg: "views.explainability",
            ..
        })
    ));
    let v = SourceView {
        warped: &t,
        valid: Some(&e),
        explainability: None,
        identity: None,
    };
    assert!(matches!(
        l.forward(&t, &[v]),
        Err(LossError::Shape {
            arg: "views.valid",
            ..
        })
    ));
    assert!(matches!(
        photometric_loss(&t, &t, None, 1.5),
        Err(LossError::Parameter { name: "alpha", .. })
    ));
}

#[test]
fn pixel_loss_config_round_trips_through_json_with_defaults() {
    let c: PixelLoss = serde_json::from_str(r#"{ "reduction": "min" }"#).unwrap();
    assert_eq!(
        c,
        PixelLoss {
            reduction: SourceReduction::Min,
            ..PixelLoss::default()
        }
    );
    assert!(serde_json::from_str::<PixelLoss>(r#"{ "alfa": 0.5 }"#).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn photometric_loss_is_zero_iff_equal_and_grows_with_noise(seed in 0u64..10_000, alpha in 0.0f64..=1.0) {
        let t = pseudo(&[1, 3, 6, 6], seed, Kind::Double) * 0.5 + 0.25;
        let noise = pseudo(&[1, 3, 6, 6], seed + 99_991, Kind::Double) - 0.5;
        prop_assert!(val(&photometric_loss(&t, &t, None, alpha).unwrap()).abs() < 1e-12);
        let mut last = 0.0;
        for sigma in [0.02, 0.1, 0.4] {
            let p = &t + &noise * sigma;
            let l = val(&photometric_loss(&p, &t, None, alpha).unwrap());
            prop_assert!(l > last, "sigma {} gave {} after {}", sigma, l, last);
            last = l;
        }
    }
}

fn auto(reduction: SourceReduction) -> PixelLoss {
    PixelLoss {
        alpha: PHOTOMETRIC_ALPHA,
        mask_reg_weight: 0.0,
        reduction,
        auto_mask: true,
    }
}

#[test]
fn auto_mask_keeps_a_perfect_reconstruction_and_removes_a_static_source() {
    let t = pseudo(&[2, 3, 6, 7], 11, Kind::Double);
    let other = pseudo(&[2, 3, 6, 7], 12, Kind::Double);
    for reduction in [SourceReduction::Mean, SourceReduction::Min] {
        // The warp reproduces the target from a different source: nothing is masked, loss 0.
        let v = SourceView {
            identity: Some(&other),
            ..SourceView::new(&t)
        };
        let terms = auto(reduction).terms(&t, &[v]).unwrap();
        assert!(val(&terms.photometric).abs() < 1e-12, "{reduction:?}");
        assert_eq!(val(terms.auto_masked.as_ref().unwrap()), 0.0);
        // The source already equals the target (a static camera): every pixel whose reconstruction
        // error exceeds the tie is auto-masked, and the loss is the tie there.
        let v = SourceView {
            identity: Some(&t),
            ..SourceView::new(&other)
        };
        let terms = auto(reduction).terms(&t, &[v]).unwrap();
        let e = photometric_error_map(&other, &t, PHOTOMETRIC_ALPHA).unwrap();
        let share = val(&e.gt(AUTO_MASK_TIE).to_kind(Kind::Double).mean(Kind::Double));
        assert!(share > 0.9);
        assert!((val(terms.auto_masked.as_ref().unwrap()) - share).abs() < 1e-12);
        let want = val(&e.clamp_max(AUTO_MASK_TIE).mean(Kind::Double));
        assert!((val(&terms.photometric) - want).abs() < 1e-12);
    }
}

#[test]
fn auto_masked_pixels_carry_no_gradient() {
    let t = pseudo(&[1, 3, 8, 8], 13, Kind::Double);
    let w = pseudo(&[1, 3, 8, 8], 14, Kind::Double).set_requires_grad(true);
    // Identity: the target itself on the left half (those pixels are explained without motion),
    // a far-off image on the right half (never the minimum).
    let far = Tensor::ones([1, 3, 8, 8], (Kind::Double, CPU)) - &t;
    let left = Tensor::zeros([1, 1, 8, 8], (Kind::Double, CPU));
    let _ = left.narrow(3, 0, 3).fill_(1.0);
    let id = &t * &left + &far * (1.0 - &left);
    for reduction in [SourceReduction::Mean, SourceReduction::Min] {
        let v = SourceView {
            identity: Some(&id),
            ..SourceView::new(&w)
        };
        let l = auto(reduction).forward(&t, &[v]).unwrap();
        let g = Tensor::run_backward(&[&l], &[&w], false, false).remove(0);
        // SSIM's 3x3 window spreads a pixel's gradient one column: column 0 reaches only the
        // pixels of columns 0 and 1, whose identity error is exactly the tie (masked).
        let masked = val(&g.narrow(3, 0, 1).abs().max());
        let kept = val(&g.narrow(3, 4, 4).abs().sum(Kind::Double));
        assert_eq!(masked, 0.0, "{reduction:?}");
        assert!(kept > 0.0, "{reduction:?}");
    }
}

#[test]
fn auto_mask_min_is_the_minimum_over_reconstructions_and_identities() {
    let t = pseudo(&[1, 3, 6, 6], 15, Kind::Double);
    let ws: Vec<Tensor> = (0..2)
        .map(|k| pseudo(&[1, 3, 6, 6], 16 + k, Kind::Double))
        .collect();
    let ids: Vec<Tensor> = (0..2)
        .map(|k| pseudo(&[1, 3, 6, 6], 20 + k, Kind::Double))
        .collect();
    let views: Vec<SourceView> = (0..2)
        .map(|k| SourceView {
            identity: Some(&ids[k]),
            ..SourceView::new(&ws[k])
        })
        .collect();
    let terms = auto(SourceReduction::Min).terms(&t, &views).unwrap();
    let pe = |x: &Tensor| photometric_error_map(x, &t, PHOTOMETRIC_ALPHA).unwrap();
    let cand = Tensor::stack(
        &[
            pe(&ws[0]),
            pe(&ws[1]),
            pe(&ids[0]) + AUTO_MASK_TIE,
            pe(&ids[1]) + AUTO_MASK_TIE,
        ],
        0,
    );
    let (min, arg) = cand.min_dim(0, false);
    assert!((val(&terms.photometric) - val(&min.mean(Kind::Double))).abs() < 1e-12);
    let share = val(&arg.ge(2).to_kind(Kind::Double).mean(Kind::Double));
    assert!((val(terms.auto_masked.as_ref().unwrap()) - share).abs() < 1e-12);
    // Every view needs its unwarped source.
    let bare = [SourceView::new(&ws[0])];
    assert!(matches!(
        auto(SourceReduction::Min).terms(&t, &bare),
        Err(LossError::Empty {
            arg: "views.identity",
            ..
        })
    ));
}
