//! Output shapes at 128x416, 192x640 and odd multiples of 32; input validation.

use super::images;
use crate::{
    ClearImageNet, DecoderConfig, DepthNet, Discriminator, DiscriminatorConfig, EncoderConfig,
    EncoderDecoderConfig, MultiTaskDepthNet, NetsError, PoseNet, PoseNetConfig, ResNetEncoder,
    Vgg16Features, VggConfig,
};
use tch::{Device, Kind, Tensor, nn::VarStore};

/// KITTI SfMLearner size, monodepth2 size, and a size whose /32 is odd in both dimensions.
const SIZES: [(i64, i64); 3] = [(128, 416), (192, 640), (160, 224)];

fn assert_pyramid(outs: &[Tensor], b: i64, c: i64, h: i64, w: i64) {
    assert_eq!(outs.len(), 4);
    for (s, o) in outs.iter().enumerate() {
        assert_eq!(o.size(), vec![b, c, h >> s, w >> s], "scale {s}");
        let (lo, hi) = (o.min().double_value(&[]), o.max().double_value(&[]));
        assert!(
            lo >= 0.0 && hi <= 1.0,
            "sigmoid output out of [0, 1]: {lo} {hi}"
        );
    }
}

#[test]
fn encoders_give_five_maps_at_halving_resolution() {
    let _g = tch::no_grad_guard();
    for layers in [18, 34, 50] {
        let vs = VarStore::new(Device::Cpu);
        let cfg = EncoderConfig {
            layers,
            in_frames: 1,
            base_width: 8,
        };
        let enc = ResNetEncoder::new(&vs.root(), &cfg).unwrap();
        let ch = cfg.feature_channels().unwrap();
        for (h, w) in SIZES {
            let feats = enc.forward_t(&images(1, 3, h, w), false).unwrap();
            assert_eq!(feats.len(), 5);
            for (i, f) in feats.iter().enumerate() {
                assert_eq!(
                    f.size(),
                    vec![1, ch[i], h >> (i + 1), w >> (i + 1)],
                    "layers {layers} map {i}"
                );
            }
        }
    }
    let full = |layers| {
        EncoderConfig {
            layers,
            in_frames: 1,
            base_width: 64,
        }
        .feature_channels()
        .unwrap()
    };
    assert_eq!(full(18), [64, 64, 128, 256, 512]);
    assert_eq!(full(50), [64, 256, 512, 1024, 2048]);
}

#[test]
fn depth_multitask_and_clear_nets_give_four_scales() {
    let _g = tch::no_grad_guard();
    let vs = VarStore::new(Device::Cpu);
    let cfg = EncoderDecoderConfig::tiny();
    let depth = DepthNet::new(&(vs.root() / "depth"), &cfg).unwrap();
    let multi = MultiTaskDepthNet::new(&(vs.root() / "multi"), &cfg).unwrap();
    let clear = ClearImageNet::new(&(vs.root() / "clear"), &cfg).unwrap();
    for (h, w) in SIZES {
        let x = images(2, 3, h, w);
        assert_pyramid(&depth.forward_t(&x, false).unwrap(), 2, 1, h, w);
        let out = multi.forward_t(&x, true).unwrap();
        assert_pyramid(&out.disparities, 2, 1, h, w);
        assert_pyramid(&out.transmissions, 2, 1, h, w);
        assert_pyramid(&multi.disparities_t(&x, false).unwrap(), 2, 1, h, w);
        assert_pyramid(&clear.forward_t(&x, false).unwrap(), 2, 3, h, w);
    }
}

#[test]
fn full_size_resnet50_depth_net_at_kitti_size() {
    let _g = tch::no_grad_guard();
    let vs = VarStore::new(Device::Cpu);
    let net = DepthNet::new(&vs.root(), &EncoderDecoderConfig::default()).unwrap();
    assert_pyramid(
        &net.forward_t(&images(1, 3, 128, 416), false).unwrap(),
        1,
        1,
        128,
        416,
    );
}

