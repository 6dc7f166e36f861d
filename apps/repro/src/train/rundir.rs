//! The run directory: its layout, atomic file writes and the `log.jsonl` writer.
//!
//! ```text
//! RUN_DIR/config.toml        the resolved config of the run
//! RUN_DIR/log.jsonl          one JSON object per logged step (every loss term), plus event lines
//! RUN_DIR/checkpoints/       step-NNNNNNNN/ folders and latest.json (see checkpoint.rs)
//! RUN_DIR/samples/           PNGs of synthesised images, depth and transmission
//! RUN_DIR/eval/              predictions and metrics written by `repro eval`
//! RUN_DIR/plots/             training curves, trajectories, depth panels (PNG + SVG)
//! ```

use std::fs::{self, File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde_json::Value;

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename, so a reader
/// never sees a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().unwrap_or_else(|| Path::new("."));
    fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    {
        let mut f = File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        f.write_all(bytes)
            .with_context(|| format!("writing {}", tmp.display()))?;
        f.sync_all().ok();
    }
    fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} -> {}", tmp.display(), path.display()))?;
    Ok(())
}

/// A temporary sibling path for a file that a library writes itself (safetensors, PNG): write there,
/// then [`commit_tmp`]. The temporary name keeps the extension, which some writers dispatch on.
pub fn tmp_path(path: &Path) -> PathBuf {
    let dir = path.parent().unwrap_or_else(|| Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    dir.join(format!(".tmp-{}-{name}", std::process::id()))
}

/// Renames a file written at [`tmp_path`] to its final name.
pub fn commit_tmp(path: &Path) -> Result<()> {
    let tmp = tmp_path(path);
    fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} -> {}", tmp.display(), path.display()))
}

/// Paths of one run.
#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// Uses (and creates) `root`.
    pub fn create(root: &Path) -> Result<Self> {
        for sub in ["checkpoints", "samples", "plots"] {
            fs::create_dir_all(root.join(sub))
                .with_context(|| format!("creating {}", root.join(sub).display()))?;
        }
        Ok(Self {
            root: root.to_path_buf(),
        })
    }

    /// Opens an existing run (for `repro eval`).
    pub fn open(root: &Path) -> Result<Self> {
        if !root.join("config.toml").is_file() {
            anyhow::bail!("{} is not a run directory (no config.toml)", root.display());
        }
        Ok(Self {
            root: root.to_path_buf(),
        })
    }

    /// `config.toml`.
    pub fn config(&self) -> PathBuf {
        self.root.join("config.toml")
    }
    /// `log.jsonl`.
    pub fn log(&self) -> PathBuf {
        self.root.join("log.jsonl")
    }
    /// `checkpoints/`.
    pub fn checkpoints(&self) -> PathBuf {
        self.root.join("checkpoints")
    }
    /// `samples/`.
    pub fn samples(&self) -> PathBuf {
        self.root.join("samples")
    }
    /// `plots/`.
    pub fn plots(&self) -> PathBuf {
        self.root.join("plots")
    }
}

/// Appends JSON lines to `log.jsonl`, flushed after every line (a killed run loses nothing logged).
pub struct JsonlLog {
    file: File,
    path: PathBuf,
}

impl JsonlLog {
    /// Opens for appending. With `keep_until = Some(step)` (resume) the file is first rewritten
    /// without the step lines after `step`, which the resumed run will log again.
    pub fn open(path: &Path, keep_until: Option<u64>) -> Result<Self> {
        if let Some(step) = keep_until
            && path.is_file()
        {
            let kept: Vec<String> = read_jsonl(path)?
                .into_iter()
                .filter(|v| {
                    v.get("step")
                        .and_then(Value::as_u64)
                        .is_none_or(|s| s <= step)
                })
                .map(|v| v.to_string())
                .collect();
            let mut text = kept.join("\n");
            if !text.is_empty() {
                text.push('\n');
            }
            write_atomic(path, text.as_bytes())?;
        } else if keep_until.is_none() && path.is_file() {
            fs::remove_file(path).with_context(|| format!("removing old {}", path.display()))?;
        }
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        Ok(Self {
            file,
            path: path.to_path_buf(),
        })
    }

    /// Appends one object.
    pub fn write(&mut self, value: &Value) -> Result<()> {
        writeln!(self.file, "{value}")
            .with_context(|| format!("writing {}", self.path.display()))?;
        self.file
            .flush()
            .with_context(|| format!("flushing {}", self.path.display()))
    }
}

/// Reads every line of a JSONL file (errors name the line).
pub fn read_jsonl(path: &Path) -> Result<Vec<Value>> {
    let f = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in BufReader::new(f).lines().enumerate() {
        let line = line.with_context(|| format!("reading {}", path.display()))?;
        if line.trim().is_empty() {
            continue;
        }
        out.push(
            serde_json::from_str(&line)
                .with_context(|| format!("{}:{}: bad JSON", path.display(), i + 1))?,
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn resume_truncates_later_steps() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.jsonl");
        let mut log = JsonlLog::open(&path, None).unwrap();
        log.write(&json!({"event": "start"})).unwrap();
        for s in [1u64, 2, 3, 4] {
            log.write(&json!({"step": s, "loss": s as f64})).unwrap();
        }
        drop(log);
        let mut log = JsonlLog::open(&path, Some(2)).unwrap();
        log.write(&json!({"step": 3, "loss": 30.0})).unwrap();
        let lines = read_jsonl(&path).unwrap();
        assert_eq!(lines.len(), 4);
        assert_eq!(lines[3]["loss"], 30.0);
        assert_eq!(lines[0]["event"], "start");
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.json");
        write_atomic(&path, b"1").unwrap();
        write_atomic(&path, b"22").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"22");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
