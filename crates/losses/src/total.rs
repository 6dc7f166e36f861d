//! Eq. 13 total loss: configured weights, the weighted sum, and every term's value for logging.

use crate::LossError;
use serde::{Deserialize, Serialize};
use tch::Tensor;

/// The terms of Eq. 13 (plus Eq. 5's explainability regulariser and the multi-task depth module's
/// Eq. 3-4), in the order they are summed and logged. Their names are the keys of a training
/// config's `[loss]` table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum LossTerm {
    /// Eq. 10 pose cycle-consistency `L_cyc`.
    Cycle,
    /// The photometric part of the Eq. 5 pixel loss (explainability-weighted, combined over views).
    Photometric,
    /// Eq. 5's explainability regulariser `L_reg(M)`.
    MaskReg,
    /// Eq. 6 edge-aware smoothness `L_s`.
    Smoothness,
    /// Eq. 9 adversarial (generator) loss `L_gan`.
    Gan,
    /// Eq. 11 gradient loss `L_gra`.
    Gradient,
    /// Eq. 12 perceptual loss `L_per`.
    Perceptual,
    /// Eq. 3 hazy-image reconstruction loss `L_rec` (multi-task depth).
    Rec,
    /// Eq. 4 auxiliary transmission loss `L_aux` (multi-task depth).
    Aux,
    /// Vid2Depth's 3D point-cloud alignment loss `L_3D` ([`crate::icp_loss`]); not a term of the
    /// paper (the `vid2depth` comparison preset).
    Icp,
    /// A distillation term on the pose network's rotations, `mean |w - w*|_1 / 0.01 rad` against a
    /// teacher's `w*` that the trainer computes (repro's photometric rotation refinement); not a term
    /// of the paper.
    Teacher,
    /// Zhan et al.'s spatial (left-right) photometric reconstruction of each frame from its stereo
    /// partner with the known baseline (the trainer's pixel loss of Eq. 5 on that pair); not a term of
    /// the paper (the `zhan` comparison preset).
    Stereo,
    /// Zhan et al.'s deep feature reconstruction ([`crate::feature_reconstruction_loss`]); not a term
    /// of the paper (the `zhan` comparison preset).
    Feature,
}

impl LossTerm {
    /// Every term, in summation and logging order (the order `repro train` has always summed them,
    /// so a refactor of the trainer keeps its losses bit for bit).
    pub const ALL: [LossTerm; 13] = [
        LossTerm::Cycle,
        LossTerm::Photometric,
        LossTerm::MaskReg,
        LossTerm::Smoothness,
        LossTerm::Gan,
        LossTerm::Gradient,
        LossTerm::Perceptual,
        LossTerm::Rec,
        LossTerm::Aux,
        LossTerm::Icp,
        LossTerm::Teacher,
        LossTerm::Stereo,
        LossTerm::Feature,
    ];

    /// The term's log name, the same as its [`LossWeights`] field and its `[loss]` config key:
    /// `cycle`, `photometric`, `mask_reg`, `smoothness`, `gan`, `gradient`, `perceptual`, `rec`, `aux`,
    /// `icp`, `teacher`, `stereo`, `feature`.
    pub fn name(self) -> &'static str {
        match self {
            LossTerm::Cycle => "cycle",
            LossTerm::Photometric => "photometric",
            LossTerm::MaskReg => "mask_reg",
            LossTerm::Smoothness => "smoothness",
            LossTerm::Gan => "gan",
            LossTerm::Gradient => "gradient",
            LossTerm::Perceptual => "perceptual",
            LossTerm::Rec => "rec",
            LossTerm::Aux => "aux",
            LossTerm::Icp => "icp",
            LossTerm::Teacher => "teacher",
            LossTerm::Stereo => "stereo",
            LossTerm::Feature => "feature",
        }
    }
}

