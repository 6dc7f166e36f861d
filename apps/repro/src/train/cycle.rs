//! One training step of the cycled GAN, read as the method section (DESIGN.md "The method"):
//! build the forward half, the backward half, sum the configured losses (Eq. 13), then step the
//! generator's and the discriminator's optimisers.
//!
//! For each consecutive pair (I_pre, I_cur) = (frame i, frame i+1) of a snippet (`[recipe] target =
//! "pair"`, the paper's reading):
//! - forward half: `D_pre = Depth(I_pre)`, `p_f = Pose(I_pre, I_cur)` (pair i of the BiLSTM over
//!   the snippet), `Î_pre = warp(I_cur, D_pre, T(p_f), K)`;
//! - backward half: `D_cur = Depth(I_cur)`, `p_b = Pose(Î_pre, I_cur)` (the pose net on the
//!   two-frame snippet [Î_pre, I_cur], or on the snippet with Î_pre in place of I_pre, `[recipe]
//!   backward_pose_input`), `Î_cur = warp(Î_pre, D_cur, T(p_b)^-1, K)`;
//! - `L_cyc = || p_f - p_b ||` (Eq. 10), LSGAN with one shared discriminator (Eq. 7-9).
//!
//! With `target = "centre"` (monodepth2) the forward half reconstructs the centre frame c from both
//! neighbours with the per-pixel minimum of their errors, and the backward half runs on the pair
//! (c, c+1) with `Î_pre` the reconstruction from c+1.
//!
//! Both halves are [`half_cycle`] on the per-scale [`Level`]s of the batch: the pixel and gradient
//! losses at every pyramid scale, averaged over scales; GAN, perceptual, L_rec and L_aux at full
//! resolution; Eq. 13 is fogvo-losses' [`total_loss`] with the `[loss]` weights (docs/METHOD.md).

use std::collections::BTreeMap;

use anyhow::{Context, Result, bail};
use tch::{Kind, Tensor};

use fogvo_losses::{
    IcpOptions, LossTerms, PixelLoss, SourceReduction, edge_aware_smoothness,
    feature_reconstruction_loss, icp_loss, lsgan_discriminator_loss, lsgan_generator_loss,
    perceptual_loss, pose_cycle_loss, second_order_smoothness, smoothness_scale_weight, total_loss,
};
use fogvo_warp::{backproject, reconstruct, se3};

use super::adam::Adam;
use super::config::TrainConfig;
use super::extras::{disparity_diagnostics, multitask_terms, pose_diagnostics, yaw_diagnostics};
use super::half::{HalfLoss, HalfOutput, HalfScale, half_cycle};
use super::levels::{self, Level};
use super::model::{DepthOutput, Networks};
use super::recipe::{BackwardPoseInput, BatchNormMode, CycleGradient, SmoothnessForm, Target};
use crate::eval::refine::{RefineOptions, refine_motions};

/// A training batch: snippets `frames` (B, L, 3, H, W) RGB in [0, 1] and intrinsics `k` (B, 3, 3)
/// in pixels of H x W.
pub struct Batch {
    /// Snippets.
    pub frames: Tensor,
    /// Intrinsics.
    pub k: Tensor,
    /// Ground-truth camera-to-world poses (B, L, 4, 4) f64 when the data has them: only for the
    /// log's pose diagnostics (`yaw_*`), never for a loss.
    pub gt_poses: Option<Tensor>,
    /// The right camera's snippets (B, L, 3, H, W) of a stereo dataset (`[data] stereo`).
    pub right_frames: Option<Tensor>,
    /// The stereo baselines (B,) in metres (right camera at `+b` along x), with `right_frames`.
    pub baselines: Option<Tensor>,
}

/// fogvo-losses' feature-extractor view of fogvo-nets' VGG-16 (features at the configured layer,
/// ImageNet normalisation inside).
pub struct VggExtractor<'a>(pub &'a fogvo_nets::Vgg16Features);

impl fogvo_losses::FeatureExtractor for VggExtractor<'_> {
    fn features(&self, images: &Tensor) -> Result<Tensor, tch::TchError> {
        self.0.forward(images).map_err(tch::TchError::from)
    }
}

/// Images kept for the PNG samples (first snippet of the batch, first pair, detached, CPU).
pub struct Sample {
    /// I_pre (3, H, W).
    pub target: Tensor,
    /// Î_pre (3, H, W).
    pub synthesised: Tensor,
    /// Î_cur (3, H, W) when the backward half runs.
    pub synthesised_b: Option<Tensor>,
    /// Disparity of I_pre (1, H, W).
    pub disparity: Tensor,
    /// Transmission of I_pre (1, H, W) (multi-task).
    pub transmission: Option<Tensor>,
    /// Clear image J of I_pre (3, H, W) (multi-task).
    pub clear: Option<Tensor>,
}

/// The generator's side of a step.
pub struct GeneratorPass {
    /// Every computed term of Eq. 13, unweighted (`fogvo_losses::total_loss` weighs and sums them).
    pub terms: LossTerms,
    /// Unweighted diagnostics logged beside the terms (not optimised).
    pub diagnostics: BTreeMap<String, f64>,
    /// (real, synthesised) image pairs the discriminator judges: forward (and backward) half.
    pub d_pairs: Vec<(Tensor, Tensor)>,
    /// PNG sample material.
    pub sample: Sample,
}

/// Which module computed something: the test that the test-time path uses no backward-half module
/// counts these.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct ModuleCalls {
    /// Backward-half pose calls.
    pub backward_pose: usize,
    /// Backward-half warps.
    pub backward_warp: usize,
    /// Discriminator forwards.
    pub discriminator: usize,
}

