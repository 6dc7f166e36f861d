//! Save -> load round trips, determinism, gradients and the random-weights notice.

use super::images;
use crate::weights::{
    LoadOptions, WeightsInit, load_or_random, load_safetensors, save_safetensors,
};
use crate::{
    DepthNet, Discriminator, DiscriminatorConfig, EncoderDecoderConfig, MultiTaskDepthNet, PoseNet,
    PoseNetConfig, Vgg16Features, VggConfig,
};
use tch::{Device, Kind, Tensor, nn::VarStore};

fn strict() -> LoadOptions {
    LoadOptions {
        strict: true,
        ..LoadOptions::default()
    }
}

#[test]
fn depth_net_round_trip_is_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("depth.safetensors");
    let vs = VarStore::new(Device::Cpu);
    let net = DepthNet::new(&vs.root(), &EncoderDecoderConfig::tiny()).unwrap();
    let x = images(2, 3, 64, 96);
    // A training pass moves the batch-norm running statistics away from (0, 1): they must travel too.
    net.forward_t(&x, true).unwrap();
    let before = tch::no_grad(|| net.forward_t(&x, false).unwrap());
    save_safetensors(&vs, &file).unwrap();
    assert!(!dir.path().join("depth.safetensors.partial").exists());

    let mut vs2 = VarStore::new(Device::Cpu);
    let net2 = DepthNet::new(&vs2.root(), &EncoderDecoderConfig::tiny()).unwrap();
    let fresh = tch::no_grad(|| net2.forward_t(&x, false).unwrap());
    assert!(
        !fresh[0].equal(&before[0]),
        "two random inits should differ"
    );
    let report = load_safetensors(&mut vs2, &file, &strict()).unwrap();
    assert!(report.missing.is_empty() && report.unexpected.is_empty());
    assert_eq!(report.loaded.len(), vs2.variables().len());
    let after = tch::no_grad(|| net2.forward_t(&x, false).unwrap());
    for (a, b) in before.iter().zip(&after) {
        assert!(a.equal(b), "outputs differ after the round trip");
    }
}

#[test]
fn pose_and_multitask_round_trips_are_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("gen.safetensors");
    let build = |vs: &VarStore| {
        let pose = PoseNet::new(&(vs.root() / "pose"), &PoseNetConfig::tiny()).unwrap();
        let multi =
            MultiTaskDepthNet::new(&(vs.root() / "depth"), &EncoderDecoderConfig::tiny()).unwrap();
        let disc = Discriminator::new(&(vs.root() / "disc"), &DiscriminatorConfig::tiny()).unwrap();
        (pose, multi, disc)
    };
    let snippet = Tensor::rand([1, 3, 3, 64, 64], (Kind::Float, Device::Cpu));
    let x = images(2, 3, 64, 64);
    let run = |(pose, multi, disc): &(PoseNet, MultiTaskDepthNet, Discriminator)| {
        tch::no_grad(|| {
            let p = pose.forward_t(&snippet, false).unwrap();
            let m = multi.forward_t(&x, false).unwrap();
            (
                p.poses,
                p.masks[0].shallow_clone(),
                m.transmissions[1].shallow_clone(),
                disc.forward_t(&x, false).unwrap(),
            )
        })
    };
    let vs = VarStore::new(Device::Cpu);
    let nets = build(&vs);
    let a = run(&nets);
    save_safetensors(&vs, &file).unwrap();
    let mut vs2 = VarStore::new(Device::Cpu);
    let nets2 = build(&vs2);
    load_safetensors(&mut vs2, &file, &strict()).unwrap();
    let b = run(&nets2);
    assert!(a.0.equal(&b.0) && a.1.equal(&b.1) && a.2.equal(&b.2) && a.3.equal(&b.3));
}

