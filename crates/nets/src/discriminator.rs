//! The GANVO-style discriminator judged with least squares (Eq. 7-9).

use crate::error::{NetsError, Result};
use crate::layers::{
    BatchNorm2d, Conv2d, ConvSpec, Linear, Pad, batch_norm2d, check_image, conv2d, leaky_relu,
    linear,
};
use tch::{Tensor, nn};

/// Slope of the LeakyReLU (DCGAN / GANVO).
pub const LEAKY_SLOPE: f64 = 0.2;
/// Kernel, stride and padding of every discriminator convolution.
const DISC_KERNEL: i64 = 3;
const DISC_STRIDE: i64 = 2;
const DISC_PADDING: i64 = 1;

/// Configuration of a [`Discriminator`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DiscriminatorConfig {
    /// Channels of the first convolution; layer `k` has `min(base_width * 2^k, max_width)`.
    pub base_width: i64,
    /// Channel cap.
    pub max_width: i64,
    /// Number of stride-2 convolutions.
    pub num_layers: usize,
    /// LeakyReLU slope.
    pub leaky_slope: f64,
}

impl Default for DiscriminatorConfig {
    /// Width 64 doubling to 512 over 5 layers, slope 0.2.
    fn default() -> Self {
        DiscriminatorConfig {
            base_width: 64,
            max_width: 512,
            num_layers: 5,
            leaky_slope: LEAKY_SLOPE,
        }
    }
}

impl DiscriminatorConfig {
    /// Width 8 doubling to 64 over 4 layers: for tests and the CPU demo.
    pub fn tiny() -> Self {
        DiscriminatorConfig {
            base_width: 8,
            max_width: 64,
            num_layers: 4,
            leaky_slope: LEAKY_SLOPE,
        }
    }
}

/// `D(I)`: stride-2 3x3 convolutions, each followed by batch norm (except the first, as in DCGAN)
/// and LeakyReLU, global average pooling, one linear output; (B, 3, H, W) in [0, 1] -> (B, 1),
/// unbounded (no sigmoid: trained with `E[(D(real)-1)^2] + E[D(fake)^2]`). Parameters
/// `layers.{k}.conv.*`, `layers.{k}.bn.*`, `fc.*`.
#[derive(Debug)]
pub struct Discriminator {
    layers: Vec<(Conv2d, Option<BatchNorm2d>)>,
    fc: Linear,
    config: DiscriminatorConfig,
}

impl Discriminator {
    /// Creates the discriminator's variables under `path`.
    pub fn new(path: &nn::Path, config: &DiscriminatorConfig) -> Result<Self> {
        if config.num_layers < 1 || config.base_width < 1 || config.max_width < config.base_width {
            return Err(NetsError::Config {
                field: "num_layers/base_width/max_width",
                reason: format!(
                    "{config:?}: need num_layers >= 1 and 1 <= base_width <= max_width"
                ),
            });
        }
        let mut layers = Vec::with_capacity(config.num_layers);
        let mut c_in = 3;
        for k in 0..config.num_layers {
            let c_out = (config.base_width << k.min(30)).min(config.max_width);
            let lp = path / "layers" / k;
            let first = k == 0;
            let spec = ConvSpec {
                kernel: DISC_KERNEL,
                stride: DISC_STRIDE,
                padding: DISC_PADDING,
                bias: first,
                pad: Pad::Zeros,
                init: None,
                trainable: true,
            };
            let conv = conv2d(&(&lp / "conv"), c_in, c_out, spec)?;
            let bn = if first {
                None
            } else {
                Some(batch_norm2d(&(&lp / "bn"), c_out)?)
            };
            layers.push((conv, bn));
            c_in = c_out;
        }
        let fc = linear(&(path / "fc"), c_in, 1)?;
        Ok(Discriminator {
            layers,
            fc,
            config: config.clone(),
        })
    }

    /// Scores (B, 1) of `images` (B, 3, H, W).
    pub fn forward_t(&self, images: &Tensor, train: bool) -> Result<Tensor> {
        check_image(images, "images", 3, 1)?;
        let mut x = images.shallow_clone();
        for (conv, bn) in &self.layers {
            x = conv.forward(&x)?;
            if let Some(bn) = bn {
                x = bn.forward_t(&x, train)?;
            }
            x = leaky_relu(&x, self.config.leaky_slope)?;
        }
        let pooled = x.f_adaptive_avg_pool2d([1, 1])?.f_flatten(1, -1)?;
        self.fc.forward(&pooled)
    }
}
