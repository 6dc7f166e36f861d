//! Encoder-decoder networks of the generator: the baseline depth net, the multi-task depth module
//! (depth + transmission from one shared encoder, Section 3.D) and the clear-image net.

use crate::decoder::{Decoder, DecoderConfig};
use crate::error::Result;
use crate::resnet::{EncoderConfig, ResNetEncoder};
use tch::{Tensor, nn};

/// Path of the encoder inside every encoder-decoder network (`encoder.conv1.weight`, ...).
pub const ENCODER_PATH: &str = "encoder";
/// Path of the single decoder of [`DepthNet`] and [`ClearImageNet`].
pub const DECODER_PATH: &str = "decoder";
/// Path of [`MultiTaskDepthNet`]'s depth decoder.
pub const DEPTH_DECODER_PATH: &str = "depth_decoder";
/// Path of [`MultiTaskDepthNet`]'s transmission decoder.
pub const TRANSMISSION_DECODER_PATH: &str = "transmission_decoder";
/// Output channels of a disparity or transmission head.
pub const SCALAR_MAP_CHANNELS: i64 = 1;
/// Output channels of the clear-image head (RGB).
pub const RGB_CHANNELS: i64 = 3;

/// Configuration of an encoder-decoder network ([`DepthNet`], [`MultiTaskDepthNet`],
/// [`ClearImageNet`]). The decoder's `out_channels` is set by the network (1 for disparity and
/// transmission, 3 for the clear image); the value given here is ignored.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EncoderDecoderConfig {
    /// The encoder (its `in_frames` must be 1).
    pub encoder: EncoderConfig,
    /// The decoder(s).
    pub decoder: DecoderConfig,
}

impl Default for EncoderDecoderConfig {
    /// The paper's: ResNet-50 encoder, monodepth2 decoder.
    fn default() -> Self {
        EncoderDecoderConfig {
            encoder: EncoderConfig::default(),
            decoder: DecoderConfig::default(),
        }
    }
}

impl EncoderDecoderConfig {
    /// ResNet-18 of width 8 with a [4, 8, 16, 32, 64] decoder: for tests and the CPU demo.
    pub fn tiny() -> Self {
        EncoderDecoderConfig {
            encoder: EncoderConfig::tiny(),
            decoder: DecoderConfig::tiny(),
        }
    }
}

fn single_frame(config: &EncoderConfig) -> Result<EncoderConfig> {
    if config.in_frames != 1 {
        return Err(crate::NetsError::Config {
            field: "encoder.in_frames",
            reason: format!(
                "{} (an encoder-decoder net takes one frame)",
                config.in_frames
            ),
        });
    }
    Ok(config.clone())
}

/// The baseline depth network: [`ResNetEncoder`] + a 1-channel [`Decoder`].
///
/// `forward_t(images (B, 3, H, W) in [0, 1])` returns sigmoid disparities `s` (B, 1, H/2^s, W/2^s),
/// s = 0..3, scale 0 at full resolution; depth is `1 / (1/max_d + (1/min_d - 1/max_d) s)`.
#[derive(Debug)]
pub struct DepthNet {
    encoder: ResNetEncoder,
    decoder: Decoder,
}

impl DepthNet {
    /// Creates `encoder.*` and `decoder.*` under `path`.
    pub fn new(path: &nn::Path, config: &EncoderDecoderConfig) -> Result<Self> {
        let encoder = ResNetEncoder::new(&(path / ENCODER_PATH), &single_frame(&config.encoder)?)?;
        let dec = config.decoder.with_out_channels(SCALAR_MAP_CHANNELS);
        let decoder = Decoder::new(&(path / DECODER_PATH), encoder.feature_channels(), &dec)?;
        Ok(DepthNet { encoder, decoder })
    }

    /// Disparities at scales 0..3 of `images` (B, 3, H, W), H and W multiples of 32.
    pub fn forward_t(&self, images: &Tensor, train: bool) -> Result<Vec<Tensor>> {
        Ok(self.forward_with_features_t(images, train)?.0)
    }

    /// [`Self::forward_t`] and the encoder's five feature maps it decoded (the first one at H/2;
    /// one encoder pass: Zhan et al.'s feature reconstruction warps them).
    pub fn forward_with_features_t(
        &self,
        images: &Tensor,
        train: bool,
    ) -> Result<(Vec<Tensor>, Vec<Tensor>)> {
        let features = self.encoder.forward_t(images, train)?;
        let disparities = self.decoder.forward(&features)?;
        Ok((disparities, features))
    }

