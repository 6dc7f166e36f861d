//! The same reconstruction and gradients on CUDA (runs only where a GPU is present).

use tch::{Cuda, Device, Kind, Tensor};

use super::{max_abs_diff, values};
use crate::{Intrinsics, reconstruct, se3};

#[test]
fn cuda_matches_cpu() {
    if !Cuda::is_available() {
        eprintln!("note: CUDA not available, skipping tests::cuda::cuda_matches_cpu");
        return;
    }
    let gpu = Device::Cuda(0);
    let src = Tensor::rand([2, 3, 24, 32], (Kind::Float, Device::Cpu));
    let depth = Tensor::rand([2, 1, 24, 32], (Kind::Float, Device::Cpu)) * 20.0 + 1.0;
    let pose = Tensor::from_slice(&[
        0.01f32, 0.02, -0.01, 0.1, 0.0, 0.2, -0.02, 0.0, 0.03, 0.0, 0.1, -0.1,
    ])
    .view([2, 6]);
    let k = Intrinsics::new(40.0, 40.0, 15.5, 11.5);
    let run = |device: Device| {
        let p = pose.to_device(device).set_requires_grad(true);
        let t = se3::pose_vec_to_matrix(&p).unwrap();
        let rec = reconstruct(
            &src.to_device(device),
            &depth.to_device(device),
            &t,
            &k.to_tensor(2, device),
        )
        .unwrap();
        assert_eq!(rec.warped.device(), device);
        assert_eq!(rec.valid.device(), device);
        (&rec.warped * &rec.valid).mean(Kind::Float).backward();
        (values(&rec.warped), values(&rec.valid), values(&p.grad()))
    };
    let (w_cpu, v_cpu, g_cpu) = run(Device::Cpu);
    let (w_gpu, v_gpu, g_gpu) = run(gpu);
    assert!(max_abs_diff(&w_cpu, &w_gpu) < 1e-4);
    let differing = v_cpu.iter().zip(&v_gpu).filter(|(a, b)| a != b).count();
    assert!(differing <= 2, "{differing} valid flags differ");
    assert!(
        max_abs_diff(&g_cpu, &g_gpu) < 1e-3,
        "{g_cpu:?} vs {g_gpu:?}"
    );
    // Mixed devices: K on the CPU, everything else on the GPU; the result is on the GPU.
    let t = se3::pose_vec_to_matrix(&pose.to_device(gpu)).unwrap();
    let rec = reconstruct(
        &src.to_device(gpu),
        &depth.to_device(gpu),
        &t,
        &k.to_tensor(2, Device::Cpu),
    )
    .unwrap();
    assert_eq!(rec.warped.device(), gpu);
}
