//! The networks of one variant, each in its own `VarStore` (one safetensors file per network in a
//! checkpoint): depth (plain or multi-task), clear image, pose, discriminator, VGG-16.

use std::path::Path;

use anyhow::{Context, Result};
use tch::nn::VarStore;
use tch::{Device, Tensor};

use fogvo_nets::{
    ClearImageNet, DecoderConfig, DepthNet, Discriminator, DiscriminatorConfig, EncoderConfig,
    EncoderDecoderConfig, LEAKY_SLOPE, LoadOptions, MultiTaskDepthNet, PoseNet, PoseNetConfig,
    PoseOutput, ResFlowNet, ResFlowNetConfig, Vgg16Features, VggConfig, WeightsInit,
    load_or_random,
};

use super::config::TrainConfig;

/// Network names: the checkpoint file stems and the Adam variable prefixes.
pub const DEPTH: &str = "depth";
/// Clear-image net (multi-task variants only).
pub const CLEAR: &str = "clear";
/// Pose net.
pub const POSE: &str = "pose";
/// Discriminator.
pub const DISC: &str = "disc";
/// GeoNet's ResFlowNet (`[flow] steps > 0`).
pub const FLOW: &str = "flow";

/// Standard names of torchvision weight files inside `--weights DIR` (as written by
/// `scripts/convert_torchvision.py`).
pub fn weight_file(dir: &Path, layers: usize) -> std::path::PathBuf {
    dir.join(format!("resnet{layers}.safetensors"))
}

/// The depth module: the baseline's encoder-decoder or the multi-task module.
pub enum DepthModule {
    /// Encoder + depth decoder.
    Plain(DepthNet),
    /// Shared encoder + depth decoder + transmission decoder.
    MultiTask(MultiTaskDepthNet),
}

/// Depth-module outputs at scales 0..3.
pub struct DepthOutput {
    /// Sigmoid disparities (N, 1, H/2^s, W/2^s).
    pub disparities: Vec<Tensor>,
    /// Transmissions (multi-task only).
    pub transmissions: Option<Vec<Tensor>>,
    /// The encoder's first feature map (N, C, H/2, W/2) (Zhan et al.'s feature reconstruction).
    pub features: Tensor,
    /// The encoder's deepest feature map (N, C5, H/32, W/32) (the learned depth level).
    pub deepest: Tensor,
}

impl DepthModule {
    /// Full training-time forward (transmissions too when multi-task).
    pub fn forward_t(&self, images: &Tensor, train: bool) -> Result<DepthOutput> {
        Ok(match self {
            DepthModule::Plain(n) => {
                let (disparities, features) = n.forward_with_features_t(images, train)?;
                let (features, deepest) = first_and_deepest(features)?;
                DepthOutput {
                    disparities,
                    transmissions: None,
                    features,
                    deepest,
                }
            }
            DepthModule::MultiTask(n) => {
                let (o, features) = n.forward_with_features_t(images, train)?;
                let (features, deepest) = first_and_deepest(features)?;
                DepthOutput {
                    disparities: o.disparities,
                    transmissions: Some(o.transmissions),
                    features,
                    deepest,
                }
            }
        })
    }

    /// The encoder's five feature maps of `images`, without the decoders.
    fn encoder_features(&self, images: &Tensor, train: bool) -> Result<Vec<Tensor>> {
        Ok(match self {
            DepthModule::Plain(n) => n.encoder().forward_t(images, train)?,
            DepthModule::MultiTask(n) => n.encoder().forward_t(images, train)?,
        })
    }

    /// The encoder's first feature map (N, C, H/2, W/2) of `images`, without the decoders (the
    /// right images of Zhan et al.'s stereo feature reconstruction).
    pub fn first_features(&self, images: &Tensor, train: bool) -> Result<Tensor> {
        Ok(first_and_deepest(self.encoder_features(images, train)?)?.0)
    }

