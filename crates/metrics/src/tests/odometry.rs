use std::path::Path;

use nalgebra::{Matrix4, Rotation3, Vector3};

use super::common::fixture;
use crate::odometry::{Alignment, TrajectoryMetrics, evaluate_trajectory, rotation_error};
use crate::poses::{Trajectory, parse_kitti_poses, read_kitti_poses};

/// kitti-odom-eval's printed values for `result/example_0 --align 7dof` (fixture NOTICE).
const REFERENCE_7DOF: [(&str, [f64; 5]); 2] = [
    (
        "09",
        [
            2.884112511407129,
            0.24905618674615418,
            8.38661922878607,
            0.34341307706920193,
            0.0633886066529585,
        ],
    ),
    (
        "10",
        [
            3.297839536933298,
            0.3045899519453301,
            6.630158107185018,
            0.04735256371856307,
            0.06626406473816236,
        ],
    ),
];

/// The numpy port of kitti_odometry.py run on the development machine (fixture NOTICE), other alignments:
/// `[t_err %, r_err deg/100m, ATE m, RPE m, RPE deg]`.
const PORT_VALUES: [(&str, Alignment, [f64; 5]); 8] = [
    (
        "09",
        Alignment::SixDof,
        [
            72.10918185726656,
            0.2490561867461048,
            215.43533486317136,
            1.0223113061968447,
            0.06338860665320394,
        ],
    ),
    (
        "09",
        Alignment::Scale,
        [
            2.866391190849178,
            0.24905618674614854,
            10.638550474032817,
            0.3409092352361217,
            0.06338860665304986,
        ],
    ),
    (
        "09",
        Alignment::Scale7Dof,
        [
            2.8841125114071233,
            0.24905618674614854,
            10.722576040736545,
            0.3434130770692031,
            0.06338860665304986,
        ],
    ),
    (
        "09",
        Alignment::None,
        [
            72.10918185726656,
            0.24905618674614854,
            349.64043511743375,
            1.0223113061968447,
            0.06338860665304986,
        ],
    ),
    (
        "10",
        Alignment::SixDof,
        [
            82.0699713366625,
            0.3045899519453109,
            201.57921166337275,
            0.7328702692628454,
            0.06626406473774227,
        ],
    ),
    (
        "10",
        Alignment::Scale,
        [
            3.9021461633160928,
            0.30458995194531213,
            12.934527718274921,
            0.04553298862166616,
            0.066264064737402,
        ],
    ),
    (
        "10",
        Alignment::Scale7Dof,
        [
            3.2978395369333025,
            0.30458995194531213,
            18.215186625767423,
            0.04735256371856607,
            0.066264064737402,
        ],
    ),
    (
        "10",
        Alignment::None,
        [
            82.0699713366625,
            0.30458995194531213,
            425.3822009779384,
            0.7328702692628459,
            0.066264064737402,
        ],
    ),
];

fn as_array(m: &TrajectoryMetrics) -> [f64; 5] {
    [
        m.t_err_pct.unwrap(),
        m.r_err_deg_per_100m.unwrap(),
        m.ate_m,
        m.rpe_m,
        m.rpe_deg,
    ]
}

fn assert_rel(got: [f64; 5], want: [f64; 5], tol: f64, what: &str) {
    for (k, (g, w)) in got.iter().zip(&want).enumerate() {
        let rel = (g - w).abs() / w.abs();
        assert!(
            rel < tol,
            "{what}: value {k}: got {g}, want {w} (rel {rel:e})"
        );
    }
}

fn load(seq: &str) -> (Trajectory, Trajectory) {
    let gt = read_kitti_poses(&fixture(&format!("odometry/poses/{seq}.txt"))).unwrap();
    let pred = read_kitti_poses(&fixture(&format!("kitti_odom_eval_example_0/{seq}.txt"))).unwrap();
    (gt, pred)
}

#[test]
fn reproduces_kitti_odom_eval_reference_7dof() {
    for (seq, want) in REFERENCE_7DOF {
        let (gt, pred) = load(seq);
        assert!(pred.indexed);
        let ev = evaluate_trajectory(&gt, &pred, Alignment::SevenDof).unwrap();
        assert_rel(as_array(&ev.metrics), want, 1e-6, seq);
        // Tighter than required: the implementation follows the reference step by step.
        assert_rel(as_array(&ev.metrics), want, 1e-9, seq);
        assert_eq!(ev.frames, pred.len());
        assert_eq!(ev.rpe_pairs, pred.len() - 1);
    }
}

#[test]
fn matches_numpy_port_for_every_alignment() {
    for (seq, align, want) in PORT_VALUES {
        let (gt, pred) = load(seq);
        let ev = evaluate_trajectory(&gt, &pred, align).unwrap();
        assert_rel(as_array(&ev.metrics), want, 1e-6, &format!("{seq} {align}"));
    }
    let (gt, pred) = load("09");
    let ev = evaluate_trajectory(&gt, &pred, Alignment::SevenDof).unwrap();
    assert_eq!(ev.segments.len(), 950, "segments of 09 (numpy port: 950)");
    let (gt, pred) = load("10");
    let ev = evaluate_trajectory(&gt, &pred, Alignment::SevenDof).unwrap();
    assert_eq!(ev.segments.len(), 456, "segments of 10 (numpy port: 456)");
}

