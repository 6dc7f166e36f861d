use nalgebra::{Matrix4, Vector3};
use proptest::prelude::*;
use tch::{Device, Kind, Tensor};

use super::{mat3_tensor, mat4_tensor, max_abs_diff, values};
use crate::cpu::{self, Image};
use crate::{Intrinsics, reconstruct, se3};

fn f(i: i64) -> f64 {
    f64::from(i32::try_from(i).unwrap())
}

/// An analytic 3-channel texture on world points (smooth: periods of several metres).
fn texture(c: usize, p: &Vector3<f64>) -> f64 {
    let ph = [0.0, 1.3, 2.6][c];
    0.5 + 0.25 * (0.9 * p.x + 0.4 * p.y + ph).sin() + 0.2 * (0.6 * p.y - 0.5 * p.x + 2.0 * ph).cos()
}

/// The world plane `n . X = d`.
struct Plane {
    n: Vector3<f64>,
    d: f64,
}

/// Renders the textured plane into a camera with camera-to-world pose `c2w`: returns the
/// (3, H, W) image and the (1, H, W) depth, exact up to f32 rounding.
fn render(k: &Intrinsics, h: i64, w: i64, c2w: &Matrix4<f64>, plane: &Plane) -> (Image, Image) {
    let r = c2w.fixed_view::<3, 3>(0, 0).into_owned();
    let o: Vector3<f64> = c2w.fixed_view::<3, 1>(0, 3).into_owned();
    let (hu, wu) = (usize::try_from(h).unwrap(), usize::try_from(w).unwrap());
    let mut img = vec![0.0f32; 3 * hu * wu];
    let mut depth = vec![0.0f32; hu * wu];
    for v in 0..h {
        for u in 0..w {
            let ray_c = Vector3::new((f(u) - k.cx) / k.fx, (f(v) - k.cy) / k.fy, 1.0);
            let ray = r * ray_c;
            let s = (plane.d - plane.n.dot(&o)) / plane.n.dot(&ray);
            let p = o + ray * s;
            let i = usize::try_from(v * w + u).unwrap();
            depth[i] = s as f32;
            for c in 0..3 {
                img[c * hu * wu + i] = texture(c, &p) as f32;
            }
        }
    }
    (
        Image::new(3, hu, wu, img).unwrap(),
        Image::new(1, hu, wu, depth).unwrap(),
    )
}

fn tensor(img: &Image) -> Tensor {
    let s = [img.channels, img.height, img.width].map(|d| i64::try_from(d).unwrap());
    Tensor::from_slice(&img.data).view([1, s[0], s[1], s[2]])
}

/// Mean and max absolute error over valid pixels, and the valid fraction.
fn masked_errors(warped: &Tensor, target: &Tensor, valid: &Tensor) -> (f64, f64, f64) {
    let diff = (warped - target).abs() * valid;
    let n = values(&valid.sum(Kind::Double))[0];
    let c = f(warped.size()[1]);
    let mean = values(&diff.sum(Kind::Double))[0] / (n * c);
    let max = values(&diff.max())[0];
    (mean, max, n / f(valid.numel().try_into().unwrap()))
}

const K: Intrinsics = Intrinsics::new(120.0, 120.0, 31.5, 23.5);
const H: i64 = 48;
const W: i64 = 64;

