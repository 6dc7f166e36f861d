//! ResNet-18/34/50 encoders exposing the five feature maps a monodepth2 decoder needs, with
//! torchvision's parameter paths (`conv1`, `bn1`, `layer1.0.conv1`, `layer1.0.downsample.0`, ...).

use crate::error::{NetsError, Result};
use crate::layers::{BatchNorm2d, Conv2d, ConvSpec, batch_norm2d, check_image, conv2d};
use tch::{Tensor, nn};

/// ImageNet per-channel mean (RGB) that torchvision's pretrained weights expect.
pub const IMAGENET_MEAN: [f64; 3] = [0.485, 0.456, 0.406];
/// ImageNet per-channel standard deviation (RGB) that torchvision's pretrained weights expect.
pub const IMAGENET_STD: [f64; 3] = [0.229, 0.224, 0.225];
/// The total down-sampling factor of a ResNet encoder (and the size multiple its input needs so
/// that a decoder's skip connections align).
pub const ENCODER_STRIDE: i64 = 32;
/// Number of feature maps an encoder returns (stem + four stages).
pub const NUM_FEATURES: usize = 5;
/// Bottleneck expansion factor of ResNet-50.
const BOTTLENECK_EXPANSION: i64 = 4;
/// Kernel, stride and padding of the 7x7 stem convolution.
const STEM_KERNEL: i64 = 7;
const STEM_STRIDE: i64 = 2;
const STEM_PADDING: i64 = 3;
/// Kernel, stride and padding of the stem's max pool.
const POOL_KERNEL: i64 = 3;
const POOL_STRIDE: i64 = 2;
const POOL_PADDING: i64 = 1;

/// Configuration of a [`ResNetEncoder`].
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EncoderConfig {
    /// ResNet depth: 18, 34 (basic blocks) or 50 (bottlenecks).
    pub layers: usize,
    /// Number of RGB frames stacked along channels: the input has `3 * in_frames` channels.
    pub in_frames: i64,
    /// Width of the stem; stage `i` has `base_width * 2^i` planes (64 in torchvision).
    pub base_width: i64,
}

impl Default for EncoderConfig {
    /// ResNet-50, one frame, torchvision width (the paper's depth encoder).
    fn default() -> Self {
        EncoderConfig {
            layers: 50,
            in_frames: 1,
            base_width: 64,
        }
    }
}

impl EncoderConfig {
    /// A small ResNet-18 of width 8 for tests and the CPU demo.
    pub fn tiny() -> Self {
        EncoderConfig {
            layers: 18,
            in_frames: 1,
            base_width: 8,
        }
    }

    /// Blocks per stage and whether they are bottlenecks.
    fn blocks(&self) -> Result<([usize; 4], bool)> {
        match self.layers {
            18 => Ok(([2, 2, 2, 2], false)),
            34 => Ok(([3, 4, 6, 3], false)),
            50 => Ok(([3, 4, 6, 3], true)),
            other => Err(NetsError::Config {
                field: "layers",
                reason: format!("{other} is not one of 18, 34, 50"),
            }),
        }
    }

    /// Channels of the five feature maps: `[w, w, 2w, 4w, 8w]` (18/34) or `[w, 4w, 8w, 16w, 32w]` (50),
    /// `w = base_width`; e.g. [64, 64, 128, 256, 512] and [64, 256, 512, 1024, 2048].
    pub fn feature_channels(&self) -> Result<[i64; NUM_FEATURES]> {
        let (_, bottleneck) = self.blocks()?;
        let w = self.base_width;
        let e = if bottleneck { BOTTLENECK_EXPANSION } else { 1 };
        Ok([w, w * e, 2 * w * e, 4 * w * e, 8 * w * e])
    }

    fn validate(&self) -> Result<()> {
        self.blocks()?;
        if self.in_frames < 1 {
            return Err(NetsError::Config {
                field: "in_frames",
                reason: format!("{} < 1", self.in_frames),
            });
        }
        if self.base_width < 1 {
            return Err(NetsError::Config {
                field: "base_width",
                reason: format!("{} < 1", self.base_width),
            });
        }
        Ok(())
    }
}

/// A residual block: basic (two 3x3) or bottleneck (1x1, 3x3 with the stride, 1x1 x4), with an
/// optional 1x1 projection `downsample.0` + `downsample.1` on the shortcut.
#[derive(Debug)]
struct Block {
    convs: Vec<(Conv2d, BatchNorm2d)>,
    downsample: Option<(Conv2d, BatchNorm2d)>,
}

impl Block {
    fn new(p: &nn::Path, c_in: i64, planes: i64, stride: i64, bottleneck: bool) -> Result<Self> {
        let c_out = if bottleneck {
            planes * BOTTLENECK_EXPANSION
        } else {
            planes
        };
        let mut convs = Vec::new();
        if bottleneck {
            let specs = [
                (c_in, planes, ConvSpec::resnet(1, 1, 0)),
                (planes, planes, ConvSpec::resnet(3, stride, 1)),
                (planes, c_out, ConvSpec::resnet(1, 1, 0)),
            ];
            for (i, (ci, co, spec)) in specs.into_iter().enumerate() {
                let conv = conv2d(&(p / format!("conv{}", i + 1)), ci, co, spec)?;
                let bn = batch_norm2d(&(p / format!("bn{}", i + 1)), co)?;
                convs.push((conv, bn));
            }
        } else {
            convs.push((
                conv2d(&(p / "conv1"), c_in, planes, ConvSpec::resnet(3, stride, 1))?,
                batch_norm2d(&(p / "bn1"), planes)?,
            ));
            convs.push((
                conv2d(&(p / "conv2"), planes, planes, ConvSpec::resnet(3, 1, 1))?,
                batch_norm2d(&(p / "bn2"), planes)?,
            ));
        }
        let downsample = if stride != 1 || c_in != c_out {
            let d = p / "downsample";
            Some((
                conv2d(&(&d / "0"), c_in, c_out, ConvSpec::resnet(1, stride, 0))?,
                batch_norm2d(&(&d / "1"), c_out)?,
            ))
        } else {
            None
        };
        Ok(Block { convs, downsample })
    }

