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

use anyhow::Result;
use std::path::Path;

/// Writes `path` through `write(tmp)` on a temporary name in the same folder, then renames it into
/// place, so an interrupted run never leaves a half-written file under the final name. The temporary
/// is [`crate::fsutil::tmp_file_for`]'s (hidden, not ending in the real extension): `write` must not
/// pick a format from the name.
pub fn atomic_write(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)
        .map_err(|e| anyhow::anyhow!("{}: cannot create folder: {e}", dir.display()))?;
    let tmp = crate::fsutil::tmp_file_for(path);
    let res = write(&tmp).and_then(|()| {
        std::fs::rename(&tmp, path).map_err(|e| {
            anyhow::anyhow!(
                "{}: cannot rename {} into place: {e}",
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

/// Writes bytes atomically ([`crate::fsutil::write_atomic`]).
pub fn atomic_write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    crate::fsutil::write_atomic(path, bytes)
}
