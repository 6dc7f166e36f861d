//! Atomic file output: write to a temporary name in the same directory, then rename.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::{MetricsError, Result};

/// Distinguishes the temporary files of concurrent writes within one process.
static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes `bytes` to `path` atomically: the data go to a temporary file next to `path`
/// (`.NAME.tmp-PID-N`) which is then renamed over `path`, so a reader never sees a partial file and a
/// failed write leaves no output behind.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let name = path
        .file_name()
        .ok_or_else(|| MetricsError::InvalidArgument {
            name: "path",
            reason: format!("{} has no file name", path.display()),
        })?
        .to_string_lossy()
        .into_owned();
    let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    let tmp = path.with_file_name(format!(".{name}.tmp-{}-{n}", std::process::id()));
    let result = (|| -> std::io::Result<()> {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.flush()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(source) = result {
        // Best effort: the temporary file must not stay behind; the original error is what matters.
        let _ = std::fs::remove_file(&tmp);
        return Err(MetricsError::io(path, source));
    }
    Ok(())
}
