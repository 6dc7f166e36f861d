//! `[recipe]` and `[experimental]`: how the self-supervision is set up around the paper's terms.
//!
//! The paper (Section 3) fixes the terms of Eq. 13 and the cycle; it leaves open how the view
//! synthesis is arranged. `[recipe]` holds the pieces that are known to make self-supervised depth
//! and pose converge from random weights (monodepth2, Wang et al. 2018), each an option measured in
//! docs/RESULTS.md, under the paper's method. `[experimental]` holds switches kept from earlier
//! investigations (docs/METHOD.md items 5 and 8) that take one value in every shipped config: they
//! exist to reproduce those measurements and are not part of any recipe.

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

/// Which frames of a snippet are reconstructed from which.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Target {
    /// The paper's reading: every consecutive pair (I_pre, I_cur) of the snippet, I_pre reconstructed
    /// from I_cur alone (SfMLearner's pair loss).
    #[default]
    Pair,
    /// monodepth2: the snippet's centre frame reconstructed from every other frame of the snippet
    /// (its two neighbours at 3 frames, all four others at 5 as in SfMLearner, the far ones through
    /// chained pair poses), combined by the per-pixel minimum of their errors, so a pixel that leaves
    /// one source's view is scored against another. Needs an odd snippet length >= 3. The backward
    /// half runs on the pair (centre, next).
    Centre,
}

/// The depth the warps use, from the depth net's sigmoid `s`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthUnit {
    /// DESIGN.md's bounded map `1 / (1/100 + (1/0.1 - 1/100) s)` (monodepth2).
    Bounded,
    /// Mean-normalised per image (Wang et al. 2018): each image's depth has harmonic mean
    /// `mean_depth`, so the image losses cannot move the depth level (docs/METHOD.md item 13).
    #[default]
    Image,
    /// Mean-normalised over the whole batch.
    Batch,
    /// Mean-normalised over each snippet: one unit for all frames of a snippet, so the forward and
    /// backward translations of L_cyc are in the same unit.
    Snippet,
    /// As `snippet`, with the mean taken over the road just ahead ([`fogvo_warp::Window::ROAD`],
    /// the bottom quarter of the rows, middle half of the columns), whose distance the camera's
    /// height fixes: a unit that is nearly the same length on every frame, where the snippet's mean
    /// follows the scene (docs/METHOD.md item 23).
    Road,
    /// The snippet unit times a learned level, `D_snippet exp(mean_snippet(l))`, with `l` one
    /// number per frame from the depth encoder ([`super::model::DepthLevel`]): the depth net
    /// sets the unit of the translations, as with the bounded map, without a bound to saturate
    /// (docs/METHOD.md item 23).
    Learned,
}

/// Batch-norm mode of the pose net in the backward half.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BatchNormMode {
    /// Training mode: batch statistics, and the running statistics updated from the synthesised pairs.
    #[default]
    Train,
    /// Evaluation mode: running statistics, left untouched by the synthesised pairs (the test-time
    /// network sees real pairs only); dropout is off in this pass too.
    Eval,
}

/// The form of the smoothness term (weight `[loss] smoothness`, divided by 2^scale).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SmoothnessForm {
    /// Eq. 6: first-order, edge-aware, on the mean-normalised disparity (monodepth2).
    #[default]
    EdgeAware,
    /// SfMLearner's second-order smoothness of the disparity (not edge-aware).
    SecondOrder,
}

/// What the backward half's pose pass `p_b = Pose(Î_pre, I_cur)` sees.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackwardPoseInput {
    /// The two-frame snippet `[Î_pre, I_cur]`: the BiLSTM runs over one step, with no previous
    /// pair, unlike the forward pass over the whole snippet.
    #[default]
    Pair,
    /// The training snippet with `I_pre` replaced by `Î_pre`: the BiLSTM runs over as many steps
    /// as in the forward pass, and `p_b` is the output of the pair `(Î_pre, I_cur)` (the same
    /// computation as `pair` for a pose CNN, `[method] pose_lstm = false`, but for the other pairs'
    /// batch norm statistics in training mode).
    Snippet,
}

