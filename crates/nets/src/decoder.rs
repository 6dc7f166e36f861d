//! monodepth2's decoder: 3x3 reflection-padded convolutions with ELU, x2 up-sampling (nearest, or
//! aligned with the encoder's stride grid, [`Upsample`]), skip concatenation, and sigmoid heads at
//! four scales.

use crate::error::{NetsError, Result};
use crate::layers::{Conv2d, ConvSpec, Pad, check_dims, conv2d};
use crate::resnet::NUM_FEATURES;
use tch::{Tensor, nn};

/// Number of output scales: scale `s` is at 1/2^s of the input resolution, s = 0..3.
pub const NUM_SCALES: usize = 4;
/// monodepth2's decoder channels `[16, 32, 64, 128, 256]` (from full resolution to 1/16).
pub const MONODEPTH2_DECODER_CHANNELS: [i64; NUM_FEATURES] = [16, 32, 64, 128, 256];
/// Kernel and padding of the decoder's convolutions.
const DECODER_KERNEL: i64 = 3;
const DECODER_PADDING: i64 = 1;
/// Up-sampling factor between consecutive decoder stages.
const UPSAMPLE: i64 = 2;

/// How a decoder stage doubles the resolution of its input (B, C, H, W) to (B, C, 2H, 2W).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Upsample {
    /// monodepth2's nearest neighbour: `y(2j) = y(2j + 1) = x(j)`. Since the encoder's stride-2
    /// layers put coarse pixel `j` over fine pixel `2 j`, this moves the decoded content by half a
    /// fine pixel to the right and down at every stage.
    #[default]
    Nearest,
    /// Aligned with the encoder's stride grid: `y(2j) = x(j)`, `y(2j + 1) = (x(j) + x(j + 1)) / 2`,
    /// the last row and column repeated ([`upsample_aligned_x2`]). Every output scale `s` then
    /// lies on the grid `u = 2^s m` of the input (`fogvo_warp::PyramidGrid::Stride`).
    Aligned,
}

/// The [`Upsample::Aligned`] x2 up-sampling: bilinear with `align_corners = true` from (H, W) to
/// (2H - 1, 2W - 1), which puts input pixel `j` on output pixel `2 j`, then the last row and column
/// replicated to reach (2H, 2W).
pub fn upsample_aligned_x2(x: &Tensor) -> Result<Tensor> {
    let size = check_dims(x, "x", 4, "(B, C, H, W)")?;
    let (h, w) = (size[2], size[3]);
    Ok(
        x.f_upsample_bilinear2d([2 * h - 1, 2 * w - 1], true, None, None)?
            .f_replication_pad2d([0, 1, 0, 1])?,
    )
}

/// Configuration of a [`Decoder`].
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DecoderConfig {
    /// Channels of the five decoder stages, full resolution first.
    pub channels: [i64; NUM_FEATURES],
    /// Channels of each sigmoid head: 1 for disparity or transmission, 3 for a clear image.
    pub out_channels: i64,
    /// Whether encoder features are concatenated as skips (monodepth2: yes).
    pub use_skips: bool,
    /// How each stage doubles the resolution (monodepth2: nearest).
    pub upsample: Upsample,
}

impl Default for DecoderConfig {
    /// monodepth2's depth decoder: channels [16, 32, 64, 128, 256], one output channel, skips.
    fn default() -> Self {
        DecoderConfig {
            channels: MONODEPTH2_DECODER_CHANNELS,
            out_channels: 1,
            use_skips: true,
            upsample: Upsample::Nearest,
        }
    }
}

impl DecoderConfig {
    /// A small decoder (channels [4, 8, 16, 32, 64]) for tests and the CPU demo.
    pub fn tiny() -> Self {
        DecoderConfig {
            channels: [4, 8, 16, 32, 64],
            out_channels: 1,
            use_skips: true,
            upsample: Upsample::Nearest,
        }
    }

    /// The same configuration with `out_channels` changed.
    pub fn with_out_channels(&self, out_channels: i64) -> Self {
        DecoderConfig {
            out_channels,
            ..self.clone()
        }
    }
}

/// `ELU(conv3x3(reflection_pad(x)))`: monodepth2's `ConvBlock`.
#[derive(Debug)]
struct ConvBlock(Conv2d);

impl ConvBlock {
    fn new(p: &nn::Path, c_in: i64, c_out: i64) -> Result<Self> {
        Ok(ConvBlock(conv2d(
            &(p / "conv"),
            c_in,
            c_out,
            reflect_spec(),
        )?))
    }
    fn forward(&self, xs: &Tensor) -> Result<Tensor> {
        Ok(self.0.forward(xs)?.f_elu()?)
    }
}

fn reflect_spec() -> ConvSpec {
    ConvSpec {
        kernel: DECODER_KERNEL,
        stride: 1,
        padding: DECODER_PADDING,
        bias: true,
        pad: Pad::Reflect,
        init: None,
        trainable: true,
    }
}

