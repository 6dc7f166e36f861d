//! O(1)-per-pixel separable filters on row-major `f32` buffers: min / max over a square window
//! (van Herk / Gil-Werman) and the box mean (running sums).
//!
//! Windows are `(2r + 1) x (2r + 1)` and clamped at the borders: a border pixel's window holds only
//! the pixels inside the image (min/max pad with +inf/-inf; the box mean divides by the count of
//! pixels inside).

use crate::error::{HazeError, Result};
use crate::image::Plane;

/// Streaming vertical van Herk / Gil-Werman extreme over a clamped window of `k = 2r + 1` lines.
///
/// `fill(y, buf)` writes source row `y` (of `h`) into `buf` (length `w`); `on_row(i, row)` receives
/// output row `i` (in order), the extreme of source rows `[i - r, i + r]` inside the image.
/// Works block by block with three `k x w` buffers (cache resident), vectorised across the row.
pub(crate) fn van_herk_vertical<const MAX: bool>(
    w: usize,
    h: usize,
    r: usize,
    mut fill: impl FnMut(usize, &mut [f32]),
    mut on_row: impl FnMut(usize, &[f32]),
) {
    let ident = if MAX {
        f32::NEG_INFINITY
    } else {
        f32::INFINITY
    };
    let op = |a: f32, b: f32| if MAX { a.max(b) } else { a.min(b) };
    let k = 2 * r + 1;
    let m = (h + 2 * r).div_ceil(k) * k;
    let blocks = m / k;
    let mut g = vec![ident; k * w];
    let mut hc = vec![ident; k * w];
    let mut hp = vec![ident; k * w];
    let mut line = vec![ident; w];
    let mut out = vec![ident; w];
    for b in 0..=blocks {
        // block b: padded lines b*k .. b*k + k (identity beyond the padded range)
        for t in 0..k {
            let j = b * k + t;
            if j >= r && j - r < h && b < blocks {
                fill(j - r, &mut line);
            } else {
                line.iter_mut().for_each(|v| *v = ident);
            }
            let (before, cur) = g.split_at_mut(t * w);
            let cur = &mut cur[..w];
            if t == 0 {
                cur.copy_from_slice(&line);
            } else {
                let prev = &before[(t - 1) * w..];
                for ((c, &a), &l) in cur.iter_mut().zip(prev).zip(&line) {
                    *c = op(a, l);
                }
            }
            // keep the raw line in hc for the backward pass
            hc[t * w..(t + 1) * w].copy_from_slice(&line);
        }
        for t in (0..k - 1).rev() {
            let (cur, next) = hc.split_at_mut((t + 1) * w);
            let cur = &mut cur[t * w..];
            for (c, &nx) in cur.iter_mut().zip(&next[..w]) {
                *c = op(*c, nx);
            }
        }
        if b > 0 {
            // output rows of block b - 1: i = (b-1) k + t, out = op(h_prev[t], g_cur[t - 1]) (t > 0)
            for t in 0..k {
                let i = (b - 1) * k + t;
                if i >= h {
                    break;
                }
                if t == 0 {
                    on_row(i, &hp[..w]);
                } else {
                    for ((o, &a), &bb) in out
                        .iter_mut()
                        .zip(&hp[t * w..(t + 1) * w])
                        .zip(&g[(t - 1) * w..t * w])
                    {
                        *o = op(a, bb);
                    }
                    on_row(i, &out);
                }
            }
        }
        std::mem::swap(&mut hp, &mut hc);
    }
}

