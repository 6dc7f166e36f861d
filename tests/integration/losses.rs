//! fogvo-losses through fogvo-warp: the Eq. 5 pixel loss on a rendered textured plane is near 0
//! with the true depth and pose, and rises when the pose is perturbed (what makes
//! self-supervision work).

use fogvo_losses::{PixelLoss, SourceReduction, SourceView, gradient_loss, photometric_loss};
use fogvo_warp::{Intrinsics, reconstruct, se3};
use tch::{Device, Kind, Tensor};

const H: usize = 48;
const W: usize = 96;
/// The plane `Z = PLANE_Z0 + PLANE_SLOPE X` in the target camera frame (metres).
const PLANE_Z0: f64 = 6.0;
const PLANE_SLOPE: f64 = 0.25;
const K: Intrinsics = Intrinsics::new(80.0, 80.0, 47.5, 23.5);

/// A smooth RGB texture on the plane, a function of the target-frame X and Y (metres), in [0, 1].
fn texture(x: f64, y: f64) -> [f64; 3] {
    let base =
        0.5 + 0.2 * (2.3 * x + 0.4).sin() * (1.9 * y).cos() + 0.15 * (1.1 * x - 1.7 * y).sin();
    [
        base,
        0.5 + 0.35 * (1.3 * x + 2.1 * y + 1.0).sin(),
        base * 0.6 + 0.2 * (2.9 * y - 0.5).cos() + 0.1,
    ]
}

/// `T_src_tgt` (4x4, row-major) of a pose vector through fogvo-warp (so the renderer and the warp
/// share one convention).
fn transform(pose: [f64; 6]) -> (Tensor, [[f64; 4]; 4]) {
    let p = Tensor::from_slice(&pose).view([1, 6]);
    let t = se3::pose_vec_to_matrix(&p).unwrap();
    let mut m = [[0.0; 4]; 4];
    for (r, row) in m.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = t.double_value(&[0, r as i64, c as i64]);
        }
    }
    (t.to_kind(Kind::Float), m)
}

/// Renders the plane seen by the camera whose pose relative to the target is `t_cam_tgt`
/// (`P_cam = R P_tgt + t`); returns the image (1, 3, H, W) and the z-depth (1, 1, H, W).
fn render(t_cam_tgt: &[[f64; 4]; 4]) -> (Tensor, Tensor) {
    let r = |i: usize, j: usize| t_cam_tgt[i][j];
    let t = [t_cam_tgt[0][3], t_cam_tgt[1][3], t_cam_tgt[2][3]];
    // Plane a . P_tgt = d with a = (-slope, 0, 1), d = z0.
    let a = [-PLANE_SLOPE, 0.0, 1.0];
    let mut img = vec![0.0f32; 3 * H * W];
    let mut depth = vec![0.0f32; H * W];
    for v in 0..H {
        for u in 0..W {
            let ray = [(u as f64 - K.cx) / K.fx, (v as f64 - K.cy) / K.fy, 1.0];
            // P_tgt = R^T (lambda ray - t); a . P_tgt = d  =>  lambda = (d + a.R^T t) / (a.R^T ray).
            let rt = |x: [f64; 3]| [0, 1, 2].map(|i| (0..3).map(|j| r(j, i) * x[j]).sum::<f64>());
            let dot = |x: [f64; 3], y: [f64; 3]| x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
            let lambda = (PLANE_Z0 + dot(a, rt(t))) / dot(a, rt(ray));
            let p = rt([0, 1, 2].map(|i| lambda * ray[i] - t[i]));
            let c = texture(p[0], p[1]);
            for (ch, value) in c.iter().enumerate() {
                img[ch * H * W + v * W + u] = *value as f32;
            }
            depth[v * W + u] = lambda as f32;
        }
    }
    let img = Tensor::from_slice(&img).view([1, 3, H as i64, W as i64]);
    let depth = Tensor::from_slice(&depth).view([1, 1, H as i64, W as i64]);
    (img, depth)
}

struct Scene {
    target: Tensor,
    depth: Tensor,
    source: Tensor,
}

fn scene(pose: [f64; 6]) -> Scene {
    let identity = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let (target, depth) = render(&identity);
    let (_, m) = transform(pose);
    let (source, _) = render(&m);
    Scene {
        target,
        depth,
        source,
    }
}