#[test]
fn eval_is_deterministic_and_training_uses_dropout() {
    let vs = VarStore::new(Device::Cpu);
    let net = PoseNet::new(&vs.root(), &PoseNetConfig::tiny()).unwrap();
    let snippet = Tensor::rand([2, 3, 3, 64, 64], (Kind::Float, Device::Cpu));
    let _g = tch::no_grad_guard();
    let a = net.forward_t(&snippet, false).unwrap();
    let b = net.forward_t(&snippet, false).unwrap();
    assert!(a.poses.equal(&b.poses) && a.masks[3].equal(&b.masks[3]));
    let depth = DepthNet::new(&(vs.root() / "d"), &EncoderDecoderConfig::tiny()).unwrap();
    let x = images(1, 3, 64, 64);
    assert!(depth.forward_t(&x, false).unwrap()[0].equal(&depth.forward_t(&x, false).unwrap()[0]));
    // Dropout 0.3 in training: two passes differ.
    let t1 = net.forward_t(&snippet, true).unwrap();
    let t2 = net.forward_t(&snippet, true).unwrap();
    assert!(!t1.initial_poses.equal(&t2.initial_poses));
}

#[test]
fn gradients_reach_every_trainable_variable() {
    let vs = VarStore::new(Device::Cpu);
    let depth =
        MultiTaskDepthNet::new(&(vs.root() / "depth"), &EncoderDecoderConfig::tiny()).unwrap();
    let pose = PoseNet::new(&(vs.root() / "pose"), &PoseNetConfig::tiny()).unwrap();
    let out = depth.forward_t(&images(2, 3, 64, 64), true).unwrap();
    let p = pose
        .forward_t(
            &Tensor::rand([2, 3, 3, 64, 64], (Kind::Float, Device::Cpu)),
            true,
        )
        .unwrap();
    let mut loss = p.poses.sum(Kind::Float) + p.initial_poses.sum(Kind::Float);
    for t in out
        .disparities
        .iter()
        .chain(&out.transmissions)
        .chain(&p.masks)
    {
        loss += t.mean(Kind::Float);
    }
    loss.backward();
    for (name, var) in vs.variables() {
        if name.contains("running_") {
            continue;
        }
        let g = var.grad();
        assert!(g.defined(), "no gradient for {name}");
    }
}

#[test]
fn vgg_is_frozen_but_passes_gradients_to_its_input() {
    let vs = VarStore::new(Device::Cpu);
    let vgg = Vgg16Features::new(&vs.root(), &VggConfig::tiny()).unwrap();
    let x = images(1, 3, 64, 64).set_requires_grad(true);
    let f = fogvo_losses::FeatureExtractor::features(&vgg, &x).unwrap();
    f.sum(Kind::Float).backward();
    assert!(x.grad().abs().sum(Kind::Float).double_value(&[]) > 0.0);
    assert!(vs.trainable_variables().is_empty());
    for (name, var) in vs.variables() {
        assert!(!var.requires_grad(), "{name} is trainable");
    }
}

#[test]
fn no_file_means_random_weights() {
    let mut vs = VarStore::new(Device::Cpu);
    DepthNet::new(&vs.root(), &EncoderDecoderConfig::tiny()).unwrap();
    assert_eq!(
        load_or_random(&mut vs, None, "depth", &LoadOptions::default()).unwrap(),
        WeightsInit::Random
    );
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("d.safetensors");
    save_safetensors(&vs, &file).unwrap();
    match load_or_random(&mut vs, Some(&file), "depth", &strict()).unwrap() {
        WeightsInit::Loaded(r) => assert_eq!(r.loaded.len(), vs.variables().len()),
        WeightsInit::Random => panic!("a file was given"),
    }
    let missing = dir.path().join("none.safetensors");
    assert!(matches!(
        load_or_random(&mut vs, Some(&missing), "depth", &strict()),
        Err(crate::NetsError::WeightsIo { .. })
    ));
}

