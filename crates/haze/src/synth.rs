//! Fog synthesis on CPU images, the Foggy Cityscapes pipeline (Sakaridis, Dai, Van Gool, IJCV 2018):
//! ray distance -> `t = exp(-beta l)` -> guided-filter refinement with the clear image as guide ->
//! clip to `[0, 1]` -> airlight from the clear image -> Eq. 2 `I = J t + A (1 - t)`.

use crate::airlight::AirlightMethod;
use crate::cpu;
use crate::dark::DCP_PATCH;
use crate::error::{HazeError, Result};
use crate::guided::GuidedFilter;
use crate::image::{PlanarRgb, Plane};
use crate::model::{RayIntrinsics, check_beta};
use crate::noise::smooth_noise;

/// Light fog, beta = 0.005 m^-1 (meteorological optical range 3 / beta, about 600 m).
pub const BETA_LIGHT: f32 = 0.005;
/// Medium fog, beta = 0.01 m^-1 (about 300 m).
pub const BETA_MEDIUM: f32 = 0.01;
/// Dense fog, beta = 0.02 m^-1 (about 150 m); the paper's setting.
pub const BETA_DENSE: f32 = 0.02;

/// Where the airlight of the synthetic fog comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Airlight {
    /// Estimated from the clear image with the dark channel ([`crate::cpu::estimate_airlight`]).
    Auto(AirlightMethod),
    /// A given colour `[r, g, b]` in `[0, 1]`.
    Fixed([f32; 3]),
}

/// Which guide the transmission refinement uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Guide {
    /// The clear image's gray value (BT.601 luma), one channel: 6 box filters (the default: it
    /// meets the 10 ms per KITTI frame budget).
    #[default]
    Gray,
    /// The clear image's three channels (He et al.'s colour guided filter, as MATLAB's
    /// `imguidedfilter` with an RGB guide in the Foggy Cityscapes code): 17 box filters, about 2.5x
    /// slower.
    Color,
}

/// Guided-filter refinement of the synthetic transmission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refine {
    /// Window and regulariser (Foggy Cityscapes: window 41, eps 1e-3).
    pub filter: GuidedFilter,
    /// The guide built from the clear image.
    pub guide: Guide,
}

impl Default for Refine {
    /// Window 41, eps 1e-3, gray guide.
    fn default() -> Self {
        Self {
            filter: GuidedFilter::default(),
            guide: Guide::default(),
        }
    }
}

/// A spatially varying fog density (beyond the paper): `beta(x, y) = beta (1 + amplitude n(x, y))`
/// with seeded smooth noise `n` in `[-1, 1]` ([`crate::smooth_noise`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BetaField {
    /// Relative amplitude of the variation, in `[0, 1)`.
    pub amplitude: f32,
    /// Spatial scale of the variation, pixels.
    pub cell_px: f32,
    /// Seed of the noise field.
    pub seed: u64,
}

/// Parameters of the fog synthesis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FogParams {
    /// Attenuation coefficient beta, m^-1 (>= 0; 0 gives the clear image back).
    pub beta: f32,
    /// Airlight source (default: estimated, median variant).
    pub airlight: Airlight,
    /// Transmission refinement (default: guided filter, window 41, eps 1e-3, gray guide);
    /// `None` uses `exp(-beta l)` as is.
    pub refine: Option<Refine>,
    /// Dark-channel patch of the airlight estimation (odd, default 15).
    pub dark_patch: usize,
    /// Optional spatially varying density.
    pub beta_field: Option<BetaField>,
}

impl FogParams {
    /// The Foggy Cityscapes pipeline at attenuation `beta` (m^-1).
    pub fn new(beta: f32) -> Self {
        Self {
            beta,
            airlight: Airlight::Auto(AirlightMethod::Median),
            refine: Some(Refine::default()),
            dark_patch: DCP_PATCH,
            beta_field: None,
        }
    }

    /// Preset: light fog, [`BETA_LIGHT`].
    pub fn light() -> Self {
        Self::new(BETA_LIGHT)
    }

    /// Preset: medium fog, [`BETA_MEDIUM`].
    pub fn medium() -> Self {
        Self::new(BETA_MEDIUM)
    }

