//! Eq. 10 pose cycle-consistency between the forward and backward half-cycles.

use crate::{LossError, check};
use serde::{Deserialize, Serialize};
use tch::Tensor;

/// Length of a pose vector `[wx, wy, wz, tx, ty, tz]` (axis-angle rotation in radians, translation).
pub const POSE_DIM: i64 = 6;

/// Eq. 10 pose cycle-consistency: the Euclidean (L2) distance between the two half-cycles' pose
/// estimates of each pair, averaged over pairs,
///
/// `L_cyc = mean_pairs || p_f - p_b ||_2`.
///
/// `p_forward` and `p_backward` are (..., 6) pose vectors (e.g. (B, 6) or (B, N, 6)), same shape,
/// dtype and device. Returns a scalar >= 0, 0 iff the poses are equal; symmetric. The gradient at
/// `p_f = p_b` is defined as 0 (libtorch's norm backward), never NaN.
///
/// ```
/// use tch::Tensor;
/// let a = Tensor::from_slice(&[0.0f32, 0.0, 0.0, 3.0, 4.0, 0.0]).view([1, 6]);
/// let b = Tensor::zeros([1, 6], (tch::Kind::Float, tch::Device::Cpu));
/// let l = fogvo_losses::pose_cycle_loss(&a, &b).unwrap();
/// assert!((l.double_value(&[]) - 5.0).abs() < 1e-6);
/// ```
pub fn pose_cycle_loss(p_forward: &Tensor, p_backward: &Tensor) -> Result<Tensor, LossError> {
    PoseCycleLoss.forward(p_forward, p_backward)
}

/// The Eq. 10 loss as a struct (it has no parameters), for symmetry with the other losses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct PoseCycleLoss;

impl PoseCycleLoss {
    /// Eq. 10, as [`pose_cycle_loss`]. Returns a scalar.
    pub fn forward(&self, p_forward: &Tensor, p_backward: &Tensor) -> Result<Tensor, LossError> {
        const F: &str = "pose_cycle_loss";
        let s = p_forward.size();
        if s.len() < 2 || s.last() != Some(&POSE_DIM) || s.contains(&0) {
            return Err(LossError::Shape {
                function: F,
                arg: "p_forward",
                expected: "(..., 6) pose vectors with at least one batch dimension".to_string(),
                got: s,
            });
        }
        check::floating(F, "p_forward", p_forward)?;
        check::same(F, "p_backward", p_backward, "p_forward", p_forward)?;
        let kind = p_forward.kind();
        let dist = (p_forward - p_backward).linalg_norm(2.0, &[-1i64][..], false, kind);
        Ok(dist.mean(kind))
    }
}
