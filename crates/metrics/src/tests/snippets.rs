use std::path::Path;

use nalgebra::{Quaternion, Rotation3, Vector3};
use proptest::prelude::*;

use super::common::fixture;
use crate::poses::{TumPose, read_kitti_poses, read_times};
use crate::snippets::{
    EulerZyx, Snippet, associate, euler_zyx_to_mat, euler_zyx_to_quaternion, evaluate_snippet_dirs,
    mat_to_euler_zyx, sfmlearner_gt_snippets, snippet_ate, summarize_ate, write_snippets,
};

/// FNV-1a 64 (the fixture CHECKSUM's hash).
struct Fnv(u64);
impl Fnv {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    fn feed(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(Self::PRIME);
        }
    }
}

/// Replaces every token "-0.000000" by "0.000000" (see the fixture NOTICE: the sign of a printed zero is
/// rounding noise of the BLAS that generated the files).
fn normalise(text: &str) -> String {
    text.split('\n')
        .map(|line| {
            line.split(' ')
                .map(|t| if t == "-0.000000" { "0.000000" } else { t })
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn generate(seq: &str, length: usize) -> Vec<Snippet> {
    let poses = read_kitti_poses(&fixture(&format!("odometry/poses/{seq}.txt"))).unwrap();
    let times_path = fixture(&format!("odometry/times/{seq}.txt"));
    let times = read_times(&times_path).unwrap();
    sfmlearner_gt_snippets(&poses, &times, &times_path, length).unwrap()
}

/// Regenerates every 3-frame snippet of 09 and 10 into a temporary directory, compares each committed
/// DeepMatchVO file byte for byte (sign of printed zeros normalised) and the checksum of all 2788 files.
#[test]
fn gt_snippets_reproduce_deepmatchvo_files() {
    let tmp = tempfile::tempdir().unwrap();
    let mut hash = Fnv(Fnv::OFFSET);
    let mut files = 0;
    let mut committed = 0;
    let mut exact_bytes = 0;
    for (seq, expected_count) in [("09", 1589), ("10", 1199)] {
        let snippets = generate(seq, 3);
        assert_eq!(snippets.len(), expected_count, "snippets of {seq}");
        let out = tmp.path().join(seq);
        assert_eq!(write_snippets(&out, &snippets).unwrap(), expected_count);
        let mut names: Vec<String> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(
            names.len(),
            expected_count,
            "files in {seq} (no temporary file left)"
        );
        assert_eq!(names[0], "000000.txt");
        assert_eq!(
            names[expected_count - 1],
            format!("{:06}.txt", expected_count - 1)
        );
        for name in &names {
            let ours = std::fs::read_to_string(out.join(name)).unwrap();
            hash.feed(format!("{seq}/{name}\n").as_bytes());
            hash.feed(normalise(&ours).as_bytes());
            files += 1;
            let reference = fixture(&format!("sfmlearner_gt_snippets_3frame/{seq}/{name}"));
            if reference.is_file() {
                let want = std::fs::read_to_string(&reference).unwrap();
                assert_eq!(normalise(&ours), normalise(&want), "{seq}/{name}");
                exact_bytes += usize::from(ours == want);
                committed += 1;
            }
        }
    }
    assert_eq!(committed, 13, "committed reference files compared");
    // Lines 2-3 are always byte-exact; the first line's zero signs may differ.
    assert!(
        exact_bytes >= 1,
        "at least one committed file is byte-identical"
    );
    let checksum =
        std::fs::read_to_string(fixture("sfmlearner_gt_snippets_3frame/CHECKSUM")).unwrap();
    assert!(checksum.contains(&format!("files {files}\n")), "{checksum}");
    assert!(
        checksum.contains(&format!("fnv1a64 {:016x}\n", hash.0)),
        "checksum of all regenerated files {:016x} differs from CHECKSUM:\n{checksum}",
        hash.0
    );
}

/// Lines other than the first are reproduced byte for byte, including the genuine negative zeros.
#[test]
fn non_first_lines_are_byte_exact() {
    for (seq, name) in [
        ("09", "000620"),
        ("09", "000792"),
        ("10", "000700"),
        ("09", "001588"),
    ] {
        let first: usize = name.parse().unwrap();
        let ours = generate(seq, 3).remove(first).to_text();
        let want = std::fs::read_to_string(fixture(&format!(
            "sfmlearner_gt_snippets_3frame/{seq}/{name}.txt"
        )))
        .unwrap();
        let ours_lines: Vec<&str> = ours.lines().collect();
        let want_lines: Vec<&str> = want.lines().collect();
        assert_eq!(ours_lines[1..], want_lines[1..], "{seq}/{name}");
    }
}

#[test]
fn five_frame_snippets_count_and_timestamps() {
    let s09 = generate("09", 5);
    let s10 = generate("10", 5);
    assert_eq!(s09.len(), 1587);
    assert_eq!(s10.len(), 1197);
    assert_eq!(s09[3].file_name(), "000003.txt");
    let times = read_times(&fixture("odometry/times/09.txt")).unwrap();
    for (k, p) in s09[3].poses.iter().enumerate() {
        assert_eq!(p.time, times[3 + k]);
    }
    // The 5-frame snippet starts like the 3-frame one of the same first frame.
    let s3 = generate("09", 3);
    assert_eq!(s09[100].poses[..3], s3[100].poses[..]);
}

#[test]
fn snippet_length_errors() {
    let poses = read_kitti_poses(&fixture("odometry/poses/10.txt")).unwrap();
    let tp = fixture("odometry/times/09.txt");
    let times = read_times(&tp).unwrap();
    let e = sfmlearner_gt_snippets(&poses, &times, &tp, 5)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("10.txt has 1201 entries but") && e.contains("09.txt has 1591"),
        "{e}"
    );
    let e = sfmlearner_gt_snippets(&poses, &times[..1201], &tp, 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("`length`"), "{e}");
}

fn euler() -> impl Strategy<Value = EulerZyx> {
    (-3.1f64..3.1, -1.5f64..1.5, -3.1f64..3.1).prop_map(|(z, y, x)| EulerZyx { z, y, x })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// `M = Rx Ry Rz`, the Euler round trip is exact, and the quaternion is the same rotation.
    #[test]
    fn euler_conventions(e in euler()) {
        let m = euler_zyx_to_mat(&e);
        let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), e.x);
        let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), e.y);
        let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), e.z);
        let want = (rx * ry * rz).into_inner();
        prop_assert!((m - want).norm() < 1e-12);
        let back = mat_to_euler_zyx(&m);
        prop_assert!((back.x - e.x).abs() < 1e-9 && (back.y - e.y).abs() < 1e-9 && (back.z - e.z).abs() < 1e-9);
        let q = nalgebra::UnitQuaternion::from_quaternion(euler_zyx_to_quaternion(&e));
        prop_assert!((q.to_rotation_matrix().into_inner() - want).norm() < 1e-12);
    }

    /// The snippet ATE is invariant to scaling and shifting the prediction, and 0 for a scaled ground truth.
    #[test]
    fn snippet_ate_invariances(
        pts in prop::collection::vec((-5.0f64..5.0, -5.0f64..5.0, -5.0f64..5.0), 3..6),
        noise in prop::collection::vec((-0.5f64..0.5, -0.5f64..0.5, -0.5f64..0.5), 6),
        s in 0.1f64..10.0,
        shift in (-3.0f64..3.0, -3.0f64..3.0, -3.0f64..3.0),
    ) {
        let mk = |v: &[Vector3<f64>]| -> Vec<TumPose> {
            v.iter().enumerate().map(|(i, p)| TumPose {
                time: 0.1 * i as f64,
                translation: *p,
                rotation: Quaternion::identity(),
                line: i + 1,
            }).collect()
        };
        let mut g: Vec<Vector3<f64>> = vec![Vector3::zeros()];
        g.extend(pts.iter().map(|&(x, y, z)| Vector3::new(x, y, z)));
        prop_assume!(g.iter().skip(1).any(|p| p.norm() > 0.1));
        let pred: Vec<Vector3<f64>> = g.iter().zip(&noise).map(|(p, n)| p + Vector3::new(n.0, n.1, n.2)).collect();
        let sh = Vector3::new(shift.0, shift.1, shift.2);
        let path = Path::new("p.txt");
        let base = snippet_ate(&mk(&g), &mk(&pred), path).unwrap();
        let moved: Vec<_> = pred.iter().map(|p| p * s + sh).collect();
        let other = snippet_ate(&mk(&g), &mk(&moved), path).unwrap();
        prop_assert!((base - other).abs() < 1e-9 * (1.0 + base));
        let scaled: Vec<_> = g.iter().map(|p| p * s).collect();
        prop_assert!(snippet_ate(&mk(&g), &mk(&scaled), path).unwrap() < 1e-12);
    }
}

