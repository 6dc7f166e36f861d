//! Rigid flow and flow warping: the rigid flow's warp is Eq. 1's reconstruction, known flows, errors.

use tch::{Device, Kind, Tensor};

use crate::{Intrinsics, WarpError, end_point_error, flow_warp, reconstruct, rigid_flow, se3};

const H: i64 = 24;
const W: i64 = 40;

fn scene() -> (Tensor, Tensor, Tensor, Tensor) {
    let o = (Kind::Double, Device::Cpu);
    let k = Intrinsics::new(30.0, 30.0, 19.5, 11.5)
        .to_tensor(2, Device::Cpu)
        .to_kind(Kind::Double);
    let src = Tensor::rand([2, 3, H, W], o);
    let v = Tensor::arange(H, o).view([1, 1, H, 1]);
    let depth = (Tensor::full([2, 1, H, W], 8.0, o) + v * 0.2).contiguous();
    let pose = Tensor::from_slice(&[
        0.0f64, 0.02, -0.01, 0.1, 0.0, -0.4, 0.01, 0.0, 0.0, 0.0, 0.05, 0.3,
    ])
    .view([2, 6]);
    let t = se3::pose_vec_to_matrix(&pose).unwrap();
    (src, depth, t, k)
}

#[test]
fn warping_along_the_rigid_flow_is_the_reconstruction_of_eq_1() {
    let (src, depth, t, k) = scene();
    let flow = rigid_flow(&depth, &t, &k).unwrap();
    assert_eq!(flow.size(), vec![2, 2, H, W]);
    let by_flow = flow_warp(&src, &flow).unwrap();
    let by_depth = reconstruct(&src, &depth, &t, &k).unwrap();
    let d = (&by_flow.warped - &by_depth.warped)
        .abs()
        .max()
        .double_value(&[]);
    assert!(d < 1e-9, "{d}");
    // Every point is in front of the camera here, so the two validity masks agree.
    let dv = (&by_flow.valid - &by_depth.valid)
        .abs()
        .sum(Kind::Double)
        .double_value(&[]);
    assert_eq!(dv, 0.0);
    // Adding a zero residual changes nothing; the identity pose has zero flow.
    let full = &flow + flow.zeros_like();
    let again = flow_warp(&src, &full).unwrap();
    assert_eq!(
        (&again.warped - &by_flow.warped)
            .abs()
            .max()
            .double_value(&[]),
        0.0
    );
    let id = se3::pose_vec_to_matrix(&Tensor::zeros([2, 6], (Kind::Double, Device::Cpu))).unwrap();
    let zero = rigid_flow(&depth, &id, &k).unwrap();
    assert!(zero.abs().max().double_value(&[]) < 1e-9);
}

#[test]
fn a_constant_flow_shifts_the_image_and_marks_what_leaves_it() {
    let o = (Kind::Double, Device::Cpu);
    let u = Tensor::arange(W, o)
        .view([1, 1, 1, W])
        .expand([1, 3, H, W], false);
    let img = (&u * 0.01).contiguous();
    let flow = Tensor::from_slice(&[2.0f64, 0.0])
        .view([1, 2, 1, 1])
        .expand([1, 2, H, W], false);
    let r = flow_warp(&img, &flow).unwrap();
    // I_hat(u) = I(u + 2) inside, border padding beyond.
    let inner = r.warped.narrow(3, 0, W - 2);
    let want = img.narrow(3, 2, W - 2);
    assert!((&inner - &want).abs().max().double_value(&[]) < 1e-12);
    assert_eq!(
        r.valid.sum(Kind::Double).double_value(&[]),
        ((W - 2) * H) as f64
    );
    // EPE: a flow 3-4-5 off the reference everywhere.
    let off = Tensor::from_slice(&[3.0f64, 4.0])
        .view([1, 2, 1, 1])
        .expand([1, 2, H, W], false);
    let e = end_point_error(&(&flow + off), &flow, Some(&r.valid)).unwrap();
    assert!((e.double_value(&[]) - 5.0).abs() < 1e-12);
    let none = r.valid.zeros_like();
    assert_eq!(
        end_point_error(&flow, &flow, Some(&none))
            .unwrap()
            .double_value(&[]),
        0.0
    );
}

#[test]
fn flow_functions_reject_bad_shapes() {
    let (src, depth, t, k) = scene();
    let flow = rigid_flow(&depth, &t, &k).unwrap();
    assert!(matches!(
        flow_warp(&src, &flow.narrow(1, 0, 1)),
        Err(WarpError::Shape { arg: "flow", .. })
    ));
    assert!(matches!(
        rigid_flow(&depth.narrow(0, 0, 1), &t, &k),
        Err(WarpError::Shape {
            arg: "t_src_tgt",
            ..
        })
    ));
    assert!(matches!(
        end_point_error(&flow, &flow.narrow(3, 0, 4), None),
        Err(WarpError::Shape {
            arg: "reference",
            ..
        })
    ));
}
