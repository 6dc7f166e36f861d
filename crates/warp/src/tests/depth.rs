use proptest::prelude::*;
use tch::{Device, Kind, Tensor};

use super::{max_abs_diff, t64, values};
use crate::{
    MAX_DEPTH, MIN_DEPTH, MeanOver, WarpError, Window, depth_to_disp, disp_to_depth,
    mean_normalised_depth,
};

#[test]
fn disp_to_depth_end_points_and_midpoint() {
    let s = t64(&[0.0, 1.0, 0.5], &[3]);
    let d = values(&disp_to_depth(&s, MIN_DEPTH, MAX_DEPTH).unwrap());
    let mid = 1.0 / (0.01 + (10.0 - 0.01) * 0.5);
    assert!(max_abs_diff(&d, &[100.0, 0.1, mid]) < 1e-12, "{d:?}");
}

#[test]
fn disp_to_depth_rejects_bad_ranges_and_integer_input() {
    let s = t64(&[0.5], &[1]);
    assert!(matches!(
        disp_to_depth(&s, 0.0, 100.0),
        Err(WarpError::InvalidValue {
            arg: "min_depth",
            ..
        })
    ));
    assert!(matches!(
        disp_to_depth(&s, 10.0, 1.0),
        Err(WarpError::InvalidValue {
            arg: "max_depth",
            ..
        })
    ));
    let i = Tensor::ones([2], (Kind::Int64, Device::Cpu));
    assert!(matches!(
        disp_to_depth(&i, MIN_DEPTH, MAX_DEPTH),
        Err(WarpError::Kind { arg: "disp", .. })
    ));
}

#[test]
fn mean_normalised_depth_known_answer_and_errors() {
    // Two images of two pixels: s = (0, 1) and (1, 1), so x = (0.01, 10) and (10, 10).
    let s = t64(&[0.0, 1.0, 1.0, 1.0], &[2, 1, 1, 2]);
    let per_image =
        values(&mean_normalised_depth(&s, MIN_DEPTH, MAX_DEPTH, 2.0, MeanOver::Image).unwrap());
    // Means 5.005 and 10: depth = 2 m / x.
    let want = [2.0 * 5.005 / 0.01, 2.0 * 5.005 / 10.0, 2.0, 2.0];
    assert!(
        max_abs_diff(&per_image, &want) < 1e-9,
        "{per_image:?} vs {want:?}"
    );
    let batch =
        values(&mean_normalised_depth(&s, MIN_DEPTH, MAX_DEPTH, 2.0, MeanOver::Batch).unwrap());
    // One mean, 7.5025, for both images: the second image stays 1000x nearer than the first's far pixel.
    let m = (0.01 + 10.0 + 10.0 + 10.0) / 4.0;
    let want = [
        2.0 * m / 0.01,
        2.0 * m / 10.0,
        2.0 * m / 10.0,
        2.0 * m / 10.0,
    ];
    assert!(max_abs_diff(&batch, &want) < 1e-9, "{batch:?} vs {want:?}");
    // Groups of one image are the per-image means, one group of two the batch mean.
    for (over, want) in [
        (MeanOver::Groups(1), &per_image),
        (MeanOver::Groups(2), &batch),
    ] {
        let got = values(&mean_normalised_depth(&s, MIN_DEPTH, MAX_DEPTH, 2.0, over).unwrap());
        assert!(max_abs_diff(&got, want) < 1e-12, "{over:?}: {got:?}");
    }
    // Four images in two snippets of two: each snippet has its own mean.
    let s4 = t64(&[0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0], &[4, 1, 1, 2]);
    let g = values(
        &mean_normalised_depth(&s4, MIN_DEPTH, MAX_DEPTH, 2.0, MeanOver::Groups(2)).unwrap(),
    );
    assert!(
        max_abs_diff(&g[..4], &batch) < 1e-12 && max_abs_diff(&g[4..], &[2.0; 4]) < 1e-12,
        "{g:?}"
    );
    for bad in [0, 3] {
        assert!(matches!(
            mean_normalised_depth(&s4, MIN_DEPTH, MAX_DEPTH, 2.0, MeanOver::Groups(bad)),
            Err(WarpError::Shape { arg: "disp", .. })
        ));
    }
    assert!(matches!(
        mean_normalised_depth(&s, MIN_DEPTH, MAX_DEPTH, 0.0, MeanOver::Batch),
        Err(WarpError::InvalidValue {
            arg: "mean_depth",
            ..
        })
    ));
    assert!(matches!(
        mean_normalised_depth(
            &t64(&[0.5], &[1]),
            MIN_DEPTH,
            MAX_DEPTH,
            1.0,
            MeanOver::Image
        ),
        Err(WarpError::Shape { arg: "disp", .. })
    ));
}