/// A similarity transform of the ground truth (rotations rotated, positions scaled, rotated, shifted) is
/// evaluated as perfect under `7dof` and `scale`, but not under `6dof` (the scale is wrong).
#[test]
fn similarity_of_ground_truth_is_perfect_under_7dof() {
    let gt = read_kitti_poses(&fixture("odometry/poses/09.txt")).unwrap();
    let r = Rotation3::new(Vector3::new(0.3, -1.2, 0.7)).into_inner();
    let (s, t) = (0.37, Vector3::new(12.0, -3.0, 40.0));
    let poses: Vec<Matrix4<f64>> = gt
        .poses()
        .iter()
        .map(|p| {
            let mut q = Matrix4::identity();
            let rot = r * p.fixed_view::<3, 3>(0, 0);
            let pos = r * Vector3::new(p[(0, 3)], p[(1, 3)], p[(2, 3)]) * s + t;
            q.fixed_view_mut::<3, 3>(0, 0).copy_from(&rot);
            q.fixed_view_mut::<3, 1>(0, 3).copy_from(&pos);
            q
        })
        .collect();
    let pred = Trajectory::from_poses("similar.txt", &poses);
    for align in [Alignment::SevenDof, Alignment::Scale, Alignment::Scale7Dof] {
        let m = evaluate_trajectory(&gt, &pred, align).unwrap().metrics;
        assert!(m.t_err_pct.unwrap() < 1e-8, "{align}: {m:?}");
        assert!(m.r_err_deg_per_100m.unwrap() < 1e-4, "{align}: {m:?}");
        assert!(
            m.ate_m < 1e-8 && m.rpe_m < 1e-9 && m.rpe_deg < 1e-4,
            "{align}: {m:?}"
        );
    }
    let m = evaluate_trajectory(&gt, &pred, Alignment::SixDof)
        .unwrap()
        .metrics;
    // Positions are 0.37 of the truth: each segment's end misses 63% of its chord.
    assert!(
        m.t_err_pct.unwrap() > 30.0 && m.t_err_pct.unwrap() < 63.0,
        "{m:?}"
    );
}

/// The same prediction as 12 columns (frames 0..N by line) and as 13 columns with indices gives the same
/// numbers, and a shuffled indexed file too (frames are matched by index, not by line).
#[test]
fn prediction_frames_are_matched_by_index() {
    let (gt, pred) = load("10");
    let base = evaluate_trajectory(&gt, &pred, Alignment::SevenDof)
        .unwrap()
        .metrics;
    // Rewrite the indexed prediction in reverse line order.
    let text = std::fs::read_to_string(fixture("kitti_odom_eval_example_0/10.txt")).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines.reverse();
    let shuffled = parse_kitti_poses(&lines.join("\n"), Path::new("rev.txt")).unwrap();
    let m = evaluate_trajectory(&gt, &shuffled, Alignment::SevenDof)
        .unwrap()
        .metrics;
    assert_rel(as_array(&m), as_array(&base), 1e-9, "reversed lines");
    // Unindexed: a prediction for every ground-truth frame equals the indexed one covering them all.
    let unindexed = Trajectory::from_poses("all.txt", &gt.poses());
    let mut indexed = unindexed.clone();
    indexed.indexed = true;
    let a = evaluate_trajectory(&gt, &unindexed, Alignment::None)
        .unwrap()
        .metrics;
    let b = evaluate_trajectory(&gt, &indexed, Alignment::None)
        .unwrap()
        .metrics;
    assert_eq!(a, b);
    assert!(a.ate_m < 1e-9 && a.t_err_pct.unwrap() < 1e-9);
}

#[test]
fn short_trajectory_has_no_segment() {
    let gt = read_kitti_poses(&fixture("odometry/poses/09.txt")).unwrap();
    let short = Trajectory::from_poses("gt-50.txt", &gt.poses()[..50]);
    let m = evaluate_trajectory(&short, &short, Alignment::SevenDof)
        .unwrap()
        .metrics;
    assert_eq!(m.t_err_pct, None);
    assert_eq!(m.r_err_deg_per_100m, None);
    assert!(m.ate_m < 1e-9);
}

#[test]
fn prediction_outside_ground_truth_names_file_and_line() {
    let gt = read_kitti_poses(&fixture("odometry/poses/10.txt")).unwrap();
    let text = "0 1 0 0 0 0 1 0 0 0 0 1 0\n5000 1 0 0 0 0 1 0 0 0 0 1 0\n";
    let pred = parse_kitti_poses(text, Path::new("pred.txt")).unwrap();
    let err = evaluate_trajectory(&gt, &pred, Alignment::SevenDof)
        .unwrap_err()
        .to_string();
    assert!(err.starts_with("pred.txt:2: predicted frame 5000"), "{err}");
    assert!(err.contains("10.txt (1201 poses)"), "{err}");
}

#[test]
fn rotation_error_is_the_angle() {
    let mut m = Matrix4::identity();
    let r = Rotation3::new(Vector3::new(0.0, 0.25, 0.0)).into_inner();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    assert!((rotation_error(&m) - 0.25).abs() < 1e-12);
}
