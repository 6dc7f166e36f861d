//! fogvo-nets: the networks of the paper in tch, named like torchvision / PyTorch so that converted
//! PyTorch weights load without renaming.
//!
//! - [`ResNetEncoder`] (18/34/50, `3n` input channels, five feature maps) and the monodepth2
//!   [`Decoder`] (sigmoid heads at 4 scales);
//! - [`DepthNet`] (the baseline), [`MultiTaskDepthNet`] (depth + transmission, one shared encoder),
//!   [`ClearImageNet`] (the haze-free image);
//! - [`PoseNet`] (ResNet-18 on pairs + BiLSTM, poses and explainability masks), optionally reading
//!   [`cell_flow`]'s parameter-free coarse optical-flow features of each pair and [`depth_cells`]'
//!   cell means of the frames' log depth;
//! - [`ResFlowNet`] (GeoNet's residual flow on top of the rigid flow, for the comparison preset);
//! - [`Discriminator`] (LSGAN, GANVO-style) and [`Vgg16Features`] (frozen, for the perceptual loss,
//!   implementing [`fogvo_losses::FeatureExtractor`]);
//! - [`weights`]: safetensors load/save with a missing/unexpected report.
//!
//! Tensors are NCHW f32; images RGB in [0, 1]. Every forward takes an explicit `train` flag and
//! returns a typed [`NetsError`] on a shape mismatch. Networks live on their `VarStore`'s device.
//! (The example is compiled, not run: doctest binaries live outside `target/` and do not find
//! libtorch through the project's RUNPATH; the unit tests run the same code.)
//!
//! ```no_run,standalone_crate
//! use fogvo_nets::{DepthNet, EncoderDecoderConfig};
//! let vs = tch::nn::VarStore::new(tch::Device::Cpu);
//! let net = DepthNet::new(&vs.root(), &EncoderDecoderConfig::tiny())?;
//! let images = tch::Tensor::rand([2, 3, 64, 96], (tch::Kind::Float, tch::Device::Cpu));
//! let disparities = net.forward_t(&images, false)?; // scales 0..3
//! assert_eq!(disparities[1].size(), [2, 1, 32, 48]);
//! # Ok::<(), fogvo_nets::NetsError>(())
//! ```
#![deny(missing_docs)]

mod decoder;
mod depth;
mod discriminator;
mod error;
mod layers;
mod lstm;
mod motion;
mod pose;
mod resflow;
mod resnet;
mod vgg;
pub mod weights;

#[cfg(test)]
mod tests;

pub use decoder::{
    Decoder, DecoderConfig, MONODEPTH2_DECODER_CHANNELS, NUM_SCALES, Upsample, upsample_aligned_x2,
};
pub use depth::{
    ClearImageNet, DECODER_PATH, DEPTH_DECODER_PATH, DepthNet, ENCODER_PATH, EncoderDecoderConfig,
    MultiTaskDepthNet, MultiTaskOutput, RGB_CHANNELS, SCALAR_MAP_CHANNELS,
    TRANSMISSION_DECODER_PATH,
};
pub use discriminator::{Discriminator, DiscriminatorConfig, LEAKY_SLOPE};
pub use error::{NetsError, Result};
pub use layers::{BN_EPS, BN_MOMENTUM};
pub use lstm::{BiLstm, LstmConfig};
pub use motion::{
    FLOW_CELLS, FLOW_CLAMP, FLOW_EPS_ABS, FLOW_EPS_REL, FLOW_FEATURES, FLOW_LEVELS, FLOW_UNIT,
    cell_flow,
};
pub use pose::{
    DEFAULT_DROPOUT, DEFAULT_LSTM_HIDDEN, DEFAULT_LSTM_LAYERS, DEPTH_CELLS, DEPTH_FEATURES,
    POSE_DOF, POSE_SCALE, PoseNet, PoseNetConfig, PoseOutput, depth_cells,
};
pub use resflow::{
    FLOW_CHANNELS, RESFLOW_IN_FRAMES, RESFLOW_INPUT_CHANNELS, RESIDUAL_FLOW_SCALE, ResFlowInput,
    ResFlowNet, ResFlowNetConfig,
};
pub use resnet::{
    ENCODER_STRIDE, EncoderConfig, IMAGENET_MEAN, IMAGENET_STD, NUM_FEATURES, ResNetEncoder,
};
pub use vgg::{RELU1_2, RELU2_2, RELU3_3, RELU4_3, RELU5_1, VGG16_LAST, Vgg16Features, VggConfig};
pub use weights::{
    LoadOptions, LoadReport, WeightsInit, load_or_random, load_safetensors, save_safetensors,
};
