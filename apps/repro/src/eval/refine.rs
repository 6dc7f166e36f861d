//! Test-time photometric refinement of the pose network's rotations (direct image alignment on the
//! learned depth, as direct VO systems do with their depth; an option of `repro eval pose` and
//! `repro ablation`, reported as its own row, never in place of the network's).
//!
//! For a pair (frame i, frame i+1) with the network's motion `T0 = T_{i+1<-i} = [R0, t0]`, the depth
//! `D_i` of frame i from the depth network (in the unit the network was trained with, see
//! [`unit_depths`]) and a rotation correction `w` (axis-angle, starting at 0), the refined motion is
//! `T(w) = [R(w) R0, t0]`: only the rotation is refined, the translation stays the network's. (With
//! the translation refined too, `T(d) = exp(d) T0`, the 5-frame ATE of the demo-size runs became 2.5x
//! worse: the direction of travel wandered by +-7 degrees on the learned depth, while the rotation,
//! which does not depend on depth, improved; docs/RESULTS.md section B. Refining the rotation and
//! the translation's heading alone, `T(w, h) = [R(w) R0, R_y(h) t0]`, at 128x416 made the heading
//! worse too, by 0.15 degrees of error std on 09 and 10 for the Vid2Depth preset; section L.) `w`
//! minimises
//!
//! `E(w) = mean_p V(p) min(pe(I_{i+1}<K T(w) D_i(p) K^-1 p>, I_i(p)), pe(I_{i+1}(p), I_i(p)))`
//!
//! with `pe` the SSIM + L1 error of Eq. 5 ([`photometric_error_map`], alpha 0.85), `V` the warp's
//! valid pixels and the minimum with the unwarped error, monodepth2's auto-mask (pixels that the
//! unmoved frame explains better give no gradient). `E` is minimised by Adam (the trainer's,
//! `train/adam.rs`), every pair at once, for a fixed number of iterations with a cosine-decayed step, at
//! half resolution, optionally followed by a pass at full resolution. The depth is not changed: only
//! the three numbers of each rotation correction are.

use anyhow::{Context, Result, bail};
use nalgebra::Matrix4;
use tch::{Device, Kind, Tensor};

use fogvo_losses::{PHOTOMETRIC_ALPHA, photometric_error_map};
use fogvo_warp::{reconstruct, se3};

use crate::train::adam::{Adam, AdamParams};
use crate::train::recipe::{DepthUnit, RecipeConfig};

/// Pairs optimised together (memory: a few hundred MB at 128x416).
const PAIR_CHUNK: usize = 48;

/// Settings of the refinement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineOptions {
    /// Adam iterations at each resolution (0 = no refinement).
    pub iterations: usize,
    /// Adam step size at the first iteration (radians), decayed to 0 by a cosine.
    pub lr: f64,
    /// Also refine at the full resolution after the half-resolution pass (4x the cost of the
    /// half-resolution pass for each iteration).
    pub full_resolution: bool,
}

impl RefineOptions {
    /// `iterations` at half resolution with the default step of 2e-3 (0.11 degrees).
    pub fn new(iterations: usize) -> Self {
        Self {
            iterations,
            lr: 2e-3,
            full_resolution: false,
        }
    }
}