/// Which pose pass Eq. 10's `L_cyc = || p_f - p_b ||` trains.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CycleGradient {
    /// Both: the gradient reaches `p_f` (the forward pose, the one evaluated) and `p_b`.
    #[default]
    Both,
    /// `p_f` is held fixed (detached) in L_cyc, so the cycle teaches the backward pass on the
    /// synthesised pair to agree with the forward pose, and never pulls the forward pose towards
    /// the estimate from `Î_pre` (docs/METHOD.md item 18).
    Backward,
}

/// `[recipe]`: the convergence pieces under the paper's method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecipeConfig {
    /// Which frames are reconstructed from which ([`Target`]).
    pub target: Target,
    /// monodepth2's auto-masking (`fogvo_losses::PixelLoss::auto_mask`): a pixel whose unwarped
    /// source already matches the target as well as the warp does carries no gradient.
    pub auto_mask: bool,
    /// Compute the pixel and gradient losses of every scale at the input resolution (monodepth2:
    /// coarse disparities and masks upsampled to H x W on the pyramid's grid), instead of at each
    /// scale's own size (SfMLearner's pyramid). Smoothness stays at each scale.
    pub full_resolution_scales: bool,
    /// The depth the warps use ([`DepthUnit`]). Evaluation is unaffected (median scaling).
    pub depth_unit: DepthUnit,
    /// Harmonic mean depth of the mean-normalised units (ignored by `bounded`).
    pub mean_depth: f64,
    /// Batch norm of the backward half's pose pass ([`BatchNormMode`]).
    pub backward_pose_bn: BatchNormMode,
    /// What the backward half's pose pass sees ([`BackwardPoseInput`]).
    #[serde(default)]
    pub backward_pose_input: BackwardPoseInput,
    /// The smoothness term's form ([`SmoothnessForm`]).
    pub smoothness_form: SmoothnessForm,
    /// The pose every pair starts from, `[wx, wy, wz, tx, ty, tz]`: the pose net's last layer starts
    /// at zero weights with the bias that gives it (`fogvo_nets::PoseNetConfig::initial_pose`;
    /// docs/METHOD.md item 15). Empty: PyTorch's random initialisation, whose heading offset follows
    /// the seed.
    pub initial_pose: Vec<f64>,
    /// Rotation warm-up `[hold, end]` in steps: the pose net's rotation gate
    /// (`fogvo_nets::PoseNet::set_rotation_gate`) is 0 before step `hold`, rises linearly to 1 at
    /// step `end`, and is 1 after, so depth and translation explain the first steps alone
    /// (docs/METHOD.md item 17). Empty (the default): no warm-up.
    #[serde(default)]
    pub rotation_warmup: Vec<u64>,
}

impl Default for RecipeConfig {
    /// The recipe every config before `[recipe]` existed trained with.
    fn default() -> Self {
        Self {
            target: Target::Pair,
            auto_mask: false,
            full_resolution_scales: false,
            depth_unit: DepthUnit::Image,
            mean_depth: 0.1,
            backward_pose_bn: BatchNormMode::Train,
            backward_pose_input: BackwardPoseInput::Pair,
            smoothness_form: SmoothnessForm::EdgeAware,
            initial_pose: Vec::new(),
            rotation_warmup: Vec::new(),
        }
    }
}

