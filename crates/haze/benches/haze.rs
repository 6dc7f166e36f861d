//! Benchmarks of fogvo-haze at KITTI size (1242 x 375), single thread:
//! the whole fog synthesis (colour and gray guide), the dark channel, the guided filters,
//! and the airlight estimation. Run: `cargo bench -p fogvo-haze --bench haze`.
//!
//! Each kernel is measured twice: in wall time (`kitti_1242x375`) and in the CPU time of the
//! benchmarking thread (`kitti_1242x375_thread_cpu`, Linux `/proc/thread-self/schedstat`), which
//! does not count the time the thread waits for a core on a shared, loaded machine.

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{Criterion, Throughput, black_box, criterion_group, criterion_main};
use fogvo_haze::{FogParams, Guide, PlanarRgb, Plane, Refine, cpu, synthesize_fog};

const W: usize = 1242;
const H: usize = 375;

/// A deterministic textured frame with a ground plane and a sky band (no RNG dependency).
fn frame() -> (PlanarRgb, Plane, fogvo_warp::Intrinsics) {
    let img = PlanarRgb::from_fn(W, H, |x, y| {
        let s = ((x * 7 + y * 13) % 97) as f32 / 97.0;
        let t = ((x * 3 + y * 29) % 61) as f32 / 61.0;
        if y < 100 {
            [0.6 + 0.1 * s, 0.65, 0.7 + 0.1 * t]
        } else {
            [s, t, 0.5 * (s + t)]
        }
    })
    .unwrap_or_else(|e| panic!("frame: {e}"));
    let depth = Plane::from_fn(W, H, |x, y| {
        if y < 100 {
            80.0
        } else {
            3.0 + 4000.0 / (y as f32 + x as f32 * 0.01)
        }
    })
    .unwrap_or_else(|e| panic!("depth: {e}"));
    let k = fogvo_warp::Intrinsics::new(721.5377, 721.5377, 609.5593, 172.854);
    (img, depth, k)
}

/// CPU time of the calling thread, nanoseconds (first field of `/proc/thread-self/schedstat`).
fn thread_cpu_ns() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .next()
                .and_then(|v| v.parse::<f64>().ok())
        })
        .unwrap_or(f64::NAN)
}

/// Criterion measurement: CPU time spent by the benchmarking thread.
struct ThreadCpuTime;

/// Formats nanoseconds like criterion's wall-time formatter.
struct NsFormatter;

impl ValueFormatter for NsFormatter {
    fn scale_values(&self, ns: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if ns < 1e3 {
            (1.0, "ns")
        } else if ns < 1e6 {
            (1e-3, "µs")
        } else if ns < 1e9 {
            (1e-6, "ms")
        } else {
            (1e-9, "s")
        };
        values.iter_mut().for_each(|v| *v *= factor);
        unit
    }
    fn scale_throughputs(
        &self,
        _typical: f64,
        _t: &Throughput,
        _values: &mut [f64],
    ) -> &'static str {
        "ns"
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

impl Measurement for ThreadCpuTime {
    type Intermediate = f64;
    type Value = f64;
    fn start(&self) -> f64 {
        thread_cpu_ns()
    }
    fn end(&self, i: f64) -> f64 {
        thread_cpu_ns() - i
    }
    fn add(&self, a: &f64, b: &f64) -> f64 {
        a + b
    }
    fn zero(&self) -> f64 {
        0.0
    }
    fn to_f64(&self, v: &f64) -> f64 {
        *v
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &NsFormatter
    }
}

fn benches(c: &mut Criterion) {
    kernels(c, "kitti_1242x375");
}

fn benches_cpu(c: &mut Criterion<ThreadCpuTime>) {
    kernels(c, "kitti_1242x375_thread_cpu");
}

fn kernels<M: Measurement>(c: &mut Criterion<M>, name: &str) {
    let (img, depth, k) = frame();
    let gray = img.gray();
    let t = Plane::from_fn(W, H, |x, y| ((x + y) % 100) as f32 / 100.0)
        .unwrap_or_else(|e| panic!("t: {e}"));
    let mut g = c.benchmark_group(name);
    g.sample_size(30);
    g.bench_function("synthesize_fog_default_gray_guide", |b| {
        b.iter(|| synthesize_fog(black_box(&img), black_box(&depth), &k, &FogParams::dense()))
    });
    let color = FogParams {
        refine: Some(Refine {
            guide: Guide::Color,
            ..Refine::default()
        }),
        ..FogParams::dense()
    };
    g.bench_function("synthesize_fog_color_guide", |b| {
        b.iter(|| synthesize_fog(black_box(&img), black_box(&depth), &k, &color))
    });
    g.bench_function("dark_channel_15", |b| {
        b.iter(|| cpu::dark_channel(black_box(&img), 15))
    });
    g.bench_function("guided_filter_gray_r20", |b| {
        b.iter(|| cpu::guided_filter_gray(black_box(&gray), black_box(&t), 20, 1e-3))
    });
    g.bench_function("guided_filter_color_r20", |b| {
        b.iter(|| cpu::guided_filter_color(black_box(&img), black_box(&t), 20, 1e-3))
    });
    g.bench_function("estimate_airlight_median", |b| {
        b.iter(|| cpu::estimate_airlight(black_box(&img), fogvo_haze::AirlightMethod::Median, 15))
    });
    g.finish();
}

criterion_group!(haze, benches);
criterion_group! {
    name = haze_cpu;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = benches_cpu
}
criterion_main!(haze, haze_cpu);
