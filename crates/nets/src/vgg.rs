//! torchvision's VGG-16 `features`, frozen, as the perceptual loss's feature extractor (Eq. 12).

use crate::error::{NetsError, Result};
use crate::layers::{Conv2d, ConvSpec, KAIMING_FAN_OUT, Pad, check_image, conv2d};
use crate::resnet::{IMAGENET_MEAN, IMAGENET_STD};
use tch::{Tensor, nn};

/// torchvision's VGG-16 configuration "D": conv widths, `0` marks a 2x2 max pool.
const VGG16_CFG: [i64; 18] = [
    64, 64, 0, 128, 128, 0, 256, 256, 256, 0, 512, 512, 512, 0, 512, 512, 512, 0,
];
/// Kernel and padding of VGG's convolutions; kernel (= stride) of its max pools.
const VGG_KERNEL: i64 = 3;
const VGG_PADDING: i64 = 1;
const VGG_POOL: i64 = 2;
/// torchvision's base width of VGG.
const VGG_BASE_WIDTH: i64 = 64;
/// Index of relu5_1 in `features` (the paper's perceptual layer).
pub const RELU5_1: usize = 25;
/// Index of relu1_2 in `features` (like relu2_2 .. relu4_3 below, a common perceptual layer).
pub const RELU1_2: usize = 3;
/// Index of relu2_2 in `features`.
pub const RELU2_2: usize = 8;
/// Index of relu3_3 in `features`.
pub const RELU3_3: usize = 15;
/// Index of relu4_3 in `features`.
pub const RELU4_3: usize = 22;
/// Index of the last layer of `features` (the fifth max pool).
pub const VGG16_LAST: usize = 30;

/// Configuration of [`Vgg16Features`].
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VggConfig {
    /// Index in torchvision's `features` whose output is returned (inclusive), 0..=30.
    pub output_layer: usize,
    /// Width of the first block (64 in torchvision); block widths scale with it.
    pub base_width: i64,
}

impl Default for VggConfig {
    /// relu5_1 (`features[25]`), torchvision width.
    fn default() -> Self {
        VggConfig {
            output_layer: RELU5_1,
            base_width: VGG_BASE_WIDTH,
        }
    }
}

impl VggConfig {
    /// relu5_1 at width 8: for tests and the CPU demo.
    pub fn tiny() -> Self {
        VggConfig {
            output_layer: RELU5_1,
            base_width: 8,
        }
    }
}

#[derive(Debug)]
enum VggLayer {
    Conv(Conv2d),
    Relu,
    MaxPool,
}

/// VGG-16 `features[0..=output_layer]` with frozen (non-trainable) parameters
/// `features.{idx}.{weight,bias}` at torchvision's indices.
///
/// `features(I)`: `I` (B, 3, H, W) RGB in [0, 1] is normalised with ImageNet mean/std, then passed
/// through 3x3 convolutions (padding 1) + ReLU and 2x2 max pools; relu5_1 is (B, 512, H/16, W/16).
/// Gradients flow to the input (for the perceptual loss), not to the parameters.
#[derive(Debug)]
pub struct Vgg16Features {
    layers: Vec<VggLayer>,
    mean: Tensor,
    std: Tensor,
    config: VggConfig,
}

impl Vgg16Features {
    /// Creates `features.*` under `path` (frozen).
    pub fn new(path: &nn::Path, config: &VggConfig) -> Result<Self> {
        if config.output_layer > VGG16_LAST {
            return Err(NetsError::Config {
                field: "output_layer",
                reason: format!("{} > {VGG16_LAST}", config.output_layer),
            });
        }
        if config.base_width < 1 {
            return Err(NetsError::Config {
                field: "base_width",
                reason: format!("{} < 1", config.base_width),
            });
        }
        let fp = path / "features";
        let mut layers = Vec::new();
        let mut c_in = 3;
        for &c in VGG16_CFG.iter() {
            if layers.len() > config.output_layer {
                break;
            }
            if c == 0 {
                layers.push(VggLayer::MaxPool);
                continue;
            }
            let c_out = c * config.base_width / VGG_BASE_WIDTH;
            let spec = ConvSpec {
                kernel: VGG_KERNEL,
                stride: 1,
                padding: VGG_PADDING,
                bias: true,
                pad: Pad::Zeros,
                init: Some(KAIMING_FAN_OUT),
                trainable: false,
            };
            let conv = conv2d(&(&fp / layers.len()), c_in, c_out, spec)?;
            if let Some(bias) = &conv.bias {
                // torchvision initialises VGG biases to 0.
                let mut bias = bias.shallow_clone();
                let _zeroed = tch::no_grad(|| bias.f_zero_())?;
            }
            layers.push(VggLayer::Conv(conv));
            layers.push(VggLayer::Relu);
            c_in = c_out;
        }
        layers.truncate(config.output_layer + 1);
        let device = path.device();
        let mean = Tensor::from_slice(&IMAGENET_MEAN.map(|m| m as f32))
            .f_view([1, 3, 1, 1])?
            .f_to_device(device)?;
        let std = Tensor::from_slice(&IMAGENET_STD.map(|s| s as f32))
            .f_view([1, 3, 1, 1])?
            .f_to_device(device)?;
        Ok(Vgg16Features {
            layers,
            mean,
            std,
            config: config.clone(),
        })
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &VggConfig {
        &self.config
    }

    /// Features at `output_layer` of `images` (B, 3, H, W) RGB in [0, 1].
    pub fn forward(&self, images: &Tensor) -> Result<Tensor> {
        check_image(images, "images", 3, 1)?;
        let device = images.device();
        let x = images
            .f_sub(&self.mean.f_to_device(device)?)?
            .f_div(&self.std.f_to_device(device)?)?;
        self.forward_normalised(&x)
    }

    /// torchvision's `features[0..=output_layer]` on an already normalised input (B, 3, H, W).
    pub fn forward_normalised(&self, x: &Tensor) -> Result<Tensor> {
        check_image(x, "x", 3, 1)?;
        let mut x = x.shallow_clone();
        for layer in &self.layers {
            x = match layer {
                VggLayer::Conv(c) => c.forward(&x)?,
                VggLayer::Relu => x.f_relu()?,
                VggLayer::MaxPool => {
                    x.f_max_pool2d([VGG_POOL; 2], [VGG_POOL; 2], [0, 0], [1, 1], false)?
                }
            };
        }
        Ok(x)
    }
}

impl fogvo_losses::FeatureExtractor for Vgg16Features {
    /// [`Vgg16Features::forward`], errors converted to `TchError`.
    fn features(&self, images: &Tensor) -> std::result::Result<Tensor, tch::TchError> {
        self.forward(images).map_err(Into::into)
    }
}