/// 1-D van Herk / Gil-Werman extreme over the clamped window `[x - r, x + r]` of one line: prefix
/// and suffix extremes within blocks of `2r + 1`, then one comparison per pixel (3 per pixel in
/// all, for any `r`). `bufs` are scratch buffers reused across lines.
fn sliding_extreme_1d<const MAX: bool>(
    src: &[f32],
    r: usize,
    bufs: &mut [Vec<f32>; 3],
    out: &mut [f32],
) {
    let ident = if MAX {
        f32::NEG_INFINITY
    } else {
        f32::INFINITY
    };
    let op = |a: f32, b: f32| if MAX { a.max(b) } else { a.min(b) };
    let n = src.len();
    let k = 2 * r + 1;
    let m = (n + 2 * r).div_ceil(k) * k;
    let [pad, g, h] = bufs;
    pad.clear();
    pad.resize(m, ident);
    pad[r..r + n].copy_from_slice(src);
    g.resize(m, ident);
    h.resize(m, ident);
    for ((pb, gb), hb) in pad
        .chunks_exact(k)
        .zip(g.chunks_exact_mut(k))
        .zip(h.chunks_exact_mut(k))
    {
        let mut acc = ident;
        for (gv, &pv) in gb.iter_mut().zip(pb) {
            acc = op(acc, pv);
            *gv = acc;
        }
        let mut acc = ident;
        for (hv, &pv) in hb.iter_mut().zip(pb).rev() {
            acc = op(acc, pv);
            *hv = acc;
        }
    }
    for ((o, &a), &b) in out.iter_mut().zip(&h[..n]).zip(&g[k - 1..k - 1 + n]) {
        *o = op(a, b);
    }
}

/// Rows processed together by [`HorizontalPass`] (one SSE vector of `f32`).
const LANES: usize = 4;

/// The horizontal van Herk pass over whole rows of a plane, four rows at a time: the four rows are
/// interleaved so that each prefix/suffix step is one 4-wide vector operation (the serial chain of
/// the 1-D algorithm then serves four rows at once); O(1) per pixel (3 comparisons).
pub(crate) struct HorizontalPass {
    pad: Vec<[f32; LANES]>,
    g: Vec<[f32; LANES]>,
    h: Vec<[f32; LANES]>,
    bufs: [Vec<f32>; 3],
}

impl HorizontalPass {
    pub(crate) fn new() -> Self {
        Self {
            pad: Vec::new(),
            g: Vec::new(),
            h: Vec::new(),
            bufs: [Vec::new(), Vec::new(), Vec::new()],
        }
    }

    /// Filters row `i` of `plane` (width `w`) in place once rows `i - 3 ..= i` are final, i.e.
    /// call it for every row in order, then [`HorizontalPass::finish`].
    pub(crate) fn row_done<const MAX: bool>(
        &mut self,
        plane: &mut [f32],
        w: usize,
        i: usize,
        r: usize,
    ) {
        if (i + 1) % LANES == 0 {
            self.four::<MAX>(plane, w, i + 1 - LANES, r);
        }
    }

    /// Filters the rows left over (fewer than four) at the end of a plane of `h` rows.
    pub(crate) fn finish<const MAX: bool>(
        &mut self,
        plane: &mut [f32],
        w: usize,
        h: usize,
        r: usize,
    ) {
        let mut tmp = vec![0.0f32; w];
        for y in (h / LANES) * LANES..h {
            let row = &mut plane[y * w..(y + 1) * w];
            sliding_extreme_1d::<MAX>(row, r, &mut self.bufs, &mut tmp);
            row.copy_from_slice(&tmp);
        }
    }

