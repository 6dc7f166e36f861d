//! One training step of the cycled GAN, read as the method section (DESIGN.md "The method"):
//! build the forward half, the backward half, sum the configured losses (Eq. 13), then step the
//! generator's and the discriminator's optimisers.
//!
//! For each consecutive pair (I_pre, I_cur) = (frame i, frame i+1) of a snippet:
//! - forward half: `D_pre = Depth(I_pre)`, `p_f = Pose(I_pre, I_cur)` (pair i of the BiLSTM over
//!   the snippet), `Î_pre = warp(I_cur, D_pre, T(p_f), K)`;
//! - backward half: `D_cur = Depth(I_cur)`, `p_b = Pose(Î_pre, I_cur)` (the pose net on the
//!   two-frame snippet [Î_pre, I_cur]), `Î_cur = warp(Î_pre, D_cur, T(p_b)^-1, K)`;
//! - `L_cyc = || p_f - p_b ||` (Eq. 10), LSGAN with one shared discriminator (Eq. 7-9).
//!
//! The pixel, smoothness and gradient losses are computed at every pyramid scale (images
//! area-downsampled, intrinsics scaled) and averaged over scales; GAN, perceptual, L_rec and L_aux
//! at full resolution (see docs/METHOD.md).

use std::collections::BTreeMap;

use anyhow::{Context, Result, bail};
use tch::{Kind, Tensor};

use fogvo_haze::{
    AirlightMethod, GuidedFilter, TraditionalTransmission, auxiliary_loss, estimate_airlight,
    reconstruction_loss, traditional_transmission,
};
use fogvo_losses::{
    PixelLoss, SourceReduction, SourceView, edge_aware_smoothness, gradient_loss,
    lsgan_discriminator_loss, lsgan_generator_loss, perceptual_loss, pose_cycle_loss,
    smoothness_scale_weight,
};
use fogvo_warp::{
    MAX_DEPTH, MIN_DEPTH, PyramidGrid, disp_to_depth, mean_normalised_depth, reconstruct, se3,
};

use super::adam::Adam;
use super::config::{LossConfig, TrainConfig};
use super::model::Networks;

/// A training batch: snippets `frames` (B, L, 3, H, W) RGB in [0, 1] and intrinsics `k` (B, 3, 3)
/// in pixels of H x W.
pub struct Batch {
    /// Snippets.
    pub frames: Tensor,
    /// Intrinsics.
    pub k: Tensor,
}

/// fogvo-losses' feature-extractor view of fogvo-nets' VGG-16 (features at the configured layer,
/// ImageNet normalisation inside).
pub struct VggExtractor<'a>(pub &'a fogvo_nets::Vgg16Features);

impl fogvo_losses::FeatureExtractor for VggExtractor<'_> {
    fn features(&self, images: &Tensor) -> Result<Tensor, tch::TchError> {
        self.0.forward(images).map_err(tch::TchError::from)
    }
}