/// The depth each pair's alignment uses, (N, 1, H, W), from the depth network's bounded depth `depth`
/// (N, 1, H, W) of every frame: in the unit the pose network was trained in, so that its motions are
/// a good start. `Bounded`: `depth` itself. `Image`: `mean_depth * m_i * depth` with `m_i` the mean
/// inverse depth of frame i. `Snippet` and `Batch`: `m` the mean inverse depth over frames
/// `i .. i + window` (the test-time window of the pose network); `Road` the same over each frame's
/// road window ([`fogvo_warp::Window::ROAD`]). `Learned`: the snippet unit times `exp` of the
/// window's mean learned level `level` (N, 1) (a unit as in training, where the level of a snippet
/// is the mean over its frames).
pub fn unit_depths(
    depth: &Tensor,
    level: Option<&Tensor>,
    recipe: &RecipeConfig,
    window: usize,
) -> Result<Tensor> {
    let s = depth.size();
    let n = s[0];
    // The road unit takes its mean over the road window of each frame, the others over the frame.
    let region = match recipe.depth_unit {
        DepthUnit::Road => {
            let (r0, rows, c0, cols) = fogvo_warp::Window::ROAD.pixels(s[2], s[3])?;
            depth.narrow(2, r0, rows).narrow(3, c0, cols)
        }
        _ => depth.shallow_clone(),
    };
    let inv_mean = region
        .reciprocal()
        .mean_dim(Some(&[1i64, 2, 3][..]), true, Kind::Float);
    // The mean of each frame's value (N, 1, ..) over frames i .. i + window.
    let window_mean = |x: &Tensor| -> Result<Tensor> {
        let v: Vec<f32> = Vec::<f32>::try_from(&x.to_kind(Kind::Float).view([-1]))?;
        let w = window.max(1);
        let means: Vec<f32> = (0..n as usize)
            .map(|i| {
                let s = i.min(v.len().saturating_sub(w));
                let e = (s + w).min(v.len());
                v[s..e].iter().sum::<f32>() / (e - s) as f32
            })
            .collect();
        Ok(Tensor::from_slice(&means).view([n, 1, 1, 1]))
    };
    let m = match recipe.depth_unit {
        DepthUnit::Bounded => return Ok(depth.shallow_clone()),
        DepthUnit::Image => inv_mean,
        DepthUnit::Snippet | DepthUnit::Batch | DepthUnit::Road | DepthUnit::Learned => {
            window_mean(&inv_mean)?
        }
    };
    let unit = depth * m * recipe.mean_depth;
    Ok(match (recipe.depth_unit, level) {
        (DepthUnit::Learned, Some(l)) => unit * window_mean(l)?.exp(),
        _ => unit,
    })
}

/// Refines the rotations of motions `T_{i+1<-i}` of pairs `(i, i+1)`: `pairs[k] = (i, T0)`. `frames` (N, 3, H, W) in
/// [0, 1], `depth` (N, 1, H, W) in the unit of the motions' translations ([`unit_depths`]), `k` the
/// (3, 3) intrinsics of these frames in pixels. Returns the refined motions in the order of `pairs`.
pub fn refine_pairs(
    frames: &Tensor,
    depth: &Tensor,
    k: &Tensor,
    pairs: &[(usize, Matrix4<f64>)],
    o: &RefineOptions,
    device: Device,
) -> Result<Vec<Matrix4<f64>>> {
    if o.iterations == 0 {
        return Ok(pairs.iter().map(|(_, t)| *t).collect());
    }
    if !(o.lr.is_finite() && o.lr > 0.0) {
        bail!(
            "pose refinement: the step must be finite and > 0, got {}",
            o.lr
        );
    }
    let n = frames.size()[0] as usize;
    if let Some((i, _)) = pairs.iter().find(|(i, _)| i + 1 >= n) {
        bail!(
            "pose refinement: pair {i} -> {} is outside the {n} frames",
            i + 1
        );
    }
    let mut out = Vec::with_capacity(pairs.len());
    for chunk in pairs.chunks(PAIR_CHUNK) {
        let idx: Vec<i64> = chunk.iter().map(|(i, _)| *i as i64).collect();
        let tgt_idx = Tensor::from_slice(&idx);
        let src_idx = &tgt_idx + 1;
        let tgt = frames.index_select(0, &tgt_idx).to_device(device);
        let src = frames.index_select(0, &src_idx).to_device(device);
        let d = depth.index_select(0, &tgt_idx).to_device(device);
        let t0: Vec<f32> = chunk
            .iter()
            .flat_map(|(_, t)| t.transpose().iter().map(|v| *v as f32).collect::<Vec<_>>())
            .collect();
        // nalgebra iterates column-major: the transpose's columns are the rows of T.
        let t0 = Tensor::from_slice(&t0)
            .view([chunk.len() as i64, 4, 4])
            .to_device(device);
        let kb = k
            .to_kind(Kind::Float)
            .to_device(device)
            .unsqueeze(0)
            .expand([chunk.len() as i64, 3, 3], false)
            .contiguous();
        let refined = refine_motions(&tgt, &src, &d, &kb, &t0, o)?
            .to_device(Device::Cpu)
            .to_kind(Kind::Double);
        let v: Vec<f64> = Vec::<f64>::try_from(&refined.contiguous().view([-1]))?;
        for p in 0..chunk.len() {
            out.push(Matrix4::from_row_slice(&v[p * 16..(p + 1) * 16]));
        }
    }
    Ok(out)
}

