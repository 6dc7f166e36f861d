//! The training configuration: one TOML file per variant (`configs/*.toml`), every hyper-parameter listed.
//!
//! Configuration is data: the five ablation variants differ only in their `[method]` switches and
//! the weights in `[loss]`. Unknown keys are an error (`deny_unknown_fields`) so a typo never falls
//! back silently to a default. The defaults below are the documented values (see `docs/METHOD.md`).

use std::path::Path;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

pub use super::recipe::{ExperimentalConfig, RecipeConfig};

/// A whole training configuration (the root of a `configs/<variant>.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Run control: steps, intervals, seed, device.
    pub run: RunConfig,
    /// Which data, at which size, in which snippets.
    pub data: DataConfig,
    /// Network sizes.
    pub model: ModelConfig,
    /// Which modules and loss terms the variant enables (Section 4.C).
    pub method: MethodConfig,
    /// Loss weights of Eq. 13 and the constants inside the terms.
    pub loss: LossConfig,
    /// Adam for the generator and for the discriminator.
    pub optim: OptimConfig,
    /// Model-based haze priors used by L_rec / L_aux (Eq. 3, 4).
    pub haze: HazeConfig,
    /// How the view synthesis is arranged around the paper's terms (target frame, auto-mask,
    /// loss resolution, depth unit, pose-net start); absent = the recipe before the table existed.
    #[serde(default)]
    pub recipe: RecipeConfig,
    /// Switches kept from earlier investigations, one value in every shipped config.
    #[serde(default)]
    pub experimental: ExperimentalConfig,
    /// GeoNet's second stage (ResFlowNet after the rigid training); absent or `steps = 0`: off.
    #[serde(default)]
    pub flow: FlowConfig,
}

/// `[flow]`: GeoNet's second stage (the `geonet` preset, docs/METHOD.md "Comparison presets"). After
/// the `run.steps` steps of the rigid training (stage 1), `steps` more train ResFlowNet alone, with
/// the depth and pose nets frozen (evaluation mode, no gradient), on the full-flow warp loss, the
/// edge-aware flow smoothness and the forward-backward consistency loss
/// (`fogvo_losses::FlowLoss`), with its own Adam at the constant rate `lr`. Every default except
/// `steps` is GeoNet's; `steps = 0` (the default) builds no flow net, so a config without the
/// section trains exactly as before.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlowConfig {
    /// Stage-2 steps after `run.steps` (0 = no second stage).
    pub steps: u64,
    /// Learning rate of the flow net's Adam (GeoNet: 2e-4), constant.
    pub lr: f64,
    /// ResNet depth of ResFlowNet's encoder (GeoNet: 50); width and decoder channels are `[model]`'s.
    pub layers: usize,
    /// lambda_fw of the full-flow warp loss (GeoNet: 1.0).
    pub warp: f64,
    /// lambda_fs of the flow smoothness (GeoNet: 0.2).
    pub smoothness: f64,
    /// lambda_gc of the consistency loss (GeoNet: 0.2); 0 also drops the occlusion masks of the warp loss.
    pub consistency: f64,
    /// Absolute tolerance of the consistency check in input pixels (GeoNet: 3).
    pub consistency_alpha: f64,
    /// Relative tolerance of the consistency check (GeoNet: 0.05).
    pub consistency_beta: f64,
    /// Fixed snippets of the first test sequence on which the learning curve (`[run] eval_every`)
    /// logs the end-point error of the rigid and the full flow against the ground-truth rigid flow
    /// (0 = not measured).
    pub epe_snippets: usize,
}

impl Default for FlowConfig {
    fn default() -> Self {
        Self {
            steps: 0,
            lr: 2e-4,
            layers: 18,
            warp: fogvo_losses::FLOW_WARP_WEIGHT,
            smoothness: fogvo_losses::FLOW_SMOOTHNESS_WEIGHT,
            consistency: fogvo_losses::FLOW_CONSISTENCY_WEIGHT,
            consistency_alpha: fogvo_losses::GEOMETRIC_CONSISTENCY_ALPHA,
            consistency_beta: fogvo_losses::GEOMETRIC_CONSISTENCY_BETA,
            epe_snippets: 4,
        }
    }
}

impl FlowConfig {
    /// Whether the second stage runs (and the flow net exists).
    pub fn enabled(&self) -> bool {
        self.steps > 0
    }
}

/// Run control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Variant name written into logs and tables (e.g. "complete").
    pub name: String,
    /// Seed for network initialisation, data order, augmentation and dropout.
    pub seed: u64,
    /// `auto`, `cpu` or `cuda` (`cuda:N` also accepted).
    pub device: String,
    /// Number of optimisation steps (one step = one batch for G and one for D).
    pub steps: u64,
    /// Write a `log.jsonl` line every this many steps.
    pub log_every: u64,
    /// Write a checkpoint every this many steps (and always at the end).
    pub checkpoint_every: u64,
    /// Save sample PNGs (synthesised image, depth, transmission) every this many steps (0 = never).
    pub sample_every: u64,
    /// Number of CPU threads for libtorch (0 = leave libtorch's default).
    pub threads: usize,
    /// Measure the learning curve (ATE-5 of the test sequences, AbsRel) every this many steps on
    /// the first `eval_frames` test frames, beside the trivial baselines (0 = never; train/curve.rs).
    #[serde(default)]
    pub eval_every: u64,
    /// Frames of each test sequence in the learning curve's subset (0 = all).
    #[serde(default = "default_eval_frames")]
    pub eval_frames: usize,
}

fn default_eval_frames() -> usize {
    200
}

