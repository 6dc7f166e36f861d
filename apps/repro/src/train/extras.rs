//! The terms beside the two halves' pixel losses: the multi-task depth module's Eq. 3 and Eq. 4
//! (Section 3.D), and the unweighted diagnostics logged with every step (collapse and scale watch).

use std::collections::BTreeMap;

use anyhow::{Context, Result};
use tch::{Kind, Tensor};

use fogvo_haze::{
    AirlightMethod, GuidedFilter, TraditionalTransmission, auxiliary_loss, estimate_airlight,
    reconstruction_loss, traditional_transmission,
};

use super::config::TrainConfig;
use super::levels::Level;
use super::model::{DepthOutput, Networks};

/// The multi-task module's terms and its sample images.
pub struct MultiTask {
    /// Eq. 3 `L_rec = || J t + A (1 - t) - I ||`, averaged over scales.
    pub rec: Tensor,
    /// Eq. 4 `L_aux = || t - t_tra ||`, averaged over scales.
    pub aux: Tensor,
    /// Transmission of the first frame (1, H, W), CPU.
    pub transmission: Tensor,
    /// Clear image of the first frame (3, H, W), CPU.
    pub clear: Tensor,
}

/// Eq. 3 and Eq. 4 at every scale: the clear-image net's `J`, the transmission heads' `t`, the
/// airlight `A` (median dark-channel method) and the traditional transmission `t_tra` (dark channel,
/// guided filter) of the hazy frames `flat` (B L, 3, H, W), downsampled on the pyramid's grid.
pub fn multitask_terms(
    cfg: &TrainConfig,
    nets: &Networks,
    flat: &Tensor,
    depth_out: &DepthOutput,
    levels: &[Level],
) -> Result<MultiTask> {
    let trans = depth_out
        .transmissions
        .as_ref()
        .context("multi-task depth gave no transmission")?;
    let (_, clear_net) = nets
        .clear
        .as_ref()
        .context("multi-task depth needs the clear-image net")?;
    let j = clear_net
        .forward_t(flat, true)
        .context("clear-image network")?;
    let (airlight, t_tra) = tch::no_grad(|| -> Result<(Tensor, Tensor)> {
        let a =
            estimate_airlight(flat, AirlightMethod::Median, cfg.haze.dark_patch)?.clamp_min(1e-3);
        let params = TraditionalTransmission {
            omega: cfg.haze.omega as f32,
            patch: cfg.haze.dark_patch,
            refine: Some(GuidedFilter {
                radius: cfg.haze.guided_radius,
                eps: cfg.haze.guided_eps as f32,
            }),
        };
        let t = traditional_transmission(flat, &a, &params)?;
        Ok((a, t))
    })?;
    let grid = cfg.model.pyramid_grid.pyramid();
    let mut rec = Vec::new();
    let mut aux = Vec::new();
    for (s, level) in levels.iter().enumerate() {
        // The transmission heads share the depth heads' sizes (one encoder, the same decoder).
        let (h_s, w_s) = (trans[s].size()[2], trans[s].size()[3]);
        rec.push(reconstruction_loss(
            &j[s],
            &trans[s],
            &airlight,
            &level.native_frames,
        )?);
        aux.push(auxiliary_loss(
            &trans[s],
            &grid.downsample(&t_tra, h_s, w_s)?,
        )?);
    }
    let mean = |v: &[Tensor]| Tensor::stack(v, 0).mean(Kind::Float);
    let cpu = |t: &Tensor| t.get(0).detach().to_device(tch::Device::Cpu);
    Ok(MultiTask {
        rec: mean(&rec),
        aux: mean(&aux),
        transmission: cpu(&trans[0]),
        clear: cpu(&j[0]),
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
pub fn pose_norms(p: &Tensor) -> (f64, f64) {
    let norm = |t: Tensor| {
        t.norm_scalaropt_dim(2, [1i64], false)
            .mean(Kind::Float)
            .double_value(&[])
    };
    (norm(p.narrow(1, 0, 3)), norm(p.narrow(1, 3, 3)))
}

/// The collapse watch: the scale-0 disparity's mean, saturated share and mean spatial std (a depth
/// net stuck at a bound, or at one constant depth, has stopped learning), each coarse head's mean
/// and their mean saturated share.
pub fn disparity_diagnostics(disparities: &[Tensor], out: &mut BTreeMap<String, f64>) {
    let d0 = disparities[0].detach();
    out.insert("disp_mean".into(), d0.mean(Kind::Float).double_value(&[]));
    out.insert("disp_saturated".into(), saturated_share(&d0));
    let std = d0
        .flatten(1, -1)
        .std_dim(Some(&[1i64][..]), true, false)
        .mean(Kind::Float)
        .double_value(&[]);
    out.insert("disp_std".into(), std);
    let mut coarse = Vec::new();
    for (s, d) in disparities.iter().enumerate().skip(1) {
        let d = d.detach();
        out.insert(
            format!("disp_mean_s{s}"),
            d.mean(Kind::Float).double_value(&[]),
        );
        coarse.push(saturated_share(&d));
    }
    if !coarse.is_empty() {
        out.insert(
            "disp_saturated_coarse".into(),
            coarse.iter().sum::<f64>() / coarse.len() as f64,
        );
    }
}

/// The scale watch of one half's poses (N, 6): depth and translation are only fixed up to a common
/// factor, so a depth net pinned at a bound shows as a translation that shrinks or grows with it.
pub fn pose_diagnostics(half: &str, poses: &Tensor, out: &mut BTreeMap<String, f64>) {
    let (rot, trans) = pose_norms(&poses.detach());
    out.insert(format!("pose_rot_{half}"), rot);
    out.insert(format!("pose_trans_{half}"), trans);
}

/// The yaw watch (only when the data has ground-truth poses; never used by a loss): for every
/// consecutive pair, the true yaw `atan2(R02, R22)` of `T_{i+1<-i} = P_{i+1}^-1 P_i` from the
/// camera-to-world `gt` (B, L, 4, 4), against the network's `w_y` of `p_f` (B(L-1), 6) and, with the
/// rotation teacher, its `w*_y` (B(L-1), 3): `yaw_gt_abs = mean |yaw|`, `yaw_err_net = mean |w_y -
/// yaw|`, `yaw_err_teacher = mean |w*_y - yaw|` (radians). A network that predicts no rotation has
/// `yaw_err_net = yaw_gt_abs`.
pub fn yaw_diagnostics(
    gt: &Tensor,
    p_f: &Tensor,
    teacher: Option<&Tensor>,
    out: &mut BTreeMap<String, f64>,
) {
    let l = gt.size()[1];
    let gt = gt.to_device(tch::Device::Cpu).to_kind(Kind::Double);
    let prev = gt.narrow(1, 0, l - 1).reshape([-1, 4, 4]);
    let next = gt.narrow(1, 1, l - 1).reshape([-1, 4, 4]);
    let t = next.inverse().matmul(&prev);
    let yaw = t
        .select(1, 0)
        .select(1, 2)
        .atan2(&t.select(1, 2).select(1, 2));
    let err = |w: &Tensor| {
        (w.detach()
            .to_device(tch::Device::Cpu)
            .to_kind(Kind::Double)
            .select(1, 1)
            - &yaw)
            .abs()
            .mean(Kind::Double)
            .double_value(&[])
    };
    out.insert(
        "yaw_gt_abs".into(),
        yaw.abs().mean(Kind::Double).double_value(&[]),
    );
    out.insert("yaw_err_net".into(), err(p_f));
    if let Some(w) = teacher {
        out.insert("yaw_err_teacher".into(), err(w));
    }
}