/// A non-finite loss or gradient: nothing was updated, so the networks keep their last finite state.
#[derive(Debug, thiserror::Error)]
#[error("non-finite loss: term `{term}` = {value} at step {step}")]
pub struct NonFinite {
    /// The term (or gradient norm) that was not finite.
    pub term: String,
    /// Its value.
    pub value: f64,
    /// The step.
    pub step: u64,
}

/// Checks a scalar term for finiteness; the [`NonFinite`] error names the term and the step.
pub fn check_finite(name: &str, value: f64, step: u64) -> Result<(), NonFinite> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(NonFinite {
            term: name.to_string(),
            value,
            step,
        })
    }
}

/// Which frames a half reconstructs from which, for snippets of `l` frames (`[recipe] target`).
pub(crate) struct Arrangement {
    /// First target frame of each snippet, and the number of targets.
    pub(crate) first: i64,
    pub(crate) count: i64,
    /// Each source view's first frame: target `first + i` takes source `frame + i` (a source before
    /// its target, `frame < first`, is related to it by inverted pair poses).
    pub(crate) sources: Vec<i64>,
    /// The view whose reconstruction the discriminator judges and the backward half takes as Î_pre.
    synth: usize,
}

impl Arrangement {
    pub(crate) fn new(target: Target, l: i64) -> Self {
        match target {
            // Every pair (i, i+1): I_pre = frame i from I_cur = frame i+1, T_cur_pre = T(p_i).
            Target::Pair => Arrangement {
                first: 0,
                count: l - 1,
                sources: vec![1],
                synth: 0,
            },
            // The centre frame c from every other frame of the snippet, nearest first: c-1
            // (T_{c-1,c} = T(p_{c-1})^-1), c+1 (T_{c+1,c} = T(p_c)), then c-2, c+2, ... with the
            // pair transforms chained (monodepth2 at l = 3, SfMLearner at l = 5).
            Target::Centre => {
                let c = (l - 1) / 2;
                Arrangement {
                    first: c,
                    count: 1,
                    sources: (1..=c).flat_map(|d| [c - d, c + d]).collect(),
                    synth: 1,
                }
            }
        }
    }

    /// The pair whose pose relates the adjacent source frame `src` to the target frames.
    fn pair(&self, src: i64) -> i64 {
        self.first.min(src)
    }

    /// The explainability mask (pair index of the forward pose pass) that weighs source `src`:
    /// each source of the snippet has its own, in frame order.
    fn mask(&self, src: i64) -> i64 {
        if src < self.first { src } else { src - 1 }
    }
}

/// The pair poses `first..first + count` of each snippet from `poses` (B, n, ...): (B count, ...).
fn pairs_of(poses: &Tensor, first: i64, count: i64) -> Tensor {
    let s = poses.size();
    let mut shape = vec![s[0] * count];
    shape.extend_from_slice(&s[2..]);
    poses.narrow(1, first, count).reshape(shape)
}

pub(crate) fn half_loss(cfg: &TrainConfig, reduction: SourceReduction) -> HalfLoss {
    HalfLoss {
        pixel: PixelLoss {
            alpha: cfg.loss.ssim_alpha,
            mask_reg_weight: cfg.loss.mask_reg,
            reduction,
            auto_mask: cfg.recipe.auto_mask,
        },
        valid_mask: cfg.experimental.valid_mask,
        gradient: cfg.method.robust_losses,
    }
}

