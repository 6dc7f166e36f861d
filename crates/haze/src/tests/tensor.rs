//! Tensor functions: agreement with the CPU versions (1e-5), shapes, losses and gradients.

use super::{max_abs_diff, random_plane, random_rgb, scene_with_sky};
use crate::{
    AirlightMethod, GuidedFilter, HazeError, PlanarRgb, Plane, TraditionalTransmission, cpu,
};
use tch::{Kind, Tensor};

fn plane_of(t: &Tensor) -> Plane {
    Plane::from_tensor(t).unwrap()
}

fn rgb_of(t: &Tensor) -> PlanarRgb {
    PlanarRgb::from_tensor(t).unwrap()
}

#[test]
fn planar_layout_is_nchw() {
    let img = random_rgb(5, 4, 1);
    let t = img.to_tensor();
    assert_eq!(t.size(), [1, 3, 4, 5]);
    // channel 1 of pixel (x=3, y=2)
    let v = t.double_value(&[0, 1, 2, 3]) as f32;
    assert_eq!(v, img.get(3, 2).unwrap()[1]);
    assert_eq!(rgb_of(&t), img);
    let u8s = img.to_interleaved_u8();
    assert_eq!(u8s.len(), 60);
    let gray = PlanarRgb::from_gray_u8(2, 1, &[0, 255]).unwrap();
    assert_eq!(gray.get(1, 0).unwrap(), [1.0, 1.0, 1.0]);
}

#[test]
fn dark_channel_cpu_and_tensor_agree() {
    let img = random_rgb(61, 37, 2);
    let c = cpu::dark_channel(&img, 15).unwrap();
    let t = crate::dark_channel(&img.to_tensor(), 15).unwrap();
    assert_eq!(t.size(), [1, 1, 37, 61]);
    assert!(max_abs_diff(c.data(), plane_of(&t).data()) < 1e-6);
}

#[test]
fn box_and_guided_filters_cpu_and_tensor_agree() {
    let (w, h) = (83, 47);
    let img = random_rgb(w, h, 3);
    let p = random_plane(w, h, 0.0, 1.0, 4);
    for r in [1usize, 5, 20] {
        let cb = cpu::box_mean(&p, r);
        let tb = crate::box_filter(&p.to_tensor(), r).unwrap();
        assert!(
            max_abs_diff(cb.data(), plane_of(&tb).data()) < 1e-5,
            "box r={r}"
        );
        let gf = GuidedFilter {
            radius: r,
            eps: 1e-3,
        };
        let g = img.gray();
        let cg = cpu::guided_filter_gray(&g, &p, r, 1e-3).unwrap();
        let tg = crate::guided_filter(&g.to_tensor(), &p.to_tensor(), gf).unwrap();
        assert!(
            max_abs_diff(cg.data(), plane_of(&tg).data()) < 1e-5,
            "gray r={r}: {}",
            max_abs_diff(cg.data(), plane_of(&tg).data())
        );
        let cc = cpu::guided_filter_color(&img, &p, r, 1e-3).unwrap();
        let tc = crate::guided_filter(&img.to_tensor(), &p.to_tensor(), gf).unwrap();
        let d = max_abs_diff(cc.data(), plane_of(&tc).data());
        assert!(d < 1e-5, "colour r={r}: {d}");
    }
}

#[test]
fn constant_guide_tensor_gives_box_of_box() {
    let p = random_plane(30, 20, 0.0, 1.0, 5).to_tensor();
    let g = Tensor::full([1, 1, 20, 30], 0.3, (Kind::Float, tch::Device::Cpu));
    let q = crate::guided_filter(
        &g,
        &p,
        GuidedFilter {
            radius: 3,
            eps: 1e-3,
        },
    )
    .unwrap();
    let bb = crate::box_filter(&crate::box_filter(&p, 3).unwrap(), 3).unwrap();
    assert!((q - bb).abs().max().double_value(&[]) < 1e-5);
}

#[test]
fn airlight_cpu_and_tensor_agree() {
    let (j, d, k) = scene_with_sky(150, 70, 15, 6);
    let f = crate::synthesize_fog(&j, &d, &k, &crate::FogParams::dense()).unwrap();
    let batch = Tensor::cat(&[f.foggy.to_tensor(), j.to_tensor()], 0);
    for m in [AirlightMethod::He, AirlightMethod::Median] {
        let t = crate::estimate_airlight(&batch, m, 15).unwrap();
        assert_eq!(t.size(), [2, 3]);
        for (b, img) in [&f.foggy, &j].into_iter().enumerate() {
            let c = cpu::estimate_airlight(img, m, 15).unwrap();
            for ch in 0..3 {
                let tv = t.double_value(&[b as i64, ch as i64]) as f32;
                assert!(
                    (tv - c[ch]).abs() < 1e-6,
                    "{m} image {b} channel {ch}: {tv} vs {}",
                    c[ch]
                );
            }
        }
    }
}