    /// Preset: dense fog, [`BETA_DENSE`] (the paper's).
    pub fn dense() -> Self {
        Self::new(BETA_DENSE)
    }

    fn validate(&self) -> Result<()> {
        check_beta(f64::from(self.beta))?;
        if let Airlight::Fixed(a) = self.airlight {
            for v in a {
                if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                    return Err(HazeError::InvalidParam {
                        name: "airlight",
                        value: f64::from(v),
                        reason: "must be in [0, 1]",
                    });
                }
            }
        }
        if let Some(f) = &self.beta_field {
            if !(0.0..1.0).contains(&f.amplitude) {
                return Err(HazeError::InvalidParam {
                    name: "beta_field.amplitude",
                    value: f64::from(f.amplitude),
                    reason: "must be in [0, 1)",
                });
            }
        }
        Ok(())
    }
}

impl Default for FogParams {
    /// [`FogParams::dense`].
    fn default() -> Self {
        Self::dense()
    }
}

/// The result of [`synthesize_fog`].
#[derive(Debug, Clone, PartialEq)]
pub struct FoggyFrame {
    /// The foggy image `I = J t + A (1 - t)`, `[0, 1]`.
    pub foggy: PlanarRgb,
    /// The (refined, clipped) transmission `t` in `[0, 1]`.
    pub transmission: Plane,
    /// The airlight `A` used, `[r, g, b]`.
    pub airlight: [f32; 3],
}

/// Raw transmission `exp(-beta(x, y) l(x, y))` straight from depth, one pass.
fn raw_transmission(
    depth: &Plane,
    k: RayIntrinsics,
    beta: f32,
    field: Option<&Plane>,
) -> Result<Plane> {
    let (w, h) = (depth.width(), depth.height());
    let d = depth.data();
    if let Some((i, &v)) = d.iter().enumerate().find(|(_, v)| v.is_nan() || **v < 0.0) {
        return Err(HazeError::InvalidValue {
            arg: "depth",
            x: i % w,
            y: i / w,
            value: v,
            reason: "depth must be >= 0 (or +inf for sky)",
        });
    }
    if beta == 0.0 {
        // no fog: t = 1 everywhere, also at infinite depth (where -0 * inf would be NaN)
        return Ok(Plane::from_parts(w, h, vec![1.0; w * h]));
    }
    let du: Vec<f32> = (0..w).map(|u| (u as f32 - k.cx).powi(2)).collect();
    let fx2 = k.fx * k.fx;
    let nb = -beta / k.fx;
    let mut out = vec![0.0f32; w * h];
    for v in 0..h {
        let dv = (v as f32 - k.cy).powi(2) + fx2;
        let row = &d[v * w..(v + 1) * w];
        let o = &mut out[v * w..(v + 1) * w];
        match field {
            None => {
                for ((o, &d), &du) in o.iter_mut().zip(row).zip(&du) {
                    *o = fast_exp(nb * d * (dv + du).sqrt());
                }
            }
            Some(f) => {
                let fr = &f.data()[v * w..(v + 1) * w];
                for (((o, &d), &du), &f) in o.iter_mut().zip(row).zip(&du).zip(fr) {
                    *o = fast_exp(nb * f * d * (dv + du).sqrt());
                }
            }
        }
    }
    Ok(Plane::from_parts(w, h, out))
}

/// `exp(x)` for `x <= 0` (a transmission exponent), vectorisable: range reduction
/// `x = n ln2 + r`, a degree-6 polynomial for `e^r` on `|r| <= ln2 / 2` (relative error below
/// 2.6e-7 against the exact `exp`: the Taylor remainder `r^7 / 7!` is up to 1.2e-7, plus f32 rounding;
/// the largest of 6e7 evenly spaced points of [-87, 0] was 2.54e-7, at x = -26.686),
/// and `2^n` through the exponent bits. `-inf` and very negative `x` give 0; NaN is not expected.
#[inline(always)]
pub(crate) fn fast_exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    const MIN_X: f32 = -87.0;
    let xc = x.clamp(MIN_X, 0.0);
    // round to nearest with the 1.5 * 2^23 trick (vectorisable, unlike `f32::round`'s libm call)
    const ROUND: f32 = 12_582_912.0;
    let shifted = xc * LOG2E + ROUND;
    let n = shifted - ROUND;
    let r = xc - n * LN2_HI - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    // the low mantissa bits of `shifted` hold n (integer ops only: vectorisable); 2^n = (n + 127) << 23
    let n_int = shifted.to_bits().wrapping_sub(ROUND.to_bits());
    let scale = f32::from_bits(n_int.wrapping_add(127) << 23);
    if x < MIN_X { 0.0 } else { p * scale }
}

