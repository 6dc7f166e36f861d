//! KITTI readers: odometry and raw layouts, calibration, times, poses, images, velodyne scans,
//! velodyne -> sparse depth (monodepth2's `generate_depth_map`), KITTI 16-bit depth PNGs.
//! Every reader error names the file and what was wrong with it.
//!
//! This is the project's reader API: not every subcommand uses every reader.
#![allow(dead_code)]

pub mod calib;
pub mod images;
pub mod layout;
pub mod object;
pub mod text;
pub mod velodyne;

#[cfg(test)]
pub(crate) mod tests;

use anyhow::{Context, Result};
use std::path::Path;

/// Writes `path` through `write(tmp)` on a temporary name in the same folder, then renames it into
/// place, so an interrupted run never leaves a half-written file under the final name.
pub fn atomic_write(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{}: cannot create folder", dir.display()))?;
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("tmp");
    // keep the extension last so that encoders choosing a format by name still work
    let tmp = dir.join(format!(".{name}.{}.part.{ext}", std::process::id()));
    let res = write(&tmp).and_then(|()| {
        std::fs::rename(&tmp, path).with_context(|| {
            format!(
                "{}: cannot rename {} into place",
                path.display(),
                tmp.display()
            )
        })
    });
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res
}

/// Writes bytes atomically (see [`atomic_write`]).
pub fn atomic_write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    atomic_write(path, |tmp| {
        std::fs::write(tmp, bytes).with_context(|| format!("{}: cannot write", tmp.display()))
    })
}
