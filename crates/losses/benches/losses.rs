//! Criterion benchmarks of the kernels this crate exists for: SSIM and the full Eq. 5 pixel loss
//! (two source views with validity and explainability masks, forward and forward + backward), at
//! 128x416 and 192x640, batch 8, on CPU and, when libtorch sees one at run time, on CUDA; and the
//! gradient-free fused rayon SSIM on CPU.
//!
//! `cargo bench -p fogvo-losses --bench losses`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use fogvo_losses::{PixelLoss, SourceView, ssim_dissimilarity, ssim_dissimilarity_fused_cpu};
use std::time::Duration;
use tch::{Cuda, Device, Kind, Tensor};

const BATCH: i64 = 8;
const SIZES: [(i64, i64); 2] = [(128, 416), (192, 640)];

fn devices() -> Vec<Device> {
    let mut d = vec![Device::Cpu];
    if Cuda::is_available() {
        d.push(Device::Cuda(0));
    }
    d
}

fn sync(device: Device) {
    if let Device::Cuda(i) = device {
        Cuda::synchronize(i as i64);
    }
}

fn name(device: Device, h: i64, w: i64) -> String {
    let dev = if device == Device::Cpu { "cpu" } else { "cuda" };
    format!("{dev}/{BATCH}x3x{h}x{w}")
}

struct Inputs {
    target: Tensor,
    warped: [Tensor; 2],
    valid: [Tensor; 2],
    expl: [Tensor; 2],
}

fn inputs(device: Device, h: i64, w: i64) -> Inputs {
    tch::manual_seed(4);
    let opts = (Kind::Float, device);
    let target = Tensor::rand([BATCH, 3, h, w], opts);
    let warped = [
        (&target * 0.8 + Tensor::rand([BATCH, 3, h, w], opts) * 0.2),
        (&target * 0.7 + Tensor::rand([BATCH, 3, h, w], opts) * 0.3),
    ];
    let valid = [
        Tensor::rand([BATCH, 1, h, w], opts)
            .gt(0.1)
            .to_kind(Kind::Float),
        Tensor::rand([BATCH, 1, h, w], opts)
            .gt(0.1)
            .to_kind(Kind::Float),
    ];
    let expl = [
        Tensor::rand([BATCH, 1, h, w], opts) * 0.9 + 0.05,
        Tensor::rand([BATCH, 1, h, w], opts) * 0.9 + 0.05,
    ];
    Inputs {
        target,
        warped,
        valid,
        expl,
    }
}

fn views(i: &Inputs) -> [SourceView<'_>; 2] {
    [0, 1].map(|k| SourceView {
        warped: &i.warped[k],
        valid: Some(&i.valid[k]),
        explainability: Some(&i.expl[k]),
        identity: None,
    })
}

fn bench_ssim(c: &mut Criterion) {
    let mut g = c.benchmark_group("ssim_dissimilarity");
    for device in devices() {
        for (h, w) in SIZES {
            let i = inputs(device, h, w);
            let id = BenchmarkId::new("libtorch", name(device, h, w));
            g.bench_with_input(id, &i, |b, i| {
                b.iter(|| {
                    let d = ssim_dissimilarity(&i.warped[0], &i.target).unwrap();
                    sync(device);
                    d
                })
            });
            if device == Device::Cpu {
                let id = BenchmarkId::new("fused_rayon", name(device, h, w));
                g.bench_with_input(id, &i, |b, i| {
                    b.iter(|| ssim_dissimilarity_fused_cpu(&i.warped[0], &i.target).unwrap())
                });
            }
        }
    }
    g.finish();
}

fn bench_pixel_loss(c: &mut Criterion) {
    let loss = PixelLoss::default();
    let mut g = c.benchmark_group("pixel_loss_eq5_2views");
    for device in devices() {
        for (h, w) in SIZES {
            let i = inputs(device, h, w);
            g.bench_with_input(
                BenchmarkId::new("forward", name(device, h, w)),
                &i,
                |b, i| {
                    b.iter(|| {
                        tch::no_grad(|| {
                            loss.forward(&i.target, &views(i))
                                .unwrap()
                                .double_value(&[])
                        })
                    })
                },
            );
            let grad = Inputs {
                target: i.target.shallow_clone(),
                warped: [
                    i.warped[0].set_requires_grad(true),
                    i.warped[1].set_requires_grad(true),
                ],
                valid: [i.valid[0].shallow_clone(), i.valid[1].shallow_clone()],
                expl: [
                    i.expl[0].set_requires_grad(true),
                    i.expl[1].set_requires_grad(true),
                ],
            };
            g.bench_with_input(
                BenchmarkId::new("forward_backward", name(device, h, w)),
                &grad,
                |b, i| {
                    b.iter(|| {
                        let l = loss.forward(&i.target, &views(i)).unwrap();
                        let gs = Tensor::run_backward(
                            &[&l],
                            &[&i.warped[0], &i.warped[1]],
                            false,
                            false,
                        );
                        sync(device);
                        gs
                    })
                },
            );
        }
    }
    g.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4))
}

criterion_group! { name = benches; config = config(); targets = bench_ssim, bench_pixel_loss }
criterion_main!(benches);
