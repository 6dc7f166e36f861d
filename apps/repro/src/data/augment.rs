//! Snippet augmentation: a colour jitter shared by every frame of a snippet and a horizontal flip.
//!
//! Jitter, in this order, each followed by a clip to [0, 1] (torchvision's `ColorJitter` operations,
//! in a fixed order): brightness `x *= b`; contrast `x = m + c (x - m)` with `m` the frame's mean gray;
//! saturation `x = g + s (x - g)` with `g` the pixel's gray (BT.601); hue: a rotation of the chroma
//! plane of YIQ by `2 pi h` (close to torchvision's HSV hue shift by `h`, and cheaper).
//! Factors are drawn uniformly: `b in [1 - B, 1 + B]`, `c in [1 - C, 1 + C]`, `s in [1 - S, 1 + S]`,
//! `h in [-H, H]`; the jitter is applied with probability `jitter_prob` (monodepth2's values by default).

use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// BT.601 luma weights.
const LUMA: [f32; 3] = [0.299, 0.587, 0.114];
/// RGB -> YIQ (rows Y, I, Q).
const RGB_TO_YIQ: [[f32; 3]; 3] = [
    [0.299, 0.587, 0.114],
    [0.595_716, -0.274_453, -0.321_263],
    [0.211_456, -0.522_591, 0.311_135],
];
/// YIQ -> RGB.
const YIQ_TO_RGB: [[f32; 3]; 3] = [
    [1.0, 0.956_3, 0.621_0],
    [1.0, -0.272_1, -0.647_4],
    [1.0, -1.107_0, 1.704_6],
];

/// Augmentation settings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Augment {
    /// Probability of flipping a snippet horizontally.
    pub flip_prob: f64,
    /// Probability of applying the colour jitter to a snippet.
    pub jitter_prob: f64,
    /// Brightness range `B`.
    pub brightness: f32,
    /// Contrast range `C`.
    pub contrast: f32,
    /// Saturation range `S`.
    pub saturation: f32,
    /// Hue range `H` (fraction of a full turn).
    pub hue: f32,
}

impl Default for Augment {
    /// monodepth2's: flip 0.5, jitter 0.5 with brightness, contrast, saturation 0.2 and hue 0.1.
    fn default() -> Self {
        Self {
            flip_prob: 0.5,
            jitter_prob: 0.5,
            brightness: 0.2,
            contrast: 0.2,
            saturation: 0.2,
            hue: 0.1,
        }
    }
}

/// One drawn colour jitter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColourJitter {
    /// Brightness factor `b`.
    pub brightness: f32,
    /// Contrast factor `c`.
    pub contrast: f32,
    /// Saturation factor `s`.
    pub saturation: f32,
    /// Hue shift `h` (turns).
    pub hue: f32,
}

fn factor(rng: &mut ChaCha8Rng, range: f32) -> f32 {
    if range > 0.0 {
        rng.gen_range((1.0 - range).max(0.0)..=1.0 + range)
    } else {
        1.0
    }
}

impl Augment {
    /// Draws a jitter (or `None` with probability `1 - jitter_prob`).
    pub fn draw_jitter(&self, rng: &mut ChaCha8Rng) -> Option<ColourJitter> {
        let apply = rng.gen_bool(self.jitter_prob.clamp(0.0, 1.0));
        let j = ColourJitter {
            brightness: factor(rng, self.brightness),
            contrast: factor(rng, self.contrast),
            saturation: factor(rng, self.saturation),
            hue: if self.hue > 0.0 {
                rng.gen_range(-self.hue..=self.hue)
            } else {
                0.0
            },
        };
        apply.then_some(j)
    }
}

impl ColourJitter {
    /// Applies the jitter in place to one planar RGB frame of `n` pixels (`img.len() == 3 n`).
    pub fn apply(&self, img: &mut [f32], n: usize) {
        let clip = |v: f32| v.clamp(0.0, 1.0);
        for v in img.iter_mut() {
            *v = clip(*v * self.brightness);
        }
        let mean = (0..n)
            .map(|i| LUMA[0] * img[i] + LUMA[1] * img[n + i] + LUMA[2] * img[2 * n + i])
            .sum::<f32>()
            / n as f32;
        for v in img.iter_mut() {
            *v = clip(mean + self.contrast * (*v - mean));
        }
        let (sin, cos) = (self.hue * std::f32::consts::TAU).sin_cos();
        for i in 0..n {
            let p = [img[i], img[n + i], img[2 * n + i]];
            let g = LUMA[0] * p[0] + LUMA[1] * p[1] + LUMA[2] * p[2];
            let mut q = [0.0f32; 3];
            for c in 0..3 {
                q[c] = clip(g + self.saturation * (p[c] - g));
            }
            if self.hue != 0.0 {
                let yiq = RGB_TO_YIQ.map(|r| r[0] * q[0] + r[1] * q[1] + r[2] * q[2]);
                let (i2, q2) = (yiq[1] * cos - yiq[2] * sin, yiq[1] * sin + yiq[2] * cos);
                for c in 0..3 {
                    q[c] = clip(
                        YIQ_TO_RGB[c][0] * yiq[0] + YIQ_TO_RGB[c][1] * i2 + YIQ_TO_RGB[c][2] * q2,
                    );
                }
            }
            img[i] = q[0];
            img[n + i] = q[1];
            img[2 * n + i] = q[2];
        }
    }
}

/// Flips `channels` planes of `w x h` horizontally in place (`u' = w - 1 - u`).
pub fn flip_planar(img: &mut [f32], w: usize, h: usize, channels: usize) {
    for row in img[..channels * w * h].chunks_exact_mut(w) {
        row.reverse();
    }
}
