//! Fog synthesis, airlight recovery, dark channel prior, illumination, depth completion.

use super::{max_abs_diff, random_rgb, scene_with_sky};
use crate::{
    Airlight, AirlightMethod, FogParams, Guide, IlluminationChange, Plane, Refine, cpu,
    synthesize_fog,
};

#[test]
fn beta_zero_gives_the_clear_image() {
    let (j, d, k) = scene_with_sky(96, 48, 12, 1);
    for refine in [
        None,
        Some(Refine::default()),
        Some(Refine {
            guide: Guide::Gray,
            ..Refine::default()
        }),
    ] {
        let p = FogParams {
            beta: 0.0,
            refine,
            ..FogParams::dense()
        };
        let f = synthesize_fog(&j, &d, &k, &p).unwrap();
        assert!(
            max_abs_diff(f.foggy.data(), j.data()) < 1e-5,
            "refine {refine:?}"
        );
        assert!(
            f.transmission
                .data()
                .iter()
                .all(|&t| (t - 1.0).abs() < 1e-5)
        );
    }
}

#[test]
fn fog_follows_equation_2_and_is_denser_far_and_with_beta() {
    let (j, d, k) = scene_with_sky(128, 64, 16, 2);
    let a = [0.8, 0.82, 0.85];
    let p = FogParams {
        airlight: Airlight::Fixed(a),
        refine: None,
        ..FogParams::new(0.02)
    };
    let f = synthesize_fog(&j, &d, &k, &p).unwrap();
    // unrefined: t = exp(-beta l) exactly, I = J t + A (1 - t)
    let l = cpu::ray_distance(&d, &k);
    let t = cpu::transmission_from_distance(&l, 0.02).unwrap();
    assert!(max_abs_diff(f.transmission.data(), t.data()) < 1e-6);
    let i = cpu::hazy_from_clear(&j, &t, a).unwrap();
    assert!(max_abs_diff(f.foggy.data(), i.data()) < 1e-6);
    // sky (infinite depth) is pure airlight
    assert_eq!(f.foggy.get(5, 3).unwrap(), a);
    // transmission decreases with distance (bottom rows are near) and with beta
    assert!(f.transmission.get(64, 63).unwrap() > f.transmission.get(64, 20).unwrap());
    let f2 = synthesize_fog(&j, &d, &k, &FogParams { beta: 0.04, ..p }).unwrap();
    assert!(f2.transmission.get(64, 40).unwrap() < f.transmission.get(64, 40).unwrap());
}

#[test]
fn airlight_is_recovered_within_two_percent() {
    let (j, d, k) = scene_with_sky(320, 120, 30, 3);
    let a = [0.78, 0.8, 0.83];
    let foggy = synthesize_fog(
        &j,
        &d,
        &k,
        &FogParams {
            airlight: Airlight::Fixed(a),
            ..FogParams::dense()
        },
    )
    .unwrap()
    .foggy;
    for m in [AirlightMethod::He, AirlightMethod::Median] {
        let est = cpu::estimate_airlight(&foggy, m, 15).unwrap();
        for c in 0..3 {
            let rel = (est[c] - a[c]).abs() / a[c];
            assert!(rel < 0.02, "{m}: channel {c}: {} vs {}", est[c], a[c]);
        }
    }
}

#[test]
fn median_airlight_ignores_a_few_bright_outliers_that_he_picks() {
    // Bright-dark-channel region of gray 0.6 and a single white lamp inside it: He takes the lamp.
    let mut img = crate::PlanarRgb::filled(200, 100, [0.05, 0.1, 0.05]).unwrap();
    for y in 0..20 {
        for x in 0..200 {
            // the lamp at (5, 0) sits among the first candidates in raster order
            let i = y * 200 + x;
            for c in 0..3 {
                img.channel_mut(c)[i] = 0.6;
            }
        }
    }
    for c in 0..3 {
        img.channel_mut(c)[5] = 1.0;
    }
    let he = cpu::estimate_airlight(&img, AirlightMethod::He, 15).unwrap();
    let med = cpu::estimate_airlight(&img, AirlightMethod::Median, 15).unwrap();
    assert_eq!(he, [1.0, 1.0, 1.0]);
    assert_eq!(med, [0.6, 0.6, 0.6]);
    assert_eq!(
        crate::airlight_candidate_count(20_000, AirlightMethod::Median),
        21
    );
    assert_eq!(
        crate::airlight_candidate_count(20_000, AirlightMethod::He),
        20
    );
}

