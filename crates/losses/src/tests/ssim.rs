//! SSIM: identities, symmetry, range, known answers, errors.

use super::{CPU, max_abs_diff, pseudo, val};
use crate::*;
use proptest::prelude::*;
use tch::{Kind, Tensor};

#[test]
fn ssim_of_an_image_with_itself_is_one() {
    let x = pseudo(&[2, 3, 7, 9], 1, Kind::Double);
    let s = ssim_map(&x, &x).unwrap();
    assert_eq!(s.size(), vec![2, 3, 7, 9]);
    assert!(max_abs_diff(&s, &s.ones_like()) < 1e-12);
    assert!(val(&ssim_dissimilarity(&x, &x).unwrap().abs().max()) < 1e-12);
    assert!(val(&ssim_loss(&x, &x, None).unwrap()).abs() < 1e-12);
}

#[test]
fn ssim_of_constant_images_is_the_luminance_term() {
    // Constant images have zero variance: SSIM = (2 a b + C1) / (a^2 + b^2 + C1) (the C2 factor cancels).
    let (a, b) = (0.2, 0.7);
    let x = Tensor::full([1, 1, 4, 5], a, (Kind::Double, CPU));
    let y = Tensor::full([1, 1, 4, 5], b, (Kind::Double, CPU));
    let want = (2.0 * a * b + SSIM_C1) / (a * a + b * b + SSIM_C1);
    let s = ssim_map(&x, &y).unwrap();
    assert!(max_abs_diff(&s, &s.full_like(want)) < 1e-12);
    let d = ssim_loss(&x, &y, None).unwrap();
    assert!((val(&d) - (1.0 - want) / 2.0).abs() < 1e-12);
}

#[test]
fn ssim_uses_reflection_padding_at_the_border() {
    // A 1-pixel bright column at the left border: with reflection padding the window at (0, 0)
    // covers columns [1, 0, 1], so its mean is 1/3 of the column value for x. Compare one corner value
    // against a hand computation.
    let x = Tensor::zeros([1, 1, 3, 3], (Kind::Double, CPU));
    let _ = x.narrow(3, 0, 1).fill_(0.9);
    let y = Tensor::full([1, 1, 3, 3], 0.5, (Kind::Double, CPU));
    let s = ssim_map(&x, &y).unwrap();
    let mu_x = 0.9 / 3.0;
    let var_x = 0.81 / 3.0 - mu_x * mu_x;
    let mu_y = 0.5;
    let want = (2.0 * mu_x * mu_y + SSIM_C1) * SSIM_C2
        / ((mu_x * mu_x + mu_y * mu_y + SSIM_C1) * (var_x + SSIM_C2));
    assert!((s.double_value(&[0, 0, 0, 0]) - want).abs() < 1e-12);
}

#[test]
fn ssim_rejects_bad_shapes_and_mixed_dtypes() {
    let x = Tensor::zeros([1, 3, 4, 4], (Kind::Float, CPU));
    let small = Tensor::zeros([1, 3, 4, 5], (Kind::Float, CPU));
    let three_d = Tensor::zeros([3, 4, 4], (Kind::Float, CPU));
    let double = Tensor::zeros([1, 3, 4, 4], (Kind::Double, CPU));
    let ints = Tensor::zeros([1, 3, 4, 4], (Kind::Int64, CPU));
    assert!(matches!(
        ssim_map(&x, &small),
        Err(LossError::Shape { arg: "y", .. })
    ));
    assert!(matches!(
        ssim_map(&three_d, &three_d),
        Err(LossError::Shape { arg: "x", .. })
    ));
    assert!(matches!(
        ssim_map(&x, &double),
        Err(LossError::Kind { arg: "y", .. })
    ));
    assert!(matches!(
        ssim_map(&ints, &ints),
        Err(LossError::Kind { arg: "x", .. })
    ));
    let tiny = Tensor::zeros([1, 3, 1, 4], (Kind::Float, CPU));
    assert!(matches!(
        ssim_loss(&tiny, &tiny, None),
        Err(LossError::Shape { .. })
    ));
    let bad_mask = Tensor::ones([1, 2, 4, 4], (Kind::Float, CPU));
    assert!(matches!(
        ssim_loss(&x, &x, Some(&bad_mask)),
        Err(LossError::Shape { arg: "valid", .. })
    ));
    let bad = SsimLoss {
        c1: 0.0,
        ..SsimLoss::default()
    };
    assert!(matches!(
        bad.map(&x, &x),
        Err(LossError::Parameter { name: "c1", .. })
    ));
}

#[test]
fn all_zero_mask_gives_zero_and_zero_gradient() {
    let x = pseudo(&[1, 3, 5, 5], 2, Kind::Float).set_requires_grad(true);
    let y = pseudo(&[1, 3, 5, 5], 3, Kind::Float);
    let m = Tensor::zeros([1, 1, 5, 5], (Kind::Float, CPU));
    let l = ssim_loss(&x, &y, Some(&m)).unwrap();
    assert_eq!(val(&l), 0.0);
    l.backward();
    assert_eq!(val(&x.grad().abs().sum(Kind::Float)), 0.0);
}

