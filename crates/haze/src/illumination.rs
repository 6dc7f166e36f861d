//! Seeded per-frame illumination change (beyond the paper, for robustness experiments):
//! a global gain times a smooth local field.

use crate::error::{HazeError, Result};
use crate::image::{PlanarRgb, Plane};
use crate::noise::smooth_noise;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Default lower bound of the global gain.
pub const ILLUM_GAIN_MIN: f32 = 0.8;
/// Default upper bound of the global gain.
pub const ILLUM_GAIN_MAX: f32 = 1.2;
/// Default amplitude of the local field (relative brightness change, +-15%).
pub const ILLUM_LOCAL_AMPLITUDE: f32 = 0.15;
/// Default spatial scale of the local field, pixels.
pub const ILLUM_LOCAL_CELL_PX: f32 = 96.0;

/// An illumination change: `I' = clip(I * g * (1 + a n(x, y)), 0, 1)` with a global gain `g`
/// drawn uniformly from `[gain_min, gain_max]` and a smooth noise field `n` in `[-1, 1]` of scale
/// `local_cell_px` ([`crate::smooth_noise`]), both from one seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IlluminationChange {
    /// Smallest global gain.
    pub gain_min: f32,
    /// Largest global gain.
    pub gain_max: f32,
    /// Amplitude `a` of the local field, in `[0, 1)`.
    pub local_amplitude: f32,
    /// Spatial scale of the local field, pixels (>= 1).
    pub local_cell_px: f32,
}

impl Default for IlluminationChange {
    /// Gain in `[0.8, 1.2]`, local amplitude 0.15 on a 96-pixel scale.
    fn default() -> Self {
        Self {
            gain_min: ILLUM_GAIN_MIN,
            gain_max: ILLUM_GAIN_MAX,
            local_amplitude: ILLUM_LOCAL_AMPLITUDE,
            local_cell_px: ILLUM_LOCAL_CELL_PX,
        }
    }
}

impl IlluminationChange {
    fn validate(&self) -> Result<()> {
        if !(self.gain_min.is_finite() && self.gain_min > 0.0) {
            return Err(HazeError::InvalidParam {
                name: "gain_min",
                value: f64::from(self.gain_min),
                reason: "must be > 0",
            });
        }
        if !(self.gain_max.is_finite() && self.gain_max >= self.gain_min) {
            return Err(HazeError::InvalidParam {
                name: "gain_max",
                value: f64::from(self.gain_max),
                reason: "must be >= gain_min",
            });
        }
        if !(0.0..1.0).contains(&self.local_amplitude) {
            return Err(HazeError::InvalidParam {
                name: "local_amplitude",
                value: f64::from(self.local_amplitude),
                reason: "must be in [0, 1)",
            });
        }
        Ok(())
    }

    /// The multiplicative field `g * (1 + a n(x, y))` for a `width x height` frame and `seed`
    /// (the same seed always gives the same field).
    pub fn field(&self, width: usize, height: usize, seed: u64) -> Result<Plane> {
        self.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let gain = if self.gain_max > self.gain_min {
            rng.gen_range(self.gain_min..=self.gain_max)
        } else {
            self.gain_min
        };
        let noise_seed: u64 = rng.r#gen();
        let mut n = smooth_noise(width, height, self.local_cell_px, noise_seed)?;
        let a = self.local_amplitude;
        n.data_mut()
            .iter_mut()
            .for_each(|v| *v = gain * (1.0 + a * *v));
        Ok(n)
    }

    /// Applies the change to an image: `clip(I * field, 0, 1)` per channel.
    pub fn apply(&self, image: &PlanarRgb, seed: u64) -> Result<PlanarRgb> {
        let field = self.field(image.width(), image.height(), seed)?;
        let mut out = image.clone();
        let f = field.data();
        for c in 0..3 {
            for (v, &g) in out.channel_mut(c).iter_mut().zip(f) {
                *v = (*v * g).clamp(0.0, 1.0);
            }
        }
        Ok(out)
    }
}

/// Function form of [`IlluminationChange::apply`].
pub fn illumination_change(
    image: &PlanarRgb,
    params: &IlluminationChange,
    seed: u64,
) -> Result<PlanarRgb> {
    params.apply(image, seed)
}
