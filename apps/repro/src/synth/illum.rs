//! Per-frame illumination changes of the clear render (`--illumination kitti|hard|none`).
//!
//! - `kitti` (default): KITTI-sized changes, slow in time. A global gain `g_k = exp(l_k)` with `l_k` an
//!   AR(1) process over the frames of a sequence, `l_k = rho l_{k-1} + sqrt(1 - rho^2) s e_k`,
//!   `e_k ~ N(0, 1)`, `rho =` [`KITTI_GAIN_RHO`], stationary std `s =` [`KITTI_GAIN_STD`] (so
//!   `std(l_k - l_{k-1}) = s sqrt(2 (1 - rho))`, about 0.016), times a weak local field
//!   `1 + a (2 n(x / c + k v, y / c) - 1)`, `a =` [`KITTI_LOCAL_AMPLITUDE`], value noise `n` on a
//!   `c =` [`KITTI_LOCAL_CELL_PX`] pixel scale drifting by `v =` [`KITTI_LOCAL_DRIFT`] cells per frame.
//! - `hard`: the earlier setting, `fogvo_haze::IlluminationChange::default()` drawn independently for
//!   every frame (gain U[0.8, 1.2], local field +-15 %).
//! - `none`: the clear render unchanged.
//!
//! Either way `I' = clip(J * field, 0, 1)`.

use anyhow::Result;
use fogvo_haze::{IlluminationChange, PlanarRgb, frame_seed};
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::noise::Value2Row;

/// AR(1) coefficient of the log gain per frame.
pub const KITTI_GAIN_RHO: f64 = 0.98;
/// Stationary standard deviation of the log gain.
pub const KITTI_GAIN_STD: f64 = 0.08;
/// Amplitude of the local field.
pub const KITTI_LOCAL_AMPLITUDE: f32 = 0.04;
/// Scale of the local field (px).
pub const KITTI_LOCAL_CELL_PX: f32 = 96.0;
/// Drift of the local field (noise cells per frame).
pub const KITTI_LOCAL_DRIFT: f32 = 0.004;

/// The illumination setting of a world.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Illumination {
    /// Slow, KITTI-sized changes (frame-to-frame std of the log mean brightness 0.01-0.04).
    Kitti,
    /// Independent strong changes on every frame (gain U[0.8, 1.2], local +-15 %).
    Hard,
    /// No change.
    None,
}

impl Illumination {
    /// What the manifest says.
    pub fn description(self) -> String {
        match self {
            Self::Kitti => format!(
                "kitti: gain exp(l_k), l_k AR(1) over the frames (rho {KITTI_GAIN_RHO}, stationary std \
                 {KITTI_GAIN_STD}, stream 2^32 + sequence of the seed) x (1 + {KITTI_LOCAL_AMPLITUDE} (2 n - 1)), \
                 value noise on a {KITTI_LOCAL_CELL_PX} px scale drifting {KITTI_LOCAL_DRIFT} cells per frame"
            ),
            Self::Hard => {
                "hard: fogvo_haze::IlluminationChange::default() (global gain U[0.8, 1.2] x \
                 (1 + 0.15 n(x, y)), smooth noise on a 96 px scale) per frame, seed = \
                 frame_seed(seed ^ (sequence << 32), frame)"
                    .into()
            }
            Self::None => "none".into(),
        }
    }
}

/// A standard normal draw (Box-Muller).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.r#gen::<f64>(); // (0, 1]
    let u2: f64 = rng.r#gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The illumination of every frame of one sequence.
#[derive(Clone, Debug)]
pub struct SequenceIllumination {
    mode: Illumination,
    seed: u64,
    seq: usize,
    /// `kitti`: the gain of each frame.
    gains: Vec<f32>,
    noise_seed: u32,
}

impl SequenceIllumination {
    /// The plan for `frames` frames of sequence `seq` of a world with seed `seed`.
    pub fn new(mode: Illumination, seed: u64, seq: usize, frames: usize) -> Self {
        let mut gains = Vec::new();
        let mut noise_seed = 0;
        if mode == Illumination::Kitti {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream((1u64 << 32) + seq as u64);
            let innov = KITTI_GAIN_STD * (1.0 - KITTI_GAIN_RHO * KITTI_GAIN_RHO).sqrt();
            let e0 = normal(&mut rng);
            let mut l = KITTI_GAIN_STD * e0;
            for _ in 0..frames {
                gains.push(l.exp() as f32);
                let e = normal(&mut rng);
                l = KITTI_GAIN_RHO * l + innov * e;
            }
            noise_seed = rng.r#gen();
        }
        Self {
            mode,
            seed,
            seq,
            gains,
            noise_seed,
        }
    }

    /// The global gain of frame `k` (`kitti` only; 1 otherwise).
    pub fn gain(&self, k: usize) -> f32 {
        self.gains.get(k).copied().unwrap_or(1.0)
    }

    /// Applies frame `k`'s change to a clear image.
    pub fn apply(&self, clear: PlanarRgb, k: usize) -> Result<PlanarRgb> {
        match self.mode {
            Illumination::None => Ok(clear),
            Illumination::Hard => {
                let seed = frame_seed(self.seed ^ ((self.seq as u64) << 32), k as u64);
                Ok(IlluminationChange::default().apply(&clear, seed)?)
            }
            Illumination::Kitti => {
                let (w, h) = (clear.width(), clear.height());
                let g = self.gain(k);
                let inv = 1.0 / KITTI_LOCAL_CELL_PX;
                let shift = k as f32 * KITTI_LOCAL_DRIFT;
                // Row by row (`value2` with each lattice cell's hashes computed once).
                let mut field: Vec<f32> = Vec::with_capacity(w * h);
                for y in 0..h {
                    let mut row = Value2Row::new(y as f32 * inv, self.noise_seed);
                    field.extend((0..w).map(|x| {
                        let n = row.at(x as f32 * inv + shift);
                        g * (1.0 + KITTI_LOCAL_AMPLITUDE * (2.0 * n - 1.0))
                    }));
                }
                let mut out = clear;
                for c in 0..3 {
                    for (v, &f) in out.channel_mut(c).iter_mut().zip(&field) {
                        *v = (*v * f).clamp(0.0, 1.0);
                    }
                }
                Ok(out)
            }
        }
    }
}

/// The statistic of issue 14: the standard deviation of `ln(m_{k+1} / m_k)`, `m_k` the mean brightness
/// of frame `k` (all pixels and channels). `None` for fewer than three frames or a black frame.
pub fn log_brightness_ratio_std(means: &[f64]) -> Option<f64> {
    if means.len() < 3 || means.iter().any(|&m| m.is_nan() || m <= 0.0) {
        return None;
    }
    let r: Vec<f64> = means.windows(2).map(|w| (w[1] / w[0]).ln()).collect();
    let mean = r.iter().sum::<f64>() / r.len() as f64;
    let var = r.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (r.len() - 1) as f64;
    Some(var.sqrt())
}

/// Mean brightness of an 8-bit image file (all pixels and channels, in [0, 1]).
pub fn mean_brightness(path: &std::path::Path) -> Result<f64> {
    use anyhow::Context;
    let img = image::open(path)
        .with_context(|| format!("reading {}", path.display()))?
        .to_rgb8();
    let n = img.as_raw().len().max(1) as f64;
    Ok(img.as_raw().iter().map(|&v| f64::from(v)).sum::<f64>() / (255.0 * n))
}
