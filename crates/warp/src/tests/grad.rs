//! Finite differences (central, f64) of the photometric error against autograd.

use tch::{Device, Kind, Tensor};

use super::values;
use crate::{Intrinsics, reconstruct, se3};

const H: i64 = 12;
const W: i64 = 16;
const FD_STEP: f64 = 1e-6;

/// A smooth analytic (1, 3, H, W) Double image.
fn smooth_image(phase: f64) -> Tensor {
    let u = Tensor::arange(W, (Kind::Double, Device::Cpu)).view([1, 1, 1, W]);
    let v = Tensor::arange(H, (Kind::Double, Device::Cpu)).view([1, 1, H, 1]);
    let c = Tensor::from_slice(&[0.0, 1.0, 2.0]).view([1, 3, 1, 1]);
    ((&u * 0.45 + &v * 0.3 + &c + phase).sin() * 0.3 + (&v * 0.5 - &u * 0.2 + &c * 2.0).cos() * 0.2)
        + 0.5
}

fn depth_map() -> Tensor {
    let u = Tensor::arange(W, (Kind::Double, Device::Cpu)).view([1, 1, 1, W]);
    let v = Tensor::arange(H, (Kind::Double, Device::Cpu)).view([1, 1, H, 1]);
    ((&u * 0.3).sin() * (&v * 0.2).cos()) * 0.8 + 5.0
}

/// `mean((I_hat - I_tgt)^2)` for pose 6-vector `pose` (1, 6) and depth (1, 1, H, W).
fn photometric(pose: &Tensor, depth: &Tensor) -> Tensor {
    let k = Intrinsics::new(20.0, 18.0, 7.5, 5.5)
        .to_tensor(1, Device::Cpu)
        .to_kind(Kind::Double);
    let t = se3::pose_vec_to_matrix(pose).unwrap();
    let rec = reconstruct(&smooth_image(0.0), depth, &t, &k).unwrap();
    (rec.warped - smooth_image(0.4)).square().mean(Kind::Double)
}

fn scalar(t: &Tensor) -> f64 {
    values(t)[0]
}

fn check_pose_gradient(p0: [f64; 6]) {
    let pose = Tensor::from_slice(&p0).view([1, 6]).set_requires_grad(true);
    let loss = photometric(&pose, &depth_map());
    loss.backward();
    let auto = values(&pose.grad());
    for i in 0..6 {
        let mut plus = p0;
        let mut minus = p0;
        plus[i] += FD_STEP;
        minus[i] -= FD_STEP;
        let lp = scalar(&photometric(
            &Tensor::from_slice(&plus).view([1, 6]),
            &depth_map(),
        ));
        let lm = scalar(&photometric(
            &Tensor::from_slice(&minus).view([1, 6]),
            &depth_map(),
        ));
        let fd = (lp - lm) / (2.0 * FD_STEP);
        assert!(
            (fd - auto[i]).abs() <= 1e-7 + 1e-4 * auto[i].abs(),
            "pose {p0:?} component {i}: fd {fd} autograd {}",
            auto[i]
        );
    }
    assert!(
        auto.iter().any(|g| g.abs() > 1e-3),
        "gradient vanished: {auto:?}"
    );
}

#[test]
fn pose_gradient_matches_finite_differences() {
    check_pose_gradient([0.01, -0.02, 0.015, 0.05, -0.03, 0.1]);
}

#[test]
fn pose_gradient_at_zero_rotation_matches_finite_differences() {
    // The small-angle (Taylor) branch of Rodrigues.
    check_pose_gradient([0.0, 0.0, 0.0, 0.05, -0.03, 0.1]);
}

#[test]
fn depth_gradient_matches_finite_differences() {
    let pose = Tensor::from_slice(&[0.01, -0.02, 0.015, 0.05, -0.03, 0.1]).view([1, 6]);
    let depth = depth_map().set_requires_grad(true);
    photometric(&pose, &depth).backward();
    let auto = depth.grad();
    let mut nonzero = 0;
    for (v, u) in [(2, 3), (5, 8), (6, 6), (9, 12), (4, 14)] {
        let bump = |s: f64| {
            let d = depth_map();
            let orig = scalar(&d.get(0).get(0).get(v).get(u));
            let _ = d.get(0).get(0).get(v).get(u).fill_(orig + s);
            scalar(&photometric(&pose, &d))
        };
        let fd = (bump(FD_STEP) - bump(-FD_STEP)) / (2.0 * FD_STEP);
        let a = scalar(&auto.get(0).get(0).get(v).get(u));
        assert!(
            (fd - a).abs() <= 1e-9 + 1e-4 * a.abs(),
            "pixel ({u}, {v}): fd {fd} autograd {a}"
        );
        if a.abs() > 1e-6 {
            nonzero += 1;
        }
    }
    assert!(nonzero >= 3, "depth gradient mostly zero");
}
