//! Vid2Depth's 3D point-cloud alignment loss (Mahjourian et al., CVPR 2018, Section 3.2).
//!
//! The point cloud `Q_{t-1}` of frame t-1, moved by the estimated ego-motion (`Q'_{t-1} = T_t Q_{t-1}`),
//! should coincide with `Q_t`. Iterative closest point (ICP) finds the rigid transform `T'` and the
//! per-point residuals `r` that remain between them; the loss is
//!
//! `L_3D = mean |T' - I|_1 + mean_inliers |r|_1`
//!
//! which is zero when the two clouds already coincide. Here ICP is point-to-point: each iteration matches
//! every source point to its nearest target point (brute force), keeps the matches closer than
//! `max_distance` as inliers, and solves the best rigid transform of the inliers in closed form (Kabsch:
//! centroids `p̄, q̄`, `H = Σ (p - p̄)(q - q̄)^T = U S V^T`, `R = V diag(1, 1, det(V U^T)) U^T`,
//! `t = q̄ - R p̄`). The iterations run without gradient; the last matches then give one differentiable
//! Kabsch solve and the residuals `r = q_match - (R' p + t')`, so the loss's gradient reaches the points
//! (and through them the depth and the ego-motion that made them) with the matches held fixed.

use tch::{Kind, Tensor};

use crate::check::like;
use crate::error::LossError;

/// Settings of [`icp`] and [`IcpLoss`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpOptions {
    /// ICP iterations (nearest-neighbour matching + Kabsch each).
    pub iterations: usize,
    /// Matches farther apart than this (in the clouds' unit) are outliers: they take no part in the
    /// transform or the residual term.
    pub max_distance: f64,
}

impl Default for IcpOptions {
    /// 10 iterations, inliers within 0.5 units (the clouds of a normalised depth map).
    fn default() -> Self {
        Self {
            iterations: 10,
            max_distance: 0.5,
        }
    }
}

/// What ICP found between a source and a target cloud.
#[derive(Debug)]
pub struct IcpResult {
    /// The rigid transform `T'` (B, 4, 4) that maps the source onto the target.
    pub transform: Tensor,
    /// Index (B, N) of each source point's matched target point after the last iteration.
    pub matches: Tensor,
    /// 1 where the match is an inlier (closer than `max_distance` after the transform), else 0 (B, N).
    pub inliers: Tensor,
    /// Residuals `q_match - T' p` (B, N, 3).
    pub residuals: Tensor,
}

fn check_cloud(function: &'static str, arg: &'static str, t: &Tensor) -> Result<(), LossError> {
    let s = t.size();
    if s.len() != 3 || s[2] != 3 || s[1] < 3 {
        return Err(LossError::Shape {
            function,
            arg,
            expected: "(B, N, 3) with N >= 3".to_string(),
            got: s,
        });
    }
    if !matches!(t.kind(), Kind::Float | Kind::Double) {
        return Err(LossError::Kind {
            function,
            arg,
            got: t.kind(),
            expected: "f32 or f64 (the SVD of the closed-form solve)".to_string(),
        });
    }
    Ok(())
}

fn check_args(
    function: &'static str,
    source: &Tensor,
    target: &Tensor,
    o: &IcpOptions,
) -> Result<(), LossError> {
    check_cloud(function, "source", source)?;
    check_cloud(function, "target", target)?;
    if source.size()[0] != target.size()[0] {
        return Err(LossError::Shape {
            function,
            arg: "target",
            expected: format!("(B, M, 3) with B = {} of `source`", source.size()[0]),
            got: target.size(),
        });
    }
    like(function, "target", target, "source", source, true)?;
    if !(o.max_distance.is_finite() && o.max_distance > 0.0) {
        return Err(LossError::Parameter {
            function,
            name: "max_distance",
            value: o.max_distance,
            reason: "must be finite and > 0",
        });
    }
    Ok(())
}

/// `R p + t` for clouds `p` (B, N, 3) and transforms `t` (B, 4, 4).
fn apply(t: &Tensor, p: &Tensor) -> Tensor {
    let r = t.narrow(1, 0, 3).narrow(2, 0, 3);
    let tr = t.narrow(1, 0, 3).narrow(2, 3, 1);
    p.matmul(&r.transpose(1, 2)) + tr.transpose(1, 2)
}

/// Nearest target point of every source point: (indices (B, N), distances (B, N)).
fn nearest(source: &Tensor, target: &Tensor) -> (Tensor, Tensor) {
    let d = Tensor::cdist(source, target, 2.0, None::<i64>);
    let (dist, idx) = d.min_dim(2, false);
    (idx, dist)
}

