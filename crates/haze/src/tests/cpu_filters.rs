//! O(1) CPU filters against brute force.

use super::{brute_window, max_abs_diff, random_plane, random_rgb};
use crate::Plane;
use crate::cpu;
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn min_max_filters_equal_brute_force(w in 1usize..23, h in 1usize..19, r in 0usize..7, seed in 0u64..1000) {
        let p = random_plane(w, h, -1.0, 1.0, seed);
        let min_b = brute_window(&p, r, |v| v.iter().copied().fold(f32::INFINITY, f32::min));
        let max_b = brute_window(&p, r, |v| v.iter().copied().fold(f32::NEG_INFINITY, f32::max));
        let (mn, mx) = (cpu::min_filter(&p, r), cpu::max_filter(&p, r));
        prop_assert_eq!(mn.data(), &min_b[..]);
        prop_assert_eq!(mx.data(), &max_b[..]);
    }

    #[test]
    fn box_mean_equals_brute_force(w in 1usize..23, h in 1usize..19, r in 0usize..9, seed in 0u64..1000) {
        let p = random_plane(w, h, 0.0, 1.0, seed);
        let b = brute_window(&p, r, |v| v.iter().sum::<f32>() / v.len() as f32);
        prop_assert!(max_abs_diff(cpu::box_mean(&p, r).data(), &b) < 1e-5);
    }

    #[test]
    fn guided_gray_equals_brute_force(w in 2usize..20, h in 2usize..16, r in 1usize..5, seed in 0u64..1000) {
        let g = random_plane(w, h, 0.0, 1.0, seed);
        let p = random_plane(w, h, 0.0, 1.0, seed + 7);
        let eps = 1e-2f32;
        // brute force in f64 from the definition
        let n = w * h;
        let mean = |v: &[f64]| -> Vec<f64> {
            (0..n).map(|k| {
                let (x, y) = (k % w, k / w);
                let (mut s, mut c) = (0.0, 0.0);
                for yy in y.saturating_sub(r)..=(y + r).min(h - 1) {
                    for xx in x.saturating_sub(r)..=(x + r).min(w - 1) { s += v[yy * w + xx]; c += 1.0; }
                }
                s / c
            }).collect()
        };
        let gi: Vec<f64> = g.data().iter().map(|&v| f64::from(v)).collect();
        let pi: Vec<f64> = p.data().iter().map(|&v| f64::from(v)).collect();
        let mi = mean(&gi);
        let mp = mean(&pi);
        let mii = mean(&gi.iter().map(|v| v * v).collect::<Vec<_>>());
        let mip = mean(&gi.iter().zip(&pi).map(|(a, b)| a * b).collect::<Vec<_>>());
        let a: Vec<f64> = (0..n).map(|k| (mip[k] - mi[k] * mp[k]) / (mii[k] - mi[k] * mi[k] + f64::from(eps))).collect();
        let b: Vec<f64> = (0..n).map(|k| mp[k] - a[k] * mi[k]).collect();
        let ma = mean(&a);
        let mb = mean(&b);
        let q: Vec<f32> = (0..n).map(|k| (ma[k] * gi[k] + mb[k]) as f32).collect();
        let fast = cpu::guided_filter_gray(&g, &p, r, eps).unwrap();
        prop_assert!(max_abs_diff(fast.data(), &q) < 2e-4, "diff {}", max_abs_diff(fast.data(), &q));
    }

    #[test]
    fn dark_channel_equals_brute_force(w in 1usize..25, h in 1usize..20, half in 0usize..8, seed in 0u64..1000) {
        let img = random_rgb(w, h, seed);
        let minc: Vec<f32> = (0..w * h).map(|i| img.channel(0)[i].min(img.channel(1)[i]).min(img.channel(2)[i])).collect();
        let b = brute_window(&Plane::new(w, h, minc).unwrap(), half, |v| v.iter().copied().fold(f32::INFINITY, f32::min));
        let dk = cpu::dark_channel(&img, 2 * half + 1).unwrap();
        prop_assert_eq!(dk.data(), &b[..]);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn top_n_equals_a_stable_sort(len in 1usize..3000, levels in 1u32..40, n in 1usize..200, seed in 0u64..1000) {
        // few distinct levels: many ties, as on dark-channel plateaus
        let p = random_plane(len, 1, 0.0, 1.0, seed);
        let key: Vec<f32> = p.data().iter().map(|&v| (v * levels as f32).floor() / levels as f32).collect();
        let mut all: Vec<usize> = (0..len).collect();
        all.sort_by(|a, b| key[*b].total_cmp(&key[*a]));
        let n = n.min(len);
        prop_assert_eq!(crate::cpu::airlight::top_n_indices(&key, n), all[..n].to_vec());
        // rising keys defeat the heap: the histogram path must give the same answer
        let rising: Vec<f32> = (0..len).map(|i| (i / 3) as f32).collect();
        let mut all: Vec<usize> = (0..len).collect();
        all.sort_by(|a, b| rising[*b].total_cmp(&rising[*a]));
        prop_assert_eq!(crate::cpu::airlight::top_n_indices(&rising, n), all[..n].to_vec());
    }
}