    /// The encoder's deepest feature map (N, C5, H/32, W/32) of `images` at test time.
    pub fn deepest_features(&self, images: &Tensor) -> Result<Tensor> {
        Ok(first_and_deepest(self.encoder_features(images, false)?)?.1)
    }

    /// Test-time forward: disparities only (the transmission decoder is not run).
    pub fn disparities(&self, images: &Tensor) -> Result<Vec<Tensor>> {
        Ok(match self {
            DepthModule::Plain(n) => n.forward_t(images, false)?,
            DepthModule::MultiTask(n) => n.disparities_t(images, false)?,
        })
    }
}

/// The first and the last of an encoder's feature maps.
fn first_and_deepest(mut features: Vec<Tensor>) -> Result<(Tensor, Tensor)> {
    let deepest = features
        .pop()
        .ok_or_else(|| anyhow::anyhow!("the depth encoder returned no feature maps"))?;
    let first = if features.is_empty() {
        deepest.shallow_clone()
    } else {
        features.swap_remove(0)
    };
    Ok((first, deepest))
}

/// The learned depth level of `[recipe] depth_unit = "learned"` (docs/METHOD.md item 23): one
/// number per frame, `l = w . avgpool(f_5) + b`, from the depth encoder's deepest features `f_5`;
/// `w` and `b` start at 0, so the first steps are those of the snippet unit. Part of the depth
/// net's variables (`level.weight`, `level.bias`).
pub struct DepthLevel(tch::nn::Linear);

impl DepthLevel {
    /// Creates `level.*` under `path` for `channels` deepest feature channels.
    fn new(path: &tch::nn::Path, channels: i64) -> Self {
        let zero = tch::nn::LinearConfig {
            ws_init: tch::nn::Init::Const(0.0),
            bs_init: Some(tch::nn::Init::Const(0.0)),
            bias: true,
        };
        DepthLevel(tch::nn::linear(path / "level", channels, 1, zero))
    }

    /// `l` (N, 1) of the deepest feature maps (N, C5, h, w).
    pub fn forward(&self, deepest: &Tensor) -> Tensor {
        use tch::nn::Module;
        self.0
            .forward(&deepest.adaptive_avg_pool2d([1, 1]).flatten(1, -1))
    }
}

/// The forward-half networks used at test time: depth and pose.
pub struct InferenceNets {
    /// Depth variables.
    pub depth_vs: VarStore,
    /// Depth module.
    pub depth: DepthModule,
    /// The learned depth level (`[recipe] depth_unit = "learned"`), in the depth net's variables.
    pub level: Option<DepthLevel>,
    /// Pose variables.
    pub pose_vs: VarStore,
    /// Pose network.
    pub pose: PoseNet,
}

/// Every network of a training run.
pub struct Networks {
    /// Depth and pose (the forward half; also used by the backward half, which shares the generator).
    pub generator: InferenceNets,
    /// Clear-image net and its variables (multi-task variants).
    pub clear: Option<(VarStore, ClearImageNet)>,
    /// Discriminator and its variables (when any GAN term is on).
    pub disc: Option<(VarStore, Discriminator)>,
    /// Frozen VGG-16 for L_per (robust variants).
    pub vgg: Option<(VarStore, Vgg16Features)>,
    /// ResFlowNet and its variables (`[flow] steps > 0`), trained in stage 2 only.
    pub flow: Option<(VarStore, ResFlowNet)>,
    /// What each network was initialised from, for the log and report.
    pub init: Vec<(String, String)>,
}

fn encdec(cfg: &TrainConfig, layers: usize) -> Result<EncoderDecoderConfig> {
    let m = &cfg.model;
    let channels: [i64; 5] = m
        .decoder_channels
        .clone()
        .try_into()
        .map_err(|_| anyhow::anyhow!("model.decoder_channels needs 5 entries"))?;
    Ok(EncoderDecoderConfig {
        encoder: EncoderConfig {
            layers,
            in_frames: 1,
            base_width: m.encoder_width,
        },
        decoder: DecoderConfig {
            channels,
            out_channels: 1,
            use_skips: true,
            upsample: m.pyramid_grid.upsample(),
        },
    })
}

