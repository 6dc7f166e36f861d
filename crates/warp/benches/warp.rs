//! Benchmarks of the view reconstruction (Eq. 1) at the training resolution (128 x 416) on the
//! CPU: forward only, and forward + backward of a photometric L1 error w.r.t. pose and depth.

use criterion::{Criterion, criterion_group, criterion_main};
use fogvo_warp::{Intrinsics, reconstruct, se3};
use tch::{Device, Kind, Tensor};

const B: i64 = 4;
const H: i64 = 128;
const W: i64 = 416;

fn inputs() -> (Tensor, Tensor, Tensor, Tensor, Tensor) {
    tch::manual_seed(0);
    let opts = (Kind::Float, Device::Cpu);
    let src = Tensor::rand([B, 3, H, W], opts);
    let tgt = Tensor::rand([B, 3, H, W], opts);
    let depth = Tensor::rand([B, 1, H, W], opts) * 50.0 + 1.0;
    let pose = Tensor::from_slice(&[0.01f32, -0.02, 0.005, 0.05, 0.0, 0.8])
        .view([1, 6])
        .repeat([B, 1]);
    let k = Intrinsics::new(241.0, 245.0, 204.0, 62.0).to_tensor(4, Device::Cpu);
    (src, tgt, depth, pose, k)
}

fn bench(c: &mut Criterion) {
    tch::set_num_threads(1);
    let (src, tgt, depth, pose, k) = inputs();
    let mut g = c.benchmark_group("reconstruct_b4_128x416_cpu_1thread");
    g.sample_size(20);
    g.bench_function("forward", |bch| {
        bch.iter(|| {
            tch::no_grad(|| {
                let t = se3::pose_vec_to_matrix(&pose).unwrap();
                reconstruct(&src, &depth, &t, &k).unwrap().warped
            })
        })
    });
    g.bench_function("forward_backward", |bch| {
        bch.iter(|| {
            let p = pose.detach().set_requires_grad(true);
            let d = depth.detach().set_requires_grad(true);
            let t = se3::pose_vec_to_matrix(&p).unwrap();
            let rec = reconstruct(&src, &d, &t, &k).unwrap();
            ((rec.warped - &tgt).abs() * rec.valid)
                .mean(Kind::Float)
                .backward();
            p.grad()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