#[test]
fn dark_channel_of_colourful_image_is_zero_and_of_hazy_sky_is_airlight() {
    let (j, d, k) = scene_with_sky(160, 80, 20, 4);
    let dark = cpu::dark_channel(&j, 15).unwrap();
    // ground (below the horizon + patch radius) of saturated colours: dark channel < 0.05
    let ground_max = (35..80)
        .flat_map(|y| (0..160).map(move |x| (x, y)))
        .map(|(x, y)| dark.get(x, y).unwrap())
        .fold(0.0, f32::max);
    assert!(ground_max < 0.05, "ground dark channel {ground_max}");
    let a = [0.75, 0.8, 0.9];
    let f = synthesize_fog(
        &j,
        &d,
        &k,
        &FogParams {
            airlight: Airlight::Fixed(a),
            refine: None,
            ..FogParams::dense()
        },
    )
    .unwrap();
    let dark_f = cpu::dark_channel(&f.foggy, 15).unwrap();
    let sky = dark_f.get(80, 3).unwrap();
    assert!((sky - 0.75).abs() < 0.01, "sky dark channel {sky}");
    // haze raises the ground's dark channel too
    assert!(dark_f.get(80, 40).unwrap() > dark.get(80, 40).unwrap() + 0.1);
}

#[test]
fn traditional_transmission_recovers_synthetic_transmission_roughly() {
    let (j, d, k) = scene_with_sky(200, 100, 20, 5);
    let a = [0.8, 0.8, 0.8];
    let f = synthesize_fog(
        &j,
        &d,
        &k,
        &FogParams {
            airlight: Airlight::Fixed(a),
            refine: None,
            ..FogParams::dense()
        },
    )
    .unwrap();
    let params = crate::TraditionalTransmission {
        refine: None,
        ..Default::default()
    };
    let t = cpu::traditional_transmission(&f.foggy, a, &params).unwrap();
    // DCP: t_tra ~ 1 - omega (1 - t) for dark-channel-zero scenes; compare in the ground interior
    let (mut err, mut n) = (0.0f32, 0);
    for y in 40..92 {
        for x in 10..190 {
            let tt = f.transmission.get(x, y).unwrap();
            err += (t.get(x, y).unwrap() - (1.0 - 0.95 * (1.0 - tt))).abs();
            n += 1;
        }
    }
    assert!(err / (n as f32) < 0.07, "mean error {}", err / n as f32);
}

#[test]
fn nan_or_negative_depth_is_an_error_naming_the_pixel() {
    let (j, mut d, k) = scene_with_sky(20, 10, 2, 6);
    d.data_mut()[3 * 20 + 7] = f32::NAN;
    match synthesize_fog(&j, &d, &k, &FogParams::dense()) {
        Err(crate::HazeError::InvalidValue {
            arg: "depth",
            x: 7,
            y: 3,
            ..
        }) => {}
        other => panic!("unexpected {other:?}"),
    }
    let small = Plane::filled(19, 10, 1.0).unwrap();
    assert!(matches!(
        synthesize_fog(&j, &small, &k, &FogParams::dense()),
        Err(crate::HazeError::SizeMismatch { .. })
    ));
}

#[test]
fn beta_field_varies_density_smoothly_and_is_seeded() {
    let (j, d, k) = scene_with_sky(120, 60, 10, 7);
    let bf = crate::BetaField {
        amplitude: 0.5,
        cell_px: 30.0,
        seed: 9,
    };
    let p = FogParams {
        beta_field: Some(bf),
        refine: None,
        airlight: Airlight::Fixed([0.8; 3]),
        ..FogParams::dense()
    };
    let a = synthesize_fog(&j, &d, &k, &p).unwrap();
    let b = synthesize_fog(&j, &d, &k, &p).unwrap();
    assert_eq!(a, b);
    let homog = synthesize_fog(
        &j,
        &d,
        &k,
        &FogParams {
            beta_field: None,
            ..p
        },
    )
    .unwrap();
    assert!(max_abs_diff(a.transmission.data(), homog.transmission.data()) > 0.01);
}