impl RecipeConfig {
    /// `initial_pose` as the pose net wants it: `None` when empty, else exactly six finite values.
    pub fn initial_pose(&self) -> Result<Option<[f64; 6]>> {
        if self.initial_pose.is_empty() {
            return Ok(None);
        }
        let p: [f64; 6] = self
            .initial_pose
            .clone()
            .try_into()
            .map_err(|v: Vec<f64>| {
                anyhow::anyhow!(
                    "recipe.initial_pose needs 6 values [wx, wy, wz, tx, ty, tz] or none, got {}",
                    v.len()
                )
            })?;
        if p.iter().any(|v| !v.is_finite()) {
            bail!("recipe.initial_pose must hold finite numbers, got {p:?}");
        }
        Ok(Some(p))
    }

    /// Checks the values serde cannot; `snippet_length` is `[data] snippet_length`.
    pub fn validate(&self, snippet_length: usize) -> Result<()> {
        if !(self.mean_depth.is_finite() && self.mean_depth > 0.0) {
            bail!(
                "recipe.mean_depth must be a positive number, got {}",
                self.mean_depth
            );
        }
        if self.target == Target::Centre && (snippet_length < 3 || snippet_length % 2 == 0) {
            bail!(
                "recipe.target = \"centre\" needs an odd data.snippet_length >= 3, got {snippet_length}"
            );
        }
        self.initial_pose()?;
        match self.rotation_warmup[..] {
            [] => {}
            [hold, end] if hold <= end => {}
            _ => bail!(
                "recipe.rotation_warmup needs [hold, end] steps with hold <= end, or none, got {:?}",
                self.rotation_warmup
            ),
        }
        Ok(())
    }

    /// The pose net's rotation gate before step `step` (0-based) of the warm-up `[hold, end]`:
    /// `g = 0` for `step < hold`, `(step - hold) / (end - hold)` up to `end`, then 1; 1 without a
    /// warm-up (and for anything but two values, which `validate` refuses).
    pub fn rotation_gate(&self, step: u64) -> f64 {
        match self.rotation_warmup[..] {
            [hold, _] if step < hold => 0.0,
            [hold, end] if step < end => (step - hold) as f64 / (end - hold) as f64,
            _ => 1.0,
        }
    }

    /// The depth maps the pose net reads with `[experimental] pose_depth_features`: the warps' depth of
    /// the scale-0 disparities `disp` (B L, 1, H, W) of B snippets of L frames, in this unit (a
    /// snippet unit over each snippet's L frames), without gradient: (B, L, 1, H, W).
    pub fn pose_depth(&self, disp: &tch::Tensor, b: i64, l: i64) -> anyhow::Result<tch::Tensor> {
        let s = disp.size();
        anyhow::ensure!(
            s.len() == 4 && s[0] == b * l && s[1] == 1,
            "pose depth: disparities must be ({}, 1, H, W), got {s:?}",
            b * l
        );
        Ok(self
            .warp_depth(&disp.detach(), l)?
            .view([b, l, 1, s[2], s[3]]))
    }

    /// The warps' depth of the disparities `disp` (N, 1, h, w) in this unit, for snippets of `l`
    /// frames: the bounded map, or mean-normalised (a snippet unit groups rows `l` at a time, so
    /// `disp` must hold whole snippets in order).
    pub fn warp_depth(&self, disp: &tch::Tensor, l: i64) -> anyhow::Result<tch::Tensor> {
        use fogvo_warp::{MAX_DEPTH, MIN_DEPTH, disp_to_depth, mean_normalised_depth};
        Ok(match self.mean_over(l as usize) {
            None => disp_to_depth(disp, MIN_DEPTH, MAX_DEPTH)?,
            Some(over) => mean_normalised_depth(disp, MIN_DEPTH, MAX_DEPTH, self.mean_depth, over)?,
        })
    }

