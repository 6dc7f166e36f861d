//! Eq. 7-9 least-squares GAN losses (binary coding: 1 for real, 0 for synthesised).

use crate::{LossError, check};
use serde::{Deserialize, Serialize};
use tch::Tensor;

/// LSGAN target of the discriminator for real images.
pub const LSGAN_REAL_LABEL: f64 = 1.0;
/// LSGAN target of the discriminator for synthesised images.
pub const LSGAN_FAKE_LABEL: f64 = 0.0;

/// Eq. 7, the discriminator's least-squares loss for one half-cycle:
///
/// `L_D = E[(D(I) - 1)^2] + E[D(Î)^2]`.
///
/// `d_real` = D(real image) and `d_fake` = D(synthesised image) are the discriminator's raw outputs
/// (no sigmoid), any non-empty shape each (e.g. (B, 1)), same dtype and device. Compute `d_fake` on the
/// *detached* synthesised image so that this loss trains only D. Returns a scalar, 0 exactly at
/// D(real) = 1, D(fake) = 0.
pub fn lsgan_discriminator_loss(d_real: &Tensor, d_fake: &Tensor) -> Result<Tensor, LossError> {
    LsganLoss::default().discriminator(&[(d_real, d_fake)])
}

/// Eq. 8, the generator's least-squares loss for one half-cycle: `L_G = E[(D(Î) - 1)^2]`.
///
/// `d_fake` = D(synthesised image, not detached), any non-empty shape. Returns a scalar, 0 at D(fake) = 1.
pub fn lsgan_generator_loss(d_fake: &Tensor) -> Result<Tensor, LossError> {
    LsganLoss::default().generator(&[d_fake])
}

/// The configured LSGAN loss over one or both half-cycles (Eq. 9 sums the forward and backward
/// terms). Default labels: real [`LSGAN_REAL_LABEL`], fake [`LSGAN_FAKE_LABEL`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LsganLoss {
    /// Target `b` of D on real images.
    pub real_label: f64,
    /// Target `a` of D on synthesised images.
    pub fake_label: f64,
}

impl Default for LsganLoss {
    fn default() -> Self {
        Self {
            real_label: LSGAN_REAL_LABEL,
            fake_label: LSGAN_FAKE_LABEL,
        }
    }
}

impl LsganLoss {
    /// `sum_h E[(D(I_h) - b)^2] + E[(D(Î_h) - a)^2]` over the half-cycles `h` given as
    /// `(d_real, d_fake)` pairs (one pair: Eq. 7; forward and backward: the D part of Eq. 9).
    pub fn discriminator(&self, halves: &[(&Tensor, &Tensor)]) -> Result<Tensor, LossError> {
        const F: &str = "lsgan_discriminator_loss";
        self.check(F)?;
        let (first, _) = halves.first().ok_or(LossError::Empty {
            function: F,
            arg: "halves",
            what: "at least one (d_real, d_fake) pair",
        })?;
        let mut terms = Vec::with_capacity(2 * halves.len());
        for (real, fake) in halves {
            scores(F, "d_real", real, first)?;
            scores(F, "d_fake", fake, first)?;
            terms.push((*real - self.real_label).square().mean(real.kind()));
            terms.push((*fake - self.fake_label).square().mean(fake.kind()));
        }
        Ok(Tensor::stack(&terms, 0).sum(first.kind()))
    }

    /// `sum_h E[(D(Î_h) - b)^2]` over the half-cycles' `d_fake` (one: Eq. 8; both: the G part of Eq. 9).
    pub fn generator(&self, d_fakes: &[&Tensor]) -> Result<Tensor, LossError> {
        const F: &str = "lsgan_generator_loss";
        self.check(F)?;
        let first = d_fakes.first().ok_or(LossError::Empty {
            function: F,
            arg: "d_fakes",
            what: "at least one d_fake",
        })?;
        let mut terms = Vec::with_capacity(d_fakes.len());
        for fake in d_fakes {
            scores(F, "d_fake", fake, first)?;
            terms.push((*fake - self.real_label).square().mean(fake.kind()));
        }
        Ok(Tensor::stack(&terms, 0).sum(first.kind()))
    }

    fn check(&self, function: &'static str) -> Result<(), LossError> {
        check::parameter(
            function,
            "real_label",
            self.real_label,
            f64::MIN,
            f64::MAX,
            "must be finite",
        )?;
        check::parameter(
            function,
            "fake_label",
            self.fake_label,
            f64::MIN,
            f64::MAX,
            "must be finite",
        )
    }
}

fn scores(
    function: &'static str,
    arg: &'static str,
    t: &Tensor,
    first: &Tensor,
) -> Result<(), LossError> {
    if t.numel() == 0 {
        return Err(LossError::Shape {
            function,
            arg,
            expected: "a non-empty tensor".to_string(),
            got: t.size(),
        });
    }
    check::floating(function, arg, t)?;
    check::like(function, arg, t, "the first score", first, true)
}
