//! Box filter and guided filter on tensors (He, Sun, Tang, ECCV 2010), O(1) per pixel with
//! cumulative sums; differentiable in both the guide and the input.

use crate::error::{HazeError, Result};
use crate::shape::{dims4, same_device};
use tch::{Kind, Tensor};

/// Radius of the guided filter that refines the synthetic transmission: window 41 x 41
/// (Foggy Cityscapes).
pub const GUIDED_RADIUS: usize = 20;
/// Regulariser `eps` of that guided filter, 1e-3 (Foggy Cityscapes).
pub const GUIDED_EPS: f32 = 1e-3;

/// Parameters of a guided filter: window `(2 radius + 1)^2`, regulariser `eps`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidedFilter {
    /// Window radius in pixels (window side `2 radius + 1`).
    pub radius: usize,
    /// Regulariser added to the guide's variance; larger is smoother.
    pub eps: f32,
}

impl Default for GuidedFilter {
    /// Window 41 ([`GUIDED_RADIUS`] 20), `eps` = [`GUIDED_EPS`].
    fn default() -> Self {
        Self {
            radius: GUIDED_RADIUS,
            eps: GUIDED_EPS,
        }
    }
}

/// Sum over the clamped window `[i - r, i + r]` along `dim` (of length `n`), and the window counts.
fn box_sum_dim(x: &Tensor, dim: i64, r: i64, n: i64) -> Result<(Tensor, Tensor)> {
    let dev = x.device();
    let c = x.f_cumsum(dim, None::<Kind>)?;
    let zero = c.narrow(dim, 0, 1).zeros_like();
    let c0 = Tensor::f_cat(&[zero, c], dim)?;
    let i = Tensor::arange(n, (Kind::Int64, dev));
    let hi = (&i + (r + 1)).clamp_max(n);
    let lo = (&i - r).clamp_min(0);
    let s = c0.f_index_select(dim, &hi)? - c0.f_index_select(dim, &lo)?;
    Ok((s, (hi - lo).to_kind(x.kind())))
}

/// Box mean over the clamped `(2 radius + 1)^2` window (He et al.'s `boxfilter(x) / N`):
/// `x` `(B, C, H, W)` -> `(B, C, H, W)`. Cumulative sums along H then W, accumulated in `f64`
/// for `f32` input (O(1) per pixel for any radius).
pub fn box_filter(x: &Tensor, radius: usize) -> Result<Tensor> {
    let [_, _, h, w] = dims4("x", x, None)?;
    let r = radius as i64;
    // Cumulative sums lose precision with the running total: accumulate single precision in double.
    let wide = if x.kind() == Kind::Float {
        x.to_kind(Kind::Double)
    } else {
        x.shallow_clone()
    };
    let (sy, ny) = box_sum_dim(&wide, 2, r, h)?;
    let (s, nx) = box_sum_dim(&sy, 3, r, w)?;
    let count = ny.view([1, 1, h, 1]) * nx.view([1, 1, 1, w]);
    Ok((s / count).to_kind(x.kind()))
}

/// Errors unless the guided filter's regulariser `eps` is finite and `> 0`.
pub(crate) fn check_eps(eps: f32) -> Result<()> {
    if eps.is_finite() && eps > 0.0 {
        Ok(())
    } else {
        Err(HazeError::InvalidParam {
            name: "eps",
            value: f64::from(eps),
            reason: "must be finite and > 0",
        })
    }
}

/// Guided filter of `src` `(B, C, H, W)` with `guide` `(B, 1, H, W)` (gray) or `(B, 3, H, W)`
/// (colour); every mean over the clamped `(2 radius + 1)^2` window:
/// gray: `a = cov(I, p) / (var(I) + eps)`, `b = mean(p) - a mean(I)`, `q = mean(a) I + mean(b)`;
/// colour: `a = (Sigma + eps U)^-1 cov(I, p)` with the 3x3 guide covariance `Sigma` (closed-form
/// inverse), `b = mean(p) - a . mean(I)`, `q = mean(a) . I + mean(b)`.
/// Each channel of `src` is filtered independently. Returns `(B, C, H, W)`.
pub fn guided_filter(guide: &Tensor, src: &Tensor, params: GuidedFilter) -> Result<Tensor> {
    let [b, cg, h, w] = dims4("guide", guide, None)?;
    let [bs, _, hs, ws] = dims4("src", src, None)?;
    if cg != 1 && cg != 3 {
        return Err(HazeError::Shape {
            arg: "guide",
            expected: "(B, 1, H, W) or (B, 3, H, W)".into(),
            got: guide.size(),
        });
    }
    if (bs, hs, ws) != (b, h, w) {
        return Err(HazeError::Shape {
            arg: "src",
            expected: format!("({b}, C, {h}, {w})"),
            got: src.size(),
        });
    }
    same_device("src", src, guide.device())?;
    check_eps(params.eps)?;
    let r = params.radius;
    let eps = f64::from(params.eps);
    let bf = |t: &Tensor| box_filter(t, r);
    let mean_p = bf(src)?;
    if cg == 1 {
        let mean_i = bf(guide)?;
        let var = bf(&(guide * guide))? - &mean_i * &mean_i;
        let cov = bf(&(guide * src))? - &mean_i * &mean_p;
        let a = cov / (var + eps);
        let bb = &mean_p - &a * &mean_i;
        return Ok(bf(&a)? * guide + bf(&bb)?);
    }
    let ch = |c: i64| guide.narrow(1, c, 1);
    let (ir, ig, ib) = (ch(0), ch(1), ch(2));
    let (mr, mg, mb) = (bf(&ir)?, bf(&ig)?, bf(&ib)?);
    let s_rr = bf(&(&ir * &ir))? - &mr * &mr + eps;
    let s_rg = bf(&(&ir * &ig))? - &mr * &mg;
    let s_rb = bf(&(&ir * &ib))? - &mr * &mb;
    let s_gg = bf(&(&ig * &ig))? - &mg * &mg + eps;
    let s_gb = bf(&(&ig * &ib))? - &mg * &mb;
    let s_bb = bf(&(&ib * &ib))? - &mb * &mb + eps;
    let i_rr = &s_gg * &s_bb - &s_gb * &s_gb;
    let i_rg = &s_gb * &s_rb - &s_rg * &s_bb;
    let i_rb = &s_rg * &s_gb - &s_gg * &s_rb;
    let i_gg = &s_rr * &s_bb - &s_rb * &s_rb;
    let i_gb = &s_rb * &s_rg - &s_rr * &s_gb;
    let i_bb = &s_rr * &s_gg - &s_rg * &s_rg;
    let det = &s_rr * &i_rr + &s_rg * &i_rg + &s_rb * &i_rb;
    let cr = bf(&(&ir * src))? - &mr * &mean_p;
    let cgg = bf(&(&ig * src))? - &mg * &mean_p;
    let cb = bf(&(&ib * src))? - &mb * &mean_p;
    let ar = (&i_rr * &cr + &i_rg * &cgg + &i_rb * &cb) / &det;
    let ag = (&i_rg * &cr + &i_gg * &cgg + &i_gb * &cb) / &det;
    let ab = (&i_rb * &cr + &i_gb * &cgg + &i_bb * &cb) / &det;
    let bb = &mean_p - &ar * &mr - &ag * &mg - &ab * &mb;
    Ok(bf(&ar)? * &ir + bf(&ag)? * &ig + bf(&ab)? * &ib + bf(&bb)?)
}