    /// The fogvo-warp normalisation of the warps' depth for snippets of `snippet_length` frames
    /// (`None`: the bounded map).
    pub fn mean_over(&self, snippet_length: usize) -> Option<fogvo_warp::MeanOver> {
        match self.depth_unit {
            DepthUnit::Bounded => None,
            DepthUnit::Image => Some(fogvo_warp::MeanOver::Image),
            DepthUnit::Batch => Some(fogvo_warp::MeanOver::Batch),
            DepthUnit::Snippet | DepthUnit::Learned => {
                Some(fogvo_warp::MeanOver::Groups(snippet_length as i64))
            }
            DepthUnit::Road => Some(fogvo_warp::MeanOver::GroupsWindow {
                n: snippet_length as i64,
                window: fogvo_warp::Window::ROAD,
            }),
        }
    }
}

/// `[experimental]`: switches kept to reproduce earlier measurements; one value in every shipped
/// config. Not a recipe: see docs/METHOD.md items 5, 8, 18, 20 and 21 for what the other values did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentalConfig {
    /// Stop the gradient of the backward half at its input `Î_pre` (`true` in every config): with
    /// `false` the backward half pulls the forward half towards zero motion, where the two warps
    /// cancel (docs/METHOD.md item 5).
    pub detach_backward_input: bool,
    /// Let the backward losses train the depth net through `D_cur` (`false` in every config: with
    /// `true` the disparity saturated within 50 demo steps, docs/METHOD.md item 5).
    pub backward_depth_grad: bool,
    /// Restrict the image losses to the warp's valid pixels (`false` in every config: a masked mean
    /// has a degenerate minimum at the lower depth bound, docs/METHOD.md item 8).
    pub valid_mask: bool,
    /// Which pose pass L_cyc trains ([`CycleGradient`]; `both` in every config: `backward` did not
    /// recover the pose the backward half costs, docs/METHOD.md item 18).
    #[serde(default)]
    pub cycle_gradient: CycleGradient,
    /// The share `w` of the backward half's image-loss gradient that reaches the pose net through `p_b`
    /// and its masks: they see `sg(p_b) + w (p_b - sg(p_b))`, the same value with the gradient scaled by `w`
    /// (`1` in every config, the paper's reading; `0`: the backward half reaches the pose net through
    /// L_cyc alone). In [0, 1]; docs/METHOD.md item 20.
    #[serde(default = "default_backward_pose_grad")]
    pub backward_pose_grad: f64,
    /// Whether the pose net also reads the depth net's depth of every frame, in the warps' unit and
    /// without gradient (`fogvo_nets::depth_cells`; `false` in every config: three demo seeds showed
    /// no change, docs/METHOD.md item 21).
    #[serde(default)]
    pub pose_depth_features: bool,
    /// Base width of the pose encoder alone (`0` in every config: `[model] encoder_width`, which
    /// the depth and clear-image encoders keep), to test whether the small nets' pose is short of
    /// capacity; docs/METHOD.md item 22.
    #[serde(default)]
    pub pose_width: i64,
    /// Whether the backward half's `Î_cur` is judged: its LSGAN generator term (Eq. 8) and a
    /// (real, fake) pair of the discriminator's loss (Eq. 9). `true` in every config (the paper's two
    /// halves); `false` keeps the forward half's GAN alone, to separate what the discriminator learns
    /// from the backward images from what L_cyc does to the pose net (docs/METHOD.md item 25).
    #[serde(default = "super::config::default_true")]
    pub backward_gan: bool,
}

impl ExperimentalConfig {
    /// The pose encoder's base width: `pose_width`, or `encoder_width` when it is 0.
    pub fn pose_encoder_width(&self, encoder_width: i64) -> i64 {
        if self.pose_width > 0 {
            self.pose_width
        } else {
            encoder_width
        }
    }
}

fn default_backward_pose_grad() -> f64 {
    1.0
}

impl Default for ExperimentalConfig {
    fn default() -> Self {
        Self {
            detach_backward_input: true,
            backward_depth_grad: false,
            valid_mask: false,
            cycle_gradient: CycleGradient::Both,
            backward_pose_grad: 1.0,
            pose_depth_features: false,
            pose_width: 0,
            backward_gan: true,
        }
    }
}