#[test]
fn window_mean_known_answer_pixels_and_errors() {
    // The road window of a 64x192 frame: rows 48..64, columns 48..144; of 4x4: row 3, columns 1..3.
    assert_eq!(Window::ROAD.pixels(64, 192).unwrap(), (48, 16, 48, 96));
    assert_eq!(Window::ROAD.pixels(4, 4).unwrap(), (3, 1, 1, 2));
    // A window thinner than a pixel still holds one row and one column.
    let thin = Window {
        top: 0.5,
        bottom: 0.5001,
        left: 0.0,
        right: 0.001,
    };
    assert_eq!(thin.pixels(10, 10).unwrap(), (5, 1, 0, 1));
    for bad in [
        Window {
            top: 0.6,
            bottom: 0.5,
            ..Window::ROAD
        },
        Window {
            top: -0.1,
            ..Window::ROAD
        },
        Window {
            right: 1.5,
            ..Window::ROAD
        },
        Window {
            left: f64::NAN,
            ..Window::ROAD
        },
    ] {
        assert!(
            matches!(bad.pixels(8, 8), Err(WarpError::InvalidValue { .. })),
            "{bad:?}"
        );
    }
    // Four 4x4 images in two groups of two: each group's mean is over row 3, columns 1..3 of its
    // two images (four pixels), computed here by hand from x = 0.01 + 9.99 s.
    let s: Vec<f64> = (0..64).map(|i| ((i * 37) % 64) as f64 / 63.0).collect();
    let x: Vec<f64> = s.iter().map(|v| 0.01 + (10.0 - 0.01) * v).collect();
    let over = MeanOver::GroupsWindow {
        n: 2,
        window: Window::ROAD,
    };
    let got = values(
        &mean_normalised_depth(&t64(&s, &[4, 1, 4, 4]), MIN_DEPTH, MAX_DEPTH, 2.0, over).unwrap(),
    );
    for g in 0..2 {
        let mut sum = 0.0;
        for img in 2 * g..2 * g + 2 {
            for col in 1..3 {
                sum += x[img * 16 + 3 * 4 + col];
            }
        }
        let m = sum / 4.0;
        for i in 32 * g..32 * g + 32 {
            assert!(
                (got[i] - 2.0 * m / x[i]).abs() < 1e-9 * got[i].abs().max(1.0),
                "{i}: {}",
                got[i]
            );
        }
    }
    // A batch that is not whole groups, and a bad window, are refused.
    let odd = MeanOver::GroupsWindow {
        n: 3,
        window: Window::ROAD,
    };
    assert!(matches!(
        mean_normalised_depth(&t64(&s, &[4, 1, 4, 4]), MIN_DEPTH, MAX_DEPTH, 2.0, odd),
        Err(WarpError::Shape { arg: "disp", .. })
    ));
    let bad = MeanOver::GroupsWindow {
        n: 2,
        window: Window {
            top: 1.0,
            ..Window::ROAD
        },
    };
    assert!(matches!(
        mean_normalised_depth(&t64(&s, &[4, 1, 4, 4]), MIN_DEPTH, MAX_DEPTH, 2.0, bad),
        Err(WarpError::InvalidValue {
            arg: "window.top",
            ..
        })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn depth_is_monotone_in_range_and_inverts(s in prop::collection::vec(0.0f64..=1.0, 8)) {
        let mut s = s;
        s.sort_by(f64::total_cmp);
        let d = values(&disp_to_depth(&t64(&s, &[8]), MIN_DEPTH, MAX_DEPTH).unwrap());
        prop_assert!(d.windows(2).all(|w| w[1] <= w[0]));
        prop_assert!(d.iter().all(|&x| (MIN_DEPTH - 1e-12..=MAX_DEPTH + 1e-9).contains(&x)));
        let back = values(&depth_to_disp(&t64(&d, &[8]), MIN_DEPTH, MAX_DEPTH).unwrap());
        prop_assert!(max_abs_diff(&back, &s) < 1e-12);
    }

    #[test]
    fn mean_normalised_depth_ignores_the_disparity_level(
        s in prop::collection::vec(0.05f64..=0.95, 12),
        c in 0.05f64..10.0,
        k in 0.3f64..1.0,
    ) {
        // Two images of 2x3 pixels. Image mode: every image has harmonic mean c. Batch mode: the
        // batch has. Both: multiplying every inverse depth by k (x -> k x, a lower disparity
        // level) changes nothing.
        let (lo, hi) = (1.0 / MAX_DEPTH, 1.0 / MIN_DEPTH);
        let scaled: Vec<f64> = s.iter().map(|v| ((lo + (hi - lo) * v) * k - lo) / (hi - lo)).collect();
        let harmonic = |d: &[f64]| d.len() as f64 / d.iter().map(|v| 1.0 / v).sum::<f64>();
        // The road window of a 2x3 image is its second row (columns 0..3).
        let road = MeanOver::GroupsWindow { n: 2, window: Window::ROAD };
        for over in [MeanOver::Image, MeanOver::Batch, MeanOver::Groups(1), MeanOver::Groups(2), road] {
            let run = |s: &[f64]| values(&mean_normalised_depth(&t64(s, &[2, 1, 2, 3]), MIN_DEPTH, MAX_DEPTH, c, over).unwrap());
            let d = run(&s);
            match over {
                MeanOver::Image | MeanOver::Groups(1) => for img in d.chunks(6) {
                    prop_assert!((harmonic(img) - c).abs() < 1e-9 * c);
                },
                MeanOver::GroupsWindow { .. } => {
                    let window: Vec<f64> = d.chunks(3).skip(1).step_by(2).flatten().copied().collect();
                    prop_assert!((harmonic(&window) - c).abs() < 1e-9 * c);
                }
                _ => prop_assert!((harmonic(&d) - c).abs() < 1e-9 * c),
            }
            let d2 = run(&scaled);
            prop_assert!(max_abs_diff(&d, &d2) < 1e-7 * c.max(1.0));
        }
    }
}