/// Data selection and sizes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Root of a KITTI odometry-layout tree (the embedded world, KITTI, foggy KITTI).
    pub root: String,
    /// Image folder inside each sequence (`image_2` = left colour camera).
    pub camera: String,
    /// Training sequences (paper: 00-08).
    pub train_sequences: Vec<String>,
    /// Test sequences (paper: 09, 10).
    pub test_sequences: Vec<String>,
    /// Training height in pixels (multiple of 32).
    pub height: usize,
    /// Training width in pixels (multiple of 32).
    pub width: usize,
    /// Frames per training snippet L (>= 2).
    pub snippet_length: usize,
    /// Frame stride inside a snippet.
    pub frame_stride: usize,
    /// Snippets per batch.
    pub batch_size: usize,
    /// Background loader threads.
    pub workers: usize,
    /// Colour jitter + horizontal flip.
    pub augment: bool,
    /// Keep decoded, resized frames in memory.
    pub cache: bool,
    /// Also load each frame's right image (`image_3`) and the rig's baseline from `calib.txt`
    /// (`[loss] stereo` needs it; a flipped stereo snippet swaps the mirrored images). Default false.
    #[serde(default)]
    pub stereo: bool,
}

/// Network sizes (fogvo-nets configs are built from these).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// ResNet depth of the depth / multi-task encoder (18, 34, 50; paper: 50).
    pub depth_layers: usize,
    /// ResNet depth of the clear-image encoder (paper: 50).
    pub clear_layers: usize,
    /// ResNet depth of the pose encoder (paper: 18).
    pub pose_layers: usize,
    /// Channel width multiplier base of the encoders (64 = torchvision).
    pub encoder_width: i64,
    /// Channels of the decoder stages, coarse to fine order as monodepth2 `[16, 32, 64, 128, 256]`.
    pub decoder_channels: Vec<i64>,
    /// Hidden units of each LSTM direction (paper: 1000).
    pub lstm_hidden: i64,
    /// LSTM layers (paper: 2).
    pub lstm_layers: i64,
    /// Width of the pose feature vector from the two fully connected layers.
    pub pose_feature: i64,
    /// Dropout after the fully connected layers (paper: 0.3).
    pub dropout: f64,
    /// Base width of the discriminator.
    pub disc_width: i64,
    /// Channel cap of the discriminator.
    pub disc_max_width: i64,
    /// Number of stride-2 stages of the discriminator.
    pub disc_layers: usize,
    /// Width of VGG-16's first block for L_per (64 = torchvision; pretrained weights need 64).
    pub vgg_width: i64,
    /// Pyramid scales used by the losses (Eq. 13 over all scales; monodepth2: 4).
    pub scales: usize,
    /// Factor on the pose regressor's outputs, `p = pose_scale * regressor(h)` (SfMLearner and
    /// monodepth2: 0.01). Depth and translation are learnt only up to a common factor, so this sets
    /// the translation the net starts from relative to the depth net's initial depth.
    #[serde(default = "default_pose_scale")]
    pub pose_scale: f64,
    /// Factor on the rotation outputs instead of `pose_scale` (0 = `pose_scale`, the default):
    /// `fogvo_nets::PoseNetConfig::rotation_scale`, docs/METHOD.md item 16.
    #[serde(default)]
    pub rotation_scale: f64,
    /// The pixel grid that the coarse scales' images, intrinsics and predictions share
    /// (docs/METHOD.md item 14): `centre` (monodepth2's nearest up-sampling decoders, area-downsampled
    /// images, level intrinsics `c_s = (c + 1/2)/f - 1/2`; the default, so run folders written before
    /// this key load unchanged) or `stride` (decoders that up-sample onto the encoder's stride grid,
    /// images box-filtered around `u = f m`, `c_s = c/f`).
    #[serde(default)]
    pub pyramid_grid: Grid,
    /// Whether the pose net also reads parameter-free coarse optical-flow features of each pair
    /// (`fogvo_nets::cell_flow`, docs/METHOD.md item 16); not in the paper. Default false.
    #[serde(default)]
    pub pose_flow_features: bool,
}

/// `[model] pyramid_grid`: mirrors [`fogvo_warp::PyramidGrid`], and picks the decoders' up-sampling.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Grid {
    /// Area-centred levels, nearest up-sampling (monodepth2's decoder).
    #[default]
    Centre,
    /// Stride-sampled levels, aligned up-sampling ([`fogvo_nets::Upsample::Aligned`]).
    Stride,
}

impl Grid {
    /// The warp crate's grid.
    pub fn pyramid(self) -> fogvo_warp::PyramidGrid {
        match self {
            Grid::Centre => fogvo_warp::PyramidGrid::Centre,
            Grid::Stride => fogvo_warp::PyramidGrid::Stride,
        }
    }

    /// The decoders' up-sampling on this grid.
    pub fn upsample(self) -> fogvo_nets::Upsample {
        match self {
            Grid::Centre => fogvo_nets::Upsample::Nearest,
            Grid::Stride => fogvo_nets::Upsample::Aligned,
        }
    }
}

fn default_pose_scale() -> f64 {
    fogvo_nets::POSE_SCALE
}

/// The variant switches (Section 4.C, DESIGN.md "Variants").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MethodConfig {
    /// LSGAN on the forward half's synthesised images (all variants: yes).
    pub forward_gan: bool,
    /// The backward half-cycle, its GAN term and L_cyc (Eq. 9, 10).
    pub backward_half: bool,
    /// L_gra (Eq. 11) and L_per (Eq. 12).
    pub robust_losses: bool,
    /// Multi-task depth module: shared encoder, transmission decoder, clear-image net, L_rec, L_aux.
    pub multitask_depth: bool,
    /// Explainability masks from the pose net weighting Eq. 5 (with L_reg).
    pub explainability_mask: bool,
    /// The pose net's BiLSTM over the snippet's pairs (Section 3.B; `[model] lstm_*` sizes it).
    /// `false`: each pair's pose from its own features, the pose CNN of SfMLearner and monodepth2.
    #[serde(default = "default_true")]
    pub pose_lstm: bool,
}

pub(super) fn default_true() -> bool {
    true
}