#[test]
fn snippet_ate_known_answer() {
    let mk = |v: &[[f64; 3]]| -> Vec<TumPose> {
        v.iter()
            .enumerate()
            .map(|(i, p)| TumPose {
                time: 0.1 * i as f64,
                translation: Vector3::new(p[0], p[1], p[2]),
                rotation: Quaternion::identity(),
                line: i + 1,
            })
            .collect()
    };
    let gt = mk(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]);
    // s = (1 + 2) / (1 + 2) = 1; error (-1, 1, 0) at the last frame: sqrt(2) / 3.
    let pred = mk(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]);
    let ate = snippet_ate(&gt, &pred, Path::new("p.txt")).unwrap();
    assert!((ate - 2f64.sqrt() / 3.0).abs() < 1e-15, "{ate}");
    // Timestamps farther than 0.01 s do not match: only one frame left is an error naming the file.
    let mut far = pred.clone();
    far[1].time = 5.0;
    far[2].time = 6.0;
    let e = snippet_ate(&gt, &far, Path::new("p.txt"))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("p.txt: only 1 frame(s) match"), "{e}");
    let s = summarize_ate(&[1.0, 2.0, 3.0, 4.0]).unwrap();
    assert_eq!((s.mean, s.count), (2.5, 4));
    assert!((s.std - 1.25f64.sqrt()).abs() < 1e-15);
}