/// The best rigid transform (B, 4, 4) taking `p` onto `q` (both (B, N, 3)) with per-point weights
/// `w` (B, N), in closed form (Kabsch, the module docs). Differentiable w.r.t. `p` and `q`.
fn kabsch(p: &Tensor, q: &Tensor, w: &Tensor) -> Tensor {
    let kind = p.kind();
    let w = w.unsqueeze(2);
    let total = w
        .sum_dim_intlist(Some(&[1i64][..]), true, kind)
        .clamp_min(1e-12);
    let pc = (p * &w).sum_dim_intlist(Some(&[1i64][..]), true, kind) / &total;
    let qc = (q * &w).sum_dim_intlist(Some(&[1i64][..]), true, kind) / &total;
    let h = ((p - &pc) * &w).transpose(1, 2).matmul(&(q - &qc));
    // H = U S V^T (the reduced SVD; torch.svd returns V itself).
    let (u, _s, v) = h.svd(true, true);
    let d = Tensor::linalg_det(&v.matmul(&u.transpose(1, 2))).sign();
    let b = p.size()[0];
    let ones = Tensor::ones([b, 1], (kind, p.device()));
    let diag = Tensor::cat(&[&ones, &ones, &d.unsqueeze(1)], 1).diag_embed(0, -2, -1);
    let r = v.matmul(&diag).matmul(&u.transpose(1, 2));
    let t = qc.transpose(1, 2) - r.matmul(&pc.transpose(1, 2));
    let top = Tensor::cat(&[r, t], 2);
    let bottom = Tensor::zeros([b, 1, 4], (kind, p.device()));
    let _ = bottom.narrow(2, 3, 1).fill_(1.0);
    Tensor::cat(&[top, bottom], 1)
}

/// Point-to-point ICP of `source` (B, N, 3) onto `target` (B, M, 3), starting from the identity.
/// The transform is differentiable w.r.t. both clouds (through the last closed-form solve, with the
/// matches fixed), as are the residuals. Errors: clouds that are not (B, N >= 3, 3) floating tensors of
/// one batch size, dtype and device, or a `max_distance` that is not finite and positive.
pub fn icp(source: &Tensor, target: &Tensor, o: &IcpOptions) -> Result<IcpResult, LossError> {
    check_args("icp", source, target, o)?;
    let b = source.size()[0];
    let eye = Tensor::eye(4, (source.kind(), source.device()))
        .unsqueeze(0)
        .repeat([b, 1, 1]);
    let (sd, td) = (source.detach(), target.detach());
    // One iteration: match the moved source to its nearest target points, solve for the transform.
    let iterate = |t: &Tensor| -> (Tensor, Tensor) {
        let (idx, dist) = nearest(&apply(t, &sd), &td);
        let w = dist.le(o.max_distance).to_kind(source.kind());
        let q = td.gather(1, &idx.unsqueeze(2).expand([-1, -1, 3], false), false);
        (kabsch(&sd, &q, &w), idx)
    };
    let mut t = eye;
    for _ in 1..o.iterations.max(1) {
        t = iterate(&t).0;
    }
    let (t, idx) = iterate(&t);
    let q = target.gather(1, &idx.unsqueeze(2).expand([-1, -1, 3], false), false);
    let inliers = tch::no_grad(|| {
        let moved = apply(&t, &sd);
        let qd = q.detach();
        (&qd - moved)
            .norm_scalaropt_dim(2.0, [2i64], false)
            .le(o.max_distance)
            .to_kind(source.kind())
    });
    let transform = kabsch(source, &q, &inliers);
    let residuals = &q - apply(&transform, source);
    Ok(IcpResult {
        transform,
        matches: idx,
        inliers,
        residuals,
    })
}

/// `L_3D = mean |T' - I|_1 + mean_inliers |r|_1` (the module docs) of ICP between `source` (the
/// previous frame's cloud moved by the estimated ego-motion) and `target`, both (B, N, 3) / (B, M, 3).
/// Returns a scalar; 0 when the clouds coincide. Errors as [`icp`].
pub fn icp_loss(source: &Tensor, target: &Tensor, o: &IcpOptions) -> Result<Tensor, LossError> {
    let r = icp(source, target, o)?;
    let eye = Tensor::eye(4, (source.kind(), source.device())).unsqueeze(0);
    let transform_term = (&r.transform - eye).abs().mean(source.kind());
    let per_point = r
        .residuals
        .abs()
        .sum_dim_intlist(Some(&[2i64][..]), false, source.kind());
    let count = r.inliers.sum(source.kind()).clamp_min(1.0);
    let residual_term = (per_point * &r.inliers).sum(source.kind()) / count;
    Ok(transform_term + residual_term)
}

/// [`icp_loss`] with fixed [`IcpOptions`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct IcpLoss {
    /// ICP settings.
    pub options: IcpOptions,
}

impl IcpLoss {
    /// `L_3D` between `source` and `target` (see [`icp_loss`]).
    pub fn forward(&self, source: &Tensor, target: &Tensor) -> Result<Tensor, LossError> {
        icp_loss(source, target, &self.options)
    }
}