/// A named loss term with its Eq. 13 weight.
pub struct Term {
    /// Log name (`photometric`, `smoothness`, ...).
    pub name: &'static str,
    /// Weight lambda.
    pub weight: f64,
    /// Scalar value (with graph).
    pub value: Tensor,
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
    /// Every weighted term of Eq. 13 (the sum is the generator loss).
    pub terms: Vec<Term>,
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

/// Repeats each batch item's intrinsics for its `n` pairs: (B, 3, 3) -> (B n, 3, 3).
fn per_pair(k: &Tensor, n: i64) -> Tensor {
    let b = k.size()[0];
    k.unsqueeze(1)
        .expand([b, n, 3, 3], false)
        .reshape([b * n, 3, 3])
}

/// Checks a scalar term for finiteness; the error names the term and the step.
pub fn check_finite(name: &str, value: f64, step: u64) -> Result<()> {
    if !value.is_finite() {
        bail!("non-finite loss: term `{name}` = {value} at step {step}");
    }
    Ok(())
}

fn pixel(cfg: &TrainConfig) -> PixelLoss {
    PixelLoss {
        alpha: cfg.loss.ssim_alpha,
        mask_reg_weight: cfg.loss.mask_reg,
        reduction: SourceReduction::Mean,
    }
}

/// The generator forward of one batch (both halves as configured) and its Eq. 13 terms.
pub fn generator_pass(
    cfg: &TrainConfig,
    nets: &Networks,
    batch: &Batch,
    calls: &mut ModuleCalls,
) -> Result<GeneratorPass> {
    let m = cfg.method;
    let size = batch.frames.size();
    if size.len() != 5 || size[2] != 3 || size[1] < 2 {
        bail!("batch.frames must be (B, L >= 2, 3, H, W), got {size:?}");
    }
    let (b, l, h, w) = (size[0], size[1], size[3], size[4]);
    let n = l - 1;
    let scales = cfg.model.scales as i64;
    let flat = batch.frames.reshape([b * l, 3, h, w]);

    // Depth of every frame (D_pre for the forward half, D_cur for the backward half).
    let depth_out = nets
        .generator
        .depth
        .forward_t(&flat, true)
        .context("depth network")?;
    // Forward-half pose: the BiLSTM runs over the snippet's pairs.
    let pose_f = nets
        .generator
        .pose
        .forward_t(&batch.frames, true)
        .context("pose network (forward half)")?;
    let p_f = pose_f.poses.reshape([b * n, 6]);
    let t_f = se3::pose_vec_to_matrix(&p_f)?;

    let pl = pixel(cfg);
    let lw = &cfg.loss;
    let grid = cfg.model.pyramid_grid.pyramid();
    let mut photometric_f = Vec::new();
    let mut mask_reg_f = Vec::new();
    let mut smooth = Vec::new();
    let mut grad_f = Vec::new();
    let mut synth_pre: Vec<Tensor> = Vec::new(); // Î_pre per scale (B n, 3, H_s, W_s)
    let mut valid_pre: Vec<Tensor> = Vec::new();
    let mut pre_imgs: Vec<Tensor> = Vec::new();
    let mut cur_imgs: Vec<Tensor> = Vec::new();
    let mut k_scaled: Vec<Tensor> = Vec::new();
    let mut native_frames: Vec<Tensor> = Vec::new(); // all frames (B L, 3, ..) at each head's size
    let mut disp_at_loss: Vec<Tensor> = Vec::new(); // every frame's disparity at its loss size
    // A pair's explainability mask at scale s, (B n, 1, H_s, W_s) at its loss size (both halves).
    let loss_mask = |native: &Tensor, h_s: i64, w_s: i64| -> Result<Tensor> {
        Ok(
            at_loss_size(native, grid, lw.full_resolution_scales, h, w)?.reshape([
                b * n,
                1,
                h_s,
                w_s,
            ]),
        )
    };
    for s in 0..scales {
        let disp_native = &depth_out.disparities[s as usize];
        disp_at_loss.push(at_loss_size(
            disp_native,
            grid,
            lw.full_resolution_scales,
            h,
            w,
        )?);
        let disp = &disp_at_loss[s as usize];
        let (h_s, w_s) = (disp.size()[2], disp.size()[3]);
        // The frames at the head's own size (smoothness, L_rec) and at the loss size (the warps):
        // one downsampling when the two are the same (always, unless full_resolution_scales).
        let (h_n, w_n) = (disp_native.size()[2], disp_native.size()[3]);
        let native_imgs = grid.downsample(&flat, h_n, w_n)?;
        let level = if (h_s, w_s) == (h_n, w_n) {
            native_imgs.shallow_clone()
        } else {
            grid.downsample(&flat, h_s, w_s)?
        };
        let imgs = level.view([b, l, 3, h_s, w_s]);
        let pre = imgs.narrow(1, 0, n).reshape([b * n, 3, h_s, w_s]);
        let cur = imgs.narrow(1, 1, n).reshape([b * n, 3, h_s, w_s]);
        let disp5 = disp.view([b, l, 1, h_s, w_s]);
        let d_pre = warp_depth(&disp5.narrow(1, 0, n).reshape([b * n, 1, h_s, w_s]), lw)?;
        let k_s = per_pair(&grid.intrinsics(&batch.k, h, w, h_s, w_s)?, n);
        let rec = reconstruct(&cur, &d_pre, &t_f, &k_s)?;
        let valid = lw.valid_mask.then_some(&rec.valid);
        let mask = m
            .explainability_mask
            .then(|| loss_mask(&pose_f.masks[s as usize], h_s, w_s))
            .transpose()?;
        let view = SourceView {
            warped: &rec.warped,
            valid,
            explainability: mask.as_ref(),
        };
        let terms = pl.terms(&pre, &[view])?;
        photometric_f.push(terms.photometric);
        mask_reg_f.push(terms.mask_reg);
        // Eq. 6 on every frame's disparity at its own scale, weight 1/2^s.
        let sm = edge_aware_smoothness(disp_native, &native_imgs, None)?;
        smooth.push(sm * smoothness_scale_weight(s as u32));
        if m.robust_losses {
            grad_f.push(gradient_loss(&rec.warped, &pre, valid)?);
        }
        synth_pre.push(rec.warped);
        valid_pre.push(rec.valid);
        pre_imgs.push(pre);
        cur_imgs.push(cur);
        k_scaled.push(k_s);
        native_frames.push(native_imgs);
    }
    let mean = |v: &[Tensor]| Tensor::stack(v, 0).mean(Kind::Float);
    let mut terms = Vec::new();
    let mut photometric = mean(&photometric_f);
    let mut mask_reg = mean(&mask_reg_f);
    let mut gradient = if m.robust_losses {
        Some(mean(&grad_f))
    } else {
        None
    };
    let mut d_pairs = Vec::new();
    let mut gan_fakes: Vec<Tensor> = Vec::new();
    let mut perceptual: Option<Tensor> = None;
    let vgg_ext = nets.vgg.as_ref().map(|(_, v)| VggExtractor(v));
    let vgg = vgg_ext.as_ref();
    if m.forward_gan {
        let (_, disc) = nets
            .disc
            .as_ref()
            .context("forward_gan needs the discriminator")?;
        calls.discriminator += 1;
        gan_fakes.push(disc.forward_t(&synth_pre[0], true)?);
        d_pairs.push((pre_imgs[0].shallow_clone(), synth_pre[0].shallow_clone()));
    }
    if let Some(vgg) = vgg {
        perceptual = Some(perceptual_loss(
            vgg as &dyn fogvo_losses::FeatureExtractor,
            &synth_pre[0],
            &pre_imgs[0],
            lw.valid_mask.then_some(&valid_pre[0]),
        )?);
    }
    let mut synth_cur0 = None;
    let mut diagnostics = BTreeMap::new();
    diagnostics.insert("photometric_fwd".to_string(), photometric.double_value(&[]));
    // Collapse watch: the mean scale-0 disparity and the share of saturated sigmoid outputs
    // (a depth net stuck at MIN_DEPTH or MAX_DEPTH everywhere has stopped learning).
    let d0 = depth_out.disparities[0].detach();
    diagnostics.insert(
        "disp_mean".to_string(),
        d0.mean(Kind::Float).double_value(&[]),
    );
    diagnostics.insert("disp_saturated".to_string(), saturated_share(&d0));
    // A depth net can also give one constant disparity at scale 0 (spatial std 0) while its coarser
    // heads saturate: the 128x416 runs of docs/RESULTS.md did both with `disp_saturated` = 0.
    diagnostics.insert(
        "disp_std".to_string(),
        d0.flatten(1, -1)
            .std_dim(Some(&[1i64][..]), true, false)
            .mean(Kind::Float)
            .double_value(&[]),
    );
    // The coarse heads (scales 1-3): each one's mean, and their mean saturated share.
    let mut coarse = Vec::new();
    for (s, d) in depth_out.disparities.iter().enumerate().skip(1) {
        let d = d.detach();
        diagnostics.insert(
            format!("disp_mean_s{s}"),
            d.mean(Kind::Float).double_value(&[]),
        );
        coarse.push(saturated_share(&d));
    }
    if !coarse.is_empty() {
        diagnostics.insert(
            "disp_saturated_coarse".to_string(),
            coarse.iter().sum::<f64>() / coarse.len() as f64,
        );
    }
    // Scale watch: depth and translation are only fixed up to a common factor, so a depth net
    // pinned at a bound usually shows as a translation that shrinks or grows with it.
    let (rot_f, trans_f) = pose_norms(&p_f.detach());
    diagnostics.insert("pose_rot_fwd".to_string(), rot_f);
    diagnostics.insert("pose_trans_fwd".to_string(), trans_f);

    if m.backward_half {
        // Backward half: pose from (Î_pre, I_cur), each pair as its own two-frame snippet.
        // Î_pre enters the backward half as data (detached) unless configured otherwise.
        let input: Vec<Tensor> = synth_pre
            .iter()
            .map(|t| {
                if m.detach_backward_input {
                    t.detach()
                } else {
                    t.shallow_clone()
                }
            })
            .collect();
        let pairs = Tensor::stack(&[&input[0], &cur_imgs[0]], 1); // (B n, 2, 3, H, W)
        calls.backward_pose += 1;
        let pose_b = nets
            .generator
            .pose
            .forward_t(&pairs, true)
            .context("pose network (backward half)")?;
        let p_b = pose_b.poses.reshape([b * n, 6]);
        let (rot_b, trans_b) = pose_norms(&p_b.detach());
        diagnostics.insert("pose_rot_bwd".to_string(), rot_b);
        diagnostics.insert("pose_trans_bwd".to_string(), trans_b);
        let t_b_inv = se3::invert(&se3::pose_vec_to_matrix(&p_b)?)?;
        let mut photometric_b = Vec::new();
        let mut mask_reg_b = Vec::new();
        let mut grad_b = Vec::new();
        for s in 0..scales as usize {
            let disp = &disp_at_loss[s];
            let (h_s, w_s) = (disp.size()[2], disp.size()[3]);
            let disp5 = disp.view([b, l, 1, h_s, w_s]);
            let d_cur = warp_depth(&disp5.narrow(1, 1, n).reshape([b * n, 1, h_s, w_s]), lw)?;
            let d_cur = if m.backward_depth_grad {
                d_cur
            } else {
                d_cur.detach()
            };
            calls.backward_warp += 1;
            let rec = reconstruct(&input[s], &d_cur, &t_b_inv, &k_scaled[s])?;
            let valid = lw.valid_mask.then_some(&rec.valid);
            let mask = m
                .explainability_mask
                .then(|| loss_mask(&pose_b.masks[s], h_s, w_s))
                .transpose()?;
            let view = SourceView {
                warped: &rec.warped,
                valid,
                explainability: mask.as_ref(),
            };
            let t = pl.terms(&cur_imgs[s], &[view])?;
            photometric_b.push(t.photometric);
            mask_reg_b.push(t.mask_reg);
            if m.robust_losses {
                grad_b.push(gradient_loss(&rec.warped, &cur_imgs[s], valid)?);
            }
            if s == 0 {
                if let Some(vgg) = vgg {
                    let per_b = perceptual_loss(
                        vgg as &dyn fogvo_losses::FeatureExtractor,
                        &rec.warped,
                        &cur_imgs[0],
                        valid,
                    )?;
                    perceptual = Some(accumulate(perceptual, per_b));
                }
                synth_cur0 = Some(rec.warped);
            }
        }
        let pb = mean(&photometric_b);
        diagnostics.insert("photometric_bwd".to_string(), pb.double_value(&[]));
        photometric += pb;
        mask_reg += mean(&mask_reg_b);
        if let Some(g) = gradient {
            gradient = Some(g + mean(&grad_b));
        }
        let synth_cur = synth_cur0
            .as_ref()
            .context("backward half produced no scale-0 image")?;
        let (_, disc) = nets
            .disc
            .as_ref()
            .context("backward half needs the discriminator")?;
        calls.discriminator += 1;
        gan_fakes.push(disc.forward_t(synth_cur, true)?);
        d_pairs.push((cur_imgs[0].shallow_clone(), synth_cur.shallow_clone()));
        terms.push(Term {
            name: "cycle",
            weight: lw.cycle,
            value: pose_cycle_loss(&p_f, &p_b)?,
        });
    }
    // Eq. 5 total = photometric + lambda_reg * L_reg; the reg is logged separately.
    terms.push(Term {
        name: "photometric",
        weight: lw.photometric,
        value: photometric,
    });
    if m.explainability_mask {
        terms.push(Term {
            name: "mask_reg",
            weight: lw.photometric * lw.mask_reg,
            value: mask_reg,
        });
    }
    terms.push(Term {
        name: "smoothness",
        weight: lw.smoothness,
        value: mean(&smooth),
    });
    if !gan_fakes.is_empty() {
        let refs: Vec<&Tensor> = gan_fakes.iter().collect();
        let mut g = lsgan_generator_loss(refs[0])?;
        for f in &refs[1..] {
            g += lsgan_generator_loss(f)?;
        }
        terms.push(Term {
            name: "gan",
            weight: lw.gan,
            value: g,
        });
    }
    if let Some(g) = gradient {
        terms.push(Term {
            name: "gradient",
            weight: lw.gradient,
            value: g,
        });
    }
    if let Some(p) = perceptual {
        terms.push(Term {
            name: "perceptual",
            weight: lw.perceptual,
            value: p,
        });
    }
    let mut transmission0 = None;
    let mut clear0 = None;
    if m.multitask_depth {
        let trans = depth_out
            .transmissions
            .as_ref()
            .context("multi-task depth gave no transmission")?;
        let (_, clear_net) = nets
            .clear
            .as_ref()
            .context("multi-task depth needs the clear-image net")?;
        let j = clear_net
            .forward_t(&flat, true)
            .context("clear-image network")?;
        let (airlight, t_tra) = tch::no_grad(|| -> Result<(Tensor, Tensor)> {
            let a = estimate_airlight(&flat, AirlightMethod::Median, cfg.haze.dark_patch)?
                .clamp_min(1e-3);
            let params = TraditionalTransmission {
                omega: cfg.haze.omega as f32,
                patch: cfg.haze.dark_patch,
                refine: Some(GuidedFilter {
                    radius: cfg.haze.guided_radius,
                    eps: cfg.haze.guided_eps as f32,
                }),
            };
            let t = traditional_transmission(&flat, &a, &params)?;
            Ok((a, t))
        })?;
        // Eq. 3 and Eq. 4 at every scale (hazy image and t_tra downsampled on the grid), averaged.
        let mut rec = Vec::new();
        let mut aux = Vec::new();
        for s in 0..scales as usize {
            // The transmission heads share the depth heads' sizes (one encoder, the same decoder).
            let (h_s, w_s) = (trans[s].size()[2], trans[s].size()[3]);
            let hazy = &native_frames[s];
            rec.push(reconstruction_loss(&j[s], &trans[s], &airlight, hazy)?);
            aux.push(auxiliary_loss(
                &trans[s],
                &grid.downsample(&t_tra, h_s, w_s)?,
            )?);
        }
        terms.push(Term {
            name: "rec",
            weight: lw.rec,
            value: mean(&rec),
        });
        terms.push(Term {
            name: "aux",
            weight: lw.aux,
            value: mean(&aux),
        });
        transmission0 = Some(trans[0].get(0).detach().to_device(tch::Device::Cpu));
        clear0 = Some(j[0].get(0).detach().to_device(tch::Device::Cpu));
    }
    let cpu = |t: &Tensor| t.detach().to_device(tch::Device::Cpu);
    let sample = Sample {
        target: cpu(&pre_imgs[0].get(0)),
        synthesised: cpu(&synth_pre[0].get(0)),
        synthesised_b: synth_cur0.as_ref().map(|t| cpu(&t.get(0))),
        disparity: cpu(&depth_out.disparities[0].get(0)),
        transmission: transmission0,
        clear: clear0,
    };
    Ok(GeneratorPass {
        terms,
        diagnostics,
        d_pairs,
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
    let mut total: Option<Tensor> = None;
    for t in &pass.terms {
        let v = t.value.double_value(&[]);
        check_finite(t.name, v, step)?;
        values.insert(t.name.to_string(), v);
        let weighted = &t.value * t.weight;
        total = Some(accumulate(total, weighted));
    }
    let total = total.context("no loss term is enabled")?;
    let g_total = total.double_value(&[]);
    check_finite("g_total", g_total, step)?;
    values.insert("g_total".to_string(), g_total);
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

/// A per-scale map (N, C, H_s, W_s) at the size its loss is computed at: upsampled to the input's
/// `h x w` on the pyramid's grid when `full_resolution` (monodepth2), else as it is (SfMLearner's
/// pyramid).
fn at_loss_size(
    x: &Tensor,
    grid: PyramidGrid,
    full_resolution: bool,
    h: i64,
    w: i64,
) -> Result<Tensor> {
    Ok(if full_resolution {
        grid.upsample(x, h, w)?
    } else {
        x.shallow_clone()
    })
}

/// Share of sigmoid outputs in `d` that are saturated: above 0.999 or below 0.001.
fn saturated_share(d: &Tensor) -> f64 {
    d.gt(0.999)
        .logical_or(&d.lt(0.001))
        .to_kind(Kind::Float)
        .mean(Kind::Float)
        .double_value(&[])
}

/// Mean Euclidean norms of the rotation (axis-angle, rad) and translation parts of poses (N, 6).
fn pose_norms(p: &Tensor) -> (f64, f64) {
    let norm = |t: Tensor| {
        t.norm_scalaropt_dim(2, [1i64], false)
            .mean(Kind::Float)
            .double_value(&[])
    };
    (norm(p.narrow(1, 0, 3)), norm(p.narrow(1, 3, 3)))
}

/// The depth the warps use from sigmoid disparities `disp` (N, 1, H, W): DESIGN.md's bounded map, or
/// with `[loss] normalised_mean_depth > 0` the mean-normalised one (docs/METHOD.md, item 13).
fn warp_depth(disp: &Tensor, lw: &LossConfig) -> Result<Tensor> {
    let c = lw.normalised_mean_depth;
    Ok(if c > 0.0 {
        mean_normalised_depth(disp, MIN_DEPTH, MAX_DEPTH, c, lw.normalise_over.into())?
    } else {
        disp_to_depth(disp, MIN_DEPTH, MAX_DEPTH)?
    })
}