#[test]
fn pose_net_gives_poses_and_masks_per_pair() {
    let _g = tch::no_grad_guard();
    let vs = VarStore::new(Device::Cpu);
    let net = PoseNet::new(&vs.root(), &PoseNetConfig::tiny()).unwrap();
    for (h, w) in SIZES {
        for l in [2, 3, 5] {
            let snippet = Tensor::rand([2, l, 3, h, w], (Kind::Float, Device::Cpu));
            let out = net.forward_t(&snippet, false).unwrap();
            assert_eq!(out.poses.size(), vec![2, l - 1, 6]);
            assert_eq!(out.initial_poses.size(), vec![2, l - 1, 6]);
            assert_eq!(out.masks.len(), 4);
            for (s, m) in out.masks.iter().enumerate() {
                assert_eq!(m.size(), vec![2, l - 1, h >> s, w >> s]);
            }
        }
    }
    let no_masks = PoseNet::new(
        &(vs.root() / "nm"),
        &PoseNetConfig {
            predict_masks: false,
            ..PoseNetConfig::tiny()
        },
    )
    .unwrap();
    let out = no_masks
        .forward_t(
            &Tensor::rand([1, 2, 3, 64, 64], (Kind::Float, Device::Cpu)),
            false,
        )
        .unwrap();
    assert!(out.masks.is_empty());
    let snippet = Tensor::rand([1, 3, 3, 64, 64], (Kind::Float, Device::Cpu));
    let (full, fast) = (
        net.forward_t(&snippet, false).unwrap(),
        net.poses_t(&snippet, false).unwrap(),
    );
    assert!(fast.masks.is_empty());
    assert!(full.poses.equal(&fast.poses));
}

#[test]
fn full_size_pose_net_on_one_pair() {
    let _g = tch::no_grad_guard();
    let vs = VarStore::new(Device::Cpu);
    let net = PoseNet::new(&vs.root(), &PoseNetConfig::default()).unwrap();
    let out = net
        .forward_t(
            &Tensor::rand([1, 2, 3, 128, 416], (Kind::Float, Device::Cpu)),
            false,
        )
        .unwrap();
    assert_eq!(out.poses.size(), vec![1, 1, 6]);
    // Outputs are scaled by 0.01: with a random init they are small.
    assert!(out.poses.abs().max().double_value(&[]) < 0.1);
}

#[test]
fn pair_features_do_not_depend_on_the_rest_of_the_snippet() {
    // The per-pair initial pose sees only its pair: pair 0 of [a, b, c] equals that of [a, b].
    let _g = tch::no_grad_guard();
    let vs = VarStore::new(Device::Cpu);
    let net = PoseNet::new(&vs.root(), &PoseNetConfig::tiny()).unwrap();
    let snippet = Tensor::rand([1, 3, 3, 64, 96], (Kind::Float, Device::Cpu));
    let long = net.forward_t(&snippet, false).unwrap();
    let short = net.forward_t(&snippet.narrow(1, 0, 2), false).unwrap();
    let a = long.initial_poses.narrow(1, 0, 1);
    assert!(super::max_abs_diff(&a, &short.initial_poses) < 1e-7);
    assert!(super::max_abs_diff(&long.masks[0].narrow(1, 0, 1), &short.masks[0]) < 1e-6);
    // The bidirectional LSTM does see the whole snippet.
    assert!(super::max_abs_diff(&long.poses.narrow(1, 0, 1), &short.poses) > 0.0);
}

#[test]
fn pose_cnn_without_lstm_scores_each_pair_alone() {
    // lstm_layers = 0 is SfMLearner's pose CNN: no recurrent parameters, and pair 0 of [a, b, c]
    // equals pair 0 of [a, b] exactly (the BiLSTM version differs, see above).
    let _g = tch::no_grad_guard();
    let vs = VarStore::new(Device::Cpu);
    let cfg = PoseNetConfig {
        lstm_layers: 0,
        ..PoseNetConfig::tiny()
    };
    let net = PoseNet::new(&vs.root(), &cfg).unwrap();
    let names: Vec<String> = vs.variables().into_keys().collect();
    assert!(
        names
            .iter()
            .all(|n| !n.starts_with("lstm") && !n.starts_with("init_pose")),
        "{names:?}"
    );
    assert_eq!(
        vs.variables()["regressor.weight"].size(),
        vec![6, cfg.feature_dim]
    );
    let snippet = Tensor::rand([2, 3, 3, 64, 96], (Kind::Float, Device::Cpu));
    let long = net.forward_t(&snippet, false).unwrap();
    assert_eq!(long.poses.size(), vec![2, 2, 6]);
    assert!(long.poses.equal(&long.initial_poses));
    let short = net.forward_t(&snippet.narrow(1, 1, 2), false).unwrap();
    assert!(super::max_abs_diff(&long.poses.narrow(1, 1, 1), &short.poses) < 1e-7);
    assert!(long.poses.abs().max().double_value(&[]) > 0.0);
}

