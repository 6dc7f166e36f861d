//! CPU / CUDA parity of every loss. Runs only where libtorch sees a GPU (the GPU check); on a
//! CPU-only machine it returns at once and says so on stderr.

use super::{pseudo, val};
use crate::*;
use tch::{Cuda, Device, Kind, Tensor};

fn all_losses(device: Device) -> Vec<f64> {
    let on = |t: Tensor| t.to_device(device);
    let t = on(pseudo(&[2, 3, 16, 24], 1, Kind::Float));
    let p = on(pseudo(&[2, 3, 16, 24], 2, Kind::Float));
    let v = on(pseudo(&[2, 1, 16, 24], 3, Kind::Float)
        .gt(0.2)
        .to_kind(Kind::Float));
    let e = on(pseudo(&[2, 1, 16, 24], 4, Kind::Float) * 0.8 + 0.1);
    let d = on(pseudo(&[2, 1, 16, 24], 5, Kind::Float) + 0.1);
    let view = SourceView {
        warped: &p,
        valid: Some(&v),
        explainability: Some(&e),
        identity: None,
    };
    let min = PixelLoss {
        reduction: SourceReduction::Min,
        ..PixelLoss::default()
    };
    let out = [
        ssim_loss(&p, &t, Some(&v)).unwrap(),
        PixelLoss::default().forward(&t, &[view]).unwrap(),
        min.forward(&t, &[view, SourceView::new(&t)]).unwrap(),
        edge_aware_smoothness(&d, &t, Some(&v)).unwrap(),
        gradient_loss(&p, &t, Some(&v)).unwrap(),
        lsgan_discriminator_loss(&d.view([-1, 1]), &e.view([-1, 1])).unwrap(),
        pose_cycle_loss(&p.view([-1, 6]), &t.view([-1, 6])).unwrap(),
    ];
    out.iter().map(val).collect()
}

#[test]
fn every_loss_agrees_on_cpu_and_cuda() {
    if !Cuda::is_available() {
        eprintln!("every_loss_agrees_on_cpu_and_cuda: no CUDA device, nothing to compare");
        return;
    }
    let cpu = all_losses(Device::Cpu);
    let gpu = all_losses(Device::Cuda(0));
    for (i, (a, b)) in cpu.iter().zip(&gpu).enumerate() {
        assert!(
            (a - b).abs() <= 1e-5 * (1.0 + a.abs()),
            "loss {i}: cpu {a} cuda {b}"
        );
    }
    // Arguments on different devices are a typed error, not a libtorch panic.
    let a = Tensor::zeros([1, 3, 4, 4], (Kind::Float, Device::Cpu));
    let b = a.to_device(Device::Cuda(0));
    assert!(matches!(
        ssim_loss(&a, &b, None),
        Err(LossError::Device { arg: "y", .. })
    ));
}