fn scene() -> (Plane, Matrix4<f64>, Matrix4<f64>) {
    let plane = Plane {
        n: Vector3::new(0.15, -0.1, 1.0).normalize(),
        d: 8.0,
    };
    let p_tgt = cpu::pose_vec_to_matrix(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let p_src = cpu::pose_vec_to_matrix(&[0.02, -0.03, 0.01, 0.3, -0.1, 0.5]);
    (plane, p_tgt, p_src)
}

#[test]
fn textured_plane_from_two_known_poses_reconstructs_the_target() {
    let (plane, p_tgt, p_src) = scene();
    let (img_tgt, depth_tgt) = render(&K, H, W, &p_tgt, &plane);
    let (img_src, _) = render(&K, H, W, &p_src, &plane);
    let t_src_tgt = cpu::invert(&p_src) * p_tgt;
    let k = K.to_tensor(1, Device::Cpu);
    let (src, tgt, depth) = (tensor(&img_src), tensor(&img_tgt), tensor(&depth_tgt));
    let t = mat4_tensor(&[t_src_tgt]).to_kind(Kind::Float);
    let rec = reconstruct(&src, &depth, &t, &k).unwrap();
    assert_eq!(rec.warped.kind(), Kind::Float);
    let (mean, max, frac) = masked_errors(&rec.warped, &tgt, &rec.valid);
    eprintln!("textured plane: mean {mean:.3e} max {max:.3e} valid {frac:.3}");
    assert!(frac > 0.8, "valid fraction {frac}");
    assert!(mean < 1e-4 && max < 5e-4, "mean {mean} max {max}");
    // The CPU twin agrees on the same inputs.
    let rc = cpu::reconstruct(&img_src, &depth_tgt, &t_src_tgt, &K).unwrap();
    let warped_cpu: Vec<f64> = rc.warped.data.iter().map(|&x| f64::from(x)).collect();
    assert!(max_abs_diff(&warped_cpu, &values(&rec.warped)) < 1e-5);
    let valid_cpu: Vec<f64> = rc.valid.iter().map(|&b| f64::from(u8::from(b))).collect();
    assert_eq!(valid_cpu, values(&rec.valid));
    // A wrong pose (10 cm off sideways) is an order of magnitude worse: the check can fail.
    let mut wrong = t_src_tgt;
    wrong[(0, 3)] += 0.1;
    let t_wrong = mat4_tensor(&[wrong]).to_kind(Kind::Float);
    let bad = reconstruct(&src, &depth, &t_wrong, &k).unwrap();
    let (bad_mean, _, _) = masked_errors(&bad.warped, &tgt, &bad.valid);
    eprintln!("wrong pose: mean {bad_mean:.3e}");
    assert!(
        bad_mean > 10.0 * mean,
        "wrong pose {bad_mean} vs true {mean}"
    );
}

#[test]
fn forward_translation_moves_a_linear_ramp_by_the_closed_form() {
    // Bilinear sampling is exact on an image that is linear in (u, v), so the warped image is the
    // ramp evaluated at the closed-form source pixel.
    let ramp = |c: i64, u: f64, v: f64| 0.1 * f(c) + 0.01 * u + 0.02 * v;
    let src = Tensor::from_slice(
        &(0..3)
            .flat_map(|c| (0..H).flat_map(move |v| (0..W).map(move |u| ramp(c, f(u), f(v)))))
            .collect::<Vec<f64>>(),
    )
    .view([1, 3, H, W]);
    let k = mat3_tensor(&K.matrix());
    for (z, tz) in [(10.0, 2.0), (10.0, -2.0)] {
        let depth = Tensor::full([1, 1, H, W], z, (Kind::Double, Device::Cpu));
        let mut t = Matrix4::identity();
        t[(2, 3)] = tz;
        let rec = reconstruct(&src, &depth, &mat4_tensor(&[t]), &k).unwrap();
        let (warped, valid) = (values(&rec.warped), values(&rec.valid));
        let n = usize::try_from(H * W).unwrap();
        for v in 0..H {
            for u in 0..W {
                let i = usize::try_from(v * W + u).unwrap();
                let us = K.cx + (f(u) - K.cx) * z / (z + tz);
                let vs = K.cy + (f(v) - K.cy) * z / (z + tz);
                let inside = (0.0..=f(W - 1)).contains(&us) && (0.0..=f(H - 1)).contains(&vs);
                assert_eq!(valid[i], f64::from(u8::from(inside)), "valid at ({u}, {v})");
                // Border padding clamps the coordinates.
                let (uc, vc) = (us.clamp(0.0, f(W - 1)), vs.clamp(0.0, f(H - 1)));
                for c in 0..3 {
                    let got = warped[usize::try_from(c).unwrap() * n + i];
                    assert!((got - ramp(c, uc, vc)).abs() < 1e-12, "({c}, {v}, {u})");
                }
            }
        }
        let frac = valid.iter().sum::<f64>() / f(H * W);
        // Moving back (tz > 0) keeps everything in view; moving forward loses the rim.
        if tz > 0.0 {
            assert_eq!(frac, 1.0);
        } else {
            assert!(frac < 0.8 && frac > 0.5, "{frac}");
        }
    }
}

#[test]
fn batch_items_are_independent() {
    let src = Tensor::rand([2, 3, 12, 16], (Kind::Double, Device::Cpu));
    let depth = Tensor::rand([2, 1, 12, 16], (Kind::Double, Device::Cpu)) * 10.0 + 1.0;
    let k = Intrinsics::new(20.0, 20.0, 7.5, 5.5).to_tensor(2, Device::Cpu);
    let pose = Tensor::from_slice(&[
        0.01, 0.02, -0.01, 0.1, 0.0, 0.2, -0.02, 0.0, 0.03, 0.0, 0.1, -0.1,
    ])
    .view([2, 6]);
    let t = crate::se3::pose_vec_to_matrix(&pose).unwrap();
    let all = reconstruct(&src, &depth, &t, &k).unwrap();
    for i in 0..2 {
        let one = reconstruct(
            &src.narrow(0, i, 1),
            &depth.narrow(0, i, 1),
            &t.narrow(0, i, 1),
            &k.narrow(0, i, 1),
        )
        .unwrap();
        assert!(max_abs_diff(&values(&one.warped), &values(&all.warped.narrow(0, i, 1))) < 1e-12);
        assert_eq!(values(&one.valid), values(&all.valid.narrow(0, i, 1)));
    }
    assert!(max_abs_diff(&values(&all.warped.get(0)), &values(&all.warped.get(1))) > 1e-2);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// The identity pose returns the source image, valid everywhere, for any positive depth.
    #[test]
    fn identity_pose_returns_the_source(
        img in prop::collection::vec(0.0f32..1.0, 2 * 3 * 5 * 7),
        depth in prop::collection::vec(0.11f32..100.0, 2 * 5 * 7),
    ) {
        let src = Tensor::from_slice(&img).view([2, 3, 5, 7]);
        let d = Tensor::from_slice(&depth).view([2, 1, 5, 7]);
        let k = Intrinsics::new(7.0, 6.0, 3.0, 2.0).to_tensor(2, Device::Cpu);
        let t = Tensor::eye(4, (Kind::Float, Device::Cpu)).unsqueeze(0).repeat([2, 1, 1]);
        let rec = reconstruct(&src, &d, &t, &k).unwrap();
        prop_assert!(max_abs_diff(&values(&rec.warped), &values(&src)) < 1e-5);
        prop_assert!(values(&rec.valid).iter().all(|&x| x == 1.0));
    }

    /// The tensor reconstruction equals the nalgebra twin for random images, depths and poses.
    #[test]
    fn tensor_reconstruction_equals_cpu_twin(
        img in prop::collection::vec(0.0f32..1.0, 2 * 6 * 8),
        depth in prop::collection::vec(0.5f32..30.0, 6 * 8),
        pose in prop::array::uniform6(-0.2f64..0.2),
    ) {
        let k = Intrinsics::new(9.0, 8.0, 3.5, 2.5);
        let src_img = Image::new(2, 6, 8, img.clone()).unwrap();
        let depth_img = Image::new(1, 6, 8, depth.clone()).unwrap();
        let t = cpu::pose_vec_to_matrix(&pose);
        let rc = cpu::reconstruct(&src_img, &depth_img, &t, &k).unwrap();
        let src = Tensor::from_slice(&img).view([1, 2, 6, 8]).to_kind(Kind::Double);
        let d = Tensor::from_slice(&depth).view([1, 1, 6, 8]).to_kind(Kind::Double);
        let rec = reconstruct(&src, &d, &mat4_tensor(&[t]), &mat3_tensor(&k.matrix())).unwrap();
        let warped_cpu: Vec<f64> = rc.warped.data.iter().map(|&x| f64::from(x)).collect();
        prop_assert!(max_abs_diff(&warped_cpu, &values(&rec.warped)) < 1e-6);
        let valid_cpu: Vec<f64> = rc.valid.iter().map(|&b| f64::from(u8::from(b))).collect();
        prop_assert_eq!(valid_cpu, values(&rec.valid));
    }
}

/// The README's example, on the CPU: a KITTI camera at the training resolution, sigmoid
/// disparities mapped to depth, a small network-like pose.
#[test]
fn readme_example_runs() -> crate::Result<()> {
    use crate::{MAX_DEPTH, MIN_DEPTH, disp_to_depth};
    let device = Device::Cpu;
    let k = Intrinsics::new(718.856, 718.856, 607.1928, 185.2157).resized(1241, 376, 416, 128)?;
    let src = Tensor::rand([4, 3, 128, 416], (Kind::Float, device));
    let disp = Tensor::rand([4, 1, 128, 416], (Kind::Float, device));
    let depth = disp_to_depth(&disp, MIN_DEPTH, MAX_DEPTH)?;
    let pose = (Tensor::rand([4, 6], (Kind::Float, device)) - 0.5) * 0.02;
    let t_src_tgt = se3::pose_vec_to_matrix(&pose)?;
    let rec = reconstruct(&src, &depth, &t_src_tgt, &k.to_tensor(4, device))?;
    assert_eq!(rec.warped.size(), vec![4, 3, 128, 416]);
    assert_eq!(rec.valid.size(), vec![4, 1, 128, 416]);
    let w = values(&rec.warped);
    assert!(w.iter().all(|x| (0.0..=1.0).contains(x)));
    let frac = values(&rec.valid.mean(Kind::Double))[0];
    assert!(frac > 0.5 && frac <= 1.0, "{frac}");
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Horizontal-flip augmentation: flipping both images and the depth, mirroring `K`
    /// (`cx' = (W - 1) - cx`) and conjugating the pose by `diag(-1, 1, 1)`
    /// (`w' = (wx, -wy, -wz)`, `t' = (-tx, ty, tz)`) flips the reconstruction.
    #[test]
    fn mirrored_intrinsics_and_pose_flip_the_reconstruction(
        pose in prop::array::uniform6(-0.2f64..0.2),
        cx in 3.0f64..9.0,
    ) {
        let (h, w) = (8, 12);
        let k = Intrinsics::new(14.0, 13.0, cx, 3.7);
        let src = Tensor::rand([1, 3, h, w], (Kind::Double, Device::Cpu));
        let depth = Tensor::rand([1, 1, h, w], (Kind::Double, Device::Cpu)) * 10.0 + 1.0;
        let t = se3::pose_vec_to_matrix(&Tensor::from_slice(&pose).view([1, 6])).unwrap();
        let rec = reconstruct(&src, &depth, &t, &mat3_tensor(&k.matrix())).unwrap();
        let m = [pose[0], -pose[1], -pose[2], -pose[3], pose[4], pose[5]];
        let tm = se3::pose_vec_to_matrix(&Tensor::from_slice(&m).view([1, 6])).unwrap();
        let km = mat3_tensor(&k.mirrored(usize::try_from(w).unwrap()).matrix());
        let flip = |x: &Tensor| x.flip([3i64]);
        let recm = reconstruct(&flip(&src), &flip(&depth), &tm, &km).unwrap();
        prop_assert!(max_abs_diff(&values(&recm.warped), &values(&flip(&rec.warped))) < 1e-9);
        prop_assert_eq!(values(&recm.valid), values(&flip(&rec.valid)));
    }
}
