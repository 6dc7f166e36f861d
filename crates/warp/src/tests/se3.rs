use approx::assert_relative_eq;
use nalgebra::{Matrix3, Rotation3, Vector3};
use proptest::prelude::*;
use tch::{Kind, Tensor};

use super::{mat3, mat4, mat4_tensor, max_abs_diff, t64, values};
use crate::{cpu, se3};

/// Axis-angle vectors with |w| below `max_angle`, at scales from 1e-7 to 1 rad.
fn axis_angle(max_angle: f64) -> impl Strategy<Value = [f64; 3]> {
    (
        prop::array::uniform3(-1.0f64..1.0),
        prop::sample::select(vec![1e-7, 1e-4, 1e-2, 0.3, 1.0, max_angle]),
    )
        .prop_filter_map("norm", move |(v, s)| {
            let n = Vector3::from(v).norm();
            (n > 1e-3 && n <= 1.0).then(|| {
                let w = Vector3::from(v) * (s.min(max_angle) * n);
                [w.x, w.y, w.z]
            })
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn rodrigues_is_orthonormal_and_matches_nalgebra(w in axis_angle(3.1)) {
        let wt = t64(&w, &[1, 3]);
        let r = mat3(&se3::axis_angle_to_matrix(&wt).unwrap(), 0);
        let reference = *Rotation3::new(Vector3::from(w)).matrix();
        prop_assert!((r - reference).abs().max() < 1e-12, "{r} vs {reference}");
        prop_assert!((r.transpose() * r - Matrix3::identity()).abs().max() < 1e-12);
        prop_assert!((r.determinant() - 1.0).abs() < 1e-12);
        let rc = cpu::rodrigues(&Vector3::from(w));
        prop_assert!((rc - reference).abs().max() < 1e-12);
        // f32 stays orthonormal to f32 precision.
        let r32 = mat3(&se3::axis_angle_to_matrix(&wt.to_kind(Kind::Float)).unwrap(), 0);
        prop_assert!((r32.transpose() * r32 - Matrix3::identity()).abs().max() < 1e-6);
        prop_assert!((r32 - reference).abs().max() < 1e-6);
    }

    #[test]
    fn pose_vec_round_trip(w in axis_angle(3.0), t in prop::array::uniform3(-5.0f64..5.0)) {
        let p = [w[0], w[1], w[2], t[0], t[1], t[2]];
        let m = se3::pose_vec_to_matrix(&t64(&p, &[1, 6])).unwrap();
        let back = values(&se3::matrix_to_pose_vec(&m).unwrap());
        prop_assert!(max_abs_diff(&back, &p) < 1e-10, "{back:?} vs {p:?}");
        let mc = cpu::pose_vec_to_matrix(&p);
        prop_assert!((mc - mat4(&m, 0)).abs().max() < 1e-12);
        prop_assert!(max_abs_diff(&cpu::matrix_to_pose_vec(&mc), &p) < 1e-10);
        let iso = cpu::pose_vec_to_isometry(&p);
        prop_assert!((iso.to_homogeneous() - mc).abs().max() < 1e-12);
        prop_assert!(max_abs_diff(&cpu::isometry_to_pose_vec(&iso), &p) < 1e-10);
    }

    #[test]
    fn log_near_pi_recovers_the_rotation(
        v in prop::array::uniform3(-1.0f64..1.0),
        angle in 3.0f64..std::f64::consts::PI,
    ) {
        let n = Vector3::from(v).norm();
        prop_assume!(n > 1e-2);
        let w = Vector3::from(v) * (angle / n);
        let r = *Rotation3::new(w).matrix();
        let rt = super::mat3_tensor(&r);
        let back = values(&se3::rotation_to_axis_angle(&rt).unwrap());
        let back = Vector3::new(back[0], back[1], back[2]);
        prop_assert!((back.norm() - angle).abs() < 1e-9);
        prop_assert!((*Rotation3::new(back).matrix() - r).abs().max() < 1e-9);
        let bc = cpu::rotation_log(&r);
        prop_assert!((bc - back).abs().max() < 1e-9);
    }

    #[test]
    fn invert_and_compose_match_nalgebra(
        w1 in axis_angle(3.0), w2 in axis_angle(3.0),
        t1 in prop::array::uniform3(-5.0f64..5.0), t2 in prop::array::uniform3(-5.0f64..5.0),
    ) {
        let a = cpu::pose_vec_to_matrix(&[w1[0], w1[1], w1[2], t1[0], t1[1], t1[2]]);
        let b = cpu::pose_vec_to_matrix(&[w2[0], w2[1], w2[2], t2[0], t2[1], t2[2]]);
        let at = mat4_tensor(&[a, b]);
        let bt = mat4_tensor(&[b, a]);
        let c = se3::compose(&at, &bt).unwrap();
        prop_assert!((mat4(&c, 0) - a * b).abs().max() < 1e-12);
        prop_assert!((mat4(&c, 1) - b * a).abs().max() < 1e-12);
        let inv = se3::invert(&at).unwrap();
        let reference = a.try_inverse().unwrap();
        prop_assert!((mat4(&inv, 0) - reference).abs().max() < 1e-10);
        prop_assert!((cpu::invert(&a) - reference).abs().max() < 1e-10);
        let id = se3::compose(&at, &inv).unwrap();
        prop_assert!((mat4(&id, 1) - nalgebra::Matrix4::identity()).abs().max() < 1e-12);
    }

    #[test]
    fn euler_matches_elementary_rotations(a in prop::array::uniform3(-3.1f64..3.1)) {
        let (rz, ry, rx) = (a[0], a[1], a[2]);
        let reference = Rotation3::from_axis_angle(&Vector3::x_axis(), rx)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), ry)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), rz);
        let m = mat3(&se3::euler_zyx_to_matrix(&t64(&a, &[1, 3])).unwrap(), 0);
        prop_assert!((m - reference.matrix()).abs().max() < 1e-12);
        prop_assert!((cpu::euler_zyx_to_matrix(rz, ry, rx) - reference.matrix()).abs().max() < 1e-12);
        // SfMLearner's pose vector: [tx, ty, tz, rx, ry, rz].
        let p = t64(&[1.0, 2.0, 3.0, rx, ry, rz], &[1, 6]);
        let t = mat4(&se3::sfmlearner_pose_vec_to_matrix(&p).unwrap(), 0);
        prop_assert!((t.fixed_view::<3, 3>(0, 0) - reference.matrix()).abs().max() < 1e-12);
        prop_assert!((t[(0, 3)], t[(1, 3)], t[(2, 3)], t[(3, 3)]) == (1.0, 2.0, 3.0, 1.0));
    }
}

