//! GeoNet's flow losses: zero at their known optimum, positive away from it, typed errors.

use super::{CPU, pseudo, val};
use crate::*;
use tch::{Kind, Tensor};

const H: i64 = 16;
const W: i64 = 24;

fn constant(du: f64, dv: f64) -> Tensor {
    Tensor::from_slice(&[du, dv])
        .view([1, 2, 1, 1])
        .expand([2, 2, H, W], false)
        .contiguous()
}

#[test]
fn flow_smoothness_is_zero_for_a_constant_flow_and_positive_for_a_ramp() {
    let img = pseudo(&[2, 3, H, W], 4, Kind::Double);
    assert_eq!(
        val(&flow_smoothness(&constant(2.5, -1.0), &img).unwrap()),
        0.0
    );
    let u = Tensor::arange(W, (Kind::Double, CPU))
        .view([1, 1, 1, W])
        .expand([2, 2, H, W], false);
    let ramp = &u * 0.5;
    let s = val(&flow_smoothness(&ramp, &img).unwrap());
    // |dx f| = 0.5 on every x-difference of both components, weighted by e^{-|dx I|} in (e^-1, 1].
    let share = (W - 1) as f64 / W as f64;
    assert!(s > 0.5 * (-1.0f64).exp() * share && s <= 0.5, "{s}");
}

#[test]
fn consistency_loss_is_zero_for_inverse_flows_and_positive_otherwise() {
    let fw = constant(3.0, -2.0);
    let bw = constant(-3.0, 2.0);
    let m = geometric_consistency_mask(&fw, &bw, 3.0, 0.05).unwrap();
    assert!(val(&m.mean(Kind::Double)) > 0.7);
    assert_eq!(
        val(&flow_consistency_loss(&fw, &bw, Some(&m)).unwrap()),
        0.0
    );
    // A backward flow that does not undo the forward one: |3 + 0| and |-2 + 1| -> mean 2.
    let wrong = constant(0.0, 1.0);
    let l = val(&flow_consistency_loss(&fw, &wrong, None).unwrap());
    assert!((l - 2.0).abs() < 1e-12, "{l}");
    // The struct: consistent flows give a zero consistency term and keep the in-view pixels.
    let img = pseudo(&[2, 3, H, W], 5, Kind::Double);
    let t = FlowLoss::default().terms(&img, &img, &fw, &bw, 0).unwrap();
    assert_eq!(val(&t.consistency), 0.0);
    let kept = val(&t.non_occluded);
    let want = ((W - 3) * (H - 2)) as f64 / (W * H) as f64;
    assert!((kept - want).abs() < 1e-12, "{kept} vs {want}");
    let t = FlowLoss::default()
        .terms(&img, &img, &fw, &wrong, 1)
        .unwrap();
    // The inconsistent pair is flagged everywhere (|(3, -1)| > 3 / 2 px), so nothing is kept.
    assert_eq!(val(&t.non_occluded), 0.0);
}

#[test]
fn flow_warp_loss_vanishes_along_the_true_flow() {
    // The source is the target shifted left by 2 px: I_src(u) = I_tgt(u - 2), so f = (+2, 0).
    let tgt = pseudo(&[2, 3, H, W + 2], 6, Kind::Double);
    let target = tgt.narrow(3, 0, W).contiguous();
    let source = Tensor::cat(&[tgt.narrow(3, 0, 2), tgt.narrow(3, 0, W - 2)], 3);
    let flow = constant(2.0, 0.0);
    let inside = Tensor::ones([2, 1, H, W], (Kind::Double, CPU));
    let _ = inside.narrow(3, W - 4, 4).fill_(0.0); // SSIM's 3x3 window reaches the border
    let l =
        val(&flow_warp_loss(&source, &target, &flow, Some(&inside), PHOTOMETRIC_ALPHA).unwrap());
    assert!(l < 1e-12, "{l}");
    let off = val(&flow_warp_loss(
        &source,
        &target,
        &constant(0.0, 0.0),
        Some(&inside),
        PHOTOMETRIC_ALPHA,
    )
    .unwrap());
    assert!(off > 0.05, "{off}");
}

#[test]
fn flow_losses_reject_bad_arguments() {
    let img = pseudo(&[2, 3, H, W], 7, Kind::Double);
    let fw = constant(1.0, 0.0);
    assert!(matches!(
        flow_smoothness(&fw.narrow(1, 0, 1), &img),
        Err(LossError::Shape { arg: "flow", .. })
    ));
    assert!(matches!(
        flow_warp_loss(&img, &img, &fw.to_kind(Kind::Float), None, 0.85),
        Err(LossError::Kind { arg: "flow", .. })
    ));
    assert!(matches!(
        flow_consistency_loss(&fw, &fw.narrow(2, 0, 4), None),
        Err(LossError::Shape { arg: "flow_bw", .. })
    ));
    let bad = FlowLoss {
        alpha: 2.0,
        ..FlowLoss::default()
    };
    assert!(matches!(
        bad.terms(&img, &img, &fw, &fw, 0),
        Err(LossError::Parameter { name: "alpha", .. })
    ));
}