/// The refined motions `T(w)` (P, 4, 4) of motions `t0` (P, 4, 4) between `tgt` and `src` (P, 3, H, W)
/// with `depth` (P, 1, H, W) of `tgt` and intrinsics `k` (P, 3, 3), all on one device: the tensor
/// form of [`refine_pairs`] (the trainer's rotation teacher). No gradient reaches the inputs.
pub fn refine_motions(
    tgt: &Tensor,
    src: &Tensor,
    depth: &Tensor,
    k: &Tensor,
    t0: &Tensor,
    o: &RefineOptions,
) -> Result<Tensor> {
    let (tgt, src, depth, t0) = (tgt.detach(), src.detach(), depth.detach(), t0.detach());
    let delta = align(&tgt, &src, &depth, &k.detach(), &t0, o)?;
    tch::no_grad(|| corrected(&delta, &t0))
}

/// The corrections `w` (P, 3) of one chunk: a pass at half resolution, then (with `full_resolution`,
/// or for images under 8 pixels, alone) one at full resolution.
fn align(
    tgt: &Tensor,
    src: &Tensor,
    depth: &Tensor,
    k: &Tensor,
    t0: &Tensor,
    o: &RefineOptions,
) -> Result<Tensor> {
    let p = tgt.size()[0];
    let delta = Tensor::zeros([p, 3], (Kind::Float, tgt.device()));
    let (h, w) = (tgt.size()[2], tgt.size()[3]);
    let half = |x: &Tensor| x.avg_pool2d([2, 2], [2, 2], [0, 0], false, true, None::<i64>);
    let k_half = k * 0.5;
    // Pixel centres: u' = (u + 0.5) / 2 - 0.5.
    let _ = k_half.narrow(1, 0, 2).narrow(2, 2, 1).g_sub_scalar_(0.25);
    let _ = k_half.narrow(1, 2, 1).narrow(2, 2, 1).fill_(1.0);
    let full = (
        tgt.shallow_clone(),
        src.shallow_clone(),
        depth.shallow_clone(),
        k.shallow_clone(),
    );
    let levels: Vec<(Tensor, Tensor, Tensor, Tensor)> = if h < 8 || w < 8 {
        vec![full]
    } else if o.full_resolution {
        vec![(half(tgt), half(src), half(depth), k_half), full]
    } else {
        vec![(half(tgt), half(src), half(depth), k_half)]
    };
    let mut delta = delta;
    for (tgt, src, depth, k) in &levels {
        delta = adam_level(tgt, src, depth, k, t0, delta, o)?;
    }
    Ok(delta)
}

/// `T(w) = [R(w) R0, t0]` (P, 4, 4) of corrections `w` (P, 3) and motions `t0` (P, 4, 4).
fn corrected(w: &Tensor, t0: &Tensor) -> Result<Tensor> {
    let r = se3::axis_angle_to_matrix(w)?.matmul(&t0.narrow(1, 0, 3).narrow(2, 0, 3));
    let top = Tensor::cat(&[r, t0.narrow(1, 0, 3).narrow(2, 3, 1)], 2);
    Ok(Tensor::cat(&[top, t0.narrow(1, 3, 1)], 1))
}

/// `E(w)` of the module docs, summed over the chunk's pairs (each pair's `w` has its own
/// gradient, so the sum optimises them independently).
fn energy(
    tgt: &Tensor,
    src: &Tensor,
    depth: &Tensor,
    k: &Tensor,
    t0: &Tensor,
    delta: &Tensor,
    identity: &Tensor,
) -> Result<Tensor> {
    let t = corrected(delta, t0)?;
    let r = reconstruct(src, depth, &t, k)?;
    let pe = photometric_error_map(&r.warped, tgt, PHOTOMETRIC_ALPHA)?;
    let e = pe.minimum(identity) * &r.valid;
    Ok(e.mean_dim(Some(&[1i64, 2, 3][..]), false, Kind::Float)
        .sum(Kind::Float))
}