#[test]
fn euler_known_answer() {
    // rz = 90 deg maps x to y.
    let m = mat3(
        &se3::euler_zyx_to_matrix(&t64(&[std::f64::consts::FRAC_PI_2, 0.0, 0.0], &[1, 3])).unwrap(),
        0,
    );
    let expected = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    assert!((m - expected).abs().max() < 1e-15, "{m}");
    // Order matters: Rx(a) Rz(b) differs from Rz(b) Rx(a).
    let m = cpu::euler_zyx_to_matrix(0.3, 0.0, 0.5);
    let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), 0.5);
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3);
    assert!((m - (rx * rz).matrix()).abs().max() < 1e-15);
    assert!((m - (rz * rx).matrix()).abs().max() > 1e-2);
}

#[test]
fn zero_rotation_is_identity_with_unit_generators() {
    let w = Tensor::zeros([1, 3], (Kind::Double, tch::Device::Cpu)).set_requires_grad(true);
    let r = se3::axis_angle_to_matrix(&w).unwrap();
    assert_eq!(mat3(&r, 0), Matrix3::identity());
    // dR/dw at 0 is the generator: d(R21 - R12)/dwx = 2, d(R02 - R20)/dwy = 2, d(R10 - R01)/dwz = 2.
    let r0 = r.get(0);
    let e = |i: i64, j: i64| r0.get(i).get(j);
    let f = (e(2, 1) - e(1, 2)) + (e(0, 2) - e(2, 0)) * 10.0 + (e(1, 0) - e(0, 1)) * 100.0;
    f.backward();
    let g = values(&w.grad());
    assert!(max_abs_diff(&g, &[2.0, 20.0, 200.0]) < 1e-12, "{g:?}");
    // The inverse map is finite and exact at the identity too.
    let back = values(&se3::rotation_to_axis_angle(&r.detach()).unwrap());
    assert_eq!(back, vec![0.0, 0.0, 0.0]);
}

#[test]
fn small_angles_match_nalgebra_on_both_sides_of_the_branch() {
    let threshold = se3::SMALL_ANGLE_SQ.sqrt();
    for scale in [0.5, 0.999, 1.001, 2.0] {
        let w = Vector3::new(0.6, -0.8, 0.0) * (threshold * scale);
        let r = mat3(
            &se3::axis_angle_to_matrix(&t64(w.as_slice(), &[1, 3])).unwrap(),
            0,
        );
        assert_relative_eq!(r, *Rotation3::new(w).matrix(), epsilon = 1e-15);
        let back = cpu::rotation_log(&r);
        assert_relative_eq!(back, w, epsilon = 1e-15);
    }
}

#[test]
fn batched_matches_per_item() {
    let p = Tensor::from_slice(&[
        0.1, -0.2, 0.3, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, -1.0, 0.5, 0.25,
    ])
    .view([2, 6]);
    let m = se3::pose_vec_to_matrix(&p).unwrap();
    for i in 0..2 {
        let one = se3::pose_vec_to_matrix(&p.narrow(0, i, 1)).unwrap();
        assert_eq!(mat4(&m, i), mat4(&one, 0));
    }
    assert_eq!(mat4(&m, 1)[(0, 0)], 1.0);
    assert_eq!(mat4(&m, 1)[(0, 3)], -1.0);
}

/// `log(exp(w)) = w` locally, so its Jacobian is the identity: autograd through both maps
/// returns ones for the sum, in every branch (small, generic, near pi) and in f32 and f64.
#[test]
fn log_of_exp_has_identity_jacobian() {
    let w = [
        [1e-6, -2e-6, 3e-6],
        [0.3, -0.2, 0.1],
        [1.2, 0.5, -0.7],
        [0.0, 0.0, 3.1],
        [1.7, -1.9, 1.6],
    ];
    for kind in [Kind::Double, Kind::Float] {
        for wi in w {
            let p = [wi[0], wi[1], wi[2], 0.5, -0.25, 2.0];
            let x = t64(&p, &[1, 6]).to_kind(kind).set_requires_grad(true);
            let back = se3::matrix_to_pose_vec(&se3::pose_vec_to_matrix(&x).unwrap()).unwrap();
            back.sum(kind).backward();
            let g = values(&x.grad());
            let tol = if kind == Kind::Double { 1e-8 } else { 2e-2 };
            assert!(max_abs_diff(&g, &[1.0; 6]) < tol, "{kind:?} {wi:?}: {g:?}");
        }
    }
}