/// Default `lambda_p`: the pixel loss is the reference term.
pub const DEFAULT_PHOTOMETRIC_WEIGHT: f64 = 1.0;
/// Default `lambda_reg` of Eq. 5 (SfMLearner's 0.2), relative to `lambda_p`.
pub const DEFAULT_MASK_REG_WEIGHT: f64 = crate::MASK_REG_WEIGHT;
/// Default `lambda_s` (monodepth2's 1e-3 on mean-normalised disparity; divided by 2^scale per level).
pub const DEFAULT_SMOOTHNESS_WEIGHT: f64 = 1e-3;
/// Default `lambda_gan`: small, so the LSGAN term regularises rather than dominates the pixel loss.
pub const DEFAULT_GAN_WEIGHT: f64 = 0.01;
/// Default `lambda_cyc`.
pub const DEFAULT_CYCLE_WEIGHT: f64 = 0.1;
/// Default `lambda_gra`: gradient differences are about half the size of intensity differences.
pub const DEFAULT_GRADIENT_WEIGHT: f64 = 0.5;
/// Default `lambda_per`: relu5_1 feature MSE is O(1), larger than the pixel loss.
pub const DEFAULT_PERCEPTUAL_WEIGHT: f64 = 0.01;
/// Default `lambda_rec` of Eq. 3, for fogvo-haze's Frobenius-norm `L_rec` (it grows with the square
/// root of the pixel count: 0.005 suits 64x192 to 128x416 images).
pub const DEFAULT_REC_WEIGHT: f64 = 0.005;
/// Default `lambda_aux` of Eq. 4, for fogvo-haze's Frobenius-norm `L_aux`.
pub const DEFAULT_AUX_WEIGHT: f64 = 0.005;
/// Default `lambda_3D` of Vid2Depth's point-cloud loss: 0, off (it is not a term of the paper; the
/// `vid2depth` preset sets it).
pub const DEFAULT_ICP_WEIGHT: f64 = 0.0;
/// Default weight of the rotation-distillation term: 0, off (not a term of the paper).
pub const DEFAULT_TEACHER_WEIGHT: f64 = 0.0;
/// Default weight of Zhan et al.'s stereo photometric term: 0, off (the `zhan` preset sets it).
pub const DEFAULT_STEREO_WEIGHT: f64 = 0.0;
/// Default weight of Zhan et al.'s feature reconstruction term: 0, off (the `zhan` preset sets it).
pub const DEFAULT_FEATURE_WEIGHT: f64 = 0.0;

/// The weights `lambda` of Eq. 13,
///
/// `L = l_p (L_photo + l_reg L_reg) + l_s L_s + l_gan L_gan + l_cyc L_cyc + l_gra L_gra + l_per L_per (+ l_rec L_rec + l_aux L_aux) (+ l_3D L_3D + l_t L_teacher + l_st L_stereo + l_ft L_feature)`,
///
/// named as the keys of a training config's `[loss]` table. `mask_reg` is Eq. 5's `lambda_reg`,
/// relative to `photometric`: the `mask_reg` term enters the sum with `photometric * mask_reg`.
/// The paper gives no values; the defaults (the `DEFAULT_*_WEIGHT` constants) are this project's
/// choice and those of its shipped configs: photometric 1, mask_reg 0.2, smoothness 1e-3, gan 0.01,
/// cycle 0.1, gradient 0.5, perceptual 0.01, rec 0.005, aux 0.005, icp 0 (Vid2Depth's `L_3D`, off), teacher 0 (off),
/// stereo 0 and feature 0 (Zhan et al.'s terms, off).
/// In TOML every field is optional
/// (missing ones take the default) and unknown fields are an error:
///
/// ```
/// let w: fogvo_losses::LossWeights = serde_json::from_str(r#"{ "cycle": 0.5 }"#).unwrap();
/// assert_eq!(w.cycle, 0.5);
/// assert_eq!(w.photometric, fogvo_losses::DEFAULT_PHOTOMETRIC_WEIGHT);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LossWeights {
    /// `lambda_p` of the Eq. 5 pixel loss.
    pub photometric: f64,
    /// `lambda_reg` of Eq. 5's explainability regulariser (relative to `photometric`).
    pub mask_reg: f64,
    /// `lambda_s` of the Eq. 6 smoothness (at scale 0).
    pub smoothness: f64,
    /// `lambda_gan` of the Eq. 9 generator loss.
    pub gan: f64,
    /// `lambda_cyc` of the Eq. 10 pose cycle loss.
    pub cycle: f64,
    /// `lambda_gra` of the Eq. 11 gradient loss.
    pub gradient: f64,
    /// `lambda_per` of the Eq. 12 perceptual loss.
    pub perceptual: f64,
    /// `lambda_rec` of the Eq. 3 hazy-image reconstruction loss.
    pub rec: f64,
    /// `lambda_aux` of the Eq. 4 auxiliary transmission loss.
    pub aux: f64,
    /// `lambda_3D` of Vid2Depth's point-cloud alignment loss (0 = not computed).
    pub icp: f64,
    /// Weight of the rotation-distillation term [`LossTerm::Teacher`] (0 = not computed).
    pub teacher: f64,
    /// Weight of the stereo photometric term [`LossTerm::Stereo`] (0 = not computed).
    pub stereo: f64,
    /// Weight of the feature reconstruction term [`LossTerm::Feature`] (0 = not computed).
    pub feature: f64,
}