#[test]
fn discriminator_scores_each_image() {
    let _g = tch::no_grad_guard();
    let vs = VarStore::new(Device::Cpu);
    let tiny = Discriminator::new(&(vs.root() / "t"), &DiscriminatorConfig::tiny()).unwrap();
    let full = Discriminator::new(&(vs.root() / "f"), &DiscriminatorConfig::default()).unwrap();
    for (h, w) in SIZES {
        assert_eq!(
            tiny.forward_t(&images(3, 3, h, w), true).unwrap().size(),
            vec![3, 1]
        );
    }
    assert_eq!(
        full.forward_t(&images(2, 3, 128, 416), false)
            .unwrap()
            .size(),
        vec![2, 1]
    );
}

#[test]
fn vgg_features_at_relu5_1() {
    let _g = tch::no_grad_guard();
    let vs = VarStore::new(Device::Cpu);
    let vgg = Vgg16Features::new(&vs.root(), &VggConfig::tiny()).unwrap();
    for (h, w) in SIZES {
        // relu5_1 follows four max pools; width 8 / 64 of torchvision's 512.
        assert_eq!(
            vgg.forward(&images(1, 3, h, w)).unwrap().size(),
            vec![1, 64, h / 16, w / 16]
        );
    }
}

#[test]
fn wrong_inputs_are_typed_errors() {
    let vs = VarStore::new(Device::Cpu);
    let depth = DepthNet::new(&vs.root(), &EncoderDecoderConfig::tiny()).unwrap();
    let shape_err =
        |r: crate::Result<Vec<Tensor>>| matches!(r, Err(NetsError::Shape { arg: "images", .. }));
    assert!(
        shape_err(depth.forward_t(&images(1, 4, 64, 64), false)),
        "4 channels"
    );
    assert!(
        shape_err(depth.forward_t(&images(1, 3, 64, 70), false)),
        "width not a multiple of 32"
    );
    assert!(shape_err(depth.forward_t(
        &Tensor::rand([3, 64, 64], (Kind::Float, Device::Cpu)),
        false
    )));
    let double = Tensor::rand([1, 3, 64, 64], (Kind::Double, Device::Cpu));
    assert!(matches!(
        depth.forward_t(&double, false),
        Err(NetsError::Dtype { .. })
    ));

    let pose = PoseNet::new(&(vs.root() / "pose"), &PoseNetConfig::tiny()).unwrap();
    let single = Tensor::rand([1, 1, 3, 64, 64], (Kind::Float, Device::Cpu));
    assert!(matches!(
        pose.forward_t(&single, false),
        Err(NetsError::Shape { arg: "snippet", .. })
    ));
    assert!(matches!(
        pose.forward_t(&images(1, 6, 64, 64), false),
        Err(NetsError::Shape { arg: "snippet", .. })
    ));

    let dec = crate::Decoder::new(
        &(vs.root() / "dec"),
        [8, 8, 16, 32, 64],
        &DecoderConfig::tiny(),
    )
    .unwrap();
    let feats = ResNetEncoder::new(&(vs.root() / "e"), &EncoderConfig::tiny())
        .unwrap()
        .forward_t(&images(1, 3, 64, 64), false)
        .unwrap();
    assert!(dec.forward(&feats).is_ok());
    assert!(matches!(
        dec.forward(&feats[..4]),
        Err(NetsError::Shape {
            arg: "features",
            ..
        })
    ));
    let swapped = vec![
        feats[0].shallow_clone(),
        feats[2].shallow_clone(),
        feats[1].shallow_clone(),
        feats[3].shallow_clone(),
        feats[4].shallow_clone(),
    ];
    assert!(matches!(
        dec.forward(&swapped),
        Err(NetsError::Shape {
            arg: "features",
            ..
        })
    ));
}

#[test]
fn bad_configs_are_typed_errors() {
    let vs = VarStore::new(Device::Cpu);
    let bad = EncoderConfig {
        layers: 20,
        ..EncoderConfig::default()
    };
    assert!(matches!(
        ResNetEncoder::new(&vs.root(), &bad),
        Err(NetsError::Config {
            field: "layers",
            ..
        })
    ));
    let two = EncoderDecoderConfig {
        encoder: EncoderConfig {
            in_frames: 2,
            ..EncoderConfig::tiny()
        },
        ..EncoderDecoderConfig::tiny()
    };
    assert!(matches!(
        DepthNet::new(&vs.root(), &two),
        Err(NetsError::Config {
            field: "encoder.in_frames",
            ..
        })
    ));
    let one = PoseNetConfig {
        encoder: EncoderConfig::tiny(),
        ..PoseNetConfig::tiny()
    };
    assert!(matches!(
        PoseNet::new(&vs.root(), &one),
        Err(NetsError::Config {
            field: "encoder.in_frames",
            ..
        })
    ));
    let vgg = VggConfig {
        output_layer: 31,
        ..VggConfig::tiny()
    };
    assert!(matches!(
        Vgg16Features::new(&vs.root(), &vgg),
        Err(NetsError::Config {
            field: "output_layer",
            ..
        })
    ));
}