fn adam_level(
    tgt: &Tensor,
    src: &Tensor,
    depth: &Tensor,
    k: &Tensor,
    t0: &Tensor,
    delta: Tensor,
    o: &RefineOptions,
) -> Result<Tensor> {
    let identity = tch::no_grad(|| photometric_error_map(src, tgt, PHOTOMETRIC_ALPHA))
        .context("pose refinement: identity error")?;
    let delta = delta.detach().set_requires_grad(true);
    let params = AdamParams {
        lr: o.lr,
        beta1: 0.9,
        beta2: 0.999,
        eps: 1e-12,
        weight_decay: 0.0,
        grad_clip: 0.0,
    };
    let mut adam = Adam::new(params, vec![("w".to_string(), delta.shallow_clone())])?;
    for it in 0..o.iterations {
        adam.zero_grad();
        energy(tgt, src, depth, k, t0, &delta, &identity)?.backward();
        if !delta.grad().defined() {
            bail!("pose refinement: no gradient");
        }
        let cosine = 0.5 * (1.0 + (std::f64::consts::PI * it as f64 / o.iterations as f64).cos());
        adam.set_lr(o.lr * cosine);
        adam.step();
    }
    let bad = delta.isfinite().logical_not().any().int64_value(&[]) != 0;
    if bad {
        bail!("pose refinement: a non-finite motion");
    }
    Ok(delta.detach())
}

#[cfg(test)]
mod tests {
    use super::*;
    use fogvo_warp::cpu as wcpu;

    /// A textured plane-and-ramp scene seen from two poses: refinement from a perturbed motion
    /// recovers the true one with the true depth.
    #[test]
    fn refinement_recovers_a_perturbed_motion_with_true_depth() {
        let _guard = crate::train::tests::rng_lock();
        tch::manual_seed(3);
        let (h, w) = (64i64, 192i64);
        let k = Tensor::from_slice(&[110.0f32, 0.0, 96.0, 0.0, 110.0, 32.0, 0.0, 0.0, 1.0])
            .view([3, 3]);
        // Depth 4-12 (units), varying by row and column; smooth random texture.
        let ys = Tensor::arange(h, (Kind::Float, Device::Cpu)).view([1, 1, h, 1]);
        let xs = Tensor::arange(w, (Kind::Float, Device::Cpu)).view([1, 1, 1, w]);
        let depth = (ys * 0.05 + xs * 0.03 + 4.0)
            .expand([1, 1, h, w], false)
            .contiguous();
        let noise = Tensor::rand([1, 3, h / 4, w / 4], (Kind::Float, Device::Cpu));
        let tex = noise.upsample_bilinear2d([h * 2, w * 2], false, None, None);
        let src = tex.narrow(2, h / 2, h).narrow(3, w / 2, w).contiguous();
        // The target = the source warped by the true motion (so the true motion is exact).
        let truth = wcpu::pose_vec_to_matrix(&[0.002, 0.01, -0.003, 0.05, -0.01, 0.4]);
        let to_t = |m: &Matrix4<f64>| {
            let v: Vec<f32> = m.transpose().iter().map(|x| *x as f32).collect();
            Tensor::from_slice(&v).view([1, 4, 4])
        };
        let tgt = reconstruct(&src, &depth, &to_t(&truth), &k.unsqueeze(0))
            .unwrap()
            .warped;
        let frames = Tensor::cat(&[&tgt, &src], 0);
        let depths = Tensor::cat(&[&depth, &depth], 0);
        let start = wcpu::pose_vec_to_matrix(&[0.0, 0.0, 0.0, 0.05, -0.01, 0.4]);
        let err = |m: &Matrix4<f64>| {
            let d = wcpu::matrix_to_pose_vec(&(m * wcpu::invert(&truth)));
            (
                (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt(),
                (m.fixed_view::<3, 1>(0, 3) - truth.fixed_view::<3, 1>(0, 3)).norm(),
            )
        };
        let (rot0, tr0) = err(&start);
        let got = refine_pairs(
            &frames,
            &depths,
            &k,
            &[(0, start)],
            &RefineOptions {
                iterations: 150,
                lr: 2e-3,
                full_resolution: true,
            },
            Device::Cpu,
        )
        .unwrap();
        let (rot1, tr1) = err(&got[0]);
        assert!(rot1 < 0.2 * rot0, "yaw error {rot0} -> {rot1}");
        // The translation is the start's.
        assert!((tr1 - tr0).abs() < 1e-6, "translation error {tr0} -> {tr1}");
        // No iterations: the motions come back unchanged.
        let same = refine_pairs(
            &frames,
            &depths,
            &k,
            &[(0, start)],
            &RefineOptions::new(0),
            Device::Cpu,
        )
        .unwrap();
        assert_eq!(same[0], start);
    }
}
