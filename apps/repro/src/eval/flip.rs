//! Test-time flip averaging (`repro eval depth|pose --flip-average`, `repro ablation --flip-average`):
//! every prediction is the mean of the network's output on the frames and the mirrored output on
//! the horizontally flipped frames.
//!
//! A flip `u' = W - 1 - u` mirrors the world through the camera's y-z plane, `S = diag(-1, 1, 1)`
//! (the training augmentation's rule, [`crate::data`]), so a motion `T = [R | t]` of the flipped
//! frames is the motion `S T S` of the original ones. For the 6-vector `[w, t]` of
//! `fogvo_warp::se3::pose_vec_to_matrix` this is `M [w, t]` with `M = diag(1, -1, -1, -1, 1, 1)`:
//! `S R(w) S = R(det(S) S w) = R(wx, -wy, -wz)` and `S t = (-tx, ty, tz)`. The averaged estimate
//!
//! `p(x) = (g(x) + M g(flip x)) / 2`
//!
//! is exactly mirror-equivariant, `p(flip x) = M p(x)`: the odd part of the network's error under
//! the mirror (for example a constant heading offset, which flip augmentation removes only in
//! expectation) cancels, and what remains is the even part. Depth is averaged the same way in
//! disparity, `d(x) = (g(x) + flip g(flip x)) / 2`, the plain mean of monodepth's post-processing. The
//! ramp of monodepth (2017) that favours the flipped image's left border is left out: it answers the
//! stereo-trained net's one-sided disocclusion border, while a monocular net trained on forward
//! motion has out-of-view pixels at both borders.
//!
//! The flip is about the image centre, not the principal point: the flipped frames are those of a
//! camera with `cx' = W - 1 - cx` (3.3 px from `cx` for 09 / 10 at 192 columns), as in training's
//! augmentation, and the nets do not read the intrinsics. A mirror about `cx` itself (bilinear
//! resampling, `y(u) = x(2 cx - u)`) was measured and gave the same scores (docs/RESULTS.md Q).

use anyhow::{Result, ensure};
use tch::Tensor;

/// `M = diag(1, -1, -1, -1, 1, 1)`: the mirror `S T S` of a 6-vector pose `[wx, wy, wz, tx, ty, tz]`.
pub const MIRROR: [f64; 6] = [1.0, -1.0, -1.0, -1.0, 1.0, 1.0];

/// `M p`: the pose vector of `S T(p) S`, `S = diag(-1, 1, 1)`.
pub fn mirror_pose_vec(p: &[f64; 6]) -> [f64; 6] {
    std::array::from_fn(|k| MIRROR[k] * p[k])
}

/// `(p + M q) / 2` of consecutive 6-vectors: `own` the poses of the frames, `of_flipped` those of the
/// flipped frames, in the same order.
pub fn average_with_mirrored(own: &[f64], of_flipped: &[f64]) -> Result<Vec<f64>> {
    ensure!(
        own.len() == of_flipped.len() && own.len() % 6 == 0,
        "flip average: {} and {} pose values, expected equal multiples of 6",
        own.len(),
        of_flipped.len()
    );
    Ok(own
        .chunks_exact(6)
        .zip(of_flipped.chunks_exact(6))
        .flat_map(|(a, b)| {
            let m = mirror_pose_vec(&std::array::from_fn(|k| b[k]));
            (0..6).map(move |k| 0.5 * (a[k] + m[k]))
        })
        .collect())
}