/// Synthesises fog over a clear image with the Foggy Cityscapes pipeline.
///
/// `clear` `J` in `[0, 1]`; `depth` dense, metres, same size (`+inf` allowed for sky; NaN or
/// negative is an error naming the pixel); `intrinsics` of that image in pixels. Steps:
/// `l = d sqrt(fx^2 + (u - cx)^2 + (v - cy)^2) / fx`, `t = exp(-beta l)` (optionally with a
/// spatially varying beta), `t <- clip(GF(guide(J), t), 0, 1)` if `params.refine`, airlight
/// `A` from `J` ([`crate::cpu::estimate_airlight`] on the clear image, 15x15 dark channel, median
/// variant by default) or fixed, then `I = J t + A (1 - t)`. Single-threaded.
pub fn synthesize_fog(
    clear: &PlanarRgb,
    depth: &Plane,
    intrinsics: &fogvo_warp::Intrinsics,
    params: &FogParams,
) -> Result<FoggyFrame> {
    params.validate()?;
    let (w, h) = (clear.width(), clear.height());
    depth.check_same_size("depth", w, h)?;
    if !(intrinsics.fx.is_finite() && intrinsics.fx > 0.0) {
        return Err(HazeError::InvalidParam {
            name: "intrinsics.fx",
            value: intrinsics.fx,
            reason: "must be finite and > 0",
        });
    }
    let k = RayIntrinsics::from(intrinsics);
    let field = match &params.beta_field {
        Some(f) => {
            let mut n = smooth_noise(w, h, f.cell_px, f.seed)?;
            n.data_mut()
                .iter_mut()
                .for_each(|v| *v = 1.0 + f.amplitude * *v);
            Some(n)
        }
        None => None,
    };
    let raw = raw_transmission(depth, k, params.beta, field.as_ref())?;
    let airlight = match params.airlight {
        Airlight::Fixed(a) => a,
        Airlight::Auto(m) => cpu::estimate_airlight(clear, m, params.dark_patch)?,
    };
    let Some(refine) = &params.refine else {
        let mut t = raw;
        t.data_mut().iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
        let foggy = cpu::hazy_from_clear(clear, &t, airlight)?;
        return Ok(FoggyFrame {
            foggy,
            transmission: t,
            airlight,
        });
    };
    // refinement, clipping and Eq. 2 fused row by row
    let n = w * h;
    let mut t = vec![0.0f32; n];
    let mut foggy = vec![0.0f32; 3 * n];
    let (jr, jg, jb) = (clear.channel(0), clear.channel(1), clear.channel(2));
    let on_row = |y: usize, q: &[f32]| {
        let rows = y * w..(y + 1) * w;
        let trow = &mut t[rows.clone()];
        for (tv, &qv) in trow.iter_mut().zip(q) {
            *tv = qv.clamp(0.0, 1.0);
        }
        for (c, j) in [jr, jg, jb].into_iter().enumerate() {
            let a = airlight[c];
            let o = &mut foggy[c * n + y * w..c * n + (y + 1) * w];
            for ((o, &jv), &tv) in o.iter_mut().zip(&j[rows.clone()]).zip(trow.iter()) {
                *o = jv * tv + a * (1.0 - tv);
            }
        }
    };
    match refine.guide {
        Guide::Gray => cpu::guided::guided_gray_rows(
            &clear.gray(),
            &raw,
            refine.filter.radius,
            refine.filter.eps,
            on_row,
        )?,
        Guide::Color => cpu::guided::guided_color_rows(
            clear,
            &raw,
            refine.filter.radius,
            refine.filter.eps,
            on_row,
        )?,
    }
    Ok(FoggyFrame {
        foggy: PlanarRgb::from_parts(w, h, foggy),
        transmission: Plane::from_parts(w, h, t),
        airlight,
    })
}