#[test]
fn partial_load_into_a_sub_network_reports_the_rest_missing() {
    // A bare encoder's file loads into a DepthNet's encoder; the decoder is reported missing.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("enc.safetensors");
    let vs = VarStore::new(Device::Cpu);
    crate::ResNetEncoder::new(&vs.root(), &crate::EncoderConfig::tiny()).unwrap();
    save_safetensors(&vs, &file).unwrap();
    let mut vs2 = VarStore::new(Device::Cpu);
    DepthNet::new(&vs2.root(), &EncoderDecoderConfig::tiny()).unwrap();
    let report = load_safetensors(
        &mut vs2,
        &file,
        &LoadOptions::torchvision_encoder("encoder."),
    )
    .unwrap();
    assert_eq!(report.loaded.len(), vs.variables().len());
    assert!(
        report.missing.is_empty(),
        "only names under the prefix count: {:?}",
        report.missing
    );
    let all = LoadOptions {
        store_prefix: String::new(),
        ..LoadOptions::default()
    };
    let report = load_safetensors(&mut vs2, &file, &all).unwrap();
    assert!(report.loaded.is_empty());
    assert_eq!(
        report.missing.len(),
        vs2.variables().len(),
        "without the prefix nothing matches"
    );
    assert_eq!(
        report.unexpected.len(),
        vs.variables().len(),
        "names without the prefix are unexpected"
    );
    let w = vs.variables()["layer1.0.conv1.weight"].shallow_clone();
    let w2 = vs2.variables()["encoder.layer1.0.conv1.weight"].shallow_clone();
    assert!(w.equal(&w2));
}

#[test]
fn cuda_matches_cpu_when_available() {
    if !tch::Cuda::is_available() {
        eprintln!("cuda_matches_cpu_when_available: no CUDA device, nothing to compare");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("all.safetensors");
    let build = |vs: &VarStore| {
        let depth =
            MultiTaskDepthNet::new(&(vs.root() / "depth"), &EncoderDecoderConfig::tiny()).unwrap();
        let pose = PoseNet::new(&(vs.root() / "pose"), &PoseNetConfig::tiny()).unwrap();
        let vgg = Vgg16Features::new(&(vs.root() / "vgg"), &VggConfig::tiny()).unwrap();
        (depth, pose, vgg)
    };
    let x = images(2, 3, 64, 96);
    let snippet = Tensor::rand([2, 3, 3, 64, 96], (Kind::Float, Device::Cpu));
    let run = |(depth, pose, vgg): &(MultiTaskDepthNet, PoseNet, Vgg16Features), device: Device| {
        tch::no_grad(|| {
            let d = depth.forward_t(&x.to_device(device), false).unwrap();
            let p = pose.forward_t(&snippet.to_device(device), false).unwrap();
            let f = vgg.forward(&x.to_device(device)).unwrap();
            [
                d.disparities[0].shallow_clone(),
                d.transmissions[3].shallow_clone(),
                p.poses,
                p.masks[0].shallow_clone(),
                f,
            ]
            .map(|t| t.to_device(Device::Cpu))
        })
    };
    let vs = VarStore::new(Device::Cpu);
    let cpu_nets = build(&vs);
    save_safetensors(&vs, &file).unwrap();
    let mut vs_gpu = VarStore::new(Device::Cuda(0));
    let gpu_nets = build(&vs_gpu);
    load_safetensors(&mut vs_gpu, &file, &strict()).unwrap();
    let (a, b) = (run(&cpu_nets, Device::Cpu), run(&gpu_nets, Device::Cuda(0)));
    for (i, (a, b)) in a.iter().zip(&b).enumerate() {
        // cuDNN may use TF32 for convolutions (PyTorch's default): compare relative to the magnitude.
        let scale = a.abs().max().double_value(&[]).max(1.0);
        let d = super::max_abs_diff(a, b);
        assert!(
            d < 1e-2 * scale,
            "output {i}: CPU vs CUDA max |diff| {d} (max |cpu| {scale})"
        );
    }
}