/// Pose-net configuration of a config.
pub fn pose_config(cfg: &TrainConfig) -> Result<PoseNetConfig> {
    let m = &cfg.model;
    let dec = encdec(cfg, m.pose_layers)?.decoder;
    Ok(PoseNetConfig {
        encoder: EncoderConfig {
            layers: m.pose_layers,
            in_frames: 2,
            base_width: cfg.experimental.pose_encoder_width(m.encoder_width),
        },
        feature_dim: m.pose_feature,
        dropout: m.dropout,
        lstm_hidden: m.lstm_hidden,
        lstm_layers: if cfg.method.pose_lstm {
            m.lstm_layers
        } else {
            0
        },
        predict_masks: cfg.method.explainability_mask,
        mask_decoder: dec,
        pose_scale: m.pose_scale,
        rotation_scale: (m.rotation_scale > 0.0).then_some(m.rotation_scale),
        initial_pose: cfg.recipe.initial_pose()?,
        flow_features: m.pose_flow_features,
        depth_features: cfg.experimental.pose_depth_features,
    })
}

fn describe(init: &WeightsInit) -> String {
    match init {
        WeightsInit::Random => "random initialisation".to_string(),
        WeightsInit::Loaded(r) => format!("pretrained ({} tensors loaded)", r.loaded.len()),
    }
}

/// Loads an encoder's torchvision ResNet file from `weights` when the architecture matches
/// (torchvision width 64); otherwise keeps the random initialisation and says why.
fn init_encoder(
    vs: &mut VarStore,
    weights: Option<&Path>,
    layers: usize,
    width: i64,
    net: &str,
) -> Result<String> {
    let file = weights.map(|d| weight_file(d, layers));
    match file {
        Some(f) if f.is_file() && width == 64 => {
            let init = load_or_random(
                vs,
                Some(&f),
                net,
                &LoadOptions::torchvision_encoder("encoder."),
            )
            .with_context(|| format!("loading {} into {net}", f.display()))?;
            Ok(format!("encoder {}", describe(&init)))
        }
        Some(f) if f.is_file() => Ok(format!(
            "random initialisation (encoder width {width} differs from torchvision's 64; {} not used)",
            f.display()
        )),
        Some(f) => Ok(format!("random initialisation ({} not found)", f.display())),
        None => Ok("random initialisation (no --weights given)".to_string()),
    }
}

/// Seeds libtorch's generator for the initialisation of one network, from the run seed and the
/// network's name only: each network starts from the same weights whatever other networks a variant
/// builds (the five variants share their depth and pose initialisation for a seed).
fn seed_for(seed: u64, net: &str) {
    let h = net.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    });
    tch::manual_seed((seed ^ h) as i64 & i64::MAX);
}

impl InferenceNets {
    /// Builds depth and pose for `cfg` on `device` (random initialisation from seed 0; load a
    /// checkpoint after).
    pub fn new(cfg: &TrainConfig, device: Device) -> Result<Self> {
        Self::seeded(cfg, device, 0)
    }

    /// As [`InferenceNets::new`], each network initialised from `seed` and its name.
    pub fn seeded(cfg: &TrainConfig, device: Device, seed: u64) -> Result<Self> {
        seed_for(seed, DEPTH);
        let depth_vs = VarStore::new(device);
        let ed = encdec(cfg, cfg.model.depth_layers)?;
        let depth = if cfg.method.multitask_depth {
            DepthModule::MultiTask(MultiTaskDepthNet::new(&depth_vs.root(), &ed)?)
        } else {
            DepthModule::Plain(DepthNet::new(&depth_vs.root(), &ed)?)
        };
        // Constant initial values: no draw from the generator, so the pose net's start is unchanged.
        let level = (cfg.recipe.depth_unit == super::recipe::DepthUnit::Learned)
            .then(|| -> Result<DepthLevel> {
                let c5 = ed.encoder.feature_channels()?[4];
                Ok(DepthLevel::new(&depth_vs.root(), c5))
            })
            .transpose()?;
        seed_for(seed, POSE);
        let pose_vs = VarStore::new(device);
        let pose = PoseNet::new(&pose_vs.root(), &pose_config(cfg)?)?;
        Ok(Self {
            depth_vs,
            depth,
            level,
            pose_vs,
            pose,
        })
    }

