//! Eq. 2 both ways, transmission and ray distance.

use super::{max_abs_diff, random_plane, random_rgb};
use crate::Plane;
use crate::cpu;
use proptest::prelude::*;

fn kitti_k() -> fogvo_warp::Intrinsics {
    fogvo_warp::Intrinsics::new(721.5377, 721.5377, 609.5593, 172.854)
}

#[test]
fn forward_then_inverse_round_trips() {
    let j = random_rgb(37, 21, 11);
    let t = random_plane(37, 21, 0.1, 1.0, 12);
    let a = [0.8, 0.85, 0.9];
    let i = cpu::hazy_from_clear(&j, &t, a).unwrap();
    let back = cpu::clear_from_hazy(&i, &t, a, crate::T0_MIN as f32).unwrap();
    assert!(max_abs_diff(back.data(), j.data()) < 1e-5);
    // below t0 the inverse is clamped: t = 0.05 < 0.1 recovers J only partially
    let t_small = Plane::filled(37, 21, 0.05).unwrap();
    let i2 = cpu::hazy_from_clear(&j, &t_small, a).unwrap();
    let back2 = cpu::clear_from_hazy(&i2, &t_small, a, 0.1).unwrap();
    let expect = (i2.data()[0] - a[0]) / 0.1 + a[0];
    assert!((back2.data()[0] - expect).abs() < 1e-6);
}

#[test]
fn hazy_is_airlight_at_zero_transmission_and_clear_at_one() {
    let j = random_rgb(9, 7, 2);
    let a = [0.7, 0.75, 0.8];
    let i0 = cpu::hazy_from_clear(&j, &Plane::filled(9, 7, 0.0).unwrap(), a).unwrap();
    for c in 0..3 {
        assert!(i0.channel(c).iter().all(|&v| (v - a[c]).abs() < 1e-7));
    }
    let i1 = cpu::hazy_from_clear(&j, &Plane::filled(9, 7, 1.0).unwrap(), a).unwrap();
    assert_eq!(i1.data(), j.data());
}

#[test]
fn ray_distance_known_values() {
    let k = kitti_k();
    let d = Plane::filled(1242, 375, 10.0).unwrap();
    let l = cpu::ray_distance(&d, &k);
    // at the principal point's pixel (609.5593 is not integer: take u=610, v=173)
    let (u, v) = (610usize, 173usize);
    let expect = 10.0
        * ((721.5377f64).powi(2) + (u as f64 - 609.5593).powi(2) + (v as f64 - 172.854).powi(2))
            .sqrt()
        / 721.5377;
    assert!((f64::from(l.get(u, v).unwrap()) - expect).abs() < 1e-4);
    // corner: longer ray
    let corner =
        10.0 * ((721.5377f64).powi(2) + 609.5593f64.powi(2) + 172.854f64.powi(2)).sqrt() / 721.5377;
    assert!((f64::from(l.get(0, 0).unwrap()) - corner).abs() < 1e-3);
    assert!(l.get(0, 0).unwrap() > l.get(u, v).unwrap());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn transmission_is_one_at_zero_and_decreases(l1 in 0.0f32..200.0, dl in 0.01f32..100.0, beta in 0.001f32..0.05, db in 0.001f32..0.05) {
        let d = Plane::new(3, 1, vec![0.0, l1, l1 + dl]).unwrap();
        let t = cpu::transmission_from_distance(&d, beta).unwrap();
        prop_assert_eq!(t.data()[0], 1.0);
        prop_assert!(t.data()[2] < t.data()[1]);
        prop_assert!((t.data()[1] - (-beta * l1).exp()).abs() < 1e-6);
        let t2 = cpu::transmission_from_distance(&d, beta + db).unwrap();
        prop_assert!(t2.data()[2] < t.data()[2]);
        prop_assert!(t2.data()[1] <= t.data()[1]);
    }

    #[test]
    fn fast_exp_matches_std(x in -90.0f32..0.0) {
        let a = crate::synth::fast_exp(x);
        let b = x.exp();
        // fast_exp's 2.6e-7 bound against the exact exp, plus one ulp (1.2e-7) of the f32 `exp`.
        prop_assert!((a - b).abs() <= 4e-7 * b + 1e-37, "x {x}: {a} vs {b}");
    }
}

#[test]
fn negative_beta_is_an_error() {
    let d = Plane::filled(2, 2, 1.0).unwrap();
    assert!(matches!(
        cpu::transmission_from_distance(&d, -0.1),
        Err(crate::HazeError::InvalidParam { name: "beta", .. })
    ));
}