impl Default for LossWeights {
    fn default() -> Self {
        Self {
            photometric: DEFAULT_PHOTOMETRIC_WEIGHT,
            mask_reg: DEFAULT_MASK_REG_WEIGHT,
            smoothness: DEFAULT_SMOOTHNESS_WEIGHT,
            gan: DEFAULT_GAN_WEIGHT,
            cycle: DEFAULT_CYCLE_WEIGHT,
            gradient: DEFAULT_GRADIENT_WEIGHT,
            perceptual: DEFAULT_PERCEPTUAL_WEIGHT,
            rec: DEFAULT_REC_WEIGHT,
            aux: DEFAULT_AUX_WEIGHT,
            icp: DEFAULT_ICP_WEIGHT,
            teacher: DEFAULT_TEACHER_WEIGHT,
            stereo: DEFAULT_STEREO_WEIGHT,
            feature: DEFAULT_FEATURE_WEIGHT,
        }
    }
}

impl LossWeights {
    /// The weight `term` enters the sum with (`photometric * mask_reg` for [`LossTerm::MaskReg`]).
    pub fn weight(&self, term: LossTerm) -> f64 {
        match term {
            LossTerm::Cycle => self.cycle,
            LossTerm::Photometric => self.photometric,
            LossTerm::MaskReg => self.photometric * self.mask_reg,
            LossTerm::Smoothness => self.smoothness,
            LossTerm::Gan => self.gan,
            LossTerm::Gradient => self.gradient,
            LossTerm::Perceptual => self.perceptual,
            LossTerm::Rec => self.rec,
            LossTerm::Aux => self.aux,
            LossTerm::Icp => self.icp,
            LossTerm::Teacher => self.teacher,
            LossTerm::Stereo => self.stereo,
            LossTerm::Feature => self.feature,
        }
    }

    /// Whether `term` contributes (its weight is non-zero): a trainer may skip computing the others.
    pub fn is_enabled(&self, term: LossTerm) -> bool {
        self.weight(term) != 0.0
    }

    /// Every weight must be finite and >= 0 (the error names the field).
    pub fn validate(&self) -> Result<(), LossError> {
        let fields = [
            ("photometric", self.photometric),
            ("mask_reg", self.mask_reg),
            ("smoothness", self.smoothness),
            ("gan", self.gan),
            ("cycle", self.cycle),
            ("gradient", self.gradient),
            ("perceptual", self.perceptual),
            ("rec", self.rec),
            ("aux", self.aux),
            ("icp", self.icp),
            ("teacher", self.teacher),
            ("stereo", self.stereo),
            ("feature", self.feature),
        ];
        for (name, w) in fields {
            if !(w.is_finite() && w >= 0.0) {
                return Err(LossError::Parameter {
                    function: "LossWeights::validate",
                    name,
                    value: w,
                    reason: "a loss weight must be finite and >= 0",
                });
            }
        }
        Ok(())
    }
}

/// The computed loss terms to combine, each a scalar tensor; `None` = not computed this step (the
/// variant does not use it), which leaves it out of the sum and the log.
#[derive(Debug, Default)]
pub struct LossTerms {
    /// Eq. 10 `L_cyc`.
    pub cycle: Option<Tensor>,
    /// Eq. 5's photometric part.
    pub photometric: Option<Tensor>,
    /// Eq. 5's `L_reg(M)`.
    pub mask_reg: Option<Tensor>,
    /// Eq. 6 `L_s`.
    pub smoothness: Option<Tensor>,
    /// Eq. 9 generator part of `L_gan`.
    pub gan: Option<Tensor>,
    /// Eq. 11 `L_gra`.
    pub gradient: Option<Tensor>,
    /// Eq. 12 `L_per`.
    pub perceptual: Option<Tensor>,
    /// Eq. 3 `L_rec`.
    pub rec: Option<Tensor>,
    /// Eq. 4 `L_aux`.
    pub aux: Option<Tensor>,
    /// Vid2Depth's `L_3D`.
    pub icp: Option<Tensor>,
    /// The rotation-distillation term.
    pub teacher: Option<Tensor>,
    /// Zhan et al.'s stereo photometric term.
    pub stereo: Option<Tensor>,
    /// Zhan et al.'s feature reconstruction term.
    pub feature: Option<Tensor>,
}

