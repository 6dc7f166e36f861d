//! Pose files: KITTI odometry (`3x4` row-major, optionally after a frame index), TUM and `times.txt`.
//!
//! * KITTI: one pose per line, the 12 numbers of the row-major `3x4` camera-to-world matrix `[R | t]`
//!   (`P_i` maps a point in camera `i` to the world frame), or 13 numbers whose first is the frame index
//!   (the format of kitti-odom-eval's `result/*/XX.txt`). Without an index, the frame is the line's
//!   position among the data lines (0-based).
//! * TUM: `t tx ty tz qx qy qz qw` (time in seconds, position in metres, unit quaternion, scalar last).
//! * `times.txt`: one timestamp (seconds) per line.
//!
//! Blank lines and lines starting with `#` are skipped. Values are separated by ASCII whitespace
//! (TUM files may also use commas). Errors name the file, the 1-based line and the 1-based column.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix4, Quaternion, Vector3};

use crate::fsutil::write_atomic;
use crate::{MetricsError, Result};

/// Numbers on a KITTI pose line without a frame index.
pub const KITTI_POSE_VALUES: usize = 12;
/// Numbers on a KITTI pose line with a leading frame index.
pub const KITTI_INDEXED_POSE_VALUES: usize = 13;
/// Numbers on a TUM trajectory line.
pub const TUM_POSE_VALUES: usize = 8;

/// One pose of a KITTI trajectory file.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseEntry {
    /// Frame index: the leading index of a 13-column line, else the 0-based position among the data lines.
    pub frame: usize,
    /// Homogeneous `4x4` camera-to-world matrix, last row `[0 0 0 1]`.
    pub pose: Matrix4<f64>,
    /// 1-based line number in the file (for error messages).
    pub line: usize,
}

/// A KITTI trajectory as read from a file, in file order.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Where the poses came from (used in error messages).
    pub source: PathBuf,
    /// The poses in file order.
    pub entries: Vec<PoseEntry>,
    /// Whether the lines carried a leading frame index (13 columns).
    pub indexed: bool,
}

impl Trajectory {
    /// A trajectory of consecutive frames `0..poses.len()` (no file behind it; `source` names it in errors).
    pub fn from_poses(source: impl Into<PathBuf>, poses: &[Matrix4<f64>]) -> Self {
        Self {
            source: source.into(),
            entries: poses
                .iter()
                .enumerate()
                .map(|(i, p)| PoseEntry {
                    frame: i,
                    pose: *p,
                    line: i + 1,
                })
                .collect(),
            indexed: false,
        }
    }

    /// Number of poses.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the trajectory has no pose.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The pose matrices in file order.
    pub fn poses(&self) -> Vec<Matrix4<f64>> {
        self.entries.iter().map(|e| e.pose).collect()
    }
}

/// One line of a TUM trajectory: `t tx ty tz qx qy qz qw`.
#[derive(Debug, Clone, PartialEq)]
pub struct TumPose {
    /// Timestamp (s).
    pub time: f64,
    /// Position (m).
    pub translation: Vector3<f64>,
    /// Orientation quaternion as written (not renormalised); `nalgebra` stores it as `(i, j, k, w)`.
    pub rotation: Quaternion<f64>,
    /// 1-based line number in the file (0 for poses not read from a file).
    pub line: usize,
}

/// Reads a whole text file, mapping the error to [`MetricsError::Io`] naming the file.
pub(crate) fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| MetricsError::io(path, e))
}

/// A data line: its 1-based number and its values.
struct DataLine {
    line: usize,
    values: Vec<f64>,
}