/// Aligned x2 up-sampling puts coarse pixel (i, j) on fine pixel (2i, 2j), averages between
/// neighbours, repeats the last row and column; a decoder built with it gives the same pyramid.
#[test]
fn aligned_upsampling_keeps_coarse_pixels_on_even_fine_pixels() {
    let x = Tensor::randn([1, 2, 3, 5], (tch::Kind::Double, Device::Cpu));
    let y = crate::upsample_aligned_x2(&x).unwrap();
    assert_eq!(y.size(), vec![1, 2, 6, 10]);
    let (xv, yv) = (
        |c: i64, i: i64, j: i64| x.double_value(&[0, c, i, j]),
        |c: i64, i: i64, j: i64| y.double_value(&[0, c, i, j]),
    );
    for c in 0..2 {
        for i in 0..3 {
            for j in 0..5 {
                assert!((yv(c, 2 * i, 2 * j) - xv(c, i, j)).abs() < 1e-12);
                let (i1, j1) = ((i + 1).min(2), (j + 1).min(4));
                let mid = (xv(c, i, j) + xv(c, i, j1)) / 2.0;
                assert!((yv(c, 2 * i, 2 * j + 1) - mid).abs() < 1e-12);
                let four = (xv(c, i, j) + xv(c, i1, j) + xv(c, i, j1) + xv(c, i1, j1)) / 4.0;
                assert!((yv(c, 2 * i + 1, 2 * j + 1) - four).abs() < 1e-12);
            }
        }
    }
    assert!(matches!(
        crate::upsample_aligned_x2(&x.view([2, 3, 5])),
        Err(NetsError::Shape { arg: "x", .. })
    ));
    let _g = tch::no_grad_guard();
    let vs = VarStore::new(Device::Cpu);
    let cfg = EncoderDecoderConfig {
        decoder: DecoderConfig {
            upsample: crate::Upsample::Aligned,
            ..DecoderConfig::tiny()
        },
        ..EncoderDecoderConfig::tiny()
    };
    let depth = DepthNet::new(&vs.root(), &cfg).unwrap();
    assert_pyramid(
        &depth.forward_t(&images(2, 3, 64, 192), false).unwrap(),
        2,
        1,
        64,
        192,
    );
    // Configs without the key keep monodepth2's nearest up-sampling.
    let dec: DecoderConfig = toml::from_str("out_channels = 1").unwrap();
    assert_eq!(dec.upsample, crate::Upsample::Nearest);
    let dec: DecoderConfig = toml::from_str("upsample = \"aligned\"").unwrap();
    assert_eq!(dec.upsample, crate::Upsample::Aligned);
}

/// With `initial_pose` a fresh pose net predicts exactly that motion for any input, yet its
/// regressor gets a gradient (it can learn) and the layers before it are random as usual.
#[test]
fn initial_pose_is_every_inputs_first_prediction_and_the_regressor_learns() {
    let vs = VarStore::new(Device::Cpu);
    let p0 = [0.0, 0.0, 0.0, 0.0, 0.0, -0.001];
    let cfg = PoseNetConfig {
        initial_pose: Some(p0),
        ..PoseNetConfig::tiny()
    };
    let net = PoseNet::new(&vs.root(), &cfg).unwrap();
    let snippet = Tensor::rand([2, 3, 3, 64, 64], (Kind::Float, Device::Cpu));
    let out = net.forward_t(&snippet, false).unwrap();
    let want = Tensor::from_slice(&p0.map(|v| v as f32)).view([1, 1, 6]);
    let err = (&out.poses - want).abs().max().double_value(&[]);
    assert!(err < 1e-9, "{err}");
    assert!(out.initial_poses.abs().max().double_value(&[]) > 0.0);
    let vars = vs.variables();
    assert_eq!(vars["regressor.weight"].abs().max().double_value(&[]), 0.0);
    for (name, t) in &vars {
        if name.ends_with(".weight") && !name.starts_with("regressor.") {
            assert!(t.abs().max().double_value(&[]) > 0.0, "{name}");
        }
    }
    let target = Tensor::ones([2, 2, 6], (Kind::Float, Device::Cpu));
    (out.poses - target).square().sum(Kind::Float).backward();
    assert!(
        vars["regressor.weight"]
            .grad()
            .abs()
            .max()
            .double_value(&[])
            > 0.0
    );
    // Off by default, read from TOML, and checked.
    assert!(PoseNetConfig::default().initial_pose.is_none());
    let read: PoseNetConfig = toml::from_str("initial_pose = [0, 0, 0, 0, 0, -0.001]").unwrap();
    assert_eq!(read.initial_pose, Some(p0));
    let bad = PoseNetConfig {
        initial_pose: Some([f64::NAN; 6]),
        ..PoseNetConfig::tiny()
    };
    assert!(matches!(
        PoseNet::new(&VarStore::new(Device::Cpu).root(), &bad),
        Err(NetsError::Config {
            field: "initial_pose",
            ..
        })
    ));
}

