//! GeoNet's ResFlowNet (Yin and Shi, CVPR 2018, Section 3.3): the residual flow that the rigid flow
//! of depth and camera motion misses (moving objects, depth and pose errors), from a
//! [`ResNetEncoder`] and a monodepth2-style [`Decoder`] with two output channels.
//!
//! Input of each (target, source) pair, as GeoNet's `build_flownet` with `flownet_type = residual`:
//! the target image, the source image, the source warped into the target along the rigid flow, the
//! rigid flow and the photometric error of that warp, `3 + 3 + 3 + 2 + 1 = 12` channels.

use crate::decoder::{Decoder, DecoderConfig, NUM_SCALES};
use crate::error::{NetsError, Result};
use crate::layers::check_dims;
use crate::resnet::{ENCODER_STRIDE, EncoderConfig, IMAGENET_MEAN, IMAGENET_STD, ResNetEncoder};
use tch::{Kind, Tensor, nn};

/// Input channels of ResFlowNet: three RGB images, a 2-channel flow, a 1-channel error.
pub const RESFLOW_INPUT_CHANNELS: i64 = 12;
/// The encoder's stem reads the 12 channels as `in_frames = 4` groups of three.
pub const RESFLOW_IN_FRAMES: i64 = RESFLOW_INPUT_CHANNELS / 3;
/// Output channels (`[du, dv]`).
pub const FLOW_CHANNELS: i64 = 2;
/// The largest residual, as a fraction of the image width (u) and height (v) at each scale
/// (GeoNet's `FLOW_SCALING`, which multiplies its linear head).
pub const RESIDUAL_FLOW_SCALE: f64 = 0.1;

/// Configuration of a [`ResFlowNet`]: its encoder (`in_frames` is set to [`RESFLOW_IN_FRAMES`];
/// GeoNet: ResNet-50) and decoder (`out_channels` is set to [`FLOW_CHANNELS`]).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResFlowNetConfig {
    /// The encoder.
    pub encoder: EncoderConfig,
    /// The decoder.
    pub decoder: DecoderConfig,
}

impl Default for ResFlowNetConfig {
    /// GeoNet's: ResNet-50, monodepth2 decoder channels.
    fn default() -> Self {
        Self {
            encoder: EncoderConfig::default(),
            decoder: DecoderConfig::default(),
        }
    }
}

/// One batch of (target, source) pairs for [`ResFlowNet::forward_t`], every tensor at the input
/// resolution H x W (multiples of 32), same batch size, dtype f32.
#[derive(Debug, Clone, Copy)]
pub struct ResFlowInput<'a> {
    /// Target images (B, 3, H, W) in [0, 1].
    pub target: &'a Tensor,
    /// Source images (B, 3, H, W) in [0, 1].
    pub source: &'a Tensor,
    /// The source warped into the target along the rigid flow (B, 3, H, W).
    pub rigid_warp: &'a Tensor,
    /// The rigid flow target -> source (B, 2, H, W), pixels.
    pub rigid_flow: &'a Tensor,
    /// The photometric error of the rigid warp (B, 1, H, W), e.g. `fogvo_losses::photometric_error_map`.
    pub rigid_error: &'a Tensor,
}

/// ResFlowNet: `r_s = ResFlowNet(I_t, I_s, I_s<p + f_rig>, f_rig, e_rig)` at scales s = 0..3, and the
/// full flow is `f_full = f_rig + r` (the caller adds it, at each scale's own rigid flow).
///
/// Inside: the images are normalised with ImageNet's statistics, the rigid flow is divided by the
/// image size (`du / W`, `dv / H`), the error enters as it is; the 12 channels go through the
/// encoder's `forward_normalised` and the decoder. Each 2-channel sigmoid head `y_s` becomes
///
/// `r_s = RESIDUAL_FLOW_SCALE (2 y_s - 1) [W_s, H_s]` pixels of scale s (W_s x H_s),
///
/// a residual bounded by a tenth of the image. The heads start at zero, so the residual is exactly 0
/// before training: the second stage starts from the rigid flow. Parameters: `encoder.*`
/// (`conv1.weight` has 12 input channels), `decoder.*`.
#[derive(Debug)]
pub struct ResFlowNet {
    encoder: ResNetEncoder,
    decoder: Decoder,
    mean: Tensor,
    std: Tensor,
}