/// The forward half: `Î_tgt = warp(I_src, D_tgt, T_src_tgt(p_f), K)` for every source of the
/// arrangement, at every scale. `t_pairs` are the pair transforms T(p_i) (B, n, 4, 4).
fn forward_half(
    cfg: &TrainConfig,
    arr: &Arrangement,
    levels: &[Level],
    t_pairs: &Tensor,
) -> Result<HalfOutput> {
    let transforms = source_transforms(arr, t_pairs)?;
    let scales = levels
        .iter()
        .map(|lv| {
            Ok(HalfScale {
                target: lv.frames(arr.first, arr.count),
                depth: lv.depth(arr.first, arr.count, &cfg.recipe)?,
                k: lv.k(arr.count),
                sources: arr
                    .sources
                    .iter()
                    .map(|&s| lv.frames(s, arr.count))
                    .collect(),
                masks: arr
                    .sources
                    .iter()
                    .map(|&s| lv.masks(arr.mask(s), arr.count))
                    .collect(),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let reduction = if arr.sources.len() > 1 {
        SourceReduction::Min
    } else {
        SourceReduction::Mean
    };
    half_cycle(&half_loss(cfg, reduction), &transforms, &scales)
}

/// `T_src_tgt` (B count, 4, 4) of each source view of `arr`, from the pair transforms (B, L-1, 4, 4):
/// for a source after its target, `T_{s,t} = T(p_{s-1}) ... T(p_t)`; before it,
/// `T_{s,t} = (T(p_{t-1}) ... T(p_s))^-1`.
pub(crate) fn source_transforms(arr: &Arrangement, t_pairs: &Tensor) -> Result<Vec<Tensor>> {
    arr.sources
        .iter()
        .map(|&src| {
            let inverse = src < arr.first;
            let (lo, hi) = if inverse {
                (src, arr.first)
            } else {
                (arr.first, src)
            };
            let mut t = pairs_of(t_pairs, lo, arr.count);
            for p in lo + 1..hi {
                t = pairs_of(t_pairs, p, arr.count).matmul(&t);
            }
            if inverse { Ok(se3::invert(&t)?) } else { Ok(t) }
        })
        .collect()
}

/// `T_right_left = [I | (-b / unit, 0, 0)]` (the right camera at `+b` along the left camera's x,
/// in the depth's unit) of every frame of every snippet: (B l, 4, 4) from `baselines` (B,) metres,
/// of the kind `kind`.
pub(crate) fn stereo_transforms(baselines: &Tensor, l: i64, unit: f64, kind: Kind) -> Tensor {
    let b = baselines.size()[0];
    let device = baselines.device();
    let eye = Tensor::eye(4, (kind, device));
    let mut corner = [0.0f32; 16];
    corner[3] = 1.0;
    let corner = Tensor::from_slice(&corner)
        .view([1, 4, 4])
        .to_kind(kind)
        .to_device(device);
    let tx = -(baselines.to_kind(kind) / unit).view([b, 1, 1]);
    (eye.unsqueeze(0) + corner * tx)
        .unsqueeze(1)
        .expand([b, l, 4, 4], false)
        .reshape([b * l, 4, 4])
}

/// Zhan et al.'s spatial reconstruction: every frame of every snippet (B l of them) from its right
/// image with `T_right_left` ([`stereo_transforms`]) and the frame's own depth, at every scale, scored
/// by the temporal terms' pixel loss (Eq. 5 with `ssim_alpha`, valid mask as configured) and
/// averaged over scales. `None` without right images.
pub(crate) fn stereo_half(
    cfg: &TrainConfig,
    levels: &[Level],
    l: i64,
    t_stereo: &Tensor,
) -> Result<Option<HalfOutput>> {
    let mut scales = Vec::with_capacity(levels.len());
    for lv in levels {
        let Some(right) = lv.right_frames(0, l) else {
            return Ok(None);
        };
        scales.push(HalfScale {
            target: lv.frames(0, l),
            depth: lv.depth(0, l, &cfg.recipe)?,
            k: lv.k(l),
            sources: vec![right],
            masks: vec![None],
        });
    }
    let loss = half_loss(cfg, SourceReduction::Mean);
    Ok(Some(half_cycle(
        &loss,
        std::slice::from_ref(t_stereo),
        &scales,
    )?))
}

/// Zhan et al.'s deep feature reconstruction ([`feature_reconstruction_loss`]): the depth encoder's
/// first feature map `features` (B l, C, H/2, W/2) of each frame of each snippet of `l` frames against the source's warped
/// into it with the target's depth at the scale of that size and the estimated motion, for every
/// source view of the arrangement, and (with `right`: the right images' feature maps and
/// `T_right_left`) of every frame against its right image's. Both feature maps are detached, so
/// the term trains depth and pose through the warp and cannot shrink the features; only the warp's
/// valid pixels count. The mean of the temporal part (itself the mean over the source views) and the
/// stereo part.
fn feature_reconstruction(
    cfg: &TrainConfig,
    arr: &Arrangement,
    levels: &[Level],
    t_pairs: &Tensor,
    features: &Tensor,
    right: Option<(&Tensor, &Tensor)>,
    l: i64,
) -> Result<Tensor> {
    let (c, h, w) = (features.size()[1], features.size()[2], features.size()[3]);
    let b = features.size()[0] / l;
    let lv = levels
        .iter()
        .find(|lv| lv.size() == (h, w))
        .with_context(|| {
            format!("loss.feature: no pyramid scale of the feature map's size {h}x{w}")
        })?;
    let f = features.detach().view([b, l, c, h, w]);
    let pick = |first: i64, count: i64| f.narrow(1, first, count).reshape([b * count, c, h, w]);
    let target = pick(arr.first, arr.count);
    let depth = lv.depth(arr.first, arr.count, &cfg.recipe)?;
    let k = lv.k(arr.count);
    let mut temporal = Vec::with_capacity(arr.sources.len());
    for (&src, t) in arr.sources.iter().zip(source_transforms(arr, t_pairs)?) {
        let rec = reconstruct(&pick(src, arr.count), &depth, &t, &k)?;
        temporal.push(feature_reconstruction_loss(
            &rec.warped,
            &target,
            Some(&rec.valid),
        )?);
    }
    let mut parts = vec![Tensor::stack(&temporal, 0).mean(Kind::Float)];
    if let Some((right_features, t_stereo)) = right {
        let rec = reconstruct(
            &right_features.detach(),
            &lv.depth(0, l, &cfg.recipe)?,
            t_stereo,
            &lv.k(l),
        )?;
        parts.push(feature_reconstruction_loss(
            &rec.warped,
            &pick(0, l),
            Some(&rec.valid),
        )?);
    }
    Ok(Tensor::stack(&parts, 0).mean(Kind::Float))
}

/// Points of an ICP cloud at most (Vid2Depth's clouds are whole depth maps; the brute-force
/// matching of [`fogvo_losses::icp`] costs `N^2`, so each depth map is area-averaged by powers of two
/// until it has at most this many pixels: 16 x 48 at 64 x 192).
const ICP_MAX_POINTS: i64 = 1024;
/// ICP inlier distance, relative to the target cloud's mean depth.
const ICP_MAX_DISTANCE_REL: f64 = 0.2;

/// Vid2Depth's `L_3D` (`[loss] icp`, fogvo-losses' [`icp_loss`]): at every scale `s`, each source
/// view's cloud `Q_src` against the target's cloud moved by the estimated motion, `T_src_tgt Q_tgt`,
/// weighted `1/2^s` as Vid2Depth, averaged over the source views and summed over scales.
fn point_cloud_loss(
    cfg: &TrainConfig,
    arr: &Arrangement,
    levels: &[Level],
    t_pairs: &Tensor,
) -> Result<Tensor> {
    let grid = cfg.model.pyramid_grid.pyramid();
    let transforms = source_transforms(arr, t_pairs)?;
    let cloud = |depth: Tensor, k: &Tensor| -> Result<Tensor> {
        let (h, w) = (depth.size()[2], depth.size()[3]);
        let mut f = 1;
        while (h / f) * (w / f) > ICP_MAX_POINTS && h / f >= 2 && w / f >= 2 {
            f *= 2;
        }
        let d = if f == 1 {
            depth
        } else {
            grid.downsample(&depth, h / f, w / f)?
        };
        let k = grid.intrinsics(k, h, w, h / f, w / f)?;
        Ok(backproject(&d, &k.inverse())?.transpose(1, 2))
    };
    let mut total = Vec::with_capacity(levels.len());
    for (s, lv) in levels.iter().enumerate() {
        let k = lv.k(arr.count);
        let target = cloud(lv.depth(arr.first, arr.count, &cfg.recipe)?, &k)?;
        let options = IcpOptions {
            max_distance: ICP_MAX_DISTANCE_REL
                * target
                    .select(2, 2)
                    .mean(Kind::Float)
                    .double_value(&[])
                    .max(1e-6),
            ..IcpOptions::default()
        };
        let mut per_source = Vec::with_capacity(arr.sources.len());
        for (&src, t) in arr.sources.iter().zip(&transforms) {
            let source = cloud(lv.depth(src, arr.count, &cfg.recipe)?, &k)?;
            let r = t.narrow(1, 0, 3).narrow(2, 0, 3);
            let moved =
                target.matmul(&r.transpose(1, 2)) + t.narrow(1, 0, 3).select(2, 3).unsqueeze(1);
            per_source.push(icp_loss(&moved, &source, &options)?);
        }
        total.push(
            Tensor::stack(&per_source, 0).mean(Kind::Float) * smoothness_scale_weight(s as u32),
        );
    }
    Ok(Tensor::stack(&total, 0).sum(Kind::Float))
}

/// Iterations of the rotation teacher's refinement per training step (half resolution).
const TEACHER_ITERATIONS: usize = 10;
/// Rotation error (radians) that the teacher term counts as 1.
const TEACHER_UNIT: f64 = 0.01;

/// The rotation-distillation term (`[loss] teacher`): every consecutive pair's network rotation
/// `w` against `w*`, the same motion's rotation after [`refine_motions`] (direct photometric
/// alignment on the current depth, the test-time refinement of `repro eval pose --refine`),
/// `mean |w - w*|_1 / TEACHER_UNIT`, and `w*` (B(L-1), 3). The teacher is a constant: only the pose
/// net gets a gradient.
fn rotation_teacher(
    cfg: &TrainConfig,
    levels: &[Level],
    p_f: &Tensor,
    t_pairs: &Tensor,
) -> Result<(Tensor, Tensor)> {
    let lv = &levels[0];
    let n = t_pairs.size()[1];
    let t0 = t_pairs.reshape([-1, 4, 4]);
    let depth = lv.depth(0, n, &cfg.recipe)?;
    let options = RefineOptions::new(TEACHER_ITERATIONS);
    let refined = refine_motions(
        &lv.frames(0, n),
        &lv.frames(1, n),
        &depth,
        &lv.k(n),
        &t0,
        &options,
    )
    .context("rotation teacher")?;
    let w_star = se3::rotation_to_axis_angle(&refined.narrow(1, 0, 3).narrow(2, 0, 3))?;
    let loss = (p_f.narrow(1, 0, 3) - &w_star).abs().mean(Kind::Float) / TEACHER_UNIT;
    Ok((loss, w_star))
}

/// What the backward half adds to the step.
struct Backward {
    half: HalfOutput,
    /// Eq. 10 `L_cyc = || p_f - p_b ||`.
    cycle: Tensor,
    /// The current frames at scale 0 (N, 3, H, W), the targets of Î_cur.
    target0: Tensor,
}

/// The backward half (Section 3.A): from `Î_pre` (the forward half's synthesised view) and the real
/// `I_cur`, `p_b = Pose(Î_pre, I_cur)` and `Î_cur = warp(Î_pre, D_cur, T(p_b)^-1, K)`.
fn backward_half(
    cfg: &TrainConfig,
    nets: &Networks,
    f: &ForwardPass,
    diagnostics: &mut BTreeMap<String, f64>,
) -> Result<Backward> {
    let (arr, levels, fwd) = (&f.arr, &f.levels, &f.half);
    let x = &cfg.experimental;
    let (cur, n) = (arr.sources[arr.synth], arr.count);
    // Î_pre enters the backward half as data (detached) unless configured otherwise.
    let input: Vec<Tensor> = fwd
        .warped
        .iter()
        .map(|w| {
            if x.detach_backward_input {
                w[arr.synth].detach()
            } else {
                w[arr.synth].shallow_clone()
            }
        })
        .collect();
    let target0 = levels[0].frames(cur, n);
    let (p_b, pose_masks) = backward_pose(cfg, nets, f, &input[0], &target0)?;
    pose_diagnostics("bwd", &p_b, diagnostics);
    // The image losses' view of p_b and its masks: their gradient scaled by w (L_cyc gets all of it).
    let w = x.backward_pose_grad;
    let p_b_warp = gradient_share(&p_b, w);
    let pose_masks: Vec<Tensor> = pose_masks.iter().map(|m| gradient_share(m, w)).collect();
    let t_b_inv = se3::invert(&se3::pose_vec_to_matrix(&p_b_warp)?)?;
    let scales = levels
        .iter()
        .zip(&input)
        .enumerate()
        .map(|(s, (lv, src))| {
            let depth = lv.depth(cur, n, &cfg.recipe)?;
            let (h, w) = (src.size()[2], src.size()[3]);
            let mask = pose_masks
                .get(s)
                .map(|m| at_size(m, cfg, h, w).map(|m| m.reshape([-1, 1, h, w])))
                .transpose()?;
            Ok(HalfScale {
                target: lv.frames(cur, n),
                depth: if x.backward_depth_grad {
                    depth
                } else {
                    depth.detach()
                },
                k: lv.k(n),
                sources: vec![src.shallow_clone()],
                masks: vec![mask],
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let half = half_cycle(&half_loss(cfg, SourceReduction::Mean), &[t_b_inv], &scales)?;
    let p_f = pairs_of(&f.pose_f.poses, arr.pair(cur), n);
    Ok(Backward {
        half,
        cycle: cycle_term(&p_f, &p_b, x.cycle_gradient)?,
        target0,
    })
}

/// `sg(t) + w (t - sg(t))`: exactly the value of `t`, with `w` times its gradient (`sg` = stop-gradient).
pub(crate) fn gradient_share(t: &Tensor, w: f64) -> Tensor {
    if w == 1.0 {
        t.shallow_clone()
    } else {
        let fixed = t.detach();
        (t - &fixed) * w + fixed
    }
}

/// The backward pose pass: `p_b` (N, 6) of each pair `(Î_pre, I_cur)` and its explainability
/// masks `[scale]` (N, 1, h_s, w_s). `synth` is the forward half's reconstructions `Î_pre`
/// (N = B count, 3, H, W) of the frames `first..first + count` of `f`'s arrangement, `cur` their
/// source frames. With [`BackwardPoseInput::Pair`] the pose net runs on the two-frame snippets
/// `[Î_pre, I_cur]`; with [`BackwardPoseInput::Snippet`] on the batch's snippets (B, L, 3, H, W)
/// with frame `first + k` replaced by its `Î_pre`, and `p_b` is that snippet's pair `first + k`
/// (the pair `(Î_pre, I_cur)`).
fn backward_pose(
    cfg: &TrainConfig,
    nets: &Networks,
    f: &ForwardPass,
    synth: &Tensor,
    cur: &Tensor,
) -> Result<(Tensor, Vec<Tensor>)> {
    let train_bn = cfg.recipe.backward_pose_bn == BatchNormMode::Train;
    let pose = &nets.generator.pose;
    let (b, l, h, w) = (f.b, f.l, f.h, f.w);
    let (first, count) = (f.arr.first, f.arr.count);
    // The forward pass's pose-net depth (B, L, 1, H', W'), if any: Î_pre reads I_pre's.
    if cfg.recipe.backward_pose_input == BackwardPoseInput::Pair {
        let pairs = Tensor::stack(&[synth, cur], 1); // (N, 2, 3, H, W)
        let depth = f.pose_depth.as_ref().map(|d| {
            let s = d.size();
            let frames = |i: i64| d.narrow(1, i, count).reshape([b * count, 1, s[3], s[4]]);
            Tensor::stack(&[frames(first), frames(f.arr.sources[f.arr.synth])], 1)
        });
        let out = pose
            .forward_with(&pairs, depth.as_ref(), train_bn, true)
            .context("pose network (backward half)")?;
        return Ok((out.poses.reshape([-1, 6]), out.masks));
    }
    let snippet = f.flat.view([b, l, 3, h, w]);
    let depth = f.pose_depth.as_ref().map(|d| {
        let s = d.size();
        d.unsqueeze(1)
            .expand([b, count, l, 1, s[3], s[4]], false)
            .reshape([b * count, l, 1, s[3], s[4]])
    });
    let synth = synth.view([b, count, 3, h, w]);
    let snippets: Vec<Tensor> = (0..count)
        .map(|k| {
            let r = first + k;
            Tensor::cat(
                &[
                    snippet.narrow(1, 0, r),
                    synth.narrow(1, k, 1),
                    snippet.narrow(1, r + 1, l - r - 1),
                ],
                1,
            )
        })
        .collect();
    // (B, count, L, 3, H, W) -> (B count, L, 3, H, W): the order of `synth` and `p_f`.
    let snippets = Tensor::stack(&snippets, 1).reshape([b * count, l, 3, h, w]);
    let out = pose
        .forward_with(&snippets, depth.as_ref(), train_bn, true)
        .context("pose network (backward half, snippet)")?;
    // Pair first + k of the k-th snippet of each batch element.
    let own_pair = |t: &Tensor| -> Tensor {
        let ts = t.size();
        let t = t.view([b, count, l - 1, -1]);
        let picked: Vec<Tensor> = (0..count)
            .map(|k| t.select(1, k).select(1, first + k))
            .collect();
        let mut shape = vec![b * count];
        shape.extend_from_slice(&ts[2..]);
        Tensor::stack(&picked, 1).reshape(shape)
    };
    let masks = out.masks.iter().map(|m| own_pair(m).unsqueeze(1)).collect();
    Ok((own_pair(&out.poses), masks))
}

/// Eq. 10 `L_cyc = || p_f - p_b ||`, with `p_f` detached when only the backward pass learns from
/// it ([`CycleGradient::Backward`]).
pub(crate) fn cycle_term(p_f: &Tensor, p_b: &Tensor, mode: CycleGradient) -> Result<Tensor> {
    let p_f = match mode {
        CycleGradient::Both => p_f.shallow_clone(),
        CycleGradient::Backward => p_f.detach(),
    };
    Ok(pose_cycle_loss(&p_f, p_b)?)
}

/// A backward-half mask (N, 1, h_s, w_s) at its loss size (the input's with full-resolution scales).
fn at_size(m: &Tensor, cfg: &TrainConfig, h: i64, w: i64) -> Result<Tensor> {
    let (hm, wm) = (m.size()[2], m.size()[3]);
    if (hm, wm) == (h, w) {
        return Ok(m.shallow_clone());
    }
    Ok(cfg.model.pyramid_grid.pyramid().upsample(m, h, w)?)
}

/// Eq. 6 (or SfMLearner's second-order form) on every frame's disparity at its own scale, weight
/// 1/2^s, averaged over scales.
fn smoothness(cfg: &TrainConfig, levels: &[Level]) -> Result<Tensor> {
    let terms = levels
        .iter()
        .enumerate()
        .map(|(s, lv)| {
            let l = match cfg.recipe.smoothness_form {
                SmoothnessForm::EdgeAware => {
                    edge_aware_smoothness(&lv.disp_native, &lv.native_frames, None)?
                }
                SmoothnessForm::SecondOrder => second_order_smoothness(&lv.disp_native)?,
            };
            Ok(l * smoothness_scale_weight(s as u32))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Tensor::stack(&terms, 0).mean(Kind::Float))
}

/// The generator's adversarial and perceptual terms over the halves' (real, synthesised) pairs at
/// scale 0, each with its validity mask: LSGAN `sum_h E[(D(Î_h) - 1)^2]` (Eq. 8, 9) and
/// `sum_h L_per(Î_h, I_h)` (Eq. 12).
struct Judged {
    gan: Option<Tensor>,
    perceptual: Option<Tensor>,
    d_pairs: Vec<(Tensor, Tensor)>,
}

fn judge(
    cfg: &TrainConfig,
    nets: &Networks,
    halves: &[(Tensor, Tensor, Tensor)],
    calls: &mut ModuleCalls,
) -> Result<Judged> {
    let mut out = Judged {
        gan: None,
        perceptual: None,
        d_pairs: Vec::new(),
    };
    let vgg_ext = nets.vgg.as_ref().map(|(_, v)| VggExtractor(v));
    for (i, (real, fake, valid)) in halves.iter().enumerate() {
        if cfg.gan_judges(i > 0) {
            let (_, disc) = nets
                .disc
                .as_ref()
                .context("the GAN terms need the discriminator")?;
            calls.discriminator += 1;
            let g = lsgan_generator_loss(&disc.forward_t(fake, true)?)?;
            out.gan = Some(accumulate(out.gan, g));
            out.d_pairs
                .push((real.shallow_clone(), fake.shallow_clone()));
        }
        if let Some(vgg) = vgg_ext.as_ref() {
            let valid = cfg.experimental.valid_mask.then_some(valid);
            let p = perceptual_loss(
                vgg as &dyn fogvo_losses::FeatureExtractor,
                fake,
                real,
                valid,
            )?;
            out.perceptual = Some(accumulate(out.perceptual, p));
        }
    }
    Ok(out)
}

/// The networks' forward on a batch and the forward half built on it: everything later terms read.
struct ForwardPass {
    /// Batch size, snippet length and image size.
    b: i64,
    l: i64,
    h: i64,
    w: i64,
    /// The snippets' frames flattened (B L, 3, H, W), the depth net's input.
    flat: Tensor,
    depth_out: DepthOutput,
    /// The learned depth level of every frame, (B L, 1) (`depth_unit = "learned"`).
    level: Option<Tensor>,
    /// What the pose net reads beside the frames (`[experimental] pose_depth_features`), (B, L, 1,
    /// H, W); the backward pose pass reuses it.
    pose_depth: Option<Tensor>,
    pose_f: fogvo_nets::PoseOutput,
    /// `p_f` of every pair (B (L-1), 6) and its transforms T(p_f) (B, L-1, 4, 4).
    p_f: Tensor,
    t_pairs: Tensor,
    levels: Vec<Level>,
    arr: Arrangement,
    half: HalfOutput,
}

/// One depth forward for every frame, the forward half's pose from the BiLSTM over the snippet,
/// the per-scale levels and the forward half.
fn forward_pass(cfg: &TrainConfig, nets: &Networks, batch: &Batch) -> Result<ForwardPass> {
    let size = batch.frames.size();
    if size.len() != 5 || size[2] != 3 || size[1] < 2 {
        bail!("batch.frames must be (B, L >= 2, 3, H, W), got {size:?}");
    }
    let (b, l, h, w) = (size[0], size[1], size[3], size[4]);
    let flat = batch.frames.reshape([b * l, 3, h, w]);
    let depth_out = nets
        .generator
        .depth
        .forward_t(&flat, true)
        .context("depth network")?;
    let pose_depth =
        nets.generator
            .pose_input_depth(cfg, &batch.frames, Some(&depth_out.disparities[0]))?;
    let pose_f = nets
        .generator
        .pose
        .forward_with(&batch.frames, pose_depth.as_ref(), true, true)
        .context("pose network (forward half)")?;
    let p_f = pose_f.poses.reshape([b * (l - 1), 6]);
    let t_pairs = se3::pose_vec_to_matrix(&p_f)?.view([b, l - 1, 4, 4]);
    let level = nets.generator.depth_level(&depth_out.deepest);
    let levels = levels::build(
        cfg,
        batch,
        &depth_out.disparities,
        level.as_ref(),
        &pose_f.masks,
    )?;
    let arr = Arrangement::new(cfg.recipe.target, l);
    let half = forward_half(cfg, &arr, &levels, &t_pairs)?;
    Ok(ForwardPass {
        b,
        l,
        h,
        w,
        flat,
        depth_out,
        level,
        pose_depth,
        pose_f,
        p_f,
        t_pairs,
        levels,
        arr,
        half,
    })
}

impl ForwardPass {
    /// The forward half's targets at scale 0.
    fn target0(&self) -> Tensor {
        self.levels[0].frames(self.arr.first, self.arr.count)
    }

    /// The (real, synthesised, valid) triple the discriminator and L_per judge.
    fn judged(&self) -> (Tensor, Tensor, Tensor) {
        let s = self.arr.synth;
        (
            self.target0(),
            self.half.warped[0][s].shallow_clone(),
            self.half.valid[0][s].shallow_clone(),
        )
    }

    /// The forward half's photometric error, auto-mask share, disparity and pose statistics.
    fn diagnostics(&self) -> BTreeMap<String, f64> {
        let mut d = BTreeMap::new();
        d.insert(
            "photometric_fwd".to_string(),
            self.half.photometric.double_value(&[]),
        );
        if let Some(a) = self.half.auto_masked {
            d.insert("auto_masked".to_string(), a);
        }
        disparity_diagnostics(&self.depth_out.disparities, &mut d);
        if let Some(l) = &self.level {
            d.insert(
                "depth_level".to_string(),
                l.mean(l.kind()).double_value(&[]),
            );
            d.insert("depth_level_std".to_string(), l.std(true).double_value(&[]));
        }
        pose_diagnostics("fwd", &self.p_f, &mut d);
        d
    }

    /// The forward half's Eq. 13 terms: photometric, L_reg(M) with the explainability mask, L_gra.
    fn terms(&self, cfg: &TrainConfig) -> LossTerms {
        LossTerms {
            photometric: Some(self.half.photometric.shallow_clone()),
            mask_reg: cfg
                .method
                .explainability_mask
                .then(|| self.half.mask_reg.shallow_clone()),
            gradient: self.half.gradient.as_ref().map(|g| g.shallow_clone()),
            ..LossTerms::default()
        }
    }
}

/// Runs the backward half and adds its terms: its photometric, L_reg and L_gra to the forward
/// half's, L_cyc, and its (real, synthesised) pair to `judged`. Returns Î_cur for the sample.
fn add_backward_half(
    cfg: &TrainConfig,
    nets: &Networks,
    f: &ForwardPass,
    calls: &mut ModuleCalls,
    out: &mut Terms,
) -> Result<Tensor> {
    calls.backward_pose += 1;
    calls.backward_warp += f.levels.len();
    let bwd = backward_half(cfg, nets, f, &mut out.diagnostics)?;
    out.diagnostics.insert(
        "photometric_bwd".to_string(),
        bwd.half.photometric.double_value(&[]),
    );
    let t = &mut out.terms;
    let add = |a: &Option<Tensor>, b: &Tensor| a.as_ref().map(|a| a + b);
    t.photometric = add(&t.photometric, &bwd.half.photometric);
    t.mask_reg = add(&t.mask_reg, &bwd.half.mask_reg);
    if let (Some(g), Some(gb)) = (t.gradient.as_ref(), bwd.half.gradient.as_ref()) {
        t.gradient = Some(g + gb);
    }
    t.cycle = Some(bwd.cycle);
    let synthesised = &bwd.half.warped[0][0];
    out.judged.push((
        bwd.target0,
        synthesised.shallow_clone(),
        bwd.half.valid[0][0].shallow_clone(),
    ));
    Ok(synthesised.detach().get(0).to_device(tch::Device::Cpu))
}

/// The terms of a step while they are being summed, with what the judge and the log read.
struct Terms {
    terms: LossTerms,
    diagnostics: BTreeMap<String, f64>,
    /// (real, synthesised, valid) images for the GAN and perceptual terms, one per half.
    judged: Vec<(Tensor, Tensor, Tensor)>,
}

/// The geometric terms the comparison presets add (each only when its weight is positive): the
/// rotation teacher, Vid2Depth's L_3D, Zhan et al.'s stereo and feature reconstruction; and the
/// yaw watch when the batch has ground-truth poses.
fn add_geometry_terms(
    cfg: &TrainConfig,
    nets: &Networks,
    batch: &Batch,
    f: &ForwardPass,
    out: &mut Terms,
) -> Result<()> {
    let mut w_star = None;
    if cfg.loss.teacher > 0.0 {
        let (loss, w) = rotation_teacher(cfg, &f.levels, &f.p_f, &f.t_pairs)?;
        out.terms.teacher = Some(loss);
        w_star = Some(w);
    }
    if let Some(gt) = &batch.gt_poses {
        yaw_diagnostics(gt, &f.p_f, w_star.as_ref(), &mut out.diagnostics);
    }
    if cfg.loss.icp > 0.0 {
        out.terms.icp = Some(point_cloud_loss(cfg, &f.arr, &f.levels, &f.t_pairs)?);
    }
    add_stereo_terms(cfg, nets, batch, f, &mut out.terms)
}

/// Zhan et al.'s left-right photometric term and deep-feature reconstruction (`[loss] stereo`,
/// `feature`), with the stereo transforms of the batch's baselines.
fn add_stereo_terms(
    cfg: &TrainConfig,
    nets: &Networks,
    batch: &Batch,
    f: &ForwardPass,
    terms: &mut LossTerms,
) -> Result<()> {
    let (b, l, h, w) = (f.b, f.l, f.h, f.w);
    let t_stereo = match (&batch.right_frames, &batch.baselines) {
        (Some(_), Some(bl)) => Some(stereo_transforms(
            bl,
            l,
            cfg.loss.stereo_unit,
            batch.frames.kind(),
        )),
        _ => None,
    };
    if cfg.loss.stereo > 0.0 {
        let t = t_stereo
            .as_ref()
            .context("loss.stereo needs a stereo batch (data.stereo = true)")?;
        let st = stereo_half(cfg, &f.levels, l, t)?
            .context("loss.stereo needs the right images at every scale")?;
        terms.stereo = Some(st.photometric);
    }
    if cfg.loss.feature > 0.0 {
        let right_features = match (&batch.right_frames, &t_stereo) {
            (Some(r), Some(_)) => Some(tch::no_grad(|| {
                nets.generator
                    .depth
                    .first_features(&r.reshape([b * l, 3, h, w]), true)
            })?),
            _ => None,
        };
        let right = right_features.as_ref().zip(t_stereo.as_ref());
        terms.feature = Some(feature_reconstruction(
            cfg,
            &f.arr,
            &f.levels,
            &f.t_pairs,
            &f.depth_out.features,
            right,
            l,
        )?);
    }
    Ok(())
}

/// The generator forward of one batch (both halves as configured) and its Eq. 13 terms.
pub fn generator_pass(
    cfg: &TrainConfig,
    nets: &Networks,
    batch: &Batch,
    calls: &mut ModuleCalls,
) -> Result<GeneratorPass> {
    let f = forward_pass(cfg, nets, batch)?;
    let mut out = Terms {
        terms: f.terms(cfg),
        diagnostics: f.diagnostics(),
        judged: vec![f.judged()],
    };
    let synthesised_b = if cfg.method.backward_half {
        Some(add_backward_half(cfg, nets, &f, calls, &mut out)?)
    } else {
        None
    };
    let j = judge(cfg, nets, &out.judged, calls)?;
    out.terms.gan = j.gan;
    out.terms.perceptual = j.perceptual;
    out.terms.smoothness = Some(smoothness(cfg, &f.levels)?);
    add_geometry_terms(cfg, nets, batch, &f, &mut out)?;
    let multitask = if cfg.method.multitask_depth {
        let mt = multitask_terms(cfg, nets, &f.flat, &f.depth_out, &f.levels)?;
        out.terms.rec = Some(mt.rec.shallow_clone());
        out.terms.aux = Some(mt.aux.shallow_clone());
        Some(mt)
    } else {
        None
    };
    let cpu = |t: &Tensor| t.detach().get(0).to_device(tch::Device::Cpu);
    let sample = Sample {
        target: cpu(&f.target0()),
        synthesised: cpu(&f.half.warped[0][f.arr.synth]),
        synthesised_b,
        disparity: cpu(&f.levels[0].disp_native.narrow(0, f.arr.first, 1)),
        transmission: multitask.as_ref().map(|m| m.transmission.shallow_clone()),
        clear: multitask.as_ref().map(|m| m.clear.shallow_clone()),
    };
    Ok(GeneratorPass {
        terms: out.terms,
        diagnostics: out.diagnostics,
        d_pairs: j.d_pairs,
        sample,
    })
}

/// The result of one optimisation step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepLosses {
    /// Every term (unweighted), the weighted generator total `g_total`, the discriminator loss
    /// `d_loss` and diagnostics.
    pub values: BTreeMap<String, f64>,
}

/// One full step: generator forward, Eq. 13, generator Adam step; then discriminator LSGAN loss on
/// the detached synthesised images and its own Adam step. Nothing is updated when a term is
/// non-finite (the error names the term and the step), so the parameters stay at their last finite state.
pub fn train_step(
    cfg: &TrainConfig,
    nets: &Networks,
    adam_g: &mut Adam,
    adam_d: Option<&mut Adam>,
    batch: &Batch,
    step: u64,
    calls: &mut ModuleCalls,
) -> Result<(StepLosses, Sample)> {
    let warmup = cfg.method.backward_half && step < cfg.optim.backward_start_step;
    let forward_only;
    let cfg = if warmup {
        let mut c = cfg.clone();
        c.method.backward_half = false;
        forward_only = c;
        &forward_only
    } else {
        cfg
    };
    let pass = generator_pass(cfg, nets, batch, calls)?;
    let mut values = pass.diagnostics.clone();
    let eq13 = total_loss(&cfg.weights(), &pass.terms).context("Eq. 13")?;
    // Each term first, so that a non-finite step names the term that caused it.
    let mut read = eq13.values().context("Eq. 13")?;
    read.rotate_left(1);
    for (name, v) in read {
        let name = if name == "total" { "g_total" } else { name };
        check_finite(name, v, step)?;
        values.insert(name.to_string(), v);
    }
    let total = eq13.total;
    adam_g.zero_grad();
    total.backward();
    let gn = adam_g.grad_norm();
    check_finite("generator gradient norm", gn, step)?;
    values.insert("g_grad_norm".to_string(), gn);

    let mut d_step = None;
    if let (Some(adam_d), Some((_, disc))) = (adam_d, nets.disc.as_ref()) {
        if !pass.d_pairs.is_empty() {
            adam_d.zero_grad(); // also clears what the generator's backward left in D
            let mut d_loss: Option<Tensor> = None;
            let (mut real_sum, mut fake_sum) = (0.0, 0.0);
            for (real, fake) in &pass.d_pairs {
                calls.discriminator += 2;
                let d_real = disc.forward_t(real, true)?;
                let d_fake = disc.forward_t(&fake.detach(), true)?;
                real_sum += d_real.mean(Kind::Float).double_value(&[]);
                fake_sum += d_fake.mean(Kind::Float).double_value(&[]);
                let l = lsgan_discriminator_loss(&d_real, &d_fake)?;
                d_loss = Some(accumulate(d_loss, l));
            }
            let d_loss = d_loss.context("no discriminator pair")?;
            let dv = d_loss.double_value(&[]);
            check_finite("d_loss", dv, step)?;
            let k = pass.d_pairs.len() as f64;
            values.insert("d_loss".to_string(), dv);
            values.insert("d_real".to_string(), real_sum / k);
            values.insert("d_fake".to_string(), fake_sum / k);
            d_loss.backward();
            let dn = adam_d.grad_norm();
            check_finite("discriminator gradient norm", dn, step)?;
            d_step = Some(adam_d);
        }
    }
    // Both losses and gradients are finite: update.
    adam_g.step();
    if let Some(adam_d) = d_step {
        adam_d.step();
    }
    Ok((StepLosses { values }, pass.sample))
}

/// `acc + t`, or `t` when nothing has been summed yet.
fn accumulate(acc: Option<Tensor>, t: Tensor) -> Tensor {
    match acc {
        Some(acc) => acc + t,
        None => t,
    }
}