impl LossTerms {
    /// The tensor of `term`, if computed.
    pub fn get(&self, term: LossTerm) -> Option<&Tensor> {
        match term {
            LossTerm::Cycle => self.cycle.as_ref(),
            LossTerm::Photometric => self.photometric.as_ref(),
            LossTerm::MaskReg => self.mask_reg.as_ref(),
            LossTerm::Smoothness => self.smoothness.as_ref(),
            LossTerm::Gan => self.gan.as_ref(),
            LossTerm::Gradient => self.gradient.as_ref(),
            LossTerm::Perceptual => self.perceptual.as_ref(),
            LossTerm::Rec => self.rec.as_ref(),
            LossTerm::Aux => self.aux.as_ref(),
            LossTerm::Icp => self.icp.as_ref(),
            LossTerm::Teacher => self.teacher.as_ref(),
            LossTerm::Stereo => self.stereo.as_ref(),
            LossTerm::Feature => self.feature.as_ref(),
        }
    }
}

/// One logged term of a [`TotalLoss`].
#[derive(Debug)]
pub struct TermValue {
    /// Which term.
    pub term: LossTerm,
    /// Its weight `lambda`.
    pub weight: f64,
    /// Its unweighted value, detached (a scalar tensor on the loss's device).
    pub value: Tensor,
}

/// The result of [`total_loss`]: the weighted sum to back-propagate and every term's value.
#[derive(Debug)]
pub struct TotalLoss {
    /// `sum_i lambda_i L_i` over the computed terms (scalar, differentiable).
    pub total: Tensor,
    /// The computed terms in [`LossTerm::ALL`] order, unweighted and detached.
    pub terms: Vec<TermValue>,
}

impl TotalLoss {
    /// The values as `(name, f64)` pairs for logging, `("total", ...)` first, then each computed
    /// term (unweighted) by [`LossTerm::name`]. Reads the tensors back (a device sync on CUDA).
    pub fn values(&self) -> Result<Vec<(&'static str, f64)>, LossError> {
        let read = |t: &Tensor| {
            t.f_double_value(&[]).map_err(|source| LossError::Torch {
                function: "TotalLoss::values",
                source,
            })
        };
        let mut out = Vec::with_capacity(self.terms.len() + 1);
        out.push(("total", read(&self.total)?));
        for t in &self.terms {
            out.push((t.term.name(), read(&t.value)?));
        }
        Ok(out)
    }
}

/// Eq. 13: the weighted sum of the computed terms, `L = sum_i lambda_i L_i` over the `Some` entries of
/// `terms`, and each term's unweighted value. Every term must be a scalar (one element) of one
/// floating dtype and device; at least one must be present; the weights must pass
/// [`LossWeights::validate`].
pub fn total_loss(weights: &LossWeights, terms: &LossTerms) -> Result<TotalLoss, LossError> {
    const F: &str = "total_loss";
    weights.validate()?;
    let mut total: Option<Tensor> = None;
    let mut logged = Vec::new();
    let mut first: Option<&Tensor> = None;
    for term in LossTerm::ALL {
        let Some(t) = terms.get(term) else { continue };
        if t.numel() != 1 {
            return Err(LossError::Shape {
                function: F,
                arg: term.name(),
                expected: "a scalar loss (one element)".to_string(),
                got: t.size(),
            });
        }
        crate::check::floating(F, term.name(), t)?;
        if let Some(f) = first {
            crate::check::like(F, term.name(), t, "the first computed term", f, true)?;
        } else {
            first = Some(t);
        }
        let t = t.reshape([0i64; 0]);
        let w = weights.weight(term);
        let weighted = &t * w;
        total = Some(match total {
            None => weighted,
            Some(s) => s + weighted,
        });
        logged.push(TermValue {
            term,
            weight: w,
            value: t.detach(),
        });
    }
    let total = total.ok_or(LossError::Empty {
        function: F,
        arg: "terms",
        what: "at least one computed loss term",
    })?;
    Ok(TotalLoss {
        total,
        terms: logged,
    })
}