    /// Loads the depth and pose nets of a checkpoint folder for evaluation: their weight averages
    /// (`depth_ema`, `pose_ema`, written with `[optim] ema`) where the folder has them, else the
    /// trained `depth` and `pose` (only these: the test-time path needs no clear-image net,
    /// discriminator or VGG).
    pub fn load_checkpoint(&mut self, dir: &Path) -> Result<()> {
        if super::ema::saved_in(dir) {
            return super::ema::load_averages(dir, self);
        }
        self.load_trained(dir)
    }

    /// Copies the depth and pose weights (batch norm's statistics included) of `src`, a net of the
    /// same config, into these nets.
    pub fn copy_weights(&mut self, src: &InferenceNets) -> Result<()> {
        self.depth_vs.copy(&src.depth_vs)?;
        self.pose_vs.copy(&src.pose_vs)?;
        Ok(())
    }

    /// The learned depth level `l` (N, 1) of frames whose deepest encoder features are `deepest`
    /// (`None` unless `[recipe] depth_unit = "learned"`).
    pub fn depth_level(&self, deepest: &Tensor) -> Option<Tensor> {
        self.level.as_ref().map(|h| h.forward(deepest))
    }

    /// Loads the trained depth and pose nets of a checkpoint folder (`--resume`).
    pub fn load_trained(&mut self, dir: &Path) -> Result<()> {
        super::checkpoint::load_net(dir, DEPTH, &mut self.depth_vs)?;
        super::checkpoint::load_net(dir, POSE, &mut self.pose_vs)?;
        Ok(())
    }

    /// The pose net on `snippet` (B, L, 3, H, W), with [`InferenceNets::pose_input_depth`]'s depth
    /// of `disp0`. `with_masks = false` skips the mask decoder (`PoseNet::poses_t`).
    pub fn poses(
        &self,
        cfg: &TrainConfig,
        snippet: &Tensor,
        disp0: Option<&Tensor>,
        train: bool,
        with_masks: bool,
    ) -> Result<PoseOutput> {
        let depth = self.pose_input_depth(cfg, snippet, disp0)?;
        Ok(self
            .pose
            .forward_with(snippet, depth.as_ref(), train, with_masks)?)
    }

    /// What the pose net reads beside `snippet` (B, L, 3, H, W): `None` without `[experimental]
    /// pose_depth_features`, else every frame's depth in the warps' unit
    /// ([`super::recipe::RecipeConfig::pose_depth`], (B, L, 1, H, W)) of `disp0` (B L, 1, H, W), the
    /// depth net's scale-0 disparities when the caller has them, or of a depth forward here in
    /// evaluation mode without gradient.
    pub fn pose_input_depth(
        &self,
        cfg: &TrainConfig,
        snippet: &Tensor,
        disp0: Option<&Tensor>,
    ) -> Result<Option<Tensor>> {
        if !cfg.experimental.pose_depth_features {
            return Ok(None);
        }
        let s = snippet.size();
        anyhow::ensure!(
            s.len() == 5,
            "pose net: the snippet must be (B, L, 3, H, W), got {s:?}"
        );
        let (b, l) = (s[0], s[1]);
        let disp = match disp0 {
            Some(d) => d.shallow_clone(),
            None => tch::no_grad(|| -> Result<Tensor> {
                let flat = snippet.reshape([b * l, s[2], s[3], s[4]]);
                let mut d = self
                    .depth
                    .disparities(&flat)
                    .context("depth network (pose input)")?;
                Ok(d.swap_remove(0))
            })?,
        };
        Ok(Some(cfg.recipe.pose_depth(&disp, b, l)?))
    }
}