/// Eq. 5 (a = 0.85, no explainability mask) of the target against the source warped with `pose`.
fn loss_with_pose(s: &Scene, pose: [f64; 6]) -> f64 {
    let (t, _) = transform(pose);
    let k = K.to_tensor(1, Device::Cpu);
    let rec = reconstruct(&s.source, &s.depth, &t, &k).unwrap();
    let view = SourceView {
        warped: &rec.warped,
        valid: Some(&rec.valid),
        explainability: None,
        identity: None,
    };
    PixelLoss::default()
        .forward(&s.target, &[view])
        .unwrap()
        .double_value(&[])
}

const TRUE_POSE: [f64; 6] = [0.01, -0.02, 0.005, 0.15, -0.05, 0.6];

#[test]
fn pixel_loss_is_near_zero_at_the_true_pose_and_rises_with_perturbation() {
    let s = scene(TRUE_POSE);
    let at_truth = loss_with_pose(&s, TRUE_POSE);
    // Only bilinear interpolation error remains.
    assert!(at_truth < 5e-4, "loss at the true pose: {at_truth}");
    for (axis, step) in [(1usize, 0.01), (3, 0.1), (5, 0.3), (2, 0.02)] {
        let mut last = at_truth;
        for scale in [1.0, 2.0, 4.0] {
            let mut pose = TRUE_POSE;
            pose[axis] += step * scale;
            let l = loss_with_pose(&s, pose);
            assert!(l > last, "axis {axis} scale {scale}: {l} after {last}");
            last = l;
        }
        assert!(
            last > 20.0 * at_truth,
            "axis {axis}: {last} vs {at_truth} at the truth"
        );
    }
}

#[test]
fn pose_gradient_of_the_pixel_loss_points_back_to_the_truth() {
    let s = scene(TRUE_POSE);
    let k = K.to_tensor(1, Device::Cpu);
    for (axis, step) in [(3usize, 0.08), (3, -0.08), (1, 0.01), (1, -0.01)] {
        let mut pose = TRUE_POSE;
        pose[axis] += step;
        let p = Tensor::from_slice(&pose)
            .view([1, 6])
            .to_kind(Kind::Float)
            .set_requires_grad(true);
        let t = se3::pose_vec_to_matrix(&p).unwrap();
        let rec = reconstruct(&s.source, &s.depth, &t, &k).unwrap();
        let view = SourceView {
            warped: &rec.warped,
            valid: Some(&rec.valid),
            explainability: None,
            identity: None,
        };
        let l = PixelLoss::default().forward(&s.target, &[view]).unwrap();
        let g = Tensor::run_backward(&[&l], &[&p], false, false).remove(0);
        let along = g.double_value(&[0, axis as i64]);
        // Gradient descent moves the perturbed component back: the gradient has the sign of the error.
        assert!(
            along * step > 0.0,
            "axis {axis} step {step}: gradient {along}"
        );
    }
}

#[test]
fn per_pixel_minimum_over_two_true_views_is_near_zero_and_gradient_loss_too() {
    let back = [-0.005, 0.015, 0.0, -0.1, 0.03, -0.5];
    let s1 = scene(TRUE_POSE);
    let s2 = scene(back);
    let k = K.to_tensor(1, Device::Cpu);
    let r1 = reconstruct(&s1.source, &s1.depth, &transform(TRUE_POSE).0, &k).unwrap();
    let r2 = reconstruct(&s2.source, &s2.depth, &transform(back).0, &k).unwrap();
    let views = [
        SourceView {
            warped: &r1.warped,
            valid: Some(&r1.valid),
            explainability: None,
            identity: None,
        },
        SourceView {
            warped: &r2.warped,
            valid: Some(&r2.valid),
            explainability: None,
            identity: None,
        },
    ];
    let min = PixelLoss {
        reduction: SourceReduction::Min,
        ..PixelLoss::default()
    }
    .forward(&s1.target, &views)
    .unwrap();
    assert!(min.double_value(&[]) < 2e-3, "{}", min.double_value(&[]));
    // The other losses agree on the true reconstruction, and see a wrong one.
    let g = gradient_loss(&r1.warped, &s1.target, Some(&r1.valid))
        .unwrap()
        .double_value(&[]);
    let wrong = reconstruct(&s2.source, &s2.depth, &transform(TRUE_POSE).0, &k).unwrap();
    let gw = gradient_loss(&wrong.warped, &s1.target, Some(&wrong.valid))
        .unwrap()
        .double_value(&[]);
    assert!(
        g < 1e-3 && gw > 5.0 * g,
        "gradient loss true {g} wrong {gw}"
    );
    let l1 = photometric_loss(&r1.warped, &s1.target, Some(&r1.valid), 0.0)
        .unwrap()
        .double_value(&[]);
    assert!(l1 < 2e-3, "{l1}");
}
