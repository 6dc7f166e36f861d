//! Dark channel prior on the CPU (He et al., CVPR 2009).

use super::filters::{HorizontalPass, patch_radius, van_herk_vertical};
use crate::error::Result;
use crate::image::{PlanarRgb, Plane};

/// Dark channel `dark(x) = min_{y in Omega(x)} min_c I_c(y)` over a clamped `patch x patch` window,
/// O(1) per pixel (van Herk / Gil-Werman min filter). `patch` must be odd (default [`crate::DCP_PATCH`]).
pub fn dark_channel(image: &PlanarRgb, patch: usize) -> Result<Plane> {
    let r = patch_radius("patch", patch)?;
    let (w, h) = (image.width(), image.height());
    let (cr, cg, cb) = (image.channel(0), image.channel(1), image.channel(2));
    let mut out = vec![0.0f32; w * h];
    let mut hp = HorizontalPass::new();
    // min over channels computed on the fly, streamed through the vertical then horizontal min filter
    van_herk_vertical::<false>(
        w,
        h,
        r,
        |y, buf| {
            let rows = y * w..(y + 1) * w;
            for (((o, &a), &b), &c) in buf
                .iter_mut()
                .zip(&cr[rows.clone()])
                .zip(&cg[rows.clone()])
                .zip(&cb[rows])
            {
                *o = a.min(b).min(c);
            }
        },
        |i, row| {
            out[i * w..(i + 1) * w].copy_from_slice(row);
            hp.row_done::<false>(&mut out, w, i, r);
        },
    );
    hp.finish::<false>(&mut out, w, h, r);
    Ok(Plane::from_parts(w, h, out))
}
