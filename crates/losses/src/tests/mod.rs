//! Unit tests of fogvo-losses: known answers, invariants (proptest), PyTorch goldens, gradient checks.

mod consistency;
mod cycle;
mod device;
mod feature;
mod flow;
mod gan;
mod golden;
mod gradcheck;
mod gradient;
mod icp;
mod masks;
mod perceptual;
mod photometric;
mod smoothness;
mod ssim;
mod total;

use tch::{Device, Kind, Tensor};

/// Deterministic pseudo-random values in [0, 1) (splitmix64), independent of libtorch's global
/// generator (tests run in parallel threads).
pub(crate) fn pseudo(shape: &[i64], seed: u64, kind: Kind) -> Tensor {
    let n: i64 = shape.iter().product();
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(1);
    let data: Vec<f64> = (0..n)
        .map(|_| {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 53) as f64
        })
        .collect();
    Tensor::from_slice(&data).view(shape).to_kind(kind)
}

/// A scalar tensor's value.
pub(crate) fn val(t: &Tensor) -> f64 {
    t.double_value(&[])
}

/// Max |a - b| over all elements.
pub(crate) fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).abs().max().double_value(&[])
}

pub(crate) const CPU: Device = Device::Cpu;