#[test]
fn model_and_traditional_transmission_cpu_and_tensor_agree() {
    let (j, d, k) = scene_with_sky(96, 40, 8, 7);
    // ray distance with a finite depth
    let dfin = random_plane(96, 40, 1.0, 80.0, 8);
    let kt = Tensor::from_slice(&[
        k.fx as f32,
        0.0,
        k.cx as f32,
        0.0,
        k.fy as f32,
        k.cy as f32,
        0.0,
        0.0,
        1.0,
    ])
    .view([1, 3, 3]);
    let lt = crate::ray_distance(&dfin.to_tensor(), &kt).unwrap();
    let lc = cpu::ray_distance(&dfin, &k);
    assert!(max_abs_diff(lc.data(), plane_of(&lt).data()) < 1e-4);
    let tt = crate::transmission_from_distance(&lt, 0.02).unwrap();
    let tc = cpu::transmission_from_distance(&lc, 0.02).unwrap();
    assert!(max_abs_diff(tc.data(), plane_of(&tt).data()) < 1e-5);
    // Eq. 2 both ways
    let a = [0.8f32, 0.82, 0.86];
    let at = Tensor::from_slice(&a).view([1, 3]);
    let hc = cpu::hazy_from_clear(&j, &tc, a).unwrap();
    let ht = crate::hazy_from_clear(&j.to_tensor(), &tt, &at).unwrap();
    assert!(max_abs_diff(hc.data(), rgb_of(&ht).data()) < 1e-5);
    let cc = cpu::clear_from_hazy(&hc, &tc, a, 0.1).unwrap();
    let ct = crate::clear_from_hazy(&ht, &tt, &at, 0.1).unwrap();
    assert!(max_abs_diff(cc.data(), rgb_of(&ct).data()) < 1e-5);
    // traditional transmission, refined
    let p = TraditionalTransmission::default();
    let trc = cpu::traditional_transmission(&hc, a, &p).unwrap();
    let trt = crate::traditional_transmission(&ht, &at, &p).unwrap();
    assert_eq!(trt.size(), [1, 1, 40, 96]);
    let diff = max_abs_diff(trc.data(), plane_of(&trt).data());
    assert!(diff < 1e-5, "t_tra diff {diff}");
    let _ = d;
}

#[test]
fn shape_errors_are_typed_and_name_the_argument() {
    let j = Tensor::zeros([2, 3, 8, 8], (Kind::Float, tch::Device::Cpu));
    let t = Tensor::zeros([2, 1, 8, 8], (Kind::Float, tch::Device::Cpu));
    let a = Tensor::ones([2, 3], (Kind::Float, tch::Device::Cpu));
    let bad_t = Tensor::zeros([2, 1, 8, 9], (Kind::Float, tch::Device::Cpu));
    assert!(matches!(
        crate::hazy_from_clear(&j, &bad_t, &a),
        Err(HazeError::Shape {
            arg: "transmission",
            ..
        })
    ));
    assert!(matches!(
        crate::hazy_from_clear(&j, &t, &a.narrow(0, 0, 1)),
        Err(HazeError::Shape {
            arg: "airlight",
            ..
        })
    ));
    assert!(matches!(
        crate::hazy_from_clear(&t, &t, &a),
        Err(HazeError::Shape { arg: "clear", .. })
    ));
    assert!(matches!(
        crate::dark_channel(&j.view([6, 8, 8]), 15),
        Err(HazeError::Shape { arg: "image", .. })
    ));
    assert!(matches!(
        crate::estimate_airlight(&t, AirlightMethod::Median, 15),
        Err(HazeError::Shape { arg: "image", .. })
    ));
    assert!(matches!(
        crate::reconstruction_loss(&j, &t, &a, &t),
        Err(HazeError::Shape { arg: "hazy", .. })
    ));
    assert!(matches!(
        crate::auxiliary_loss(&t, &bad_t),
        Err(HazeError::Shape {
            arg: "traditional",
            ..
        })
    ));
    assert!(matches!(
        crate::guided_filter(&j.narrow(1, 0, 2), &t, GuidedFilter::default()),
        Err(HazeError::Shape { arg: "guide", .. })
    ));
    assert!(matches!(
        crate::transmission_from_distance(&t, -1.0),
        Err(HazeError::InvalidParam { name: "beta", .. })
    ));
    let k = Tensor::zeros([1, 3, 3], (Kind::Float, tch::Device::Cpu));
    assert!(matches!(
        crate::ray_distance(&t, &k),
        Err(HazeError::Shape { arg: "k", .. })
    ));
}

