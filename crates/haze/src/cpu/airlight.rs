//! Airlight estimation on the CPU from the dark channel.

use super::dark::dark_channel;
use crate::airlight::{AirlightMethod, airlight_candidate_count};
use crate::error::Result;
use crate::image::PlanarRgb;

/// Histogram bins used to find the brightest dark-channel pixels in O(N).
const SELECT_BINS: usize = 4096;

/// Histogram threshold over `idx` (raster-ordered indices into `key`): returns the indices whose
/// bin lies strictly above the cut (raster order) and those in the cut bin (raster order), where the
/// cut bin is the highest bin at which the count from the top reaches `need`.
fn split_top(
    key: &[f32],
    idx: impl Iterator<Item = usize> + Clone,
    need: usize,
    lo: f32,
    hi: f32,
) -> (Vec<usize>, Vec<usize>) {
    let scale = (SELECT_BINS as f32 - 1.0) / (hi - lo);
    let bin = |v: f32| -> usize { (((v - lo) * scale) as usize).min(SELECT_BINS - 1) };
    let mut hist = vec![0usize; SELECT_BINS];
    for i in idx.clone() {
        hist[bin(key[i])] += 1;
    }
    let mut cum = 0;
    let mut cut = 0;
    for b in (0..SELECT_BINS).rev() {
        cum += hist[b];
        if cum >= need {
            cut = b;
            break;
        }
    }
    let (mut sure, mut border) = (Vec::new(), Vec::new());
    for i in idx {
        let b = bin(key[i]);
        if b > cut {
            sure.push(i);
        } else if b == cut {
            border.push(i);
        }
    }
    (sure, border)
}

/// Minimum and maximum of a slice, with 8 independent lanes (vectorisable).
fn min_max(v: &[f32]) -> (f32, f32) {
    const LANES: usize = 8;
    let mut lo = [f32::INFINITY; LANES];
    let mut hi = [f32::NEG_INFINITY; LANES];
    let chunks = v.chunks_exact(LANES);
    let rest = chunks.remainder();
    for c in chunks {
        for l in 0..LANES {
            lo[l] = lo[l].min(c[l]);
            hi[l] = hi[l].max(c[l]);
        }
    }
    let mut out = (f32::INFINITY, f32::NEG_INFINITY);
    for l in 0..LANES {
        out = (out.0.min(lo[l]), out.1.max(hi[l]));
    }
    rest.iter().fold(out, |(a, b), &x| (a.min(x), b.max(x)))
}

/// Indices of the `n` pixels with the largest `key`, ordered by (key descending, index ascending).
///
/// Same order as a stable descending sort of the whole map (which the tensor version uses), found
/// in O(N) with histograms refined over the bin that holds the cut (so that large plateaus of
/// equal values, such as a uniform sky, cost no sorting).
pub(crate) fn top_n_indices(key: &[f32], n: usize) -> Vec<usize> {
    let n = n.min(key.len());
    if n == 0 {
        return Vec::new();
    }
    top_n_heap(key, n).unwrap_or_else(|| top_n_histogram(key, n))
}

/// A candidate in [`top_n_heap`]'s heap, ordered so that the heap's root is the *worst* one
/// (smallest key, then largest index).
#[derive(Clone, Copy)]
struct Cand {
    key: f32,
    idx: usize,
}

impl PartialEq for Cand {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == std::cmp::Ordering::Equal
    }
}
impl Eq for Cand {}
impl PartialOrd for Cand {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Cand {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.key.total_cmp(&self.key).then(self.idx.cmp(&o.idx))
    }
}

/// Replacements allowed per kept candidate before [`top_n_heap`] gives up for the histogram.
const HEAP_BUDGET: usize = 8;