#[test]
fn associate_is_greedy_by_smallest_difference() {
    let a = [0.0, 0.1, 0.2];
    let b = [0.004, 0.102, 0.5];
    assert_eq!(associate(&a, &b, 0.01), vec![(0, 0), (1, 1)]);
    // One b near two a's: the closer a wins.
    assert_eq!(associate(&[0.0, 0.006], &[0.005], 0.01), vec![(1, 0)]);
}

#[test]
fn snippet_directories_evaluate_and_report_missing_files() {
    let tmp = tempfile::tempdir().unwrap();
    let gt_dir = tmp.path().join("gt");
    let pred_dir = tmp.path().join("pred");
    let snippets = generate("10", 5);
    write_snippets(&gt_dir, &snippets).unwrap();
    // Prediction = ground truth: every ATE is 0 (SfMLearner would skip them; here they count).
    write_snippets(&pred_dir, &snippets[..50]).unwrap();
    let s = evaluate_snippet_dirs(&gt_dir, &pred_dir).unwrap();
    assert_eq!(s.count, 50);
    assert!(s.mean < 1e-6 && s.std < 1e-6, "{s:?}");
    std::fs::write(pred_dir.join("999999.txt"), "0 0 0 0 0 0 0 1\n").unwrap();
    let e = evaluate_snippet_dirs(&gt_dir, &pred_dir)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("999999.txt: no counterpart of the same name"),
        "{e}"
    );
    std::fs::remove_file(pred_dir.join("999999.txt")).unwrap();
    std::fs::write(pred_dir.join("000003.txt"), "0.3 0 0 0 0 0 0 1\n0.4 0 0\n").unwrap();
    let e = evaluate_snippet_dirs(&gt_dir, &pred_dir)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("000003.txt:2: expected 8 numbers, found 3"),
        "{e}"
    );
}
