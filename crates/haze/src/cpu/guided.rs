//! Guided filter on the CPU (He, Sun, Tang, ECCV 2010 / TPAMI 2013), O(1) per pixel with box means.

use super::filters::{Src, box_rows};
use crate::error::Result;
use crate::guided::check_eps;
use crate::image::{PlanarRgb, Plane};

/// Runs a row-streaming filter and gathers its `h` rows of `w` values into one plane.
fn collect_rows(
    w: usize,
    h: usize,
    stream: impl FnOnce(&mut dyn FnMut(usize, &[f32])) -> Result<()>,
) -> Result<Plane> {
    let mut q = vec![0.0f32; w * h];
    stream(&mut |y, row| q[y * w..(y + 1) * w].copy_from_slice(row))?;
    Ok(Plane::from_parts(w, h, q))
}

/// Guided filter with a gray guide `I`:
/// `a = cov(I, p) / (var(I) + eps)`, `b = mean(p) - a mean(I)`, `q = mean(a) I + mean(b)`,
/// every mean over the clamped `(2 radius + 1)^2` window. O(1) per pixel, 6 streamed box means.
pub fn guided_filter_gray(guide: &Plane, src: &Plane, radius: usize, eps: f32) -> Result<Plane> {
    collect_rows(guide.width(), guide.height(), |on_row| {
        guided_gray_rows(guide, src, radius, eps, on_row)
    })
}

/// [`guided_filter_gray`] streamed: `on_row(y, q_row)` receives each output row in order.
pub(crate) fn guided_gray_rows(
    guide: &Plane,
    src: &Plane,
    radius: usize,
    eps: f32,
    mut on_row: impl FnMut(usize, &[f32]),
) -> Result<()> {
    check_eps(eps)?;
    let (w, h) = (guide.width(), guide.height());
    src.check_same_size("src", w, h)?;
    let gi = guide.data();
    let p = src.data();
    let n = w * h;
    let mut a = vec![0.0f32; n];
    let mut b = vec![0.0f32; n];
    box_rows(
        &[
            Src::One(gi),
            Src::One(p),
            Src::Prod(gi, gi),
            Src::Prod(gi, p),
        ],
        w,
        h,
        radius,
        |y, m| {
            let (ar, br) = (&mut a[y * w..(y + 1) * w], &mut b[y * w..(y + 1) * w]);
            for x in 0..w {
                let (mi, mp) = (m[0][x], m[1][x]);
                let var = m[2][x] - mi * mi;
                let cov = m[3][x] - mi * mp;
                let av = cov / (var + eps);
                ar[x] = av;
                br[x] = mp - av * mi;
            }
        },
    );
    let mut q = vec![0.0f32; w];
    box_rows(&[Src::One(&a), Src::One(&b)], w, h, radius, |y, m| {
        let ir = &gi[y * w..(y + 1) * w];
        for x in 0..w {
            q[x] = m[0][x] * ir[x] + m[1][x];
        }
        on_row(y, &q);
    });
    Ok(())
}

/// Guided filter with a colour guide `I` (3 channels): per window the 3x3 covariance `Sigma`,
/// `a = (Sigma + eps U)^-1 cov(I, p)` (a 3-vector), `b = mean(p) - a . mean(I)`,
/// `q = mean(a) . I + mean(b)`; the 3x3 inverse is the closed-form adjugate. O(1) per pixel,
/// 17 streamed box means.
pub fn guided_filter_color(
    guide: &PlanarRgb,
    src: &Plane,
    radius: usize,
    eps: f32,
) -> Result<Plane> {
    collect_rows(guide.width(), guide.height(), |on_row| {
        guided_color_rows(guide, src, radius, eps, on_row)
    })
}

