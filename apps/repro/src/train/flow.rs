//! GeoNet's second stage (`[flow]`, Yin and Shi, CVPR 2018, Section 3.3-3.4): the rigid flow of the
//! frozen depth and pose nets, ResFlowNet's residual on top of it, and the flow losses; then the flow
//! net's own Adam step. Depth and pose run in evaluation mode without gradient: nothing of theirs
//! changes (batch-norm statistics included).
//!
//! For every (target, source) pair of the `[recipe] target` arrangement, at every scale s:
//! `f_rig,fw = rigid_flow(D_tgt, T_src_tgt, K_s)` and `f_rig,bw = rigid_flow(D_src, T_src_tgt^-1, K_s)`;
//! ResFlowNet reads the scale-0 pair (both directions as a batch) and gives `r_s`; the full flows
//! `f_fw = f_rig,fw + r_s` and `f_bw = f_rig,bw + r_s'` enter `fogvo_losses::FlowLoss` at each scale,
//! summed over scales as GeoNet does: `L = l_fw L_fw + l_fs L_fs + l_gc L_gc`.

use std::collections::BTreeMap;

use anyhow::{Context, Result, bail};
use tch::{Kind, Tensor};

use fogvo_losses::{FlowLoss, photometric_error_map, photometric_loss};
use fogvo_nets::{ResFlowInput, ResFlowNet};
use fogvo_warp::{flow_warp, rigid_flow, se3};

use super::adam::Adam;
use super::config::TrainConfig;
use super::cycle::{Arrangement, Batch, Sample, StepLosses, check_finite, source_transforms};
use super::levels;
use super::model::Networks;

/// One scale of the pairs of a batch, 2P rows: rows `0..P` are the forward direction (the flow of
/// each target into its source), rows `P..2P` the backward one (each source into its target), in
/// the order source view, then snippet.
pub struct FlowScale {
    /// The image each row's flow is defined on, (2P, 3, h, w).
    pub image: Tensor,
    /// The image it maps into, (2P, 3, h, w).
    pub other: Tensor,
    /// The rigid flow, (2P, 2, h, w) pixels (no gradient).
    pub rigid: Tensor,
    /// The full flow `rigid + residual`, (2P, 2, h, w) pixels.
    pub full: Tensor,
}

impl FlowScale {
    /// P, the number of pairs.
    pub fn pairs(&self) -> i64 {
        self.image.size()[0] / 2
    }
}

/// The rigid flows of every pair at every scale from the frozen depth and pose nets, and the
/// residual of `net` on them (`train`: the flow net's batch-norm mode). See the module docs.
pub fn flow_forward(
    cfg: &TrainConfig,
    nets: &Networks,
    net: &ResFlowNet,
    batch: &Batch,
    train: bool,
) -> Result<Vec<FlowScale>> {
    let size = batch.frames.size();
    let (b, l, h, w) = (size[0], size[1], size[3], size[4]);
    let arr = Arrangement::new(cfg.recipe.target, l);
    let rigid = tch::no_grad(|| -> Result<Vec<(Tensor, Tensor, Tensor)>> {
        let g = &nets.generator;
        let flat = batch.frames.reshape([b * l, 3, h, w]);
        let disparities = g
            .depth
            .disparities(&flat)
            .context("depth network (frozen)")?;
        let level = match &g.level {
            Some(head) => Some(head.forward(&g.depth.deepest_features(&flat)?)),
            None => None,
        };
        let poses = g
            .poses(cfg, &batch.frames, Some(&disparities[0]), false, false)
            .context("pose network (frozen)")?
            .poses
            .reshape([b * (l - 1), 6]);
        let t_pairs = se3::pose_vec_to_matrix(&poses)?.view([b, l - 1, 4, 4]);
        let transforms = source_transforms(&arr, &t_pairs)?;
        let levels = levels::build(cfg, batch, &disparities, level.as_ref(), &[])?;
        levels
            .iter()
            .map(|lv| {
                let (n, k) = (arr.count, lv.k(arr.count));
                let target = lv.frames(arr.first, n);
                let d_tgt = lv.depth(arr.first, n, &cfg.recipe)?;
                let (mut image, mut other, mut fw, mut bw) = (vec![], vec![], vec![], vec![]);
                for (&src, t) in arr.sources.iter().zip(&transforms) {
                    let source = lv.frames(src, n);
                    let d_src = lv.depth(src, n, &cfg.recipe)?;
                    fw.push(rigid_flow(&d_tgt, t, &k)?);
                    bw.push(rigid_flow(&d_src, &se3::invert(t)?, &k)?);
                    image.push(target.shallow_clone());
                    other.push(source);
                }
                let (images, others) = (Tensor::cat(&image, 0), Tensor::cat(&other, 0));
                Ok((
                    Tensor::cat(&[&images, &others], 0),
                    Tensor::cat(&[&others, &images], 0),
                    Tensor::cat(&[Tensor::cat(&fw, 0), Tensor::cat(&bw, 0)], 0),
                ))
            })
            .collect()
    })?;
    let (image0, other0, rigid0) = &rigid[0];
    let rigid_warp = tch::no_grad(|| flow_warp(other0, rigid0))?.warped;
    let error = tch::no_grad(|| photometric_error_map(&rigid_warp, image0, cfg.loss.ssim_alpha))?;
    let input = ResFlowInput {
        target: image0,
        source: other0,
        rigid_warp: &rigid_warp,
        rigid_flow: rigid0,
        rigid_error: &error,
    };
    let residuals = net.forward_t(&input, train).context("ResFlowNet")?;
    rigid
        .into_iter()
        .zip(residuals)
        .map(|((image, other, rigid), r)| {
            if r.size() != rigid.size() {
                bail!(
                    "ResFlowNet's residual {:?} does not match the scale's rigid flow {:?}",
                    r.size(),
                    rigid.size()
                );
            }
            Ok(FlowScale {
                full: &rigid + r,
                image,
                other,
                rigid,
            })
        })
        .collect()
}