impl Networks {
    /// Builds every network `cfg` enables. `seed` fixes the random initialisation; `weights` is the
    /// `--weights DIR` of torchvision files (`resnet18/34/50.safetensors`, `vgg16.safetensors`).
    pub fn new(
        cfg: &TrainConfig,
        device: Device,
        seed: u64,
        weights: Option<&Path>,
    ) -> Result<Self> {
        let mut generator = InferenceNets::seeded(cfg, device, seed)?;
        let m = &cfg.model;
        let mut init = Vec::new();
        init.push((
            DEPTH.to_string(),
            init_encoder(
                &mut generator.depth_vs,
                weights,
                m.depth_layers,
                m.encoder_width,
                DEPTH,
            )?,
        ));
        init.push((
            POSE.to_string(),
            init_encoder(
                &mut generator.pose_vs,
                weights,
                m.pose_layers,
                cfg.experimental.pose_encoder_width(m.encoder_width),
                POSE,
            )?,
        ));
        let clear = cfg
            .method
            .multitask_depth
            .then(|| build_clear(cfg, device, seed, weights, &mut init))
            .transpose()?;
        let disc = cfg
            .has_discriminator()
            .then(|| build_discriminator(cfg, device, seed, &mut init))
            .transpose()?;
        let vgg = (cfg.method.robust_losses && cfg.loss.perceptual > 0.0)
            .then(|| build_vgg(cfg, device, seed, weights, &mut init))
            .transpose()?;
        let flow = cfg
            .flow
            .enabled()
            .then(|| build_flow(cfg, device, seed, &mut init))
            .transpose()?;
        Ok(Self {
            generator,
            clear,
            disc,
            vgg,
            flow,
            init,
        })
    }

    /// The generator's networks (name, store) in checkpoint order.
    pub fn generator_stores(&self) -> Vec<(&'static str, &VarStore)> {
        let mut v = vec![
            (DEPTH, &self.generator.depth_vs),
            (POSE, &self.generator.pose_vs),
        ];
        if let Some((vs, _)) = &self.clear {
            v.push((CLEAR, vs));
        }
        v
    }

    /// Every saved network (generator then discriminator).
    pub fn all_stores(&self) -> Vec<(&'static str, &VarStore)> {
        let mut v = self.generator_stores();
        if let Some((vs, _)) = &self.disc {
            v.push((DISC, vs));
        }
        if let Some((vs, _)) = &self.flow {
            v.push((FLOW, vs));
        }
        v
    }

    /// Loads every network of a checkpoint folder.
    pub fn load_checkpoint(&mut self, dir: &Path) -> Result<()> {
        self.generator.load_trained(dir)?;
        if let Some((vs, _)) = &mut self.clear {
            super::checkpoint::load_net(dir, CLEAR, vs)?;
        }
        if let Some((vs, _)) = &mut self.disc {
            super::checkpoint::load_net(dir, DISC, vs)?;
        }
        Ok(())
    }

    /// Loads the flow net of a checkpoint folder when the run has one and the folder holds its file;
    /// `false` when the file is absent (a checkpoint of the rigid stage written without `[flow]`: the
    /// net keeps its seeded initialisation).
    pub fn load_flow(&mut self, dir: &Path) -> Result<bool> {
        let Some((vs, _)) = &mut self.flow else {
            return Ok(false);
        };
        if !dir.join(format!("{FLOW}.safetensors")).is_file() {
            return Ok(false);
        }
        super::checkpoint::load_net(dir, FLOW, vs)?;
        Ok(true)
    }
}