/// [`guided_filter_color`] streamed: `on_row(y, q_row)` receives each output row in order.
pub(crate) fn guided_color_rows(
    guide: &PlanarRgb,
    src: &Plane,
    radius: usize,
    eps: f32,
    mut on_row: impl FnMut(usize, &[f32]),
) -> Result<()> {
    check_eps(eps)?;
    let (w, h) = (guide.width(), guide.height());
    src.check_same_size("src", w, h)?;
    let n = w * h;
    let (ir, ig, ib) = (guide.channel(0), guide.channel(1), guide.channel(2));
    let p = src.data();
    let mut ar = vec![0.0f32; n];
    let mut ag = vec![0.0f32; n];
    let mut ab = vec![0.0f32; n];
    let mut bb = vec![0.0f32; n];
    let srcs = [
        Src::One(ir),
        Src::One(ig),
        Src::One(ib),
        Src::One(p),
        Src::Prod(ir, p),
        Src::Prod(ig, p),
        Src::Prod(ib, p),
        Src::Prod(ir, ir),
        Src::Prod(ir, ig),
        Src::Prod(ir, ib),
        Src::Prod(ig, ig),
        Src::Prod(ig, ib),
        Src::Prod(ib, ib),
    ];
    box_rows(&srcs, w, h, radius, |y, m| {
        let rows = y * w..(y + 1) * w;
        let (o_r, o_g, o_b, o_c) = (
            &mut ar[rows.clone()],
            &mut ag[rows.clone()],
            &mut ab[rows.clone()],
            &mut bb[rows],
        );
        for x in 0..w {
            let (mr, mg, mb, mp) = (m[0][x], m[1][x], m[2][x], m[3][x]);
            let cr = m[4][x] - mr * mp;
            let cg = m[5][x] - mg * mp;
            let cb = m[6][x] - mb * mp;
            let s_rr = m[7][x] - mr * mr + eps;
            let s_rg = m[8][x] - mr * mg;
            let s_rb = m[9][x] - mr * mb;
            let s_gg = m[10][x] - mg * mg + eps;
            let s_gb = m[11][x] - mg * mb;
            let s_bb = m[12][x] - mb * mb + eps;
            let [a0, a1, a2] = solve_sym3([s_rr, s_rg, s_rb, s_gg, s_gb, s_bb], [cr, cg, cb]);
            o_r[x] = a0;
            o_g[x] = a1;
            o_b[x] = a2;
            o_c[x] = mp - a0 * mr - a1 * mg - a2 * mb;
        }
    });
    let mut q = vec![0.0f32; w];
    box_rows(
        &[Src::One(&ar), Src::One(&ag), Src::One(&ab), Src::One(&bb)],
        w,
        h,
        radius,
        |y, m| {
            let rows = y * w..(y + 1) * w;
            let (gr, gg, gb) = (&ir[rows.clone()], &ig[rows.clone()], &ib[rows]);
            for x in 0..w {
                q[x] = m[0][x] * gr[x] + m[1][x] * gg[x] + m[2][x] * gb[x] + m[3][x];
            }
            on_row(y, &q);
        },
    );
    Ok(())
}

/// Solves `S x = c` for a symmetric 3x3 `S = [rr rg rb; rg gg gb; rb gb bb]` with the adjugate.
#[inline(always)]
pub(crate) fn solve_sym3(s: [f32; 6], c: [f32; 3]) -> [f32; 3] {
    let [rr, rg, rb, gg, gb, bb] = s;
    let i_rr = gg * bb - gb * gb;
    let i_rg = gb * rb - rg * bb;
    let i_rb = rg * gb - gg * rb;
    let i_gg = rr * bb - rb * rb;
    let i_gb = rb * rg - rr * gb;
    let i_bb = rr * gg - rg * rg;
    let det = rr * i_rr + rg * i_rg + rb * i_rb;
    let inv = 1.0 / det;
    [
        (i_rr * c[0] + i_rg * c[1] + i_rb * c[2]) * inv,
        (i_rg * c[0] + i_gg * c[1] + i_gb * c[2]) * inv,
        (i_rb * c[0] + i_gb * c[1] + i_bb * c[2]) * inv,
    ]
}
