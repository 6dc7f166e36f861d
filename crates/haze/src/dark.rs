//! Dark channel prior on tensors (He, Sun, Tang, CVPR 2009).

use crate::cpu::filters::patch_radius;
use crate::error::Result;
use crate::shape::dims4;
use tch::Tensor;

/// Side of the dark channel's square patch, 15 x 15 (He et al.; the paper's `t_tra`).
pub const DCP_PATCH: usize = 15;
/// Weight `omega` of the dark channel in the traditional transmission, 0.95 (He et al.).
pub const DCP_OMEGA: f32 = 0.95;

/// Dark channel `dark(x) = min_{y in Omega(x)} min_c I_c(y)`, `Omega` a clamped `patch x patch`
/// window (odd `patch`, default [`DCP_PATCH`]): `image` `(B, C, H, W)` -> `(B, 1, H, W)`.
/// Computed as `-max_pool(-min_c I)` (implicit -inf padding = clamped window), separably: a
/// `patch x 1` pool then a `1 x patch` one, the same minimum with `2 patch` comparisons per pixel
/// instead of `patch^2`. Differentiable (the gradient flows to the arg-min pixel).
pub fn dark_channel(image: &Tensor, patch: usize) -> Result<Tensor> {
    dims4("image", image, None)?;
    let r = patch_radius("patch", patch)? as i64;
    let k = 2 * r + 1;
    let minc = image.amin([1i64].as_slice(), true);
    let neg = -minc;
    let rows = neg.f_max_pool2d([k, 1], [1, 1], [r, 0], [1, 1], false)?;
    Ok(-rows.f_max_pool2d([1, k], [1, 1], [0, r], [1, 1], false)?)
}