    fn four<const MAX: bool>(&mut self, plane: &mut [f32], w: usize, y0: usize, r: usize) {
        let ident = if MAX {
            f32::NEG_INFINITY
        } else {
            f32::INFINITY
        };
        let op = |a: [f32; LANES], b: [f32; LANES]| -> [f32; LANES] {
            std::array::from_fn(|l| if MAX { a[l].max(b[l]) } else { a[l].min(b[l]) })
        };
        let k = 2 * r + 1;
        let m = (w + 2 * r).div_ceil(k) * k;
        self.pad.clear();
        self.pad.resize(m, [ident; LANES]);
        for l in 0..LANES {
            let row = &plane[(y0 + l) * w..(y0 + l + 1) * w];
            for (p, &v) in self.pad[r..r + w].iter_mut().zip(row) {
                p[l] = v;
            }
        }
        self.g.resize(m, [ident; LANES]);
        self.h.resize(m, [ident; LANES]);
        for ((pb, gb), hb) in self
            .pad
            .chunks_exact(k)
            .zip(self.g.chunks_exact_mut(k))
            .zip(self.h.chunks_exact_mut(k))
        {
            let mut acc = [ident; LANES];
            for (gv, &pv) in gb.iter_mut().zip(pb) {
                acc = op(acc, pv);
                *gv = acc;
            }
            let mut acc = [ident; LANES];
            for (hv, &pv) in hb.iter_mut().zip(pb).rev() {
                acc = op(acc, pv);
                *hv = acc;
            }
        }
        for l in 0..LANES {
            let row = &mut plane[(y0 + l) * w..(y0 + l + 1) * w];
            for ((o, a), b) in row
                .iter_mut()
                .zip(&self.h[..w])
                .zip(&self.g[k - 1..k - 1 + w])
            {
                *o = if MAX { a[l].max(b[l]) } else { a[l].min(b[l]) };
            }
        }
    }
}

fn extreme_filter<const MAX: bool>(src: &Plane, radius: usize) -> Plane {
    let (w, hgt) = (src.width(), src.height());
    let d = src.data();
    let mut out = vec![0.0f32; w * hgt];
    let mut hp = HorizontalPass::new();
    van_herk_vertical::<MAX>(
        w,
        hgt,
        radius,
        |y, buf| buf.copy_from_slice(&d[y * w..(y + 1) * w]),
        |i, row| {
            out[i * w..(i + 1) * w].copy_from_slice(row);
            hp.row_done::<MAX>(&mut out, w, i, radius);
        },
    );
    hp.finish::<MAX>(&mut out, w, hgt, radius);
    Plane::from_parts(w, hgt, out)
}

/// Minimum over the clamped `(2 radius + 1)^2` window of every pixel, O(1) per pixel
/// (van Herk / Gil-Werman, separable: columns then rows).
pub fn min_filter(src: &Plane, radius: usize) -> Plane {
    extreme_filter::<false>(src, radius)
}

/// Maximum over the clamped `(2 radius + 1)^2` window of every pixel, O(1) per pixel
/// (grey-scale dilation with a full square kernel).
pub fn max_filter(src: &Plane, radius: usize) -> Plane {
    extreme_filter::<true>(src, radius)
}

/// Number of lines inside the clamped window `[i - r, i + r]` of a line of length `n`, inverted.
fn inv_counts(n: usize, r: usize) -> Vec<f32> {
    (0..n)
        .map(|i| {
            let lo = i.saturating_sub(r);
            let hi = (i + r).min(n - 1);
            1.0 / (hi - lo + 1) as f32
        })
        .collect()
}

/// One input of [`box_rows`]: a plane, or the product of two planes computed on the fly.
#[derive(Clone, Copy)]
pub(crate) enum Src<'a> {
    /// A row-major plane.
    One(&'a [f32]),
    /// The element-wise product of two row-major planes.
    Prod(&'a [f32], &'a [f32]),
}

impl Src<'_> {
    /// `acc += row y` (or `-=` when `sub`), vectorised across the row.
    #[inline(always)]
    fn accumulate(&self, acc: &mut [f32], y: usize, w: usize, sub: bool) {
        let range = y * w..(y + 1) * w;
        match *self {
            Src::One(a) => {
                let a = &a[range];
                if sub {
                    acc.iter_mut().zip(a).for_each(|(s, &v)| *s -= v);
                } else {
                    acc.iter_mut().zip(a).for_each(|(s, &v)| *s += v);
                }
            }
            Src::Prod(a, b) => {
                let (a, b) = (&a[range.clone()], &b[range]);
                if sub {
                    acc.iter_mut()
                        .zip(a)
                        .zip(b)
                        .for_each(|((s, &x), &y)| *s -= x * y);
                } else {
                    acc.iter_mut()
                        .zip(a)
                        .zip(b)
                        .for_each(|((s, &x), &y)| *s += x * y);
                }
            }
        }
    }
}