impl ResFlowNet {
    /// Creates `encoder.*` and `decoder.*` under `path`, the decoder's heads zeroed.
    pub fn new(path: &nn::Path, config: &ResFlowNetConfig) -> Result<Self> {
        let enc = EncoderConfig {
            in_frames: RESFLOW_IN_FRAMES,
            ..config.encoder.clone()
        };
        let encoder = ResNetEncoder::new(&(path / crate::ENCODER_PATH), &enc)?;
        let dec = config.decoder.with_out_channels(FLOW_CHANNELS);
        let decoder = Decoder::new(
            &(path / crate::DECODER_PATH),
            encoder.feature_channels(),
            &dec,
        )?;
        decoder.zero_heads()?;
        let device = path.device();
        let stats = |v: [f64; 3]| -> Result<Tensor> {
            let v: Vec<f32> = v.iter().map(|&x| x as f32).collect();
            Ok(Tensor::from_slice(&v)
                .f_view([1, 3, 1, 1])?
                .f_to_device(device)?)
        };
        Ok(Self {
            encoder,
            decoder,
            mean: stats(IMAGENET_MEAN)?,
            std: stats(IMAGENET_STD)?,
        })
    }

    fn check(input: &ResFlowInput<'_>) -> Result<(i64, i64, i64)> {
        let s = check_dims(input.target, "target", 4, "(B, 3, H, W)")?;
        let (b, h, w) = (s[0], s[2], s[3]);
        if s[1] != 3 || h % ENCODER_STRIDE != 0 || w % ENCODER_STRIDE != 0 {
            return Err(NetsError::Shape {
                arg: "target",
                expected: format!("(B, 3, H, W) with H, W multiples of {ENCODER_STRIDE}"),
                got: s,
            });
        }
        for (arg, t, c) in [
            ("source", input.source, 3),
            ("rigid_warp", input.rigid_warp, 3),
            ("rigid_flow", input.rigid_flow, FLOW_CHANNELS),
            ("rigid_error", input.rigid_error, 1),
        ] {
            if t.size() != [b, c, h, w] {
                return Err(NetsError::Shape {
                    arg,
                    expected: format!("[{b}, {c}, {h}, {w}] (the target's B, H, W)"),
                    got: t.size(),
                });
            }
        }
        for (arg, t) in [
            ("target", input.target),
            ("source", input.source),
            ("rigid_warp", input.rigid_warp),
            ("rigid_flow", input.rigid_flow),
            ("rigid_error", input.rigid_error),
        ] {
            if t.kind() != Kind::Float {
                return Err(NetsError::Dtype {
                    arg,
                    got: format!("{:?}", t.kind()),
                });
            }
        }
        Ok((b, h, w))
    }

    /// The residual flows (B, 2, H/2^s, W/2^s) in pixels of each scale, s = 0..3, scale 0 first (see
    /// the type's documentation).
    pub fn forward_t(&self, input: &ResFlowInput<'_>, train: bool) -> Result<Vec<Tensor>> {
        let (_, h, w) = Self::check(input)?;
        let device = input.target.device();
        let (mean, std) = (
            self.mean.f_to_device(device)?,
            self.std.f_to_device(device)?,
        );
        let image = |t: &Tensor| -> Result<Tensor> { Ok(t.f_sub(&mean)?.f_div(&std)?) };
        let size = Tensor::from_slice(&[w as f32, h as f32])
            .f_view([1, 2, 1, 1])?
            .f_to_device(device)?;
        let x = Tensor::f_cat(
            &[
                image(input.target)?,
                image(input.source)?,
                image(input.rigid_warp)?,
                input.rigid_flow.f_div(&size)?,
                input.rigid_error.shallow_clone(),
            ],
            1,
        )?;
        let features = self.encoder.forward_normalised(&x, train)?;
        let heads = self.decoder.forward(&features)?;
        heads
            .iter()
            .take(NUM_SCALES)
            .map(|y| {
                let s = y.size();
                let scale = Tensor::from_slice(&[s[3] as f32, s[2] as f32])
                    .f_view([1, 2, 1, 1])?
                    .f_to_device(device)?
                    .f_mul_scalar(RESIDUAL_FLOW_SCALE)?;
                Ok(y.f_mul_scalar(2.0)?.f_sub_scalar(1.0)?.f_mul(&scale)?)
            })
            .collect()
    }
}