/// Eq. 13 weights and the constants inside the terms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossConfig {
    /// lambda_p: pixel loss Eq. 5.
    pub photometric: f64,
    /// alpha of Eq. 5 (SSIM share, 0.85).
    pub ssim_alpha: f64,
    /// lambda_reg: weight of L_reg(M) inside Eq. 5 (SfMLearner: 0.2).
    pub mask_reg: f64,
    /// lambda_s: edge-aware smoothness Eq. 6 (divided by 2^scale).
    pub smoothness: f64,
    /// lambda_gan: generator LSGAN term Eq. 8 (per half).
    pub gan: f64,
    /// lambda_cyc: pose cycle consistency Eq. 10.
    pub cycle: f64,
    /// lambda_gra: gradient loss Eq. 11.
    pub gradient: f64,
    /// lambda_per: perceptual loss Eq. 12.
    pub perceptual: f64,
    /// lambda_rec: hazy-image reconstruction Eq. 3.
    pub rec: f64,
    /// lambda_aux: transmission prior Eq. 4.
    pub aux: f64,
    /// lambda_3D: Vid2Depth's point-cloud alignment loss (the `vid2depth` preset; not in the
    /// paper). 0 (the default) = not computed.
    #[serde(default)]
    pub icp: f64,
    /// Weight of the rotation-distillation term (docs/METHOD.md item 16; not in the paper): the pose
    /// net's rotations against the trainer's photometric refinement of them. 0 (default) = off.
    #[serde(default)]
    pub teacher: f64,
    /// Weight of Zhan et al.'s spatial (left-right) photometric reconstruction of every frame from
    /// its right image with the known baseline, at every scale (the `zhan` preset; needs
    /// `[data] stereo = true` and the metric `[recipe] depth_unit = "bounded"`). 0 (default) = off.
    #[serde(default)]
    pub stereo: f64,
    /// Metres per unit of the bounded depth in the stereo warp: the baseline enters as
    /// `b / stereo_unit` (monodepth2's stereo scale factor 5.4, the default; with 1 the bounded depth is
    /// metres and its initial 0.2 m puts the stereo disparity outside the image).
    #[serde(default = "default_stereo_unit")]
    pub stereo_unit: f64,
    /// Weight of Zhan et al.'s deep feature reconstruction: L1 between each target's depth-encoder
    /// feature map (H/2) and the source's, warped with the same depth and motion, for the temporal
    /// and (with `stereo`) the stereo pairs. 0 (default) = off.
    #[serde(default)]
    pub feature: f64,
    /// File of VGG-16 `features` weights (safetensors). Empty = random initialisation (said in the log).
    pub vgg_weights: String,
    /// torchvision `features` index whose output feeds L_per (25 = relu5_1).
    pub vgg_layer: usize,
}

fn default_stereo_unit() -> f64 {
    5.4
}

/// Adam settings (generator and discriminator have separate optimisers).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimConfig {
    /// Generator learning rate (paper: 1e-4).
    pub lr: f64,
    /// Discriminator learning rate.
    pub disc_lr: f64,
    /// Adam beta1.
    pub beta1: f64,
    /// Adam beta2.
    pub beta2: f64,
    /// Adam epsilon.
    pub eps: f64,
    /// L2 weight decay added to the gradient (0 = none).
    pub weight_decay: f64,
    /// Clip the global gradient norm of each optimiser to this (0 = no clipping).
    pub grad_clip: f64,
    /// First step at which a cycle variant's backward half runs (0 = from the start): a forward-only
    /// warm-up, so the backward half starts from syntheses `Î_pre` that already resemble `I_pre`.
    /// A schedule, not a module switch, so it lives here: `repro ablation --base` takes it from the base
    /// config for every variant (a `[method]` key would come from each variant's own config).
    #[serde(default)]
    pub backward_start_step: u64,
    /// Step decay of both learning rates (monodepth2: x0.1 after 15 of 20 epochs): at each fraction
    /// `f` of `run.steps` listed here, the rates are multiplied by `lr_decay`, so step `s` trains at
    /// `lr * lr_decay^#{f : s >= round(f * steps)}`. Empty = constant rates.
    #[serde(default)]
    pub lr_decay_at: Vec<f64>,
    /// Factor of each decay in `lr_decay_at` (0.1).
    #[serde(default = "default_lr_decay")]
    pub lr_decay: f64,
    /// Further decays of the pose net's rate alone (not the paper's): at each fraction `f` of
    /// `run.steps` listed here, the pose net's rate is also multiplied by `lr_decay`, so that the pose
    /// settles while the depth net, whose learned level (`depth_unit = "learned"`) can follow it,
    /// keeps training. Empty (the default) = the pose net follows `lr_decay_at` only.
    #[serde(default)]
    pub pose_lr_decay_at: Vec<f64>,
    /// Decay `γ` of the Polyak average of the depth and pose nets that is evaluated
    /// (`w̄ ← γ_t w̄ + (1 - γ_t) w` after each step, `γ_t = min(γ, (1 + t) / (10 + t))`; see
    /// `train::ema`). 0 = off: the trained weights are evaluated.
    #[serde(default)]
    pub ema: f64,
}

fn default_lr_decay() -> f64 {
    0.1
}

impl OptimConfig {
    /// The factor of the base learning rates at `step` of a `steps`-step run (see `lr_decay_at`).
    pub fn lr_factor(&self, step: u64, steps: u64) -> f64 {
        decay_factor(&self.lr_decay_at, self.lr_decay, step, steps)
    }

    /// The pose net's further factor at `step` (see `pose_lr_decay_at`), on top of [`Self::lr_factor`].
    pub fn pose_lr_factor(&self, step: u64, steps: u64) -> f64 {
        decay_factor(&self.pose_lr_decay_at, self.lr_decay, step, steps)
    }
}