/// `(d + flip(d_f)) / 2` of disparities (N, 1, H, W): `own` of the frames, `of_flipped` of the flipped
/// frames (flipped back along the width here).
pub fn average_flipped_disparity(own: &Tensor, of_flipped: &Tensor) -> Result<Tensor> {
    ensure!(
        own.size() == of_flipped.size() && own.dim() == 4,
        "flip average: disparities of sizes {:?} and {:?}, expected equal (N, 1, H, W)",
        own.size(),
        of_flipped.size()
    );
    Ok((own + of_flipped.flip([3])) * 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::Model;
    use crate::train::config::TrainConfig;
    use fogvo_warp::cpu::{matrix_to_pose_vec, pose_vec_to_matrix};
    use nalgebra::Matrix4;
    use proptest::prelude::*;
    use std::path::Path;
    use tch::{Device, Kind};

    proptest! {
        /// `T(M p) = S T(p) S` for the project's own 6-vector convention.
        #[test]
        fn mirror_of_a_pose_vector_is_s_t_s(p in prop::array::uniform6(-0.5f64..0.5)) {
            let s = Matrix4::from_diagonal(&nalgebra::Vector4::new(-1.0, 1.0, 1.0, 1.0));
            let want = s * pose_vec_to_matrix(&p) * s;
            let got = pose_vec_to_matrix(&mirror_pose_vec(&p));
            prop_assert!((got - want).abs().max() < 1e-12, "{got} vs {want}");
        }
    }

    #[test]
    fn mismatched_inputs_are_refused() {
        let e = average_with_mirrored(&[0.0; 6], &[0.0; 12]).unwrap_err();
        assert!(e.to_string().contains("6 and 12 pose values"), "{e}");
        let a = Tensor::zeros([1, 1, 4, 6], (Kind::Float, Device::Cpu));
        let b = Tensor::zeros([1, 1, 4, 5], (Kind::Float, Device::Cpu));
        assert!(average_flipped_disparity(&a, &b).is_err());
    }

    fn tiny_model() -> Model {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let mut cfg = TrainConfig::load(&configs.join("demo.toml")).unwrap();
        cfg.data.height = 64;
        cfg.data.width = 96;
        cfg.run.device = "cpu".into();
        // Random pose init (the configs' zero-weight last layer gives every pair one symmetric motion).
        cfg.recipe.initial_pose.clear();
        Model::untrained(cfg, Device::Cpu).unwrap()
    }

    /// The averaged estimator is mirror-equivariant: on the flipped frames it gives exactly the
    /// mirrored motions and the flipped depth (a random net is not, so the test can fail), and the
    /// plain net's motions of the frames and of the flipped frames average to it.
    /// One net serves as both estimators (two builds would race other tests for libtorch's
    /// process-wide generator and could differ), and the test holds the generator's lock.
    #[test]
    fn flip_averaged_predictions_are_mirror_equivariant() {
        let _guard = crate::train::tests::rng_lock();
        tch::manual_seed(11);
        let frames = Tensor::rand([6, 3, 64, 96], (Kind::Float, Device::Cpu));
        let flipped = frames.flip([3]);
        let starts = [0, 1, 3];
        let mut model = tiny_model();
        let mut run = |flip_average: bool, x: &Tensor| {
            model.flip_average = flip_average;
            (
                model.window_motions(x, &starts, 3).unwrap(),
                model.depth(x).unwrap(),
            )
        };
        let ((p, d), (pf, df)) = (run(true, &frames), run(true, &flipped));
        let ((g, gd), (gf, gdf)) = (run(false, &frames), run(false, &flipped));
        let max_diff = |a: &[Vec<Matrix4<f64>>], b: &[Vec<Matrix4<f64>>], mirror: bool| {
            let s = Matrix4::from_diagonal(&nalgebra::Vector4::new(-1.0, 1.0, 1.0, 1.0));
            a.iter()
                .flatten()
                .zip(b.iter().flatten())
                .map(|(x, y)| {
                    let y = if mirror { s * y * s } else { *y };
                    (x - y).abs().max()
                })
                .fold(0.0f64, f64::max)
        };
        assert!(
            max_diff(&p, &pf, true) < 1e-6,
            "{}",
            max_diff(&p, &pf, true)
        );
        assert!(
            max_diff(&g, &gf, true) > 1e-5,
            "a random net is already symmetric"
        );
        assert!(
            max_diff(&g, &p, false) > 1e-6,
            "the average changed nothing"
        );
        // Each averaged motion is (g + M g_flipped) / 2 of the plain net's 6-vectors.
        for ((pm, gm), gfm) in p
            .iter()
            .flatten()
            .zip(g.iter().flatten())
            .zip(gf.iter().flatten())
        {
            let (a, b) = (
                matrix_to_pose_vec(gm),
                mirror_pose_vec(&matrix_to_pose_vec(gfm)),
            );
            let got = matrix_to_pose_vec(pm);
            for k in 0..6 {
                assert!(
                    (got[k] - 0.5 * (a[k] + b[k])).abs() < 1e-9,
                    "{got:?} {a:?} {b:?}"
                );
            }
        }

        let asym = |a: &Tensor, b: &Tensor| (a - b.flip([3])).abs().max().double_value(&[]);
        assert!(asym(&d, &df) < 1e-4 * d.abs().max().double_value(&[]));
        assert!(asym(&gd, &gdf) > 1e-3 * gd.abs().max().double_value(&[]));
    }
}