/// `rotation_scale` scales only the rotation outputs: the same weights of a pose CNN give rotations
/// `r / t` times those of `pose_scale` alone and the same translations; with `initial_pose` the
/// first prediction is still exactly `p0`. With `flow_features` the first layer reads 288 more inputs, and a pair whose
/// second frame is shifted gets other poses than the unshifted pair.
#[test]
fn rotation_scale_and_flow_features_change_only_what_they_say() {
    let snippet = Tensor::rand([1, 3, 3, 64, 64], (Kind::Float, Device::Cpu));
    // Every net of this test gets the weights of one reference net of its architecture (the global
    // RNG is shared with tests running in parallel, so seeding is not enough).
    let reference = |cfg: &PoseNetConfig| {
        let vs = VarStore::new(Device::Cpu);
        PoseNet::new(&vs.root(), cfg).unwrap();
        vs
    };
    let cnn_weights = reference(&PoseNetConfig {
        lstm_layers: 0,
        ..PoseNetConfig::tiny()
    });
    let run = |cfg: &PoseNetConfig| {
        let mut vs = VarStore::new(Device::Cpu);
        let net = PoseNet::new(&vs.root(), cfg).unwrap();
        if cfg.lstm_layers == 0 && !cfg.flow_features && cfg.initial_pose.is_none() {
            vs.copy(&cnn_weights).unwrap();
        }
        (net.forward_t(&snippet, false).unwrap().poses, vs)
    };
    // A pose CNN (no LSTM): with the LSTM the initial-pose head's scaled rotations are also LSTM
    // inputs, so the outputs change by more than the factor.
    let cnn = PoseNetConfig {
        lstm_layers: 0,
        ..PoseNetConfig::tiny()
    };
    let (plain, _) = run(&cnn);
    let (scaled, _) = run(&PoseNetConfig {
        rotation_scale: Some(0.1),
        ..cnn.clone()
    });
    let ratio = (scaled.narrow(2, 0, 3) / plain.narrow(2, 0, 3) - 10.0)
        .abs()
        .max()
        .double_value(&[]);
    assert!(ratio < 1e-3, "rotation ratio off by {ratio}");
    let dt = (scaled.narrow(2, 3, 3) - plain.narrow(2, 3, 3))
        .abs()
        .max()
        .double_value(&[]);
    assert!(dt < 1e-9, "translation changed by {dt}");
    let p0 = [0.002, -0.01, 0.0, 0.0, 0.0, -0.005];
    let (first, _) = run(&PoseNetConfig {
        rotation_scale: Some(0.1),
        initial_pose: Some(p0),
        ..PoseNetConfig::tiny()
    });
    let want = Tensor::from_slice(&p0.map(|v| v as f32)).view([1, 1, 6]);
    assert!((first - want).abs().max().double_value(&[]) < 1e-9);

    let flow_cfg = PoseNetConfig {
        flow_features: true,
        ..PoseNetConfig::tiny()
    };
    let (_, vs) = run(&flow_cfg);
    let fc1 = &vs.variables()["fc1.weight"];
    let (_, vs_plain) = run(&PoseNetConfig::tiny());
    assert_eq!(
        fc1.size()[1],
        vs_plain.variables()["fc1.weight"].size()[1] + crate::FLOW_FEATURES
    );
    let vs = VarStore::new(Device::Cpu);
    let net = PoseNet::new(&vs.root(), &flow_cfg).unwrap();
    let shifted = Tensor::cat(
        &[
            snippet.narrow(1, 0, 1),
            snippet.narrow(1, 0, 1).roll([1], [4]),
            snippet.narrow(1, 2, 1),
        ],
        1,
    );
    let a = net.forward_t(&snippet, false).unwrap().poses;
    let b = net.forward_t(&shifted, false).unwrap().poses;
    assert!((a - b).abs().max().double_value(&[]) > 0.0);
    assert!(!PoseNetConfig::default().flow_features);
    assert!(PoseNetConfig::default().rotation_scale.is_none());
}