/// GeoNet's flow losses of `cfg`.
fn flow_loss(cfg: &TrainConfig) -> FlowLoss {
    FlowLoss {
        alpha: cfg.loss.ssim_alpha,
        consistency_alpha: cfg.flow.consistency_alpha,
        consistency_beta: cfg.flow.consistency_beta,
        consistency: cfg.flow.consistency > 0.0,
    }
}

/// One stage-2 step: [`flow_forward`], the flow losses summed over scales, the flow net's Adam step.
/// Nothing is updated when a term is non-finite. Logged: `flow_warp`, `flow_smoothness`,
/// `flow_consistency`, `f_total`, `f_grad_norm`, the share of non-occluded pixels `flow_noc`, the mean
/// residual `flow_residual_px` and the scale-0 photometric errors of the rigid and the full warp
/// (`flow_photometric_rigid`, `flow_photometric_full`, every pixel, forward direction).
pub fn train_step(
    cfg: &TrainConfig,
    nets: &Networks,
    adam: &mut Adam,
    batch: &Batch,
    step: u64,
) -> Result<(StepLosses, Sample)> {
    let (_, net) = nets.flow.as_ref().context("[flow] needs the flow net")?;
    let scales = flow_forward(cfg, nets, net, batch, true)?;
    let loss = flow_loss(cfg);
    let (mut warp, mut smooth, mut cons, mut noc) = (vec![], vec![], vec![], vec![]);
    for (s, sc) in scales.iter().enumerate() {
        let p = sc.pairs();
        let t = loss.terms(
            &sc.image.narrow(0, 0, p),
            &sc.other.narrow(0, 0, p),
            &sc.full.narrow(0, 0, p),
            &sc.full.narrow(0, p, p),
            s as u32,
        )?;
        warp.push(t.warp);
        smooth.push(t.smoothness);
        cons.push(t.consistency);
        noc.push(t.non_occluded);
    }
    let sum = |v: &[Tensor]| Tensor::stack(v, 0).sum(Kind::Float);
    let (warp, smooth, cons) = (sum(&warp), sum(&smooth), sum(&cons));
    let f = &cfg.flow;
    let total = &warp * f.warp + &smooth * f.smoothness + &cons * f.consistency;
    let mut values = BTreeMap::new();
    for (name, t) in [
        ("flow_warp", &warp),
        ("flow_smoothness", &smooth),
        ("flow_consistency", &cons),
        ("f_total", &total),
    ] {
        let v = t.double_value(&[]);
        check_finite(name, v, step)?;
        values.insert(name.to_string(), v);
    }
    let sc = &scales[0];
    let p = sc.pairs();
    let (image, other) = (sc.image.narrow(0, 0, p), sc.other.narrow(0, 0, p));
    let full_warp = flow_warp(&other, &sc.full.narrow(0, 0, p))?.warped;
    tch::no_grad(|| -> Result<()> {
        let rigid_warp = flow_warp(&other, &sc.rigid.narrow(0, 0, p))?.warped;
        let a = cfg.loss.ssim_alpha;
        let diag = [
            ("flow_noc", Tensor::stack(&noc, 0).mean(Kind::Float)),
            (
                "flow_residual_px",
                (&sc.full - &sc.rigid).abs().mean(Kind::Float),
            ),
            (
                "flow_photometric_rigid",
                photometric_loss(&rigid_warp, &image, None, a)?,
            ),
            (
                "flow_photometric_full",
                photometric_loss(&full_warp, &image, None, a)?,
            ),
        ];
        for (name, t) in diag {
            values.insert(name.to_string(), t.double_value(&[]));
        }
        Ok(())
    })?;
    adam.zero_grad();
    total.backward();
    let gn = adam.grad_norm();
    check_finite("flow gradient norm", gn, step)?;
    values.insert("f_grad_norm".to_string(), gn);
    adam.step();
    let cpu = |t: &Tensor| t.detach().get(0).to_device(tch::Device::Cpu);
    let disparity = tch::no_grad(|| nets.generator.depth.disparities(&image.narrow(0, 0, 1)))?;
    let sample = Sample {
        target: cpu(&image),
        synthesised: cpu(&full_warp),
        synthesised_b: None,
        disparity: cpu(&disparity[0]),
        transmission: None,
        clear: None,
    };
    Ok((StepLosses { values }, sample))
}
