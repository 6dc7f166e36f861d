//! fogvo-nets with fogvo-losses: VGG-16 features as the perceptual loss's extractor (Eq. 12).

use fogvo_losses::perceptual_loss;
use fogvo_nets::{Vgg16Features, VggConfig};
use tch::{Device, Kind, Tensor, nn::VarStore};

#[test]
fn vgg16_features_drive_the_perceptual_loss() {
    tch::manual_seed(5);
    let vs = VarStore::new(Device::Cpu);
    let vgg = Vgg16Features::new(&vs.root(), &VggConfig::tiny()).unwrap();
    let target = Tensor::rand([2, 3, 64, 96], (Kind::Float, Device::Cpu));
    let same = perceptual_loss(&vgg, &target, &target, None).unwrap();
    assert_eq!(same.double_value(&[]), 0.0);
    let pred = (&target * 0.5 + 0.25).set_requires_grad(true);
    let loss = perceptual_loss(&vgg, &pred, &target, None).unwrap();
    assert!(loss.double_value(&[]) > 0.0);
    loss.backward();
    assert!(
        pred.grad().abs().sum(Kind::Float).double_value(&[]) > 0.0,
        "gradient must reach the image"
    );
    assert!(
        vs.trainable_variables().is_empty(),
        "the extractor stays frozen"
    );
}