/// `depth_cells` is the cell mean of ln D per frame (a known answer on a map whose cells are
/// constant), pairs `(i, i+1)` in order; a pose net with `depth_features` reads 96 more inputs in
/// `fc1`, answers a different depth map with other poses and refuses a missing, unexpected or
/// misshapen one.
#[test]
fn depth_features_are_cell_log_means_and_change_the_poses() {
    // Frame f's cell (r, c) of a 4x12 grid (8x8 pixels each) holds depth exp(f + r / 4 + c / 12).
    let (h, w) = (32i64, 96i64);
    let mut v = Vec::with_capacity((3 * h * w) as usize);
    for f in 0..3 {
        for y in 0..h {
            for x in 0..w {
                v.push((f as f32 + (y / 8) as f32 / 4.0 + (x / 8) as f32 / 12.0).exp());
            }
        }
    }
    let depth = Tensor::from_slice(&v).view([1, 3, 1, h, w]);
    let cells = crate::depth_cells(&depth).unwrap();
    assert_eq!(cells.size(), [2, crate::DEPTH_FEATURES]);
    for pair in 0..2i64 {
        for frame in 0..2i64 {
            for r in 0..4i64 {
                for c in 0..12i64 {
                    let got = cells.double_value(&[pair, frame * 48 + r * 12 + c]);
                    let want = (pair + frame) as f64 + r as f64 / 4.0 + c as f64 / 12.0;
                    assert!(
                        (got - want).abs() < 1e-5,
                        "pair {pair} frame {frame} cell {r},{c}: {got} vs {want}"
                    );
                }
            }
        }
    }
    assert!(
        crate::depth_cells(&Tensor::ones([1, 3, 1, 2, 96], (Kind::Float, Device::Cpu))).is_err()
    );

    let snippet = Tensor::rand([1, 3, 3, 64, 64], (Kind::Float, Device::Cpu));
    let cfg = PoseNetConfig {
        depth_features: true,
        ..PoseNetConfig::tiny()
    };
    let vs = VarStore::new(Device::Cpu);
    let net = PoseNet::new(&vs.root(), &cfg).unwrap();
    let vs_plain = VarStore::new(Device::Cpu);
    let plain = PoseNet::new(&vs_plain.root(), &PoseNetConfig::tiny()).unwrap();
    assert_eq!(
        vs.variables()["fc1.weight"].size()[1],
        vs_plain.variables()["fc1.weight"].size()[1] + crate::DEPTH_FEATURES
    );
    let near = Tensor::full([1, 3, 1, 64, 64], 0.05, (Kind::Float, Device::Cpu));
    let far = Tensor::full([1, 3, 1, 64, 64], 0.2, (Kind::Float, Device::Cpu));
    let a = net
        .forward_with(&snippet, Some(&near), false, false)
        .unwrap()
        .poses;
    let b = net
        .forward_with(&snippet, Some(&far), false, false)
        .unwrap()
        .poses;
    assert_eq!(a.size(), [1, 2, 6]);
    assert!((&a - &b).abs().max().double_value(&[]) > 0.0);
    // The same map again gives the same poses (evaluation mode, no dropout).
    let a2 = net
        .forward_with(&snippet, Some(&near), false, false)
        .unwrap()
        .poses;
    assert!((&a - a2).abs().max().double_value(&[]) == 0.0);
    assert!(net.forward_t(&snippet, false).is_err());
    assert!(
        plain
            .forward_with(&snippet, Some(&near), false, true)
            .is_err()
    );
    let wrong_l = Tensor::full([1, 2, 1, 64, 64], 0.1, (Kind::Float, Device::Cpu));
    assert!(
        net.forward_with(&snippet, Some(&wrong_l), false, true)
            .is_err()
    );
    assert!(!PoseNetConfig::default().depth_features);
}

