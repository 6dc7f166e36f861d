use std::path::Path;

use nalgebra::Matrix4;

use crate::MetricsError;
use crate::poses::{
    format_kitti_poses, format_tum, parse_kitti_poses, parse_times, parse_tum, read_kitti_poses,
    read_times, read_tum,
};

use super::common::fixture;

const ID12: &str = "1 0 0 0 0 1 0 0 0 0 1 0";

#[test]
fn reads_the_kitti_fixtures() {
    let gt = read_kitti_poses(&fixture("odometry/poses/09.txt")).unwrap();
    assert_eq!(gt.len(), 1591);
    assert!(!gt.indexed);
    // Last line of 09.txt: `... 8.222648e+00`.
    assert_eq!(gt.entries[1590].frame, 1590);
    assert_eq!(gt.entries[1590].pose[(2, 3)], 8.222648);
    assert_eq!(
        gt.entries[1590]
            .pose
            .row(3)
            .iter()
            .copied()
            .collect::<Vec<_>>(),
        vec![0.0, 0.0, 0.0, 1.0]
    );
    let pred = read_kitti_poses(&fixture("kitti_odom_eval_example_0/09.txt")).unwrap();
    assert!(pred.indexed);
    assert_eq!(pred.entries[0].frame, 2);
    assert_eq!(pred.entries[0].pose[(0, 0)], 0.9999999999999999);
    assert_eq!(pred.entries.last().unwrap().frame, 1590);
    let times = read_times(&fixture("odometry/times/09.txt")).unwrap();
    assert_eq!(times.len(), 1591);
    assert_eq!(times[1], 0.103755);
}

#[test]
fn kitti_round_trip_is_lossless() {
    let gt = read_kitti_poses(&fixture("odometry/poses/10.txt")).unwrap();
    let text = format_kitti_poses(&gt.poses());
    let back = parse_kitti_poses(&text, Path::new("x.txt")).unwrap();
    assert_eq!(back.poses(), gt.poses());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("10.txt");
    crate::poses::write_kitti_poses(&path, &gt.poses()).unwrap();
    assert_eq!(read_kitti_poses(&path).unwrap().poses(), gt.poses());
    // Nothing else is left in the directory (atomic write through a temporary name).
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn tum_round_trip_and_quaternion_order() {
    let text = "# comment\n0.5 1 2 3 0.1 0.2 0.3 0.9\n\n0.6,4,5,6,0,0,0,1\n";
    let p = parse_tum(text, Path::new("t.txt")).unwrap();
    assert_eq!(p.len(), 2);
    assert_eq!(p[0].line, 2);
    assert_eq!(p[1].line, 4);
    assert_eq!(
        (
            p[0].rotation.i,
            p[0].rotation.j,
            p[0].rotation.k,
            p[0].rotation.w
        ),
        (0.1, 0.2, 0.3, 0.9)
    );
    assert_eq!(p[1].translation.z, 6.0);
    let back = parse_tum(&format_tum(&p), Path::new("t2.txt")).unwrap();
    assert_eq!(back.len(), 2);
    assert_eq!(back[0].rotation, p[0].rotation);
    assert_eq!(back[1].translation, p[1].translation);
}

fn err(text: &str) -> String {
    parse_kitti_poses(text, Path::new("poses.txt"))
        .unwrap_err()
        .to_string()
}

#[test]
fn wrong_column_count_names_file_and_line() {
    assert_eq!(
        err("1 2 3\n"),
        "poses.txt:1: expected 12 or 13 numbers, found 3"
    );
    let e = err(&format!("{ID12}\n\n{ID12} 7\n"));
    assert_eq!(
        e,
        "poses.txt:3: expected 12 (as on line 1) numbers, found 13"
    );
    let e = parse_tum("0 1 2 3 4 5 6\n", Path::new("s.txt"))
        .unwrap_err()
        .to_string();
    assert_eq!(e, "s.txt:1: expected 8 numbers, found 7");
    let e = parse_times("0.1\n0.2 0.3\n", Path::new("times.txt"))
        .unwrap_err()
        .to_string();
    assert_eq!(e, "times.txt:2: expected 1 numbers, found 2");
}

#[test]
fn nan_and_garbage_name_file_line_and_column() {
    let e = err(&format!("{ID12}\n1 0 0 0 0 1 NaN 0 0 0 1 0\n"));
    assert_eq!(e, "poses.txt:2: column 7: value \"NaN\" is not finite");
    let e = err(&format!("{ID12}\n{ID12}\n1 0 0 0 0 1 0 0 0 0 1 inf\n"));
    assert!(e.starts_with("poses.txt:3: column 12"), "{e}");
    let e = err("1 0 0 0 0 1 0 0 0 0 1 0,5\n");
    assert_eq!(
        e,
        "poses.txt:1: column 12: cannot parse \"0,5\" as a number"
    );
    let e = parse_times("0.1\nabc\n", Path::new("times.txt"))
        .unwrap_err()
        .to_string();
    assert_eq!(e, "times.txt:2: column 1: cannot parse \"abc\" as a number");
}

#[test]
fn bad_frame_indices_are_rejected() {
    let e = err(&format!("1.5 {ID12}\n"));
    assert!(
        e.starts_with("poses.txt:1: frame index 1.5 is not a non-negative integer"),
        "{e}"
    );
    let e = err(&format!("3 {ID12}\n4 {ID12}\n3 {ID12}\n"));
    assert_eq!(e, "poses.txt:3: frame index 3 repeats (first on line 1)");
}

#[test]
fn missing_and_empty_files() {
    let e = read_kitti_poses(Path::new("/nonexistent/09.txt")).unwrap_err();
    assert!(matches!(e, MetricsError::Io { .. }));
    assert!(e.to_string().starts_with("/nonexistent/09.txt: "), "{e}");
    assert!(read_tum(Path::new("/nonexistent/s.txt")).is_err());
    assert_eq!(err("\n# only a comment\n"), "poses.txt: no data lines");
}

#[test]
fn indexed_file_keeps_indices() {
    let t = parse_kitti_poses(&format!("7 {ID12}\n2 {ID12}\n"), Path::new("p.txt")).unwrap();
    assert!(t.indexed);
    assert_eq!(
        t.entries.iter().map(|e| e.frame).collect::<Vec<_>>(),
        vec![7, 2]
    );
    assert_eq!(t.entries[1].pose, Matrix4::identity());
}