/// Splits `text` into data lines of finite numbers; `commas` also accepts `,` as a separator.
fn data_lines(text: &str, path: &Path, commas: bool) -> Result<Vec<DataLine>> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let tokens = trimmed
            .split(|c: char| c.is_ascii_whitespace() || (commas && c == ','))
            .filter(|t| !t.is_empty());
        let mut values = Vec::with_capacity(KITTI_INDEXED_POSE_VALUES);
        for (j, token) in tokens.enumerate() {
            let value: f64 = token.parse().map_err(|_| MetricsError::Parse {
                path: path.to_path_buf(),
                line,
                column: j + 1,
                token: token.to_string(),
            })?;
            if !value.is_finite() {
                return Err(MetricsError::NotFinite {
                    path: path.to_path_buf(),
                    line,
                    column: j + 1,
                    token: token.to_string(),
                });
            }
            values.push(value);
        }
        out.push(DataLine { line, values });
    }
    if out.is_empty() {
        return Err(MetricsError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(out)
}

/// Reads a KITTI pose file (12 or 13 numbers per line, the same on every line).
pub fn read_kitti_poses(path: &Path) -> Result<Trajectory> {
    parse_kitti_poses(&read_text(path)?, path)
}

/// Parses the text of a KITTI pose file; `path` only names the source in errors.
///
/// Each line `r11 r12 r13 tx r21 r22 r23 ty r31 r32 r33 tz` (optionally after a frame index) becomes
/// `[[r11 r12 r13 tx] [r21 r22 r23 ty] [r31 r32 r33 tz] [0 0 0 1]]`. A frame index must be a
/// non-negative integer and may not repeat.
pub fn parse_kitti_poses(text: &str, path: &Path) -> Result<Trajectory> {
    let lines = data_lines(text, path, false)?;
    let first = lines[0].values.len();
    if first != KITTI_POSE_VALUES && first != KITTI_INDEXED_POSE_VALUES {
        return Err(MetricsError::ColumnCount {
            path: path.to_path_buf(),
            line: lines[0].line,
            expected: format!("{KITTI_POSE_VALUES} or {KITTI_INDEXED_POSE_VALUES}"),
            found: first,
        });
    }
    let indexed = first == KITTI_INDEXED_POSE_VALUES;
    let mut entries = Vec::with_capacity(lines.len());
    let mut seen: Vec<Option<usize>> = Vec::new();
    for (pos, dl) in lines.iter().enumerate() {
        if dl.values.len() != first {
            return Err(MetricsError::ColumnCount {
                path: path.to_path_buf(),
                line: dl.line,
                expected: format!("{first} (as on line {})", lines[0].line),
                found: dl.values.len(),
            });
        }
        let (frame, m) = if indexed {
            let idx = dl.values[0];
            if idx < 0.0 || idx.fract() != 0.0 || idx > u32::MAX as f64 {
                return Err(MetricsError::FrameIndex {
                    path: path.to_path_buf(),
                    line: dl.line,
                    reason: format!("frame index {idx} is not a non-negative integer"),
                });
            }
            (idx as usize, &dl.values[1..])
        } else {
            (pos, &dl.values[..])
        };
        if seen.len() <= frame {
            seen.resize(frame + 1, None);
        }
        if let Some(first_line) = seen[frame] {
            return Err(MetricsError::FrameIndex {
                path: path.to_path_buf(),
                line: dl.line,
                reason: format!("frame index {frame} repeats (first on line {first_line})"),
            });
        }
        seen[frame] = Some(dl.line);
        let pose = Matrix4::new(
            m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8], m[9], m[10], m[11], 0.0, 0.0,
            0.0, 1.0,
        );
        entries.push(PoseEntry {
            frame,
            pose,
            line: dl.line,
        });
    }
    Ok(Trajectory {
        source: path.to_path_buf(),
        entries,
        indexed,
    })
}

/// Largest entry of `|R^T R - I|` accepted for the rotation part `R` of a pose ([`check_rotations`]).
/// Poses written with 6 significant digits (KITTI's ground truth) are orthonormal to about 1e-6.
pub const ROTATION_TOLERANCE: f64 = 1e-3;