/// The rotation gate: 0 gives exactly zero rotations and no gradient on the last layer's rotation
/// rows (the translation rows still get one), 0.5 halves a pose CNN's rotations and leaves its
/// translations, 1 gives back the ungated poses, and a gate outside [0, 1] is refused.
#[test]
fn rotation_gate_scales_and_stops_the_rotation() {
    let snippet = Tensor::rand([2, 3, 3, 64, 64], (Kind::Float, Device::Cpu));
    let cnn = PoseNetConfig {
        lstm_layers: 0,
        rotation_scale: Some(1.0),
        ..PoseNetConfig::tiny()
    };
    let vs = VarStore::new(Device::Cpu);
    let mut net = PoseNet::new(&vs.root(), &cnn).unwrap();
    assert_eq!(net.rotation_gate(), 1.0);
    let open = net.forward_t(&snippet, false).unwrap().poses;
    net.set_rotation_gate(0.5).unwrap();
    let half = net.forward_t(&snippet, false).unwrap().poses;
    let dr = (half.narrow(2, 0, 3) * 2.0 - open.narrow(2, 0, 3))
        .abs()
        .max()
        .double_value(&[]);
    let dt = (half.narrow(2, 3, 3) - open.narrow(2, 3, 3))
        .abs()
        .max()
        .double_value(&[]);
    assert!(
        dr < 1e-7 && dt < 1e-9,
        "gate 0.5: rotation off by {dr}, translation by {dt}"
    );
    assert!(open.narrow(2, 0, 3).abs().max().double_value(&[]) > 1e-4);

    // With the LSTM (the initial-pose head's rotations are LSTM inputs too).
    let vs = VarStore::new(Device::Cpu);
    let mut net = PoseNet::new(
        &vs.root(),
        &PoseNetConfig {
            rotation_scale: Some(1.0),
            ..PoseNetConfig::tiny()
        },
    )
    .unwrap();
    let before = net.forward_t(&snippet, false).unwrap().poses;
    net.set_rotation_gate(0.0).unwrap();
    let closed = net.forward_t(&snippet, false).unwrap().poses;
    assert_eq!(closed.narrow(2, 0, 3).abs().max().double_value(&[]), 0.0);
    closed.sum(Kind::Float).backward();
    let grad = vs.variables()["regressor.weight"].grad();
    assert_eq!(grad.narrow(0, 0, 3).abs().max().double_value(&[]), 0.0);
    assert!(grad.narrow(0, 3, 3).abs().max().double_value(&[]) > 0.0);
    let head = vs.variables()["init_pose.weight"].grad();
    assert_eq!(head.narrow(0, 0, 3).abs().max().double_value(&[]), 0.0);
    net.set_rotation_gate(1.0).unwrap();
    let after = net.forward_t(&snippet, false).unwrap().poses;
    assert_eq!((after - before).abs().max().double_value(&[]), 0.0);
    for bad in [-0.1, 1.5, f64::NAN] {
        assert!(matches!(
            net.set_rotation_gate(bad),
            Err(NetsError::Config {
                field: "rotation_gate",
                ..
            })
        ));
    }
}

#[test]
fn configs_read_from_toml_with_defaults() {
    let enc: EncoderConfig = toml::from_str("layers = 34").unwrap();
    assert_eq!(
        enc,
        EncoderConfig {
            layers: 34,
            ..EncoderConfig::default()
        }
    );
    let pose = PoseNetConfig::tiny();
    let text = toml::to_string(&pose).unwrap();
    assert_eq!(toml::from_str::<PoseNetConfig>(&text).unwrap(), pose);
    let partial: PoseNetConfig =
        toml::from_str("lstm_hidden = 64\n[encoder]\nbase_width = 16").unwrap();
    assert_eq!(partial.lstm_hidden, 64);
    assert_eq!(partial.encoder.base_width, 16);
    // A partial nested table takes the nested type's defaults (documented on PoseNetConfig).
    assert_eq!(
        partial.encoder.in_frames,
        EncoderConfig::default().in_frames
    );
    assert!(PoseNet::new(&VarStore::new(Device::Cpu).root(), &partial).is_err());
    assert!(
        toml::from_str::<EncoderConfig>("depth = 18").is_err(),
        "unknown fields are rejected"
    );
}

