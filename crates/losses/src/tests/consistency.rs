//! GeoNet's geometric consistency mask: consistent flows pass, an occluder is flagged, errors.

use tch::{Device, Kind, Tensor};

use crate::{
    GEOMETRIC_CONSISTENCY_ALPHA as ALPHA, GEOMETRIC_CONSISTENCY_BETA as BETA, LossError,
    geometric_consistency_mask,
};

const H: i64 = 40;
const W: i64 = 64;

fn coords() -> (Tensor, Tensor) {
    let o = (Kind::Double, Device::Cpu);
    let u = Tensor::arange(W, o)
        .view([1, 1, W])
        .expand([1, H, W], false);
    let v = Tensor::arange(H, o)
        .view([1, H, 1])
        .expand([1, H, W], false);
    (u, v)
}

/// The flow of forward motion towards a fronto-parallel plane, `f_fw(p) = s (p - c)`, and its exact
/// inverse `f_bw(q) = -s / (1 + s) (q - c)`: a rigid flow, linear, so bilinear sampling is exact.
fn zoom(s: f64) -> (Tensor, Tensor) {
    let (u, v) = coords();
    let (cu, cv) = (31.5, 19.5);
    let fw = Tensor::stack(&[(&u - cu) * s, (&v - cv) * s], 1);
    let k = -s / (1.0 + s);
    let bw = Tensor::stack(&[(&u - cu) * k, (&v - cv) * k], 1);
    (fw, bw)
}

/// 1 where `p + f_fw(p)` is inside the image.
fn lands_inside(fw: &Tensor) -> Tensor {
    let (u, v) = coords();
    let tu = u + fw.select(1, 0);
    let tv = v + fw.select(1, 1);
    (tu.ge(0.0) * tu.le((W - 1) as f64) * tv.ge(0.0) * tv.le((H - 1) as f64)).to_kind(Kind::Double)
}

#[test]
fn a_consistent_rigid_flow_passes_everywhere_it_stays_in_view() {
    let (fw, bw) = zoom(0.08);
    let m = geometric_consistency_mask(&fw, &bw, ALPHA, BETA).unwrap();
    assert_eq!(m.size(), vec![1, 1, H, W]);
    let expected = lands_inside(&fw).unsqueeze(1);
    assert_eq!(
        (&m - &expected).abs().sum(Kind::Double).double_value(&[]),
        0.0
    );
    // Some pixels near the border leave the view under the zoom; the centre stays.
    let n = m.sum(Kind::Double).double_value(&[]);
    assert!(n < (H * W) as f64 && n > 0.7 * (H * W) as f64, "{n}");
    // A constant flow and its negation: consistent too.
    let c = Tensor::from_slice(&[3.2f64, -1.5])
        .view([1, 2, 1, 1])
        .expand([1, 2, H, W], false);
    let m = geometric_consistency_mask(&c, &(-&c), ALPHA, BETA).unwrap();
    let expected = lands_inside(&c).unsqueeze(1);
    assert_eq!(
        (&m - expected).abs().sum(Kind::Double).double_value(&[]),
        0.0
    );
}

#[test]
fn a_synthetic_occluder_is_flagged() {
    // The camera pans by 6 px; in the source, a 12 x 12 px object moves with the camera (its
    // backward flow is 0), so target pixels that land on it fail the check.
    let c = Tensor::from_slice(&[6.0f64, 0.0])
        .view([1, 2, 1, 1])
        .expand([1, 2, H, W], false);
    let bw = (-&c).contiguous();
    let _ = bw.narrow(2, 14, 12).narrow(3, 30, 12).fill_(0.0);
    let m = geometric_consistency_mask(&c, &bw, ALPHA, BETA).unwrap();
    // Target pixels landing strictly inside the object (u + 6 in 31..=40, v in 15..=24) are flagged.
    let inner = m.narrow(2, 15, 10).narrow(3, 25, 10);
    assert_eq!(inner.sum(Kind::Double).double_value(&[]), 0.0);
    // Far from it, and inside the view, every pixel passes.
    let far = m.narrow(2, 0, 10).narrow(3, 0, 50);
    assert_eq!(far.sum(Kind::Double).double_value(&[]), 500.0);
    // The flagged pixels are the object's 144 plus at most its one-pixel bilinear rim and the 6
    // columns that leave the view.
    let flagged = (H * W) as f64 - m.sum(Kind::Double).double_value(&[]);
    let out_of_view = (6 * H) as f64;
    assert!(
        flagged >= 100.0 + out_of_view && flagged <= 196.0 + out_of_view,
        "{flagged}"
    );
}

#[test]
fn bad_arguments_are_typed_errors() {
    let (fw, bw) = zoom(0.05);
    let one = Tensor::zeros([1, 1, H, W], (Kind::Double, Device::Cpu));
    assert!(matches!(
        geometric_consistency_mask(&one, &bw, ALPHA, BETA),
        Err(LossError::Shape { arg: "flow_fw", .. })
    ));
    assert!(matches!(
        geometric_consistency_mask(&fw, &bw.narrow(3, 0, 10), ALPHA, BETA),
        Err(LossError::Shape { arg: "flow_bw", .. })
    ));
    assert!(matches!(
        geometric_consistency_mask(&fw, &bw.to_kind(Kind::Float), ALPHA, BETA),
        Err(LossError::Kind { arg: "flow_bw", .. })
    ));
    assert!(matches!(
        geometric_consistency_mask(&fw, &bw, -1.0, BETA),
        Err(LossError::Parameter { name: "alpha", .. })
    ));
}
