//! The disparity-to-depth map of the depth network's sigmoid output.

use tch::Tensor;

use crate::error::{Result, WarpError};

/// Smallest depth the network can express, metres (DESIGN.md: `min_d`).
pub const MIN_DEPTH: f64 = 0.1;
/// Largest depth the network can express, metres (DESIGN.md: `max_d`).
pub const MAX_DEPTH: f64 = 100.0;

fn check_range(min_depth: f64, max_depth: f64) -> Result<()> {
    if !(min_depth.is_finite() && min_depth > 0.0) {
        return Err(WarpError::InvalidValue {
            arg: "min_depth",
            value: min_depth,
            reason: "must be finite and positive",
        });
    }
    if !(max_depth.is_finite() && max_depth > min_depth) {
        return Err(WarpError::InvalidValue {
            arg: "max_depth",
            value: max_depth,
            reason: "must be finite and greater than min_depth",
        });
    }
    Ok(())
}

/// Maps a sigmoid disparity `s` in [0, 1] (any shape, typically (B, 1, H, W)) to depth in metres:
/// `depth = 1 / (1/max_depth + (1/min_depth - 1/max_depth) s)`, so `s = 0` gives `max_depth` and
/// `s = 1` gives `min_depth`. Errors unless `0 < min_depth < max_depth` (both finite) or when
/// `disp` is not floating point.
pub fn disp_to_depth(disp: &Tensor, min_depth: f64, max_depth: f64) -> Result<Tensor> {
    Ok(scaled_disparity(disp, min_depth, max_depth)?.reciprocal())
}

/// The inverse depth `1/max_depth + (1/min_depth - 1/max_depth) s` of [`disp_to_depth`], checked.
fn scaled_disparity(disp: &Tensor, min_depth: f64, max_depth: f64) -> Result<Tensor> {
    check_range(min_depth, max_depth)?;
    if !disp.is_floating_point() {
        return Err(WarpError::Kind {
            arg: "disp",
            kind: disp.kind(),
        });
    }
    let (min_disp, max_disp) = (1.0 / max_depth, 1.0 / min_depth);
    Ok(disp * (max_disp - min_disp) + min_disp)
}

/// The inverse of [`disp_to_depth`]: `s = (1/depth - 1/max_depth) / (1/min_depth - 1/max_depth)`.
pub fn depth_to_disp(depth: &Tensor, min_depth: f64, max_depth: f64) -> Result<Tensor> {
    check_range(min_depth, max_depth)?;
    if !depth.is_floating_point() {
        return Err(WarpError::Kind {
            arg: "depth",
            kind: depth.kind(),
        });
    }
    let (min_disp, max_disp) = (1.0 / max_depth, 1.0 / min_depth);
    Ok((depth.reciprocal() - min_disp) / (max_disp - min_disp))
}

/// Which pixels share the mean of [`mean_normalised_depth`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MeanOver {
    /// Each image has its own mean: every image's depth has harmonic mean `mean_depth`, so the
    /// ratio of two images' depth levels is lost (Wang et al. 2018).
    Image,
    /// One mean over every pixel of the batch: the batch's depth has harmonic mean `mean_depth`, and
    /// the network's ratios between images are kept.
    Batch,
    /// One mean over each run of `n` consecutive images of the batch (the frames of one snippet,
    /// when the batch is B snippets of `n` frames flattened): one depth unit per snippet, so the
    /// translations of every pair of the snippet share it. The batch size must be a multiple of `n`.
    Groups(i64),
    /// As [`MeanOver::Groups`], with each group's mean taken over one `window` of its images only,
    /// while the whole image is divided by it. With [`Window::ROAD`], the road just ahead of a
    /// forward-looking car camera, whose distance the camera's height fixes: the unit is then nearly
    /// the same metric length on every frame, instead of following the scene's mean depth.
    GroupsWindow {
        /// Images per group, as in [`MeanOver::Groups`].
        n: i64,
        /// Where in each image the mean is taken.
        window: Window,
    },
}

/// A rectangle of an image in fractions of its height and width: rows `top * H .. bottom * H` and
/// columns `left * W .. right * W` (rounded outwards, at least one row and one column), with
/// `0 <= top < bottom <= 1` and `0 <= left < right <= 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// First row, as a fraction of the height.
    pub top: f64,
    /// End row (exclusive), as a fraction of the height.
    pub bottom: f64,
    /// First column, as a fraction of the width.
    pub left: f64,
    /// End column (exclusive), as a fraction of the width.
    pub right: f64,
}