#[test]
fn resflow_net_starts_at_zero_residual_and_learns_a_signed_bounded_one() {
    use crate::{RESIDUAL_FLOW_SCALE, ResFlowInput, ResFlowNet, ResFlowNetConfig};
    let vs = VarStore::new(Device::Cpu);
    let cfg = ResFlowNetConfig {
        encoder: EncoderConfig::tiny(),
        decoder: DecoderConfig::tiny(),
    };
    let net = ResFlowNet::new(&vs.root(), &cfg).unwrap();
    let (b, h, w) = (2, 64, 96);
    let (t, s, r) = (images(b, 3, h, w), images(b, 3, h, w), images(b, 3, h, w));
    let flow = images(b, 2, h, w) * 4.0 - 2.0;
    let err = images(b, 1, h, w);
    let input = ResFlowInput {
        target: &t,
        source: &s,
        rigid_warp: &r,
        rigid_flow: &flow,
        rigid_error: &err,
    };
    let out = net.forward_t(&input, true).unwrap();
    assert_pyramid(&out, b, 2, h, w);
    // Zero heads: exactly zero residual before training, yet the heads get a gradient.
    for o in &out {
        assert_eq!(o.abs().max().double_value(&[]), 0.0);
    }
    let loss = (&out[0] - 1.0).square().mean(Kind::Float);
    loss.backward();
    let head = vs
        .variables()
        .into_iter()
        .find(|(n, _)| n == "decoder.head_0.weight")
        .unwrap()
        .1;
    assert!(head.grad().abs().sum(Kind::Float).double_value(&[]) > 0.0);
    // The first convolution reads 12 channels; a random head gives non-zero residuals bounded by a
    // tenth of each scale's size, and the negated head gives exactly the negated residual
    // (`0.1 s (2 sigmoid(-x) - 1) = -0.1 s (2 sigmoid(x) - 1)`), so the residual is signed. (Asking for
    // both signs at every scale of one random draw failed at a coarse scale in a full `make test`.)
    let conv1 = vs
        .variables()
        .into_iter()
        .find(|(n, _)| n == "encoder.conv1.weight")
        .unwrap()
        .1;
    assert_eq!(conv1.size()[1], 12);
    tch::no_grad(|| {
        for (n, mut v) in vs.variables() {
            if n.contains("head_") {
                v.copy_(&(Tensor::randn(v.size(), (Kind::Float, Device::Cpu)) * 3.0));
            }
        }
    });
    let out = net.forward_t(&input, false).unwrap();
    tch::no_grad(|| {
        for (n, mut v) in vs.variables() {
            if n.contains("head_") {
                let negated = -&v;
                v.copy_(&negated);
            }
        }
    });
    let negated = net.forward_t(&input, false).unwrap();
    for (k, (o, m)) in out.iter().zip(&negated).enumerate() {
        let ws = (w >> k) as f64;
        let u = o.select(1, 0);
        assert!(u.abs().max().double_value(&[]) > 0.0);
        assert!(u.abs().max().double_value(&[]) <= RESIDUAL_FLOW_SCALE * ws + 1e-4);
        let asym = (o + m).abs().max().double_value(&[]);
        // A few f32 ulps of the bound (measured: 1.9e-6 at scale 0 of this 96-wide input).
        assert!(
            asym <= 1e-5 * (1.0 + RESIDUAL_FLOW_SCALE * ws),
            "scale {k}: {asym}"
        );
    }
    // Inputs of the wrong size are typed errors.
    let small = images(b, 2, h, w / 2);
    let bad = ResFlowInput {
        rigid_flow: &small,
        ..input
    };
    assert!(matches!(
        net.forward_t(&bad, false),
        Err(crate::NetsError::Shape {
            arg: "rigid_flow",
            ..
        })
    ));
}

/// A loss through the pose net's evaluation-mode forward (`train = false`, as the trainer's backward
/// pose pass with its batch norm in evaluation mode) has a finite, non-zero gradient on the LSTM's
/// weights, on CPU and on CUDA. Only the CUDA run can fail without `BiLstm::forward_t`'s training-mode
/// recurrence (cuDNN's RNN backward refuses an evaluation-mode forward); on CPU it passes either way.
#[test]
fn pose_lstm_backward_from_an_eval_forward_on_cpu_and_cuda() {
    let mut devices = vec![Device::Cpu];
    if tch::Cuda::is_available() {
        devices.push(Device::Cuda(0));
    } else {
        eprintln!(
            "pose_lstm_backward_from_an_eval_forward_on_cpu_and_cuda: no CUDA device, CPU only"
        );
    }
    for device in devices {
        tch::manual_seed(7);
        let vs = VarStore::new(device);
        let cfg = PoseNetConfig {
            dropout: 0.0,
            ..PoseNetConfig::tiny()
        };
        let net = PoseNet::new(&(vs.root() / "pose"), &cfg).unwrap();
        let snippet = Tensor::rand([2, 3, 3, 64, 96], (Kind::Float, device));
        let eval = net.forward_t(&snippet, false).unwrap().poses;
        let lstm_w: Vec<Tensor> = vs
            .variables()
            .into_iter()
            .filter(|(k, _)| k.contains("lstm"))
            .map(|(_, v)| v)
            .collect();
        assert!(!lstm_w.is_empty(), "the tiny pose net has an LSTM");
        eval.square().sum(Kind::Float).backward();
        let g: f64 = lstm_w
            .iter()
            .map(|w| w.grad().abs().sum(Kind::Double).double_value(&[]))
            .sum();
        assert!(g.is_finite() && g > 0.0, "{device:?}: LSTM gradient {g}");
    }
}