/// One pass with a bounded heap of the `n` best so far: a pixel enters only when its key is
/// strictly larger than the worst kept one (an equal key has a larger index, so it ranks below),
/// which is one comparison per pixel for most images. Gives up (`None`) when keys keep rising in
/// raster order and the replacements exceed `HEAP_BUDGET * n`.
fn top_n_heap(key: &[f32], n: usize) -> Option<Vec<usize>> {
    let mut heap: std::collections::BinaryHeap<Cand> = key[..n]
        .iter()
        .enumerate()
        .map(|(idx, &key)| Cand { key, idx })
        .collect();
    let mut worst = heap.peek()?.key;
    let mut budget = HEAP_BUDGET * n;
    for (i, &k) in key.iter().enumerate().skip(n) {
        if k.total_cmp(&worst).is_gt() {
            budget = budget.checked_sub(1)?;
            if let Some(mut root) = heap.peek_mut() {
                *root = Cand { key: k, idx: i };
            }
            worst = heap.peek()?.key;
        }
    }
    let mut out: Vec<Cand> = heap.into_vec();
    out.sort(); // best first: `Cand`'s order ranks larger keys, then smaller indices, first
    Some(out.into_iter().map(|c| c.idx).collect())
}

/// The histogram path of [`top_n_indices`], O(N) whatever the order of the keys.
fn top_n_histogram(key: &[f32], n: usize) -> Vec<usize> {
    let by_key = |a: &usize, b: &usize| key[*b].total_cmp(&key[*a]).then(a.cmp(b));
    let range = |idx: &[usize]| {
        idx.iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &i| {
                (lo.min(key[i]), hi.max(key[i]))
            })
    };
    let mut chosen: Vec<usize> = Vec::with_capacity(n);
    let (lo, hi) = min_max(key);
    let mut set: Vec<usize> = if lo < hi && (hi - lo).is_finite() {
        let (sure, border) = split_top(key, 0..key.len(), n, lo, hi);
        chosen.extend(sure);
        border
    } else {
        (0..key.len()).collect()
    };
    const SMALL: usize = 64;
    loop {
        let need = n - chosen.len();
        if need == 0 {
            break;
        }
        let (lo, hi) = range(&set);
        if set.len() <= SMALL || !(lo < hi && (hi - lo).is_finite()) {
            if lo == hi {
                // a plateau of equal values: raster order decides
                chosen.extend(set.iter().take(need));
            } else {
                set.sort_by(by_key);
                chosen.extend(set.iter().take(need));
            }
            break;
        }
        let (sure, border) = split_top(key, set.iter().copied(), need, lo, hi);
        chosen.extend(sure);
        set = border;
    }
    chosen.sort_by(by_key);
    chosen
}

/// Airlight `A = [r, g, b]` of an image from its dark channel (`patch x patch`, odd):
/// the candidates are the brightest [`crate::AIRLIGHT_TOP_FRACTION`] of the dark channel's pixels
/// (at least one; ties broken by raster order); [`AirlightMethod::He`] returns the candidate of
/// largest gray value (He et al.), [`AirlightMethod::Median`] makes the count odd and returns the
/// candidate of median gray value (Foggy Cityscapes). Gray = BT.601 luma.
pub fn estimate_airlight(
    image: &PlanarRgb,
    method: AirlightMethod,
    patch: usize,
) -> Result<[f32; 3]> {
    let dark = dark_channel(image, patch)?;
    let n = airlight_candidate_count(image.pixels(), method);
    let cands = top_n_indices(dark.data(), n);
    let n_px = image.pixels();
    let d = image.data();
    // gray value of the candidates only (same formula and order as `PlanarRgb::gray`)
    let gray = |i: usize| {
        crate::LUMA_R * d[i] + crate::LUMA_G * d[n_px + i] + crate::LUMA_B * d[2 * n_px + i]
    };
    let mut order: Vec<(usize, f32)> = cands.iter().map(|&i| (i, gray(i))).collect();
    // stable sorts of the candidates (already in dark-channel order) by gray value
    let pick = match method {
        AirlightMethod::He => {
            order.sort_by(|a, b| b.1.total_cmp(&a.1));
            order[0].0
        }
        AirlightMethod::Median => {
            order.sort_by(|a, b| a.1.total_cmp(&b.1));
            order[(order.len() - 1) / 2].0
        }
    };
    Ok([d[pick], d[n_px + pick], d[2 * n_px + pick]])
}
