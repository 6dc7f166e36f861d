//! Unit and property tests of fogvo-warp (one module per source file).

use nalgebra::{Matrix3, Matrix4};
use tch::{Device, Kind, Tensor};

mod camera;
mod cpu;
mod cuda;
mod depth;
mod errors;
mod flow;
mod grad;
mod intrinsics;
mod pyramid;
mod reconstruct;
mod se3;

/// A Double tensor of the given shape from f64 values.
pub(crate) fn t64(values: &[f64], shape: &[i64]) -> Tensor {
    Tensor::from_slice(values).view(shape)
}

/// All values of a tensor as f64, flattened.
pub(crate) fn values(t: &Tensor) -> Vec<f64> {
    Vec::<f64>::try_from(
        t.to_device(Device::Cpu)
            .to_kind(Kind::Double)
            .flatten(0, -1),
    )
    .unwrap()
}

/// The `i`-th (3, 3) block of a (B, 3, 3) tensor.
pub(crate) fn mat3(t: &Tensor, i: i64) -> Matrix3<f64> {
    Matrix3::from_row_slice(&values(&t.get(i)))
}

/// The `i`-th (4, 4) block of a (B, 4, 4) tensor.
pub(crate) fn mat4(t: &Tensor, i: i64) -> Matrix4<f64> {
    Matrix4::from_row_slice(&values(&t.get(i)))
}

/// A (B, 4, 4) Double tensor from nalgebra matrices.
pub(crate) fn mat4_tensor(ms: &[Matrix4<f64>]) -> Tensor {
    let v: Vec<f64> = ms
        .iter()
        .flat_map(|m| m.transpose().as_slice().to_vec())
        .collect();
    let b = i64::try_from(ms.len()).unwrap();
    t64(&v, &[b, 4, 4])
}

/// Largest absolute difference of two equally long slices.
pub(crate) fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// A (1, 3, 3) Double tensor from an nalgebra matrix.
pub(crate) fn mat3_tensor(m: &Matrix3<f64>) -> Tensor {
    t64(m.transpose().as_slice(), &[1, 3, 3])
}