#[test]
fn constant_guide_gives_box_of_box() {
    // With a constant guide var = cov = 0, so a = 0, b = mean(p), q = mean(b) = box(box(p)).
    let p = random_plane(31, 17, 0.0, 1.0, 3);
    let g = Plane::filled(31, 17, 0.4).unwrap();
    let q = cpu::guided_filter_gray(&g, &p, 3, 1e-3).unwrap();
    let bb = cpu::box_mean(&cpu::box_mean(&p, 3), 3);
    assert!(max_abs_diff(q.data(), bb.data()) < 1e-5);
    let gc = crate::PlanarRgb::filled(31, 17, [0.2, 0.5, 0.9]).unwrap();
    let qc = cpu::guided_filter_color(&gc, &p, 3, 1e-3).unwrap();
    assert!(max_abs_diff(qc.data(), bb.data()) < 1e-5);
    // and it is a true smoothing: not the input itself
    assert!(max_abs_diff(q.data(), p.data()) > 0.1);
}

#[test]
fn guided_filter_preserves_edges_of_the_guide() {
    // p = guide (a step edge): q reproduces the step (a ~ 1 for var >> eps) much better than a box.
    let g = Plane::from_fn(40, 10, |x, _| if x < 20 { 0.1 } else { 0.9 }).unwrap();
    let q = cpu::guided_filter_gray(&g, &g, 4, 1e-4).unwrap();
    let bx = cpu::box_mean(&g, 4);
    let err_q = max_abs_diff(q.data(), g.data());
    let err_b = max_abs_diff(bx.data(), g.data());
    assert!(err_q < 0.01, "guided error {err_q}");
    assert!(err_b > 0.3, "box error {err_b}");
}

#[test]
fn colour_guide_solve_matches_nalgebra_free_identity() {
    // S x = c with a known SPD matrix.
    let s = [2.0f32, 0.3, 0.1, 1.5, 0.2, 1.0];
    let x = [0.5f32, -1.0, 2.0];
    let c = [
        s[0] * x[0] + s[1] * x[1] + s[2] * x[2],
        s[1] * x[0] + s[3] * x[1] + s[4] * x[2],
        s[2] * x[0] + s[4] * x[1] + s[5] * x[2],
    ];
    let got = cpu::guided::solve_sym3(s, c);
    for i in 0..3 {
        assert!((got[i] - x[i]).abs() < 1e-5);
    }
}

#[test]
fn bad_patch_and_eps_are_errors() {
    let img = random_rgb(8, 8, 1);
    assert!(matches!(
        cpu::dark_channel(&img, 4),
        Err(crate::HazeError::InvalidParam { name: "patch", .. })
    ));
    let p = random_plane(8, 8, 0.0, 1.0, 1);
    assert!(matches!(
        cpu::guided_filter_gray(&p, &p, 2, 0.0),
        Err(crate::HazeError::InvalidParam { name: "eps", .. })
    ));
    let q = random_plane(9, 8, 0.0, 1.0, 1);
    assert!(matches!(
        cpu::guided_filter_gray(&p, &q, 2, 1e-3),
        Err(crate::HazeError::SizeMismatch { arg: "src", .. })
    ));
}