    fn forward_t(&self, xs: &Tensor, train: bool) -> Result<Tensor> {
        let mut ys = xs.shallow_clone();
        let last = self.convs.len() - 1;
        for (i, (conv, bn)) in self.convs.iter().enumerate() {
            ys = bn.forward_t(&conv.forward(&ys)?, train)?;
            if i != last {
                ys = ys.f_relu()?;
            }
        }
        let shortcut = match &self.downsample {
            Some((conv, bn)) => bn.forward_t(&conv.forward(xs)?, train)?,
            None => xs.shallow_clone(),
        };
        Ok(ys.f_add(&shortcut)?.f_relu()?)
    }
}

/// A torchvision ResNet without `avgpool` and `fc`, returning its five feature maps.
///
/// Input: `3 * in_frames` channels of RGB in [0, 1], (B, 3n, H, W), H and W multiples of 32. It is
/// normalised inside, `x' = (x - mean) / std` with ImageNet's per-channel statistics repeated for each
/// frame. Output, in order: `relu(bn1(conv1 x'))` at H/2, then `layer1` (after the 3x3/2 max pool)
/// at H/4, `layer2` H/8, `layer3` H/16, `layer4` H/32, with
/// [`EncoderConfig::feature_channels`] channels.
#[derive(Debug)]
pub struct ResNetEncoder {
    conv1: Conv2d,
    bn1: BatchNorm2d,
    stages: Vec<Vec<Block>>,
    mean: Tensor,
    std: Tensor,
    config: EncoderConfig,
    channels: [i64; NUM_FEATURES],
}

impl ResNetEncoder {
    /// Creates the encoder's variables under `path` with torchvision's names and init.
    pub fn new(path: &nn::Path, config: &EncoderConfig) -> Result<Self> {
        config.validate()?;
        let (blocks, bottleneck) = config.blocks()?;
        let channels = config.feature_channels()?;
        let w = config.base_width;
        let conv1 = conv2d(
            &(path / "conv1"),
            3 * config.in_frames,
            w,
            ConvSpec::resnet(STEM_KERNEL, STEM_STRIDE, STEM_PADDING),
        )?;
        let bn1 = batch_norm2d(&(path / "bn1"), w)?;
        let mut stages = Vec::with_capacity(4);
        let mut c_in = w;
        for (s, &n) in blocks.iter().enumerate() {
            let planes = w << s;
            let stride = if s == 0 { 1 } else { 2 };
            let sp = path / format!("layer{}", s + 1);
            let mut stage = Vec::with_capacity(n);
            for b in 0..n {
                let block = Block::new(
                    &(&sp / b),
                    c_in,
                    planes,
                    if b == 0 { stride } else { 1 },
                    bottleneck,
                )?;
                c_in = channels[s + 1];
                stage.push(block);
            }
            stages.push(stage);
        }
        let device = path.device();
        let reps = config.in_frames as usize;
        let mean: Vec<f32> = IMAGENET_MEAN
            .iter()
            .map(|&m| m as f32)
            .cycle()
            .take(3 * reps)
            .collect();
        let std: Vec<f32> = IMAGENET_STD
            .iter()
            .map(|&s| s as f32)
            .cycle()
            .take(3 * reps)
            .collect();
        let mean = Tensor::from_slice(&mean)
            .f_view([1, -1, 1, 1])?
            .f_to_device(device)?;
        let std = Tensor::from_slice(&std)
            .f_view([1, -1, 1, 1])?
            .f_to_device(device)?;
        Ok(ResNetEncoder {
            conv1,
            bn1,
            stages,
            mean,
            std,
            config: config.clone(),
            channels,
        })
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &EncoderConfig {
        &self.config
    }

    /// Channels of the five feature maps (see [`EncoderConfig::feature_channels`]).
    pub fn feature_channels(&self) -> [i64; NUM_FEATURES] {
        self.channels
    }

    /// The five feature maps of `images` (B, 3n, H, W) in [0, 1]; see the type's documentation.
    pub fn forward_t(&self, images: &Tensor, train: bool) -> Result<Vec<Tensor>> {
        check_image(images, "images", 3 * self.config.in_frames, ENCODER_STRIDE)?;
        let device = images.device();
        let x = images
            .f_sub(&self.mean.f_to_device(device)?)?
            .f_div(&self.std.f_to_device(device)?)?;
        self.forward_normalised(&x, train)
    }

    /// The same as [`Self::forward_t`] on an input that is already normalised (no range assumption);
    /// this is exactly torchvision's `conv1 .. layer4` and what the parity tests compare.
    pub fn forward_normalised(&self, x: &Tensor, train: bool) -> Result<Vec<Tensor>> {
        check_image(x, "x", 3 * self.config.in_frames, ENCODER_STRIDE)?;
        let mut feats = Vec::with_capacity(NUM_FEATURES);
        let f0 = self
            .bn1
            .forward_t(&self.conv1.forward(x)?, train)?
            .f_relu()?;
        let mut ys = f0.f_max_pool2d(
            [POOL_KERNEL; 2],
            [POOL_STRIDE; 2],
            [POOL_PADDING; 2],
            [1, 1],
            false,
        )?;
        feats.push(f0);
        for stage in &self.stages {
            for block in stage {
                ys = block.forward_t(&ys, train)?;
            }
            feats.push(ys.shallow_clone());
        }
        Ok(feats)
    }
}