#[test]
fn illumination_change_is_seeded_bounded_and_smooth() {
    let img = random_rgb(128, 64, 8);
    let ic = IlluminationChange::default();
    let a = ic.apply(&img, 42).unwrap();
    assert_eq!(a, ic.apply(&img, 42).unwrap());
    assert_ne!(a, ic.apply(&img, 43).unwrap());
    let f = ic.field(128, 64, 42).unwrap();
    let (lo, hi) = (0.8 * 0.85 - 1e-6, 1.2 * 1.15 + 1e-6);
    assert!(f.data().iter().all(|&g| g >= lo && g <= hi));
    // smooth: neighbouring factors differ by far less than the amplitude
    let step = (0..127)
        .map(|x| (f.get(x + 1, 10).unwrap() - f.get(x, 10).unwrap()).abs())
        .fold(0.0, f32::max);
    assert!(step < 0.02, "step {step}");
    assert!(a.data().iter().all(|&v| (0.0..=1.0).contains(&v)));
    // the field multiplies the image
    let i = 10 * 128 + 5;
    assert!((a.channel(1)[i] - (img.channel(1)[i] * f.data()[i]).clamp(0.0, 1.0)).abs() < 1e-6);
    assert_ne!(crate::frame_seed(1, 0), crate::frame_seed(1, 1));
}

#[test]
fn depth_completion_fills_a_sparse_plane() {
    // a ground plane seen by a camera: depth grows towards the horizon; 5% of pixels sampled
    let (w, h) = (200, 100);
    let truth = Plane::from_fn(w, h, |_, y| 400.0 / (y as f32 + 1.0)).unwrap();
    let mut sparse = Plane::filled(w, h, 0.0).unwrap();
    let mut s: u64 = 1;
    for y in 30..h {
        for x in 0..w {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            if (s >> 33) % 20 == 0 {
                sparse.data_mut()[y * w + x] = truth.get(x, y).unwrap();
            }
        }
    }
    let dense = crate::complete_depth(&sparse, &crate::DepthCompletion::default()).unwrap();
    assert!(dense.data().iter().all(|&d| d > 0.0 && d.is_finite()));
    // rows above the LiDAR's reach get the sky depth
    assert_eq!(dense.get(100, 2).unwrap(), crate::COMPLETION_SKY_DEPTH);
    // the interior is close to the truth (relative error)
    let mut worst = 0.0f32;
    for y in 40..h - 3 {
        for x in 3..w - 3 {
            worst = worst.max(
                (dense.get(x, y).unwrap() - truth.get(x, y).unwrap()).abs()
                    / truth.get(x, y).unwrap(),
            );
        }
    }
    assert!(worst < 0.15, "worst relative error {worst}");
}

#[test]
fn fused_synthesis_equals_the_pipeline_step_by_step() {
    let (j, d, k) = scene_with_sky(140, 60, 12, 11);
    for guide in [Guide::Gray, Guide::Color] {
        let p = FogParams {
            refine: Some(Refine {
                guide,
                ..Refine::default()
            }),
            ..FogParams::new(0.01)
        };
        let f = synthesize_fog(&j, &d, &k, &p).unwrap();
        let raw = cpu::transmission_from_distance(&cpu::ray_distance(&d, &k), 0.01).unwrap();
        let mut t = match guide {
            Guide::Gray => cpu::guided_filter_gray(&j.gray(), &raw, 20, 1e-3).unwrap(),
            Guide::Color => cpu::guided_filter_color(&j, &raw, 20, 1e-3).unwrap(),
        };
        t.data_mut().iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
        let a = cpu::estimate_airlight(&j, AirlightMethod::Median, 15).unwrap();
        assert_eq!(f.airlight, a);
        assert!(
            max_abs_diff(f.transmission.data(), t.data()) < 1e-5,
            "{guide:?}"
        );
        let i = cpu::hazy_from_clear(&j, &t, a).unwrap();
        assert!(max_abs_diff(f.foggy.data(), i.data()) < 1e-5, "{guide:?}");
    }
}
