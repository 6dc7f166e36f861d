//! Criterion benchmarks of fogvo-nets at the KITTI training size 128x416.
//!
//! - `depthnet_r50` / `multitask_r50`: forward (eval, no grad) and forward+backward (train) at batch 4;
//! - `posenet`: the same on snippets of 3 frames (2 pairs) at batch 4;
//! - `posenet_online`: inference on one consecutive pair (batch 1, L = 2), the odometry's rate
//!   (throughput in pairs = frames per second): poses only (the test-time path) and with masks.
//!
//! Every group runs on the CPU and, when libtorch sees one at run time, on CUDA device 0.
//! Run: `cargo bench -p fogvo-nets` (filter: `cargo bench -p fogvo-nets -- posenet_online`).
//! `FOGVO_BENCH_THREADS=n` sets libtorch's intra-op CPU threads (default: libtorch's choice).

use criterion::{
    BenchmarkId, Criterion, SamplingMode, Throughput, criterion_group, criterion_main,
};
use fogvo_nets::{DepthNet, EncoderDecoderConfig, MultiTaskDepthNet, PoseNet, PoseNetConfig};
use std::time::Duration;
use tch::{Device, Kind, Tensor, nn::VarStore};

const H: i64 = 128;
const W: i64 = 416;
const BATCH: i64 = 4;
const SNIPPET: i64 = 3;

/// Applies `FOGVO_BENCH_THREADS` once.
fn set_threads() {
    if let Some(n) = std::env::var("FOGVO_BENCH_THREADS")
        .ok()
        .and_then(|v| v.parse::<i32>().ok())
    {
        tch::set_num_threads(n);
    }
}

fn devices() -> Vec<Device> {
    set_threads();
    let mut d = vec![Device::Cpu];
    if tch::Cuda::is_available() {
        d.push(Device::Cuda(0));
    }
    d
}

fn name(device: Device) -> &'static str {
    if device.is_cuda() { "cuda" } else { "cpu" }
}

fn sync(device: Device) {
    if let Device::Cuda(i) = device {
        tch::Cuda::synchronize(i as i64);
    }
}

fn configure<'a>(
    c: &'a mut Criterion,
    group: &str,
) -> criterion::BenchmarkGroup<'a, criterion::measurement::WallTime> {
    let mut g = c.benchmark_group(group);
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .warm_up_time(Duration::from_secs(2));
    g.measurement_time(Duration::from_secs(10));
    g
}

fn depth_benches(c: &mut Criterion) {
    for device in devices() {
        let x = Tensor::rand([BATCH, 3, H, W], (Kind::Float, device));
        let vs = VarStore::new(device);
        let depth = DepthNet::new(&(vs.root() / "depth"), &EncoderDecoderConfig::default())
            .expect("depth net");
        let multi =
            MultiTaskDepthNet::new(&(vs.root() / "multi"), &EncoderDecoderConfig::default())
                .expect("multi-task net");
        let mut g = configure(c, "depthnet_r50");
        g.throughput(Throughput::Elements(BATCH as u64));
        g.bench_function(BenchmarkId::new("forward", name(device)), |b| {
            b.iter(|| {
                let _g = tch::no_grad_guard();
                let out = depth.forward_t(&x, false).expect("forward");
                sync(device);
                out
            })
        });
        g.bench_function(BenchmarkId::new("forward_backward", name(device)), |b| {
            b.iter(|| {
                let out = depth.forward_t(&x, true).expect("forward");
                let loss = out
                    .iter()
                    .map(|d| d.mean(Kind::Float))
                    .fold(Tensor::from(0f32).to_device(device), |a, b| a + b);
                loss.backward();
                sync(device);
            })
        });
        g.finish();
        let mut g = configure(c, "multitask_r50");
        g.throughput(Throughput::Elements(BATCH as u64));
        g.bench_function(BenchmarkId::new("forward", name(device)), |b| {
            b.iter(|| {
                let _g = tch::no_grad_guard();
                let out = multi.forward_t(&x, false).expect("forward");
                sync(device);
                out
            })
        });
        g.bench_function(BenchmarkId::new("forward_backward", name(device)), |b| {
            b.iter(|| {
                let out = multi.forward_t(&x, true).expect("forward");
                let loss = out
                    .disparities
                    .iter()
                    .chain(&out.transmissions)
                    .map(|d| d.mean(Kind::Float))
                    .fold(Tensor::from(0f32).to_device(device), |a, b| a + b);
                loss.backward();
                sync(device);
            })
        });
        g.finish();
    }
}

fn pose_benches(c: &mut Criterion) {
    for device in devices() {
        let vs = VarStore::new(device);
        let pose = PoseNet::new(&vs.root(), &PoseNetConfig::default()).expect("pose net");
        let snippet = Tensor::rand([BATCH, SNIPPET, 3, H, W], (Kind::Float, device));
        let mut g = configure(c, "posenet");
        g.throughput(Throughput::Elements((BATCH * (SNIPPET - 1)) as u64));
        g.bench_function(BenchmarkId::new("forward", name(device)), |b| {
            b.iter(|| {
                let _g = tch::no_grad_guard();
                let out = pose.forward_t(&snippet, false).expect("forward");
                sync(device);
                out
            })
        });
        g.bench_function(BenchmarkId::new("forward_backward", name(device)), |b| {
            b.iter(|| {
                let out = pose.forward_t(&snippet, true).expect("forward");
                let mut loss = out.poses.abs().mean(Kind::Float);
                for m in &out.masks {
                    loss += m.mean(Kind::Float);
                }
                loss.backward();
                sync(device);
            })
        });
        g.finish();
        let pair = Tensor::rand([1, 2, 3, H, W], (Kind::Float, device));
        let mut g = configure(c, "posenet_online");
        g.throughput(Throughput::Elements(1));
        g.bench_function(BenchmarkId::new("pair_poses_only", name(device)), |b| {
            b.iter(|| {
                let _g = tch::no_grad_guard();
                let out = pose.poses_t(&pair, false).expect("forward");
                sync(device);
                out
            })
        });
        g.bench_function(
            BenchmarkId::new("pair_poses_and_masks", name(device)),
            |b| {
                b.iter(|| {
                    let _g = tch::no_grad_guard();
                    let out = pose.forward_t(&pair, false).expect("forward");
                    sync(device);
                    out
                })
            },
        );
        g.finish();
    }
}

criterion_group!(benches, depth_benches, pose_benches);
criterion_main!(benches);