impl Trajectory {
    /// Checks that every pose's `3x3` part `R` is a rotation: `max |R^T R - I| <= tol` (orthonormal)
    /// and `det R > 0` (not a reflection). The error names the file and line of the first that is not.
    pub fn check_rotations(&self, tol: f64) -> Result<()> {
        for e in &self.entries {
            let r = e.pose.fixed_view::<3, 3>(0, 0).into_owned();
            let dev = (r.transpose() * r - nalgebra::Matrix3::identity()).amax();
            let fail = |reason: String| MetricsError::NotRotation {
                path: self.source.clone(),
                line: e.line,
                reason,
            };
            if dev.is_nan() || dev > tol {
                return Err(fail(format!(
                    "max |R^T R - I| = {dev:.3e} exceeds the tolerance {tol:.0e}"
                )));
            }
            let det = r.determinant();
            if det <= 0.0 {
                return Err(fail(format!("det R = {det:.6} (a reflection), need +1")));
            }
        }
        Ok(())
    }
}

/// Formats poses as KITTI lines (12 numbers, shortest round-trip decimal form).
pub fn format_kitti_poses(poses: &[Matrix4<f64>]) -> String {
    let mut s = String::with_capacity(poses.len() * 12 * 24);
    for p in poses {
        for r in 0..3 {
            for c in 0..4 {
                let sep = if r == 0 && c == 0 { "" } else { " " };
                // Writing to a String cannot fail.
                let _ = write!(s, "{sep}{:e}", p[(r, c)]);
            }
        }
        s.push('\n');
    }
    s
}

/// Writes poses as a KITTI pose file (12 numbers per line), atomically.
pub fn write_kitti_poses(path: &Path, poses: &[Matrix4<f64>]) -> Result<()> {
    write_atomic(path, format_kitti_poses(poses).as_bytes())
}

/// Reads a TUM trajectory file (`t tx ty tz qx qy qz qw`).
pub fn read_tum(path: &Path) -> Result<Vec<TumPose>> {
    parse_tum(&read_text(path)?, path)
}

/// Parses the text of a TUM trajectory file; `path` only names the source in errors.
pub fn parse_tum(text: &str, path: &Path) -> Result<Vec<TumPose>> {
    let lines = data_lines(text, path, true)?;
    lines
        .into_iter()
        .map(|dl| {
            if dl.values.len() != TUM_POSE_VALUES {
                return Err(MetricsError::ColumnCount {
                    path: path.to_path_buf(),
                    line: dl.line,
                    expected: TUM_POSE_VALUES.to_string(),
                    found: dl.values.len(),
                });
            }
            let v = &dl.values;
            Ok(TumPose {
                time: v[0],
                translation: Vector3::new(v[1], v[2], v[3]),
                rotation: Quaternion::new(v[7], v[4], v[5], v[6]),
                line: dl.line,
            })
        })
        .collect()
}

/// Formats TUM lines with full (shortest round-trip) precision.
pub fn format_tum(poses: &[TumPose]) -> String {
    let mut s = String::with_capacity(poses.len() * 8 * 20);
    for p in poses {
        let q = &p.rotation;
        let _ = writeln!(
            s,
            "{} {} {} {} {} {} {} {}",
            p.time, p.translation.x, p.translation.y, p.translation.z, q.i, q.j, q.k, q.w
        );
    }
    s
}

/// Writes a TUM trajectory file atomically.
pub fn write_tum(path: &Path, poses: &[TumPose]) -> Result<()> {
    write_atomic(path, format_tum(poses).as_bytes())
}

/// Reads a KITTI `times.txt` (one timestamp in seconds per line).
pub fn read_times(path: &Path) -> Result<Vec<f64>> {
    parse_times(&read_text(path)?, path)
}

/// Parses the text of a `times.txt`; `path` only names the source in errors.
pub fn parse_times(text: &str, path: &Path) -> Result<Vec<f64>> {
    data_lines(text, path, false)?
        .into_iter()
        .map(|dl| {
            if dl.values.len() != 1 {
                return Err(MetricsError::ColumnCount {
                    path: path.to_path_buf(),
                    line: dl.line,
                    expected: "1".to_string(),
                    found: dl.values.len(),
                });
            }
            Ok(dl.values[0])
        })
        .collect()
}