/// A monodepth2-style decoder over the five feature maps of a [`crate::ResNetEncoder`].
///
/// For stage `i = 4, 3, 2, 1, 0`: `x = ELU(conv(x))`, `x = upsample_x2(x)` ([`Upsample`]), concatenate the
/// encoder feature `i - 1` (for i > 0), `x = ELU(conv(x))`; for `i < 4` the head is
/// `sigmoid(conv3x3(x))`. Outputs (B, out_channels, H/2^s, W/2^s) for s = 0..3, scale 0 first,
/// values in (0, 1). Parameters: `upconv_{i}_{0,1}.conv.{weight,bias}`, `head_{s}.{weight,bias}`.
#[derive(Debug)]
pub struct Decoder {
    upconvs: Vec<(ConvBlock, ConvBlock)>,
    heads: Vec<Conv2d>,
    enc_channels: [i64; NUM_FEATURES],
    config: DecoderConfig,
}

impl Decoder {
    /// Creates a decoder under `path` for encoder features with `enc_channels` channels.
    pub fn new(
        path: &nn::Path,
        enc_channels: [i64; NUM_FEATURES],
        config: &DecoderConfig,
    ) -> Result<Self> {
        if config.out_channels < 1 {
            return Err(NetsError::Config {
                field: "out_channels",
                reason: format!("{} < 1", config.out_channels),
            });
        }
        if let Some(c) = config.channels.iter().find(|&&c| c < 1) {
            return Err(NetsError::Config {
                field: "channels",
                reason: format!("{c} < 1"),
            });
        }
        let dec = config.channels;
        let mut upconvs = Vec::with_capacity(NUM_FEATURES);
        for i in (0..NUM_FEATURES).rev() {
            let c_in = if i == NUM_FEATURES - 1 {
                enc_channels[NUM_FEATURES - 1]
            } else {
                dec[i + 1]
            };
            let first = ConvBlock::new(&(path / format!("upconv_{i}_0")), c_in, dec[i])?;
            let skip = if config.use_skips && i > 0 {
                enc_channels[i - 1]
            } else {
                0
            };
            let second = ConvBlock::new(&(path / format!("upconv_{i}_1")), dec[i] + skip, dec[i])?;
            upconvs.push((first, second));
        }
        let mut heads = Vec::with_capacity(NUM_SCALES);
        for (s, &c) in dec.iter().enumerate().take(NUM_SCALES) {
            heads.push(conv2d(
                &(path / format!("head_{s}")),
                c,
                config.out_channels,
                reflect_spec(),
            )?);
        }
        Ok(Decoder {
            upconvs,
            heads,
            enc_channels,
            config: config.clone(),
        })
    }

    /// Sets every head's weight and bias to zero (no gradient recorded): each output starts at
    /// `sigmoid(0) = 1/2` everywhere, while the heads still receive gradients.
    pub(crate) fn zero_heads(&self) -> Result<()> {
        tch::no_grad(|| -> Result<()> {
            for head in &self.heads {
                let _w = head.weight.shallow_clone().f_zero_()?;
                if let Some(b) = &head.bias {
                    let _b = b.shallow_clone().f_zero_()?;
                }
            }
            Ok(())
        })
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &DecoderConfig {
        &self.config
    }

    /// Sigmoid outputs at scales 0..3 from the encoder's five `features` (see the type's documentation).
    pub fn forward(&self, features: &[Tensor]) -> Result<Vec<Tensor>> {
        self.check_features(features)?;
        let mut outputs: Vec<Option<Tensor>> = (0..NUM_SCALES).map(|_| None).collect();
        let mut x = features[NUM_FEATURES - 1].shallow_clone();
        for (k, (first, second)) in self.upconvs.iter().enumerate() {
            let i = NUM_FEATURES - 1 - k;
            x = first.forward(&x)?;
            x = match self.config.upsample {
                Upsample::Nearest => {
                    let size = x.size();
                    x.f_upsample_nearest2d([size[2] * UPSAMPLE, size[3] * UPSAMPLE], None, None)?
                }
                Upsample::Aligned => upsample_aligned_x2(&x)?,
            };
            if self.config.use_skips && i > 0 {
                x = Tensor::f_cat(&[&x, &features[i - 1]], 1)?;
            }
            x = second.forward(&x)?;
            if i < NUM_SCALES {
                outputs[i] = Some(self.heads[i].forward(&x)?.f_sigmoid()?);
            }
        }
        outputs
            .into_iter()
            .enumerate()
            .map(|(s, o)| {
                o.ok_or(NetsError::Config {
                    field: "channels",
                    reason: format!("no output at scale {s}"),
                })
            })
            .collect()
    }

    fn check_features(&self, features: &[Tensor]) -> Result<()> {
        if features.len() != NUM_FEATURES {
            return Err(NetsError::Shape {
                arg: "features",
                expected: format!("{NUM_FEATURES} feature maps"),
                got: vec![features.len() as i64],
            });
        }
        let s0 = check_dims(&features[0], "features", 4, "(B, C, H/2, W/2)")?;
        for (i, f) in features.iter().enumerate() {
            let size = check_dims(f, "features", 4, "(B, C, H, W)")?;
            let scale = 1i64 << i;
            let expected = [s0[0], self.enc_channels[i], s0[2] / scale, s0[3] / scale];
            if size != expected || s0[2] % scale != 0 || s0[3] % scale != 0 {
                return Err(NetsError::Shape {
                    arg: "features",
                    expected: format!("feature {i}: {expected:?} (halving resolution per map)"),
                    got: size,
                });
            }
        }
        Ok(())
    }
}
