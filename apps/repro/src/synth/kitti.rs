//! KITTI odometry's ground-truth trajectories 00-10, embedded in the binary (`apps/repro/data/kitti_odometry/`,
//! CC BY-NC-SA 3.0, see its NOTICE), and each sequence's left colour camera (P2) intrinsics.
//!
//! The poses are camera 0's (KITTI's GT); the world takes camera 2 (the left colour camera, 0.06 m to
//! its left) to coincide with camera 0. Frame 0 is (numerically) the identity; the world frame is camera
//! 0's first frame: x right, y down, z forward, which is the synthetic world's X east, Y down, Z north.

use std::path::Path;

use anyhow::{Context, Result, bail};
use nalgebra::Matrix4;

use super::geom::Vec3;
use super::path::CamPose;

/// Number of KITTI odometry sequences with ground truth (00-10).
pub const KITTI_SEQUENCES: usize = 11;

macro_rules! embed {
    ($kind:literal) => {
        [
            include_str!(concat!("../../data/kitti_odometry/", $kind, "/00.txt")),
            include_str!(concat!("../../data/kitti_odometry/", $kind, "/01.txt")),
            include_str!(concat!("../../data/kitti_odometry/", $kind, "/02.txt")),
            include_str!(concat!("../../data/kitti_odometry/", $kind, "/03.txt")),
            include_str!(concat!("../../data/kitti_odometry/", $kind, "/04.txt")),
            include_str!(concat!("../../data/kitti_odometry/", $kind, "/05.txt")),
            include_str!(concat!("../../data/kitti_odometry/", $kind, "/06.txt")),
            include_str!(concat!("../../data/kitti_odometry/", $kind, "/07.txt")),
            include_str!(concat!("../../data/kitti_odometry/", $kind, "/08.txt")),
            include_str!(concat!("../../data/kitti_odometry/", $kind, "/09.txt")),
            include_str!(concat!("../../data/kitti_odometry/", $kind, "/10.txt")),
        ]
    };
}

/// The GT pose files `poses/NN.txt`, verbatim.
pub const POSES_TXT: [&str; KITTI_SEQUENCES] = embed!("poses");
/// The timestamp files `times/NN.txt`, verbatim.
pub const TIMES_TXT: [&str; KITTI_SEQUENCES] = embed!("times");

/// Frames of each sequence (lines of its pose file).
pub const FRAMES: [usize; KITTI_SEQUENCES] = [
    4541, 1101, 4661, 801, 271, 2761, 1101, 1101, 4071, 1591, 1201,
];

/// KITTI odometry P2 of a sequence: `(fx = fy, cx, cy, width, height)` at KITTI's image size.
pub fn calib(seq: usize) -> (f64, f64, f64, usize, usize) {
    match seq {
        0..=2 => (718.856, 607.1928, 185.2157, 1241, 376),
        3 => (721.5377, 609.5593, 172.854, 1242, 375),
        _ => (707.0912, 601.8873, 183.1104, 1226, 370),
    }
}

/// The first `n` lines of `text` (with their line ends), verbatim.
pub fn first_lines(text: &str, n: usize) -> &str {
    let mut end = 0;
    for (i, line) in text.split_inclusive('\n').enumerate() {
        if i == n {
            break;
        }
        end += line.len();
    }
    &text[..end]
}

/// The GT camera-to-world poses and timestamps of sequence `seq`, first `frames` of them.
#[derive(Clone, Debug)]
pub struct KittiTrajectory {
    /// Sequence index 0-10.
    pub seq: usize,
    /// Camera-to-world 4x4 poses (camera 0 = camera 2 here).
    pub poses: Vec<Matrix4<f64>>,
    /// Timestamps (s).
    pub times: Vec<f64>,
}

impl KittiTrajectory {
    /// The first `frames` poses of sequence `seq` (0-10); `frames` larger than the sequence is an error.
    pub fn load(seq: usize, frames: usize) -> Result<Self> {
        if seq >= KITTI_SEQUENCES {
            bail!("KITTI odometry has ground truth for sequences 00-10 only (got {seq:02})");
        }
        if frames > FRAMES[seq] {
            bail!(
                "--frames {frames}: KITTI sequence {seq:02} has only {} frames",
                FRAMES[seq]
            );
        }
        let name = format!("data/kitti_odometry/poses/{seq:02}.txt");
        let traj = fogvo_metrics::poses::parse_kitti_poses(
            first_lines(POSES_TXT[seq], frames),
            Path::new(&name),
        )
        .with_context(|| format!("embedded {name}"))?;
        let tname = format!("data/kitti_odometry/times/{seq:02}.txt");
        let times = fogvo_metrics::poses::parse_times(
            first_lines(TIMES_TXT[seq], frames),
            Path::new(&tname),
        )
        .with_context(|| format!("embedded {tname}"))?;
        let poses = traj.poses();
        if poses.len() != frames || times.len() != frames {
            bail!(
                "embedded KITTI {seq:02}: {} poses and {} times for {frames} frames",
                poses.len(),
                times.len()
            );
        }
        Ok(Self { seq, poses, times })
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.poses.len()
    }

    /// Pose of frame `k` in the renderer's f32 form.
    pub fn pose(&self, k: usize) -> CamPose {
        let m = &self.poses[k.min(self.poses.len().saturating_sub(1))];
        let mut rot = [[0.0f32; 3]; 3];
        for (i, row) in rot.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = m[(i, j)] as f32;
            }
        }
        CamPose {
            rot,
            pos: Vec3::new(m[(0, 3)] as f32, m[(1, 3)] as f32, m[(2, 3)] as f32),
        }
    }
}