/// `decay^#{f in at : step >= round(f * steps)}`.
fn decay_factor(at: &[f64], decay: f64, step: u64, steps: u64) -> f64 {
    let passed = at
        .iter()
        .filter(|&&f| step >= (f * steps as f64).round() as u64)
        .count();
    decay.powi(passed as i32)
}

/// Model-based haze priors (fogvo-haze) for L_rec and L_aux.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HazeConfig {
    /// Dark-channel patch (15).
    pub dark_patch: usize,
    /// omega of `t_tra = 1 - omega * dark(I / A)` (0.95).
    pub omega: f64,
    /// Guided-filter radius refining t_tra.
    pub guided_radius: usize,
    /// Guided-filter epsilon.
    pub guided_eps: f64,
}

impl TrainConfig {
    /// This config (the `--base` of `repro ablation`) with `variant`'s name, `[method]` switches,
    /// `[loss]` and `[recipe]`: sizes, schedule (including the warm-up `[optim] backward_start_step`),
    /// data and `[experimental]` come from `self`. The five paper variants share one `[loss]` and
    /// `[recipe]` (a test checks it), so their rows differ only in their modules; the comparison
    /// presets (`sfmlearner`, `monodepth2`) bring their own losses and recipe, and `geonet` its
    /// second stage (`[flow]`, which also comes from the variant). A variant's
    /// `[data] stereo` (what its `[loss] stereo` needs) comes from the variant too, and with stereo
    /// the unit of its pose outputs, `[model] pose_scale` and `rotation_scale` (metric: the `zhan`
    /// preset's stereo scale); without stereo every variant keeps the base's networks as they are,
    /// and the base's `[recipe] rotation_warmup` with them.
    pub fn with_variant(&self, variant: &TrainConfig) -> TrainConfig {
        let mut c = self.clone();
        c.method = variant.method;
        c.loss = variant.loss.clone();
        c.recipe = variant.recipe.clone();
        // The rotation warm-up goes with the rotation scale it tames (docs/METHOD.md item 17).
        c.recipe.rotation_warmup = self.recipe.rotation_warmup.clone();
        c.data.stereo = variant.data.stereo;
        if variant.data.stereo {
            c.model.pose_scale = variant.model.pose_scale;
            c.model.rotation_scale = variant.model.rotation_scale;
            c.recipe.rotation_warmup = variant.recipe.rotation_warmup.clone();
        }
        c.run.name = variant.run.name.clone();
        c.flow = variant.flow.clone();
        c
    }

    /// [`TrainConfig::with_variant`] keeping this config's `[recipe]` too (`repro ablation
    /// --base-recipe`): for a preset whose recipe differs from the one the paper's variants share
    /// (`configs/cpu64.toml`).
    pub fn with_variant_keeping_recipe(&self, variant: &TrainConfig) -> TrainConfig {
        let mut c = self.with_variant(variant);
        c.recipe = self.recipe.clone();
        c
    }

    /// Steps of the whole run: `run.steps` of stage 1 plus `[flow] steps` of stage 2.
    pub fn total_steps(&self) -> u64 {
        self.run.steps + self.flow.steps
    }

    /// Parses a TOML string and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let cfg: TrainConfig = toml::from_str(text).context("parsing training config")?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The config of the run folder `run` (its `config.toml`, read and validated).
    pub fn of_run(run: &Path) -> Result<Self> {
        Self::load(&crate::train::rundir::RunDir::open(run)?.config())
    }