impl Window {
    /// The bottom quarter of the rows and the middle half of the columns: for KITTI's camera
    /// (1.65 m above the road, horizon near mid-height) the road from about 6 to 13 m ahead, and
    /// within about 4 m of the car's centre line, clear of most parked cars.
    pub const ROAD: Window = Window {
        top: 0.75,
        bottom: 1.0,
        left: 0.25,
        right: 0.75,
    };

    /// The window's rows and columns in an `h x w` image: `(row0, rows, col0, cols)`. Errors unless
    /// the fractions are ordered and within [0, 1].
    pub fn pixels(&self, h: i64, w: i64) -> Result<(i64, i64, i64, i64)> {
        let ordered =
            |a: f64, b: f64| (0.0..=1.0).contains(&a) && (0.0..=1.0).contains(&b) && a < b;
        if !ordered(self.top, self.bottom) {
            return Err(WarpError::InvalidValue {
                arg: "window.top",
                value: self.top,
                reason: "needs 0 <= top < bottom <= 1",
            });
        }
        if !ordered(self.left, self.right) {
            return Err(WarpError::InvalidValue {
                arg: "window.left",
                value: self.left,
                reason: "needs 0 <= left < right <= 1",
            });
        }
        let span = |a: f64, b: f64, n: i64| {
            let lo = ((a * n as f64).floor() as i64).clamp(0, n - 1);
            let hi = ((b * n as f64).ceil() as i64).clamp(lo + 1, n);
            (lo, hi - lo)
        };
        let (r0, rows) = span(self.top, self.bottom, h);
        let (c0, cols) = span(self.left, self.right, w);
        Ok((r0, rows, c0, cols))
    }
}

/// Depth with the global scale taken out (after Wang et al., CVPR 2018, "Learning depth from
/// monocular videos using direct methods"): the inverse depth `x = 1/max_depth + (1/min_depth -
/// 1/max_depth) s` (the bounded map of [`disp_to_depth`]) is divided by its mean `m` over each image
/// ([`MeanOver::Image`]), over the whole batch ([`MeanOver::Batch`]), over each group of `n`
/// consecutive images ([`MeanOver::Groups`]) or over a window of each group's images
/// ([`MeanOver::GroupsWindow`]), and `depth = mean_depth / (x / m) = mean_depth * m / x`.
///
/// `disp` is (B, 1, H, W). A photometric loss on a warp with this depth cannot change the common
/// scale of the depths it normalises together (that is left to the pose's translation), so it cannot
/// push the sigmoid to a bound everywhere. Gradients flow through the mean. Errors as
/// [`disp_to_depth`], when `disp` is not 4-D, or unless `mean_depth` is finite and positive.
pub fn mean_normalised_depth(
    disp: &Tensor,
    min_depth: f64,
    max_depth: f64,
    mean_depth: f64,
    over: MeanOver,
) -> Result<Tensor> {
    if !(mean_depth.is_finite() && mean_depth > 0.0) {
        return Err(WarpError::InvalidValue {
            arg: "mean_depth",
            value: mean_depth,
            reason: "must be finite and positive",
        });
    }
    if disp.dim() != 4 {
        return Err(WarpError::Shape {
            arg: "disp",
            expected: "(B, 1, H, W)".to_string(),
            got: disp.size(),
        });
    }
    let inverse = scaled_disparity(disp, min_depth, max_depth)?;
    let mean = match over {
        MeanOver::Image => inverse.mean_dim(Some(&[1i64, 2, 3][..]), true, inverse.kind()),
        MeanOver::Batch => inverse.mean_dim(Some(&[0i64, 1, 2, 3][..]), true, inverse.kind()),
        MeanOver::Groups(n) => group_mean(&inverse, n)?,
        MeanOver::GroupsWindow { n, window } => {
            let s = inverse.size();
            let (r0, rows, c0, cols) = window.pixels(s[2], s[3])?;
            group_mean(&inverse.f_narrow(2, r0, rows)?.f_narrow(3, c0, cols)?, n)?
        }
    };
    Ok((mean / inverse) * mean_depth)
}

/// The mean of `x` (B, C, h, w) over each run of `n` consecutive images, one value per image:
/// (B, 1, 1, 1). Errors unless B is a multiple of `n >= 1`.
fn group_mean(x: &Tensor, n: i64) -> Result<Tensor> {
    let s = x.size();
    if n < 1 || s[0] % n != 0 {
        return Err(WarpError::Shape {
            arg: "disp",
            expected: format!("(B, 1, H, W) with B a multiple of the group size {n}"),
            got: s,
        });
    }
    Ok(x.f_view([s[0] / n, n, s[1], s[2], s[3]])?
        .f_mean_dim(Some(&[1i64, 2, 3, 4][..]), true, x.kind())?
        .f_expand([s[0] / n, n, 1, 1, 1], false)?
        .f_reshape([s[0], 1, 1, 1])?)
}