#[test]
fn losses_have_known_values() {
    let (b, h, w) = (2i64, 4i64, 5i64);
    let opts = (Kind::Float, tch::Device::Cpu);
    let j = Tensor::rand([b, 3, h, w], opts);
    let t = Tensor::rand([b, 1, h, w], opts);
    let a = Tensor::rand([b, 3], opts);
    let i = crate::hazy_from_clear(&j, &t, &a).unwrap();
    // exact model: L_rec = 0
    assert!(
        crate::reconstruction_loss(&j, &t, &a, &i)
            .unwrap()
            .double_value(&[])
            .abs()
            < 1e-6
    );
    // image 0 off by 0.1 everywhere, image 1 exact: (0.1 * sqrt(3*4*5) + 0) / 2
    let off = Tensor::cat(
        &[
            Tensor::full([1, 3, h, w], 0.1, opts),
            Tensor::zeros([1, 3, h, w], opts),
        ],
        0,
    );
    let l = crate::reconstruction_loss(&j, &t, &a, &(&i + &off))
        .unwrap()
        .double_value(&[]);
    assert!((l - 0.1 * 60f64.sqrt() / 2.0).abs() < 1e-5, "L_rec {l}");
    // L_aux: image 0 differs by 0.2, image 1 by 0.4: (0.2 + 0.4) * sqrt(20) / 2
    let tt = Tensor::cat(&[&t.narrow(0, 0, 1) + 0.2, &t.narrow(0, 1, 1) - 0.4], 0);
    let la = crate::auxiliary_loss(&t, &tt).unwrap().double_value(&[]);
    assert!((la - 0.6 * 20f64.sqrt() / 2.0).abs() < 1e-5, "L_aux {la}");
    let weighted = crate::HazeLosses {
        rec_weight: 2.0,
        aux_weight: 0.5,
    }
    .weighted(&j, &t, &a, &i, &tt)
    .unwrap()
    .double_value(&[]);
    assert!((weighted - 0.5 * la).abs() < 1e-5);
}

#[test]
fn gradients_of_rec_and_aux_flow_to_j_and_t() {
    let opts = (Kind::Float, tch::Device::Cpu);
    let j = Tensor::rand([2, 3, 6, 7], opts).set_requires_grad(true);
    let t = (Tensor::rand([2, 1, 6, 7], opts) * 0.8 + 0.1).set_requires_grad(true);
    let a = Tensor::from_slice(&[0.8f32, 0.8, 0.8, 0.7, 0.75, 0.8]).view([2, 3]);
    let i = Tensor::rand([2, 3, 6, 7], opts);
    let t_tra =
        crate::traditional_transmission(&i, &a, &TraditionalTransmission::default()).unwrap();
    let rec = crate::reconstruction_loss(&j, &t, &a, &i).unwrap();
    let aux = crate::auxiliary_loss(&t, &t_tra).unwrap();
    let gj_t = Tensor::run_backward(&[&rec], &[&j, &t], true, false);
    let ga_t = Tensor::run_backward(&[&aux], &[&t], false, false);
    assert!(gj_t[0].abs().sum(Kind::Float).double_value(&[]) > 1e-3);
    assert!(gj_t[1].abs().sum(Kind::Float).double_value(&[]) > 1e-3);
    assert!(ga_t[0].abs().sum(Kind::Float).double_value(&[]) > 1e-3);
    // analytic gradient of L_aux: (t - t_tra) / ||t - t_tra|| / B
    let diff = &t.detach() - &t_tra;
    let norm = diff
        .view([2, -1])
        .square()
        .sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
        .sqrt()
        .view([2, 1, 1, 1]);
    let expect = diff / norm / 2.0;
    assert!((&ga_t[0] - expect).abs().max().double_value(&[]) < 1e-5);
    // finite difference of L_rec in one element of J
    let e = 1e-2;
    let jp = j.detach().copy();
    let _ = jp
        .get(0)
        .get(1)
        .get(2)
        .get(3)
        .f_add_(&Tensor::from(e as f32))
        .unwrap();
    let lp = crate::reconstruction_loss(&jp, &t.detach(), &a, &i)
        .unwrap()
        .double_value(&[]);
    let fd = (lp - rec.double_value(&[])) / e;
    let g = gj_t[0].double_value(&[0, 1, 2, 3]);
    assert!((fd - g).abs() < 2e-3, "fd {fd} vs autograd {g}");
}