    /// Reads and validates `path`.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading config {}", path.display()))?;
        Self::from_toml_str(&text).with_context(|| format!("in config {}", path.display()))
    }

    /// Whether the discriminator judges a half's synthesised image (its LSGAN terms, Eq. 8 and 9):
    /// the forward half with `[method] forward_gan`, the backward half when it runs and
    /// `[experimental] backward_gan` is on.
    pub fn gan_judges(&self, backward: bool) -> bool {
        if backward {
            self.method.backward_half && self.experimental.backward_gan
        } else {
            self.method.forward_gan
        }
    }

    /// Whether the variant needs a discriminator: some half is judged ([`Self::gan_judges`]).
    pub fn has_discriminator(&self) -> bool {
        self.gan_judges(false) || self.gan_judges(true)
    }

    /// The Eq. 13 weights of `[loss]`, as fogvo-losses' [`fogvo_losses::LossWeights`] (same names).
    pub fn weights(&self) -> fogvo_losses::LossWeights {
        let l = &self.loss;
        fogvo_losses::LossWeights {
            photometric: l.photometric,
            mask_reg: l.mask_reg,
            smoothness: l.smoothness,
            gan: l.gan,
            cycle: l.cycle,
            gradient: l.gradient,
            perceptual: l.perceptual,
            rec: l.rec,
            aux: l.aux,
            icp: l.icp,
            teacher: l.teacher,
            stereo: l.stereo,
            feature: l.feature,
        }
    }

    /// Serialises to TOML (written into the run dir as `config.toml`).
    pub fn to_toml_string(&self) -> Result<String> {
        toml::to_string_pretty(self).context("serialising config")
    }

    /// Checks ranges that serde cannot.
    pub fn validate(&self) -> Result<()> {
        self.validate_data()?;
        self.validate_model()?;
        self.validate_floats()?;
        self.validate_schedule()?;
        self.validate_combinations()
    }

    /// `[data]`: image size, snippet length, batch size and stride.
    fn validate_data(&self) -> Result<()> {
        let d = &self.data;
        if d.height % 32 != 0 || d.width % 32 != 0 || d.height == 0 || d.width == 0 {
            bail!(
                "data.height/width must be positive multiples of 32, got {}x{}",
                d.height,
                d.width
            );
        }
        if d.snippet_length < 2 {
            bail!("data.snippet_length must be >= 2, got {}", d.snippet_length);
        }
        if d.batch_size == 0 || d.frame_stride == 0 {
            bail!("data.batch_size and data.frame_stride must be >= 1");
        }
        Ok(())
    }

    /// `[model]`'s integer keys (and `haze.dark_patch`).
    fn validate_model(&self) -> Result<()> {
        let m = &self.model;
        for (name, l) in [
            ("depth_layers", m.depth_layers),
            ("clear_layers", m.clear_layers),
            ("pose_layers", m.pose_layers),
        ] {
            if ![18, 34, 50].contains(&l) {
                bail!("model.{name} must be 18, 34 or 50, got {l}");
            }
        }
        if m.decoder_channels.len() != 5 {
            bail!(
                "model.decoder_channels needs 5 entries, got {}",
                m.decoder_channels.len()
            );
        }
        if let Some(c) = m.decoder_channels.iter().find(|&&c| c < 1) {
            bail!(
                "model.decoder_channels entries must be >= 1, got {c} in {:?}",
                m.decoder_channels
            );
        }
        for (key, v) in [
            ("model.encoder_width", m.encoder_width),
            ("model.lstm_hidden", m.lstm_hidden),
            ("model.lstm_layers", m.lstm_layers),
            ("model.pose_feature", m.pose_feature),
            ("model.disc_width", m.disc_width),
            ("model.disc_max_width", m.disc_max_width),
            ("model.disc_layers", m.disc_layers as i64),
            ("model.vgg_width", m.vgg_width),
            ("haze.dark_patch", self.haze.dark_patch as i64),
        ] {
            if v < 1 {
                bail!("{key} must be >= 1, got {v}");
            }
        }
        if self.experimental.pose_width < 0 {
            bail!(
                "experimental.pose_width must be >= 0 (0 = model.encoder_width), got {}",
                self.experimental.pose_width
            );
        }
        if m.disc_max_width < m.disc_width {
            bail!(
                "model.disc_max_width ({}) must be >= model.disc_width ({})",
                m.disc_max_width,
                m.disc_width
            );
        }
        if !(1..=4).contains(&m.scales) {
            bail!("model.scales must be in 1..=4, got {}", m.scales);
        }
        Ok(())
    }

    /// Every float key: finite and inside its range.
    fn validate_floats(&self) -> Result<()> {
        let m = &self.model;
        // Every float key: finite, and inside its range (NaN fails every comparison, so each check
        // is written as "is inside", never as "is outside").
        let o = &self.optim;
        let l = &self.loss;
        let h = &self.haze;
        type Range = (fn(f64) -> bool, &'static str);
        const POSITIVE: Range = (|v| v.is_finite() && v > 0.0, "a finite number > 0");
        const NON_NEGATIVE: Range = (|v| v.is_finite() && v >= 0.0, "a finite number >= 0");
        const UNIT_OPEN: Range = (|v| (0.0..1.0).contains(&v), "in [0, 1)");
        const UNIT_CLOSED: Range = (|v| (0.0..=1.0).contains(&v), "in [0, 1]");
        const UNIT_LEFT_OPEN: Range = (|v| v > 0.0 && v <= 1.0, "in (0, 1]");
        let f = &self.flow;
        let checks: [(&str, f64, Range); 36] = [
            ("optim.lr", o.lr, POSITIVE),
            ("optim.ema", o.ema, UNIT_OPEN),
            ("optim.disc_lr", o.disc_lr, POSITIVE),
            ("optim.beta1", o.beta1, UNIT_OPEN),
            ("optim.beta2", o.beta2, UNIT_OPEN),
            ("optim.eps", o.eps, POSITIVE),
            ("optim.weight_decay", o.weight_decay, NON_NEGATIVE),
            ("optim.grad_clip", o.grad_clip, NON_NEGATIVE),
            ("optim.lr_decay", o.lr_decay, UNIT_LEFT_OPEN),
            ("loss.photometric", l.photometric, NON_NEGATIVE),
            ("loss.ssim_alpha", l.ssim_alpha, UNIT_CLOSED),
            ("loss.mask_reg", l.mask_reg, NON_NEGATIVE),
            ("loss.smoothness", l.smoothness, NON_NEGATIVE),
            ("loss.gan", l.gan, NON_NEGATIVE),
            ("loss.cycle", l.cycle, NON_NEGATIVE),
            ("loss.gradient", l.gradient, NON_NEGATIVE),
            ("loss.perceptual", l.perceptual, NON_NEGATIVE),
            ("loss.rec", l.rec, NON_NEGATIVE),
            ("loss.aux", l.aux, NON_NEGATIVE),
            ("loss.icp", l.icp, NON_NEGATIVE),
            ("loss.teacher", l.teacher, NON_NEGATIVE),
            ("loss.stereo", l.stereo, NON_NEGATIVE),
            ("loss.stereo_unit", l.stereo_unit, POSITIVE),
            ("loss.feature", l.feature, NON_NEGATIVE),
            ("model.pose_scale", m.pose_scale, POSITIVE),
            ("model.rotation_scale", m.rotation_scale, NON_NEGATIVE),
            ("model.dropout", m.dropout, UNIT_OPEN),
            ("haze.omega", h.omega, UNIT_LEFT_OPEN),
            ("haze.guided_eps", h.guided_eps, POSITIVE),
            ("flow.lr", f.lr, POSITIVE),
            ("flow.warp", f.warp, NON_NEGATIVE),
            ("flow.smoothness", f.smoothness, NON_NEGATIVE),
            ("flow.consistency", f.consistency, NON_NEGATIVE),
            ("flow.consistency_alpha", f.consistency_alpha, NON_NEGATIVE),
            ("flow.consistency_beta", f.consistency_beta, NON_NEGATIVE),
            (
                "experimental.backward_pose_grad",
                self.experimental.backward_pose_grad,
                UNIT_CLOSED,
            ),
        ];
        for (key, v, (inside, range)) in checks {
            if !inside(v) {
                bail!("{key} must be {range}, got {v}");
            }
        }
        Ok(())
    }

    /// The learning-rate decay points and `[run]`'s counts.
    fn validate_schedule(&self) -> Result<()> {
        let o = &self.optim;
        for (key, at) in [
            ("optim.lr_decay_at", &o.lr_decay_at),
            ("optim.pose_lr_decay_at", &o.pose_lr_decay_at),
        ] {
            if let Some(f) = at
                .iter()
                .find(|f| !(f.is_finite() && **f > 0.0 && **f < 1.0))
            {
                bail!("{key} entries must be fractions of run.steps in (0, 1), got {f}");
            }
            if at.windows(2).any(|w| w[0] >= w[1]) {
                bail!("{key} must be increasing, got {at:?}");
            }
        }
        for (key, v) in [
            ("run.steps", self.run.steps),
            ("run.checkpoint_every", self.run.checkpoint_every),
            ("run.log_every", self.run.log_every),
        ] {
            if v == 0 {
                bail!("{key} must be >= 1, got 0");
            }
        }
        Ok(())
    }

    /// Settings that only make sense together: the recipe against the snippet, the comparison
    /// presets' losses against the data and the depth unit, GeoNet's second stage against the scales.
    fn validate_combinations(&self) -> Result<()> {
        let (d, m, l, f) = (&self.data, &self.model, &self.loss, &self.flow);
        self.recipe.validate(d.snippet_length)?;
        if l.feature > 0.0 && (m.scales < 2 || self.recipe.full_resolution_scales) {
            bail!(
                "loss.feature warps the depth encoder's H/2 feature map with scale 1's depth: it needs model.scales >= 2 and recipe.full_resolution_scales = false"
            );
        }
        if l.stereo > 0.0 && !d.stereo {
            bail!(
                "loss.stereo = {} needs the right images: set data.stereo = true (or loss.stereo = 0)",
                l.stereo
            );
        }
        if l.stereo > 0.0 && self.recipe.depth_unit != super::recipe::DepthUnit::Bounded {
            bail!(
                "loss.stereo = {} needs metric depth for the baseline: set recipe.depth_unit = \"bounded\", got {:?}",
                l.stereo,
                self.recipe.depth_unit
            );
        }
        if f.enabled() {
            if ![18, 34, 50].contains(&f.layers) {
                bail!("flow.layers must be 18, 34 or 50, got {}", f.layers);
            }
            if self.recipe.full_resolution_scales {
                bail!(
                    "[flow] steps > 0: the flow losses run at each scale's own size, set recipe.full_resolution_scales = false"
                );
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn configs_dir() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
    }

    #[test]
    fn every_shipped_config_parses_and_variants_differ_only_as_designed() {
        let mut seen = Vec::new();
        for name in [
            "baseline",
            "cycle",
            "robust",
            "multitask",
            "complete",
            "demo",
            "synthetic-cpu",
        ] {
            let cfg = TrainConfig::load(&configs_dir().join(format!("{name}.toml"))).unwrap();
            seen.push((name, cfg));
        }
        let m = |n: &str| seen.iter().find(|(k, _)| *k == n).unwrap().1.method;
        assert!(
            !m("baseline").backward_half
                && !m("baseline").robust_losses
                && !m("baseline").multitask_depth
        );
        assert!(
            m("cycle").backward_half && !m("cycle").robust_losses && !m("cycle").multitask_depth
        );
        assert!(
            m("robust").backward_half && m("robust").robust_losses && !m("robust").multitask_depth
        );
        assert!(
            !m("multitask").backward_half
                && !m("multitask").robust_losses
                && m("multitask").multitask_depth
        );
        assert!(
            m("complete").backward_half
                && m("complete").robust_losses
                && m("complete").multitask_depth
        );
        // The demo is the complete method with a pose CNN in place of the BiLSTM (docs/METHOD.md
        // item 19: better pose and depth over three demo seeds).
        let mut demo_method = m("demo");
        assert!(!demo_method.pose_lstm && m("complete").pose_lstm);
        demo_method.pose_lstm = true;
        assert_eq!(demo_method, m("complete"));
        assert_eq!(m("synthetic-cpu"), m("complete"));
        // The CPU preset of `make reproduce-synthetic` is the demo at 128x416 on data/synth, with
        // the paper's BiLSTM (the demo's pose CNN was not measured at that size).
        let get = |n: &str| &seen.iter().find(|(k, _)| *k == n).unwrap().1;
        let (demo, cpu) = (get("demo"), get("synthetic-cpu"));
        assert_eq!((cpu.data.height, cpu.data.width), (128, 416));
        assert_eq!(cpu.data.root, "data/synth");
        // The same networks, except the coarse scales' grid (docs/METHOD.md item 14: the demo's stride
        // grid gave worse depth at 128x416), with the pose net's options of item 16; at 128x416 they
        // need the rotation warm-up of item 17 (without it the recipe collapsed, docs/RESULTS.md
        // section D; with it, section E), which the demo does without (section E).
        assert_eq!(
            (demo.model.pyramid_grid, cpu.model.pyramid_grid),
            (Grid::Stride, Grid::Centre)
        );
        for c in [demo, cpu] {
            assert_eq!(
                (c.model.rotation_scale, c.model.pose_flow_features),
                (1.0, true)
            );
        }
        assert_eq!(
            (
                &demo.recipe.rotation_warmup[..],
                &cpu.recipe.rotation_warmup[..]
            ),
            (&[][..], &[100, 300][..])
        );
        let mut cpu_model = cpu.model.clone();
        cpu_model.pyramid_grid = demo.model.pyramid_grid;
        assert_eq!(cpu_model, demo.model);
        assert_eq!(cpu.loss, demo.loss);
        let mut cpu_recipe = cpu.recipe.clone();
        cpu_recipe.rotation_warmup = demo.recipe.rotation_warmup.clone();
        assert_eq!(cpu_recipe, demo.recipe);
        assert_eq!(cpu.experimental, demo.experimental);
        // The demo's schedule: the three seeds of docs/RESULTS.md sections E and F ran it.
        assert_eq!(cpu.optim, demo.optim);
        assert_eq!(cpu.run.steps, demo.run.steps);
        for (name, cfg) in &seen {
            assert!(cfg.method.forward_gan, "{name}");
            if *name != "demo" && *name != "synthetic-cpu" {
                assert_eq!(cfg.optim.lr, 1e-4, "{name}");
            }
        }
        // The five paper variants share everything but the switches.
        let base = &seen[0].1;
        for (_, cfg) in &seen[1..5] {
            assert_eq!(cfg.loss, base.loss);
            assert_eq!(cfg.recipe, base.recipe);
            assert_eq!(cfg.experimental, base.experimental);
            assert_eq!(cfg.model, base.model);
            assert_eq!(cfg.optim, base.optim);
            assert_eq!(cfg.data, base.data);
        }
    }

    #[test]
    fn ablation_base_keeps_its_schedule_and_takes_the_variant_switches() {
        let load = |n: &str| TrainConfig::load(&configs_dir().join(format!("{n}.toml"))).unwrap();
        let (mut base, cycle) = (load("synthetic-cpu"), load("cycle"));
        // A base with a forward-only warm-up gives it to the variant (the schedule is the base's).
        assert_eq!(cycle.optim.backward_start_step, 0);
        base.optim.backward_start_step = 100;
        let c = base.with_variant(&cycle);
        assert_eq!(c.run.name, "cycle");
        assert_eq!(c.method, cycle.method);
        assert!(!c.method.robust_losses && c.method.backward_half);
        assert_eq!(c.optim, base.optim);
        assert_eq!(c.optim.backward_start_step, 100);
        assert_ne!(cycle.run.steps, base.run.steps);
        assert_eq!(c.run.steps, base.run.steps);
        assert_eq!((c.data.height, c.data.width), (128, 416));
        // The base's rotation warm-up goes with its rotation scale to every variant but zhan's.
        assert!(cycle.recipe.rotation_warmup.is_empty());
        assert_eq!(c.recipe.rotation_warmup, base.recipe.rotation_warmup);
        assert_eq!(c.model.rotation_scale, base.model.rotation_scale);
        // The zhan preset keeps its stereo data and metric pose unit on any base.
        let z = base.with_variant(&load("zhan"));
        z.validate().unwrap();
        assert!(z.data.stereo && z.loss.stereo > 0.0);
        assert_eq!((z.model.pose_scale, z.model.rotation_scale), (0.2, 0.01));
        assert_eq!((z.data.height, z.data.width), (128, 416));
        for n in [
            "baseline",
            "cycle",
            "robust",
            "multitask",
            "complete",
            "sfmlearner",
            "monodepth2",
            "vid2depth",
        ] {
            let v = load(n);
            assert!(
                !v.data.stereo && v.loss.stereo == 0.0 && v.loss.feature == 0.0,
                "{n}"
            );
            assert_eq!(base.with_variant(&v).model, base.model, "{n}");
        }
    }

    /// `configs/cpu64.toml` is the demo's config with the keys its header lists changed, and nothing
    /// else (the setup docs/RESULTS.md sections P-U measured); with `--base-recipe` each paper
    /// variant gets its recipe.
    #[test]
    fn cpu64_preset_is_the_demo_with_its_listed_changes() {
        let load = |n: &str| TrainConfig::load(&configs_dir().join(format!("{n}.toml"))).unwrap();
        let (demo, cpu64) = (load("demo"), load("cpu64"));
        let mut want = demo.clone();
        want.run.steps = 2400;
        want.run.eval_every = 200;
        want.run.checkpoint_every = 200;
        want.run.sample_every = 0;
        want.data.root = "data/full64".into();
        want.recipe.depth_unit = super::super::recipe::DepthUnit::Learned;
        want.optim.pose_lr_decay_at = vec![0.25];
        want.experimental.cycle_gradient = super::super::recipe::CycleGradient::Backward;
        want.experimental.backward_pose_grad = 0.0;
        want.experimental.backward_gan = false;
        assert_eq!(cpu64, want);
        for n in ["baseline", "cycle", "robust", "multitask", "complete"] {
            let v = load(n);
            let c = cpu64.with_variant_keeping_recipe(&v);
            assert_eq!(
                (&c.method, &c.loss, &c.run.name),
                (&v.method, &v.loss, &v.run.name)
            );
            assert_eq!(c.recipe, cpu64.recipe, "{n}");
            assert_ne!(c.recipe, cpu64.with_variant(&v).recipe, "{n}");
            assert_eq!(
                (&c.model, &c.optim, &c.data),
                (&cpu64.model, &cpu64.optim, &cpu64.data)
            );
        }
    }

    #[test]
    fn learning_rate_schedule_steps_at_the_listed_fractions() {
        let text = std::fs::read_to_string(configs_dir().join("demo.toml")).unwrap();
        let mut o = TrainConfig::from_toml_str(&text).unwrap().optim;
        assert_eq!(o.lr_decay_at, vec![0.75]);
        assert_eq!(o.lr_factor(0, 600), 1.0);
        assert_eq!(o.lr_factor(449, 600), 1.0);
        assert!((o.lr_factor(450, 600) - 0.1).abs() < 1e-15);
        assert!((o.lr_factor(599, 600) - 0.1).abs() < 1e-15);
        o.lr_decay_at = vec![0.5, 0.9];
        o.lr_decay = 0.5;
        assert_eq!(o.lr_factor(49, 100), 1.0);
        assert_eq!(o.lr_factor(50, 100), 0.5);
        assert_eq!(o.lr_factor(90, 100), 0.25);
        o.lr_decay_at.clear();
        assert_eq!(o.lr_factor(99, 100), 1.0);
        // The pose net's own decays: none by default, then on top of the shared ones.
        assert!(o.pose_lr_decay_at.is_empty());
        assert_eq!(o.pose_lr_factor(99, 100), 1.0);
        o.pose_lr_decay_at = vec![0.3];
        assert_eq!(o.pose_lr_factor(29, 100), 1.0);
        assert_eq!(o.pose_lr_factor(30, 100), 0.5);
        assert_eq!(o.lr_factor(30, 100), 1.0);
        // (A fraction outside (0, 1) is refused: the bad-input table's `pose_lr_decay_at` row.)
        // Unsorted fractions are refused.
        let bad = text.replace("lr_decay_at = [0.75]", "lr_decay_at = [0.8, 0.5]");
        assert_ne!(bad, text);
        let err = format!("{:#}", TrainConfig::from_toml_str(&bad).unwrap_err());
        assert!(
            err.contains("optim.lr_decay_at must be increasing"),
            "{err}"
        );
    }

    #[test]
    fn unknown_key_is_an_error_naming_it() {
        let text = std::fs::read_to_string(configs_dir().join("demo.toml")).unwrap();
        let bad = text.replace("[loss]\n", "[loss]\nphotometrik = 1.0\n");
        assert_ne!(bad, text);
        let err = format!("{:#}", TrainConfig::from_toml_str(&bad).unwrap_err());
        assert!(err.contains("photometrik"), "{err}");
    }

    #[test]
    fn round_trip_and_range_checks() {
        let text = std::fs::read_to_string(configs_dir().join("demo.toml")).unwrap();
        let cfg = TrainConfig::from_toml_str(&text).unwrap();
        let again = TrainConfig::from_toml_str(&cfg.to_toml_string().unwrap()).unwrap();
        assert_eq!(cfg, again);
        let mut bad = cfg.clone();
        bad.data.height = 100;
        assert!(bad.validate().is_err());
        let mut bad = cfg.clone();
        bad.data.snippet_length = 1;
        assert!(bad.validate().is_err());
        let mut bad = cfg.clone();
        bad.loss.cycle = -1.0;
        assert!(bad.validate().is_err());
        let mut bad = cfg.clone();
        bad.recipe.mean_depth = -0.1;
        let err = format!("{:#}", bad.validate().unwrap_err());
        assert!(err.contains("recipe.mean_depth"), "{err}");
        let mut bad = cfg.clone();
        bad.recipe.target = super::super::recipe::Target::Centre;
        bad.data.snippet_length = 2;
        let err = format!("{:#}", bad.validate().unwrap_err());
        assert!(
            err.contains("recipe.target") && err.contains("got 2"),
            "{err}"
        );
        let mut bad = cfg.clone();
        bad.loss.stereo = -0.5;
        let err = format!("{:#}", bad.validate().unwrap_err());
        assert!(err.contains("loss.stereo") && err.contains("-0.5"), "{err}");
        let mut bad = cfg.clone();
        bad.loss.feature = f64::NAN;
        let err = format!("{:#}", bad.validate().unwrap_err());
        assert!(err.contains("loss.feature"), "{err}");
        let mut bad = cfg.clone();
        bad.loss.stereo = 1.0;
        bad.recipe.depth_unit = super::super::recipe::DepthUnit::Bounded;
        let err = format!("{:#}", bad.validate().unwrap_err());
        assert!(
            err.contains("loss.stereo") && err.contains("data.stereo = true"),
            "{err}"
        );
        bad.data.stereo = true;
        bad.recipe.depth_unit = super::super::recipe::DepthUnit::Image;
        let err = format!("{:#}", bad.validate().unwrap_err());
        assert!(
            err.contains("loss.stereo") && err.contains("recipe.depth_unit"),
            "{err}"
        );
        bad.recipe.depth_unit = super::super::recipe::DepthUnit::Bounded;
        bad.validate().unwrap();
        let mut bad = cfg;
        bad.model.pose_scale = 0.0;
        let err = format!("{:#}", bad.validate().unwrap_err());
        assert!(err.contains("model.pose_scale"), "{err}");
        let mut bad = TrainConfig::from_toml_str(&text).unwrap();
        bad.recipe.initial_pose = vec![0.0; 5];
        let err = format!("{:#}", bad.validate().unwrap_err());
        assert!(
            err.contains("recipe.initial_pose") && err.contains("got 5"),
            "{err}"
        );
        // The rotation warm-up: off by default; [hold, end] holds the gate at 0, ramps it, then 1.
        let mut warm = TrainConfig::from_toml_str(&text).unwrap();
        assert_eq!(warm.recipe.rotation_gate(0), 1.0);
        warm.recipe.rotation_warmup = vec![100, 300];
        warm.validate().unwrap();
        let gates = [0, 99, 100, 200, 299, 300, 5000].map(|s| warm.recipe.rotation_gate(s));
        assert_eq!(gates, [0.0, 0.0, 0.0, 0.5, 0.995, 1.0, 1.0]);
        warm.recipe.rotation_warmup = vec![50, 50];
        assert_eq!([49, 50].map(|s| warm.recipe.rotation_gate(s)), [0.0, 1.0]);
        for bad_warmup in [vec![300, 100], vec![100]] {
            warm.recipe.rotation_warmup = bad_warmup;
            let err = format!("{:#}", warm.validate().unwrap_err());
            assert!(err.contains("recipe.rotation_warmup"), "{err}");
        }
        // The grid: absent -> centre (older run folders), a bad word names the key and the choices.
        let without = text.replace("pyramid_grid = ", "# pyramid_grid = ");
        let cfg = TrainConfig::from_toml_str(&without).unwrap();
        assert_eq!(cfg.model.pyramid_grid, Grid::Centre);
        let err = TrainConfig::from_toml_str(
            &without.replace("# pyramid_grid = \"stride\"", "pyramid_grid = \"corner\""),
        )
        .map(|_| ())
        .unwrap_err();
        let err = format!("{err:#}");
        assert!(
            err.contains("pyramid_grid") && err.contains("stride"),
            "{err}"
        );
    }
}
