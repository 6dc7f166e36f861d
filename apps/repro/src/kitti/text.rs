//! KITTI text files: `times.txt` (one time in seconds per frame) and `poses/XX.txt` (one row-major
//! 3x4 camera-0-to-world matrix per frame). Every error names the file and line.

use anyhow::{Context, Result, bail};
use nalgebra::Matrix4;
use std::path::Path;

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))
}

/// Reads `times.txt`: one finite number (seconds) per non-empty line.
pub fn read_times(path: &Path) -> Result<Vec<f64>> {
    parse_times(&read_text(path)?, path)
}

/// Parses the text of a `times.txt` (`path` names it in errors).
pub fn parse_times(text: &str, path: &Path) -> Result<Vec<f64>> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let v: f64 = line.parse().with_context(|| {
            format!("{}: line {}: not a number: {line:?}", path.display(), i + 1)
        })?;
        if !v.is_finite() {
            bail!("{}: line {}: non-finite time {v}", path.display(), i + 1);
        }
        out.push(v);
    }
    Ok(out)
}

/// Reads a KITTI pose file: 12 numbers per line (a row-major 3x4 `[R | t]`, camera 0 to world),
/// returned as 4x4 matrices.
pub fn read_poses(path: &Path) -> Result<Vec<Matrix4<f64>>> {
    parse_poses(&read_text(path)?, path)
}

/// Parses the text of a KITTI pose file (`path` names it in errors).
pub fn parse_poses(text: &str, path: &Path) -> Result<Vec<Matrix4<f64>>> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let vals: Vec<f64> = line
            .split_whitespace()
            .map(str::parse)
            .collect::<std::result::Result<_, _>>()
            .with_context(|| {
                format!(
                    "{}: line {}: not a number in {line:?}",
                    path.display(),
                    i + 1
                )
            })?;
        if vals.len() != 12 {
            bail!(
                "{}: line {}: {} numbers, expected 12",
                path.display(),
                i + 1,
                vals.len()
            );
        }
        if vals.iter().any(|v| !v.is_finite()) {
            bail!("{}: line {}: non-finite value", path.display(), i + 1);
        }
        let mut m = Matrix4::identity();
        for r in 0..3 {
            for c in 0..4 {
                m[(r, c)] = vals[r * 4 + c];
            }
        }
        out.push(m);
    }
    Ok(out)
}

/// Reads a raw-layout `timestamps.txt` (`YYYY-MM-DD HH:MM:SS.fffffffff` per line) as seconds
/// relative to the first line.
pub fn read_raw_timestamps(path: &Path) -> Result<Vec<f64>> {
    parse_raw_timestamps(&read_text(path)?, path)
}

/// Parses the text of a raw-layout `timestamps.txt` (`path` names it in errors).
pub fn parse_raw_timestamps(text: &str, path: &Path) -> Result<Vec<f64>> {
    let mut abs = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let bad = || {
            format!(
                "{}: line {}: expected `YYYY-MM-DD HH:MM:SS.f`, got {line:?}",
                path.display(),
                i + 1
            )
        };
        let (date, time) = line.split_once(' ').with_context(bad)?;
        let day: i64 = date
            .rsplit('-')
            .next()
            .with_context(bad)?
            .parse()
            .with_context(bad)?;
        let mut hms = time.split(':');
        let h: f64 = hms.next().with_context(bad)?.parse().with_context(bad)?;
        let m: f64 = hms.next().with_context(bad)?.parse().with_context(bad)?;
        let s: f64 = hms.next().with_context(bad)?.parse().with_context(bad)?;
        abs.push(day as f64 * 86_400.0 + h * 3600.0 + m * 60.0 + s);
    }
    let t0 = abs.first().copied().unwrap_or(0.0);
    Ok(abs.into_iter().map(|t| t - t0).collect())
}