    /// The encoder.
    pub fn encoder(&self) -> &ResNetEncoder {
        &self.encoder
    }
}

/// What [`MultiTaskDepthNet::forward_t`] returns.
#[derive(Debug)]
pub struct MultiTaskOutput {
    /// Sigmoid disparities (B, 1, H/2^s, W/2^s), s = 0..3.
    pub disparities: Vec<Tensor>,
    /// Transmission maps `t` in (0, 1), (B, 1, H/2^s, W/2^s), s = 0..3.
    pub transmissions: Vec<Tensor>,
}

/// The multi-task depth module (Section 3.D): one shared [`ResNetEncoder`] feeding a depth decoder
/// and a transmission decoder of the same architecture with separate weights.
#[derive(Debug)]
pub struct MultiTaskDepthNet {
    encoder: ResNetEncoder,
    depth_decoder: Decoder,
    transmission_decoder: Decoder,
}

impl MultiTaskDepthNet {
    /// Creates `encoder.*`, `depth_decoder.*` and `transmission_decoder.*` under `path`.
    pub fn new(path: &nn::Path, config: &EncoderDecoderConfig) -> Result<Self> {
        let encoder = ResNetEncoder::new(&(path / ENCODER_PATH), &single_frame(&config.encoder)?)?;
        let dec = config.decoder.with_out_channels(SCALAR_MAP_CHANNELS);
        let ch = encoder.feature_channels();
        let depth_decoder = Decoder::new(&(path / DEPTH_DECODER_PATH), ch, &dec)?;
        let transmission_decoder = Decoder::new(&(path / TRANSMISSION_DECODER_PATH), ch, &dec)?;
        Ok(MultiTaskDepthNet {
            encoder,
            depth_decoder,
            transmission_decoder,
        })
    }

    /// Disparities and transmissions at scales 0..3 of `images` (B, 3, H, W) in [0, 1].
    pub fn forward_t(&self, images: &Tensor, train: bool) -> Result<MultiTaskOutput> {
        Ok(self.forward_with_features_t(images, train)?.0)
    }

    /// [`Self::forward_t`] and the shared encoder's five feature maps (the first one at H/2).
    pub fn forward_with_features_t(
        &self,
        images: &Tensor,
        train: bool,
    ) -> Result<(MultiTaskOutput, Vec<Tensor>)> {
        let features = self.encoder.forward_t(images, train)?;
        let out = MultiTaskOutput {
            disparities: self.depth_decoder.forward(&features)?,
            transmissions: self.transmission_decoder.forward(&features)?,
        };
        Ok((out, features))
    }

    /// Only the disparities (test time: the transmission decoder is skipped).
    pub fn disparities_t(&self, images: &Tensor, train: bool) -> Result<Vec<Tensor>> {
        let features = self.encoder.forward_t(images, train)?;
        self.depth_decoder.forward(&features)
    }

    /// The shared encoder.
    pub fn encoder(&self) -> &ResNetEncoder {
        &self.encoder
    }
}

/// The clear-image network: its own [`ResNetEncoder`] and a 3-channel sigmoid [`Decoder`] giving
/// the haze-free image `J` in (0, 1), (B, 3, H/2^s, W/2^s), s = 0..3.
#[derive(Debug)]
pub struct ClearImageNet {
    encoder: ResNetEncoder,
    decoder: Decoder,
}

impl ClearImageNet {
    /// Creates `encoder.*` and `decoder.*` under `path`.
    pub fn new(path: &nn::Path, config: &EncoderDecoderConfig) -> Result<Self> {
        let encoder = ResNetEncoder::new(&(path / ENCODER_PATH), &single_frame(&config.encoder)?)?;
        let dec = config.decoder.with_out_channels(RGB_CHANNELS);
        let decoder = Decoder::new(&(path / DECODER_PATH), encoder.feature_channels(), &dec)?;
        Ok(ClearImageNet { encoder, decoder })
    }

    /// Clear images at scales 0..3 of the hazy `images` (B, 3, H, W) in [0, 1].
    pub fn forward_t(&self, images: &Tensor, train: bool) -> Result<Vec<Tensor>> {
        let features = self.encoder.forward_t(images, train)?;
        self.decoder.forward(&features)
    }

    /// The encoder.
    pub fn encoder(&self) -> &ResNetEncoder {
        &self.encoder
    }
}
