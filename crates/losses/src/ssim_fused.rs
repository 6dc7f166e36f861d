//! A fused, one-pass CPU SSIM dissimilarity (rayon over image rows), for gradient-free use.

use crate::ssim::{SSIM_C1, SSIM_C2, SSIM_WINDOW};
use crate::{LossError, check};
use rayon::prelude::*;
use tch::{Device, Kind, Tensor};

/// Number of pixels in one SSIM window, `SSIM_WINDOW^2` (the box filter divides by it).
const WINDOW_AREA: f32 = (SSIM_WINDOW * SSIM_WINDOW) as f32;

/// Per-pixel SSIM dissimilarity `clamp((1 - SSIM(x, y)) / 2, 0, 1)`, exactly the quantity of
/// [`crate::ssim_dissimilarity`] (3x3 box windows, reflection padding, `C1`, `C2`), computed in one
/// pass per image row with rayon instead of a composition of libtorch ops:
///
/// `SSIM = ((2 mu_x mu_y + C1)(2 sigma_xy + C2)) / ((mu_x^2 + mu_y^2 + C1)(sigma_x^2 + sigma_y^2 + C2))`.
///
/// For evaluation and other gradient-free uses: the result carries **no gradient** (use
/// [`crate::ssim_dissimilarity`] in training). `x` and `y` are (B, C, H, W) `f32` CPU tensors with
/// H, W at least 2, same shape; returns (B, C, H, W) `f32`. Agrees with the libtorch version to f32
/// rounding (both within 5e-5 of an f64 computation; tested).
pub fn ssim_dissimilarity_fused_cpu(x: &Tensor, y: &Tensor) -> Result<Tensor, LossError> {
    const F: &str = "ssim_dissimilarity_fused_cpu";
    let [b, c, h, w] = check::image(F, "x", x, 2, 2)?;
    check::same(F, "y", y, "x", x)?;
    if x.device() != Device::Cpu {
        return Err(LossError::Device {
            function: F,
            arg: "x",
            reference: "the CPU",
            got: x.device(),
            expected: Device::Cpu,
        });
    }
    if x.kind() != Kind::Float {
        return Err(LossError::Kind {
            function: F,
            arg: "x",
            got: x.kind(),
            expected: "Float (f32)".to_string(),
        });
    }
    let read = |t: &Tensor| {
        Vec::<f32>::try_from(t.detach().contiguous().view([-1])).map_err(|source| {
            LossError::Torch {
                function: F,
                source,
            }
        })
    };
    let (xs, ys) = (read(x)?, read(y)?);
    let (hu, wu) = (to_usize(h), to_usize(w));
    let mut out = vec![0.0f32; xs.len()];
    out.par_chunks_mut(wu).enumerate().for_each_init(
        || Sums::new(wu),
        |sums, (row, out_row)| {
            let (plane, v) = (row / hu, row % hu);
            let base = plane * hu * wu;
            let rows = [reflect(v as isize - 1, hu), v, reflect(v as isize + 1, hu)];
            sums.vertical(&xs, &ys, base, wu, rows);
            sums.finish(out_row);
        },
    );
    Ok(Tensor::from_slice(&out).view([b, c, h, w]))
}

/// Tensor sizes checked positive by `check::image`: the conversion is exact.
fn to_usize(n: i64) -> usize {
    usize::try_from(n).unwrap_or(0)
}

/// Reflection padding by one pixel (`-1 -> 1`, `n -> n - 2`), as `reflection_pad2d`.
fn reflect(i: isize, n: usize) -> usize {
    if i < 0 {
        1
    } else if i as usize >= n {
        n - 2
    } else {
        i as usize
    }
}

/// Column sums over the three window rows of x, y, x^2, y^2, x y, for one output row.
struct Sums {
    x: Vec<f32>,
    y: Vec<f32>,
    xx: Vec<f32>,
    yy: Vec<f32>,
    xy: Vec<f32>,
}

impl Sums {
    fn new(w: usize) -> Self {
        Self {
            x: vec![0.0; w],
            y: vec![0.0; w],
            xx: vec![0.0; w],
            yy: vec![0.0; w],
            xy: vec![0.0; w],
        }
    }

    fn vertical(&mut self, xs: &[f32], ys: &[f32], base: usize, w: usize, rows: [usize; 3]) {
        let r = rows.map(|r| base + r * w);
        let (x0, x1, x2) = (
            &xs[r[0]..r[0] + w],
            &xs[r[1]..r[1] + w],
            &xs[r[2]..r[2] + w],
        );
        let (y0, y1, y2) = (
            &ys[r[0]..r[0] + w],
            &ys[r[1]..r[1] + w],
            &ys[r[2]..r[2] + w],
        );
        for u in 0..w {
            let (a0, a1, a2) = (x0[u], x1[u], x2[u]);
            let (b0, b1, b2) = (y0[u], y1[u], y2[u]);
            self.x[u] = a0 + a1 + a2;
            self.y[u] = b0 + b1 + b2;
            self.xx[u] = a0 * a0 + a1 * a1 + a2 * a2;
            self.yy[u] = b0 * b0 + b1 * b1 + b2 * b2;
            self.xy[u] = a0 * b0 + a1 * b1 + a2 * b2;
        }
    }

    fn finish(&self, out: &mut [f32]) {
        let w = out.len();
        let (c1, c2) = (SSIM_C1 as f32, SSIM_C2 as f32);
        let box3 = |s: &[f32], u: usize| {
            let l = reflect(u as isize - 1, w);
            let r = reflect(u as isize + 1, w);
            (s[l] + s[u] + s[r]) / WINDOW_AREA
        };
        for (u, o) in out.iter_mut().enumerate() {
            let mx = box3(&self.x, u);
            let my = box3(&self.y, u);
            let sx = box3(&self.xx, u) - mx * mx;
            let sy = box3(&self.yy, u) - my * my;
            let sxy = box3(&self.xy, u) - mx * my;
            let ssim = ((2.0 * mx * my + c1) * (2.0 * sxy + c2))
                / ((mx * mx + my * my + c1) * (sx + sy + c2));
            *o = ((1.0 - ssim) * 0.5).clamp(0.0, 1.0);
        }
    }
}