/// The clear-image net of the multi-task module (Eq. 3-4), with its encoder initialisation.
fn build_clear(
    cfg: &TrainConfig,
    device: Device,
    seed: u64,
    weights: Option<&Path>,
    init: &mut Vec<(String, String)>,
) -> Result<(VarStore, ClearImageNet)> {
    let m = &cfg.model;
    seed_for(seed, CLEAR);
    let mut vs = VarStore::new(device);
    let net = ClearImageNet::new(&vs.root(), &encdec(cfg, m.clear_layers)?)?;
    init.push((
        CLEAR.to_string(),
        init_encoder(&mut vs, weights, m.clear_layers, m.encoder_width, CLEAR)?,
    ));
    Ok((vs, net))
}

/// The GANVO-style discriminator shared by both halves (Eq. 7-9).
fn build_discriminator(
    cfg: &TrainConfig,
    device: Device,
    seed: u64,
    init: &mut Vec<(String, String)>,
) -> Result<(VarStore, Discriminator)> {
    let m = &cfg.model;
    seed_for(seed, DISC);
    let vs = VarStore::new(device);
    let dc = DiscriminatorConfig {
        base_width: m.disc_width,
        max_width: m.disc_max_width,
        num_layers: m.disc_layers,
        leaky_slope: LEAKY_SLOPE,
    };
    let net = Discriminator::new(&vs.root(), &dc)?;
    init.push((
        DISC.to_string(),
        "random initialisation (GANVO-style discriminator)".to_string(),
    ));
    Ok((vs, net))
}

/// The frozen VGG-16 features of L_per (Eq. 12): torchvision weights when given at width 64, random otherwise (logged).
fn build_vgg(
    cfg: &TrainConfig,
    device: Device,
    seed: u64,
    weights: Option<&Path>,
    init: &mut Vec<(String, String)>,
) -> Result<(VarStore, Vgg16Features)> {
    let m = &cfg.model;
    seed_for(seed, "vgg16");
    let mut vs = VarStore::new(device);
    let net = Vgg16Features::new(
        &vs.root(),
        &VggConfig {
            output_layer: cfg.loss.vgg_layer,
            base_width: m.vgg_width,
        },
    )?;
    let file = if !cfg.loss.vgg_weights.is_empty() {
        Some(std::path::PathBuf::from(&cfg.loss.vgg_weights))
    } else {
        weights
            .map(|d| d.join("vgg16.safetensors"))
            .filter(|f| f.is_file())
    };
    let how = match file {
        Some(f) if m.vgg_width == 64 => {
            let opts = LoadOptions {
                store_prefix: "features.".into(),
                file_prefix: "features.".into(),
                strict: true,
                expand_input_channels: vec![],
            };
            let r = load_or_random(&mut vs, Some(&f), "vgg16", &opts)
                .with_context(|| format!("loading VGG-16 weights {}", f.display()))?;
            describe(&r)
        }
        Some(f) => format!(
            "random initialisation (vgg_width {} != 64; {} not used)",
            m.vgg_width,
            f.display()
        ),
        None => "random initialisation (no VGG-16 weights given): L_per uses random features"
            .to_string(),
    };
    vs.freeze();
    init.push(("vgg16".to_string(), how));
    Ok((vs, net))
}

/// GeoNet's ResFlowNet (the `geonet` preset's second stage), zero residual heads.
fn build_flow(
    cfg: &TrainConfig,
    device: Device,
    seed: u64,
    init: &mut Vec<(String, String)>,
) -> Result<(VarStore, ResFlowNet)> {
    seed_for(seed, FLOW);
    let vs = VarStore::new(device);
    let ed = encdec(cfg, cfg.flow.layers)?;
    let rc = ResFlowNetConfig {
        encoder: ed.encoder,
        decoder: ed.decoder,
    };
    let net = ResFlowNet::new(&vs.root(), &rc)?;
    init.push((
        FLOW.to_string(),
        "random initialisation (12-channel stem: no torchvision file applies), zero residual heads"
            .to_string(),
    ));
    Ok((vs, net))
}
