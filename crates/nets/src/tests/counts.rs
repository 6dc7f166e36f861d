//! Parameter counts equal torchvision's.

use crate::{EncoderConfig, PoseNet, PoseNetConfig, ResNetEncoder, Vgg16Features, VggConfig};
use tch::{Device, nn::VarStore};

fn trainable_count(vs: &VarStore) -> i64 {
    vs.trainable_variables()
        .iter()
        .map(|t| t.numel() as i64)
        .sum()
}

fn encoder_params(layers: usize) -> i64 {
    let vs = VarStore::new(Device::Cpu);
    ResNetEncoder::new(
        &vs.root(),
        &EncoderConfig {
            layers,
            in_frames: 1,
            base_width: 64,
        },
    )
    .unwrap();
    trainable_count(&vs)
}

#[test]
fn resnet18_without_fc_matches_torchvision() {
    assert_eq!(encoder_params(18), 11_176_512);
}

#[test]
fn resnet34_without_fc_matches_torchvision() {
    assert_eq!(encoder_params(34), 21_284_672);
}

#[test]
fn resnet50_without_fc_matches_torchvision() {
    assert_eq!(encoder_params(50), 23_508_032);
}

#[test]
fn vgg16_features_match_torchvision_and_are_frozen() {
    let vs = VarStore::new(Device::Cpu);
    let cfg = VggConfig {
        output_layer: crate::VGG16_LAST,
        ..VggConfig::default()
    };
    Vgg16Features::new(&vs.root(), &cfg).unwrap();
    let all: i64 = vs.variables().values().map(|t| t.numel() as i64).sum();
    assert_eq!(all, 14_714_688);
    assert_eq!(trainable_count(&vs), 0, "VGG must be frozen");
    assert_eq!(vs.variables().len(), 26, "13 convolutions x (weight, bias)");
}

#[test]
fn pose_encoder_has_six_channel_conv1() {
    let vs = VarStore::new(Device::Cpu);
    let net = PoseNet::new(&vs.root(), &PoseNetConfig::default()).unwrap();
    let vars = vs.variables();
    assert_eq!(vars["encoder.conv1.weight"].size(), vec![64, 6, 7, 7]);
    let enc: i64 = vars
        .iter()
        .filter(|(k, _)| k.starts_with("encoder.") && !k.contains("running_"))
        .map(|(_, t)| t.numel() as i64)
        .sum();
    // ResNet-18 without fc plus the second frame's 64 x 3 x 7 x 7 stem kernel.
    assert_eq!(enc, 11_176_512 + 64 * 3 * 49);
    assert_eq!(net.encoder().feature_channels(), [64, 64, 128, 256, 512]);
    // The BiLSTM: 2 layers x 2 directions, hidden 1000, layer-0 input 512 + 6, layer-1 input 2000.
    let lstm: i64 = vars
        .iter()
        .filter(|(k, _)| k.starts_with("lstm."))
        .map(|(_, t)| t.numel() as i64)
        .sum();
    let gates = 4 * 1000;
    let expected = 2 * (gates * 518 + gates * 1000 + 2 * gates)
        + 2 * (gates * 2000 + gates * 1000 + 2 * gates);
    assert_eq!(lstm, expected);
}
