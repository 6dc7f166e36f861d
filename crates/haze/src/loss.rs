//! The multi-task depth module's haze losses: Eq. 3 (reconstruction) and Eq. 4 (auxiliary).

use crate::error::Result;
use crate::model::hazy_from_clear;
use crate::shape::{dims4, expect4};
use tch::{Kind, Tensor};

/// Frobenius norm of each image of `(B, ...)`, averaged over the batch (a scalar).
fn mean_frobenius(x: &Tensor) -> Result<Tensor> {
    let b = x.size()[0];
    let per_image = x
        .reshape([b, -1])
        .f_norm_scalaropt_dim(2.0, [1i64].as_slice(), false)?;
    Ok(per_image.mean(None::<Kind>))
}

/// Eq. 3, `L_rec = || J t + A (1 - t) - I ||_F`: the hazy image re-synthesised from the predicted
/// clear image `clear` `J` `(B, 3, H, W)`, transmission `t` `(B, 1, H, W)` and airlight `A` `(B, 3)`
/// against the input `hazy` `I` `(B, 3, H, W)`. The Frobenius norm is taken per image (over C, H, W)
/// and averaged over the batch. Gradients flow to `J`, `t` (and `A` if it requires them).
pub fn reconstruction_loss(
    clear: &Tensor,
    transmission: &Tensor,
    airlight: &Tensor,
    hazy: &Tensor,
) -> Result<Tensor> {
    let [b, _, h, w] = dims4("clear", clear, Some(3))?;
    expect4("hazy", hazy, b, 3, h, w)?;
    let rec = hazy_from_clear(clear, transmission, airlight)?;
    mean_frobenius(&(rec - hazy))
}

/// Eq. 4, `L_aux = || t - t_tra ||_F`: predicted transmission `t` `(B, 1, H, W)` against the
/// traditional estimate `t_tra` `(B, 1, H, W)` (from [`crate::traditional_transmission`]; it is
/// detached here, a target). Frobenius norm per image, averaged over the batch.
pub fn auxiliary_loss(transmission: &Tensor, traditional: &Tensor) -> Result<Tensor> {
    let [b, _, h, w] = dims4("transmission", transmission, Some(1))?;
    expect4("traditional", traditional, b, 1, h, w)?;
    crate::shape::same_device("traditional", traditional, transmission.device())?;
    mean_frobenius(&(transmission - traditional.detach()))
}

/// Eq. 3 and Eq. 4 as a configured object (weights for Eq. 13's `l_rec L_rec + l_aux L_aux`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HazeLosses {
    /// Weight `l_rec` of Eq. 3.
    pub rec_weight: f64,
    /// Weight `l_aux` of Eq. 4.
    pub aux_weight: f64,
}

impl HazeLosses {
    /// `rec_weight * L_rec(J, t, A, I) + aux_weight * L_aux(t, t_tra)`, a scalar.
    pub fn weighted(
        &self,
        clear: &Tensor,
        transmission: &Tensor,
        airlight: &Tensor,
        hazy: &Tensor,
        traditional: &Tensor,
    ) -> Result<Tensor> {
        let rec = reconstruction_loss(clear, transmission, airlight, hazy)?;
        let aux = auxiliary_loss(transmission, traditional)?;
        Ok(rec * self.rec_weight + aux * self.aux_weight)
    }
}
