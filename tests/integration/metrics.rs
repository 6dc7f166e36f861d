//! fogvo-metrics with fogvo-warp: the two crates agree on SfMLearner's Euler convention, and relative
//! motions in warp's `T_src_tgt` convention chain into trajectories that metrics evaluates as the ground truth.

use std::path::PathBuf;

use fogvo_metrics::odometry::{Alignment, evaluate_trajectory};
use fogvo_metrics::poses::{Trajectory, read_kitti_poses};
use fogvo_metrics::snippets::{EulerZyx, euler_zyx_to_mat, mat_to_euler_zyx};
use fogvo_warp::cpu;
use nalgebra::Matrix4;
use proptest::prelude::*;

fn fixture(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data/kitti")
        .join(rel)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// warp's `euler_zyx_to_matrix` and metrics' `euler_zyx_to_mat` are the same `M = Rx Ry Rz`, and
    /// metrics' `mat_to_euler_zyx` inverts warp's.
    #[test]
    fn euler_conventions_agree(z in -3.1f64..3.1, y in -1.5f64..1.5, x in -3.1f64..3.1) {
        let w = cpu::euler_zyx_to_matrix(z, y, x);
        let m = euler_zyx_to_mat(&EulerZyx { z, y, x });
        prop_assert!((w - m).norm() < 1e-14);
        let e = mat_to_euler_zyx(&w);
        prop_assert!((e.z - z).abs() < 1e-9 && (e.y - y).abs() < 1e-9 && (e.x - x).abs() < 1e-9);
    }
}

/// Relative motions `T_src_tgt = inv(P_src) P_tgt` of KITTI 09 (first 400 frames), through warp's 6-vectors
/// and back, chained `P_{k+1} = P_k T`, evaluate as perfect against the ground truth.
#[test]
fn chained_warp_motions_reproduce_kitti_trajectory() {
    let gt = read_kitti_poses(&fixture("odometry/poses/09.txt")).unwrap();
    let poses = &gt.poses()[..400];
    let gt = Trajectory::from_poses("09[..400]", poses);
    let mut chained: Vec<Matrix4<f64>> = vec![poses[0]];
    for k in 0..poses.len() - 1 {
        let t_src_tgt = poses[k].try_inverse().unwrap() * poses[k + 1];
        let v = cpu::matrix_to_pose_vec(&t_src_tgt);
        // A monocular method: the translation known up to scale (here 0.5).
        let v = [v[0], v[1], v[2], 0.5 * v[3], 0.5 * v[4], 0.5 * v[5]];
        let next = chained[k] * cpu::pose_vec_to_matrix(&v);
        chained.push(next);
    }
    let pred = Trajectory::from_poses("chained", &chained);
    for align in [Alignment::SevenDof, Alignment::Scale] {
        let m = evaluate_trajectory(&gt, &pred, align).unwrap().metrics;
        // KITTI rotations are orthonormal to ~1e-7 only and the exp/log round trip re-orthonormalises them;
        // the trace-based angle turns that into ~sqrt(1e-7) rad: the rotation errors have a floor near 0.006 deg.
        assert!(m.t_err_pct.unwrap() < 1e-3, "{align}: {m:?}");
        assert!(m.r_err_deg_per_100m.unwrap() < 0.05, "{align}: {m:?}");
        assert!(
            m.ate_m < 1e-4 && m.rpe_m < 1e-6 && m.rpe_deg < 0.05,
            "{align}: {m:?}"
        );
    }
    let m = evaluate_trajectory(&gt, &pred, Alignment::SixDof)
        .unwrap()
        .metrics;
    assert!(
        m.t_err_pct.unwrap() > 10.0,
        "the 0.5 scale is visible without scale alignment: {m:?}"
    );
}
