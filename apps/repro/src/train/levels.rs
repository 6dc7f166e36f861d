//! The pyramid of one batch (Eq. 13 is summed over every scale): each scale's frames, intrinsics,
//! disparities and explainability masks, built once per step and read by both halves of the cycle.

use anyhow::Result;
use tch::Tensor;

use fogvo_warp::PyramidGrid;

use super::config::TrainConfig;
use super::cycle::Batch;
use super::recipe::RecipeConfig;

/// One scale `s` of a batch of B snippets of L frames. "Loss size" is the size the image losses of
/// this scale are computed at: the scale's own `H/2^s x W/2^s` (SfMLearner's pyramid) or the input
/// size (`[recipe] full_resolution_scales`).
pub struct Level {
    /// Every frame at the loss size, (B, L, 3, h, w).
    frames: Tensor,
    /// Every frame at the depth head's own size, (B L, 3, h_n, w_n): smoothness and L_rec.
    pub native_frames: Tensor,
    /// Intrinsics in pixels of the loss size, (B, 3, 3).
    k: Tensor,
    /// Every frame's sigmoid disparity at the loss size, (B, L, 1, h, w).
    disp: Tensor,
    /// The depth head's own output, (B L, 1, h_n, w_n).
    pub disp_native: Tensor,
    /// The forward pose pass's explainability masks at the loss size, (B, L-1, h, w).
    masks: Option<Tensor>,
    /// The right camera's frames at the loss size, (B, L, 3, h, w), of a stereo batch.
    right: Option<Tensor>,
    /// `exp` of each snippet's mean learned depth level, (B, 1, 1, 1, 1) (`depth_unit = "learned"`).
    level_scale: Option<Tensor>,
}

impl Level {
    fn dims(&self) -> (i64, i64, i64, i64) {
        let s = self.frames.size();
        (s[0], s[1], s[3], s[4])
    }

    /// Frames `first..first + count` of every snippet, flattened: (B count, 3, h, w).
    pub fn frames(&self, first: i64, count: i64) -> Tensor {
        let (b, _, h, w) = self.dims();
        self.frames
            .narrow(1, first, count)
            .reshape([b * count, 3, h, w])
    }

    /// The right images of frames `first..first + count` (B count, 3, h, w), of a stereo batch.
    pub fn right_frames(&self, first: i64, count: i64) -> Option<Tensor> {
        let (b, _, h, w) = self.dims();
        self.right
            .as_ref()
            .map(|r| r.narrow(1, first, count).reshape([b * count, 3, h, w]))
    }

    /// The loss size `(h, w)` of this scale.
    pub fn size(&self) -> (i64, i64) {
        let (_, _, h, w) = self.dims();
        (h, w)
    }

    /// The explainability masks of pairs `first..first + count`: (B count, 1, h, w).
    pub fn masks(&self, first: i64, count: i64) -> Option<Tensor> {
        let (b, _, h, w) = self.dims();
        self.masks
            .as_ref()
            .map(|m| m.narrow(1, first, count).reshape([b * count, 1, h, w]))
    }

    /// The intrinsics repeated for `count` frames of each snippet: (B count, 3, 3).
    pub fn k(&self, count: i64) -> Tensor {
        let b = self.k.size()[0];
        self.k
            .unsqueeze(1)
            .expand([b, count, 3, 3], false)
            .reshape([b * count, 3, 3])
    }

    /// The depth the warps use for frames `first..first + count`: (B count, 1, h, w), in the unit
    /// `recipe.depth_unit` gives (a snippet unit is computed over all L frames of each snippet).
    pub fn depth(&self, first: i64, count: i64, recipe: &RecipeConfig) -> Result<Tensor> {
        let (b, l, h, w) = self.dims();
        let frames = |t: &Tensor| t.narrow(1, first, count).reshape([b * count, 1, h, w]);
        if let Some(fogvo_warp::MeanOver::Groups(_) | fogvo_warp::MeanOver::GroupsWindow { .. }) =
            recipe.mean_over(l as usize)
        {
            let depth = recipe
                .warp_depth(&self.disp.reshape([b * l, 1, h, w]), l)?
                .view([b, l, 1, h, w]);
            return Ok(frames(&match &self.level_scale {
                Some(scale) => depth * scale,
                None => depth,
            }));
        }
        recipe.warp_depth(&frames(&self.disp), l)
    }
}

/// A per-scale map (N, C, h_s, w_s) at the size its loss is computed at: upsampled to the input's
/// `h x w` on the pyramid's grid when `full_resolution` (monodepth2), else as it is.
fn at_loss_size(
    x: &Tensor,
    grid: PyramidGrid,
    full_resolution: bool,
    h: i64,
    w: i64,
) -> Result<Tensor> {
    Ok(if full_resolution {
        grid.upsample(x, h, w)?
    } else {
        x.shallow_clone()
    })
}

/// Builds every scale of `batch` from the depth module's `disparities` (scale 0..S-1, each
/// (B L, 1, h_s, w_s)), the learned depth `level` of every frame ((B L, 1), `depth_unit =
/// "learned"`) and the forward pose pass's `masks` (each (B, L-1, h_s, w_s); empty without
/// explainability masks). Each frame is downsampled once per scale (twice when the loss size is
/// the input's).
pub fn build(
    cfg: &TrainConfig,
    batch: &Batch,
    disparities: &[Tensor],
    level: Option<&Tensor>,
    masks: &[Tensor],
) -> Result<Vec<Level>> {
    let size = batch.frames.size();
    let (b, l, h, w) = (size[0], size[1], size[3], size[4]);
    let level_scale = level.map(|v| {
        v.view([b, l])
            .mean_dim(1, true, v.kind())
            .exp()
            .view([b, 1, 1, 1, 1])
    });
    let flat = batch.frames.reshape([b * l, 3, h, w]);
    let right_flat = batch
        .right_frames
        .as_ref()
        .map(|r| r.reshape([b * l, 3, h, w]));
    let grid = cfg.model.pyramid_grid.pyramid();
    let full = cfg.recipe.full_resolution_scales;
    let mut levels = Vec::with_capacity(disparities.len());
    for (s, disp_native) in disparities.iter().enumerate() {
        let disp = at_loss_size(disp_native, grid, full, h, w)?;
        let (h_s, w_s) = (disp.size()[2], disp.size()[3]);
        let (h_n, w_n) = (disp_native.size()[2], disp_native.size()[3]);
        let native_frames = grid.downsample(&flat, h_n, w_n)?;
        let frames = if (h_s, w_s) == (h_n, w_n) {
            native_frames.shallow_clone()
        } else {
            grid.downsample(&flat, h_s, w_s)?
        };
        let masks = masks
            .get(s)
            .map(|m| at_loss_size(m, grid, full, h, w))
            .transpose()?;
        let right = right_flat
            .as_ref()
            .map(|r| -> Result<Tensor> {
                // The left frames' operation (a same-size downsample is what scale 0 does to them).
                Ok(grid.downsample(r, h_s, w_s)?.view([b, l, 3, h_s, w_s]))
            })
            .transpose()?;
        levels.push(Level {
            frames: frames.view([b, l, 3, h_s, w_s]),
            native_frames,
            k: grid.intrinsics(&batch.k, h, w, h_s, w_s)?,
            disp: disp.view([b, l, 1, h_s, w_s]),
            disp_native: disp_native.shallow_clone(),
            masks,
            right,
            level_scale: level_scale.as_ref().map(|s| s.shallow_clone()),
        });
    }
    Ok(levels)
}
