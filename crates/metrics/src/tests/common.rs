//! Paths of the fixtures (inside the project, `tests/data/kitti`).

use std::path::PathBuf;

/// `tests/data/kitti/<rel>` of the workspace.
pub fn fixture(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/kitti")
        .join(rel)
}