#[test]
fn bool_masks_are_accepted() {
    let x = pseudo(&[1, 3, 5, 5], 4, Kind::Float);
    let y = pseudo(&[1, 3, 5, 5], 5, Kind::Float);
    let mf = pseudo(&[1, 1, 5, 5], 6, Kind::Float)
        .gt(0.5)
        .to_kind(Kind::Float);
    let mb = mf.gt(0.5);
    let a = val(&ssim_loss(&x, &y, Some(&mf)).unwrap());
    let b = val(&ssim_loss(&x, &y, Some(&mb)).unwrap());
    assert_eq!(a, b);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn ssim_is_symmetric_and_dissimilarity_lies_in_0_1(seed in 0u64..10_000, h in 2i64..9, w in 2i64..9) {
        let x = pseudo(&[1, 2, h, w], seed, Kind::Double);
        let y = pseudo(&[1, 2, h, w], seed + 77_777, Kind::Double);
        let sxy = ssim_map(&x, &y).unwrap();
        let syx = ssim_map(&y, &x).unwrap();
        prop_assert!(max_abs_diff(&sxy, &syx) < 1e-12);
        prop_assert!(val(&sxy.max()) <= 1.0 + 1e-9 && val(&sxy.min()) >= -1.0 - 1e-9);
        let d = ssim_dissimilarity(&x, &y).unwrap();
        prop_assert!(val(&d.min()) >= 0.0 && val(&d.max()) <= 1.0);
        let l = val(&ssim_loss(&x, &y, None).unwrap());
        prop_assert!((0.0..=1.0).contains(&l));
    }
}

#[test]
fn fused_cpu_ssim_agrees_with_the_libtorch_composition() {
    let shapes = [
        ([2i64, 3, 7, 9], 11u64),
        ([1, 1, 2, 2], 12),
        ([1, 2, 16, 3], 13),
        ([3, 3, 5, 40], 14),
    ];
    for (shape, seed) in shapes {
        let x = pseudo(&shape, seed, Kind::Float);
        let y = (pseudo(&shape, seed + 1, Kind::Float) * 0.5 + &x * 0.5).clamp(0.0, 1.0);
        let a = ssim_dissimilarity(&x, &y).unwrap().to_kind(Kind::Double);
        let b = ssim_dissimilarity_fused_cpu(&x, &y)
            .unwrap()
            .to_kind(Kind::Double);
        assert_eq!(a.size(), b.size());
        // Both are f32 with E[x^2] - mu^2 cancellation: compare each with the f64 result.
        let xd = x.to_kind(Kind::Double);
        let exact = ssim_dissimilarity(&xd, &y.to_kind(Kind::Double)).unwrap();
        let (ea, eb) = (max_abs_diff(&a, &exact), max_abs_diff(&b, &exact));
        assert!(
            ea < 5e-5 && eb < 5e-5,
            "{shape:?}: libtorch {ea:e}, fused {eb:e}"
        );
        assert!(max_abs_diff(&a, &b) < 5e-5, "{shape:?}");
    }
    let x = pseudo(&[1, 3, 6, 6], 15, Kind::Float);
    let same = ssim_dissimilarity_fused_cpu(&x, &x).unwrap();
    assert!(max_abs_diff(&same, &x.zeros_like()) < 1e-6);
    let d = x.to_kind(Kind::Double);
    let err = ssim_dissimilarity_fused_cpu(&d, &d);
    assert!(matches!(err, Err(LossError::Kind { arg: "x", .. })));
    // A non-contiguous input (a transposed view) is read correctly.
    let t = pseudo(&[1, 2, 9, 7], 16, Kind::Float).transpose(2, 3);
    let u = pseudo(&[1, 2, 9, 7], 17, Kind::Float).transpose(2, 3);
    let fused = ssim_dissimilarity_fused_cpu(&t, &u).unwrap();
    let diff = max_abs_diff(&ssim_dissimilarity(&t, &u).unwrap(), &fused);
    assert!(diff < 5e-5, "{diff}");
}

/// The SSIM map of the textbook composition: reflection pad, then libtorch's `avg_pool2d` of each
/// moment (what `ssim_map` computed before its separable box sum).
fn ssim_map_by_avg_pool(x: &Tensor, y: &Tensor) -> Tensor {
    let pool = |t: &Tensor| t.avg_pool2d([3, 3], [1, 1], [0, 0], false, true, None::<i64>);
    let (xp, yp) = (
        x.reflection_pad2d([1, 1, 1, 1]),
        y.reflection_pad2d([1, 1, 1, 1]),
    );
    let (mx, my) = (pool(&xp), pool(&yp));
    let sx = pool(&(&xp * &xp)) - &mx * &mx;
    let sy = pool(&(&yp * &yp)) - &my * &my;
    let sxy = pool(&(&xp * &yp)) - &mx * &my;
    let num = (&mx * &my * 2.0 + SSIM_C1) * (sxy * 2.0 + SSIM_C2);
    let den = (&mx * &mx + &my * &my + SSIM_C1) * (sx + sy + SSIM_C2);
    num / den
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn ssim_map_equals_the_avg_pool_composition(seed in 0u64..10_000, n in 1i64..3, c in 1i64..4, h in 2i64..12, w in 2i64..12) {
        let x = pseudo(&[n, c, h, w], seed, Kind::Double);
        let y = pseudo(&[n, c, h, w], seed + 5_000, Kind::Double);
        let d = max_abs_diff(&ssim_map(&x, &y).unwrap(), &ssim_map_by_avg_pool(&x, &y));
        prop_assert!(d < 1e-12, "{d:e}");
    }
}
