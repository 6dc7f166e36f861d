//! Unit tests of fogvo-nets: shapes, parameter counts, PyTorch parity, weights I/O, determinism.

mod counts;
mod parity;
mod shapes;
mod weights_io;

use tch::{Device, Kind, Tensor};

/// Uniform [0, 1) images (B, C, H, W) on the CPU.
pub(crate) fn images(b: i64, c: i64, h: i64, w: i64) -> Tensor {
    Tensor::rand([b, c, h, w], (Kind::Float, Device::Cpu))
}

/// Largest absolute difference between two tensors.
pub(crate) fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    assert_eq!(a.size(), b.size(), "shapes differ");
    (a - b).abs().max().double_value(&[])
}