/// Streams the box means of `K` same-size inputs row by row: for each output row `y` (in order)
/// `on_row(y, means)` receives the `K` rows of means over the clamped `(2r+1)^2` window.
///
/// O(1) per pixel: vertical running sums (vectorised across the row) in zero-padded row buffers,
/// then horizontal running sums with the `K` inputs interleaved (independent chains), so the
/// `K` mean planes are never stored.
#[allow(clippy::needless_range_loop)] // interleaved chains over k: indexing is the point
pub(crate) fn box_rows<const K: usize>(
    srcs: &[Src<'_>; K],
    w: usize,
    h: usize,
    r: usize,
    mut on_row: impl FnMut(usize, &[Vec<f32>; K]),
) {
    let inv_y = inv_counts(h, r);
    let inv_x = inv_counts(w, r);
    let span = 2 * r + 1;
    // vpad[k][r + 1 + x] = vertical window sum at column x; zeros at both ends
    let mut vpad: [Vec<f32>; K] = std::array::from_fn(|_| vec![0.0f32; w + 2 * r + 2]);
    let mut out: [Vec<f32>; K] = std::array::from_fn(|_| vec![0.0f32; w]);
    for (src, v) in srcs.iter().zip(vpad.iter_mut()) {
        for yy in 0..=r.min(h - 1) {
            src.accumulate(&mut v[r + 1..r + 1 + w], yy, w, false);
        }
    }
    let mut s = [0.0f32; K];
    for y in 0..h {
        for k in 0..K {
            s[k] = vpad[k][..span].iter().sum();
        }
        let iy = inv_y[y];
        {
            // slices of exactly `w` values: the indexing below needs no bounds checks
            let incoming: [&[f32]; K] = std::array::from_fn(|k| &vpad[k][span..span + w]);
            let outgoing: [&[f32]; K] = std::array::from_fn(|k| &vpad[k][..w]);
            let outs: [&mut [f32]; K] = out.each_mut().map(|o| &mut o[..w]);
            let inv_x = &inv_x[..w];
            for x in 0..w {
                let sc = inv_x[x] * iy;
                for k in 0..K {
                    s[k] += incoming[k][x] - outgoing[k][x];
                    outs[k][x] = s[k] * sc;
                }
            }
        }
        on_row(y, &out);
        for (src, v) in srcs.iter().zip(vpad.iter_mut()) {
            let acc = &mut v[r + 1..r + 1 + w];
            if y + r + 1 < h {
                src.accumulate(acc, y + r + 1, w, false);
            }
            if y >= r {
                src.accumulate(acc, y - r, w, true);
            }
        }
    }
}

/// Box mean over the clamped `(2 radius + 1)^2` window of every pixel (He et al.'s `boxfilter / N`),
/// O(1) per pixel with running sums.
pub fn box_mean(src: &Plane, radius: usize) -> Plane {
    let (w, h) = (src.width(), src.height());
    let mut data = vec![0.0f32; w * h];
    box_rows(&[Src::One(src.data())], w, h, radius, |y, m| {
        data[y * w..(y + 1) * w].copy_from_slice(&m[0])
    });
    Plane::from_parts(w, h, data)
}

/// Checks that a patch size is odd and positive, returning its radius `(patch - 1) / 2`.
pub(crate) fn patch_radius(name: &'static str, patch: usize) -> Result<usize> {
    if patch == 0 || patch % 2 == 0 {
        return Err(HazeError::InvalidParam {
            name,
            value: patch as f64,
            reason: "must be odd and positive",
        });
    }
    Ok(patch / 2)
}
