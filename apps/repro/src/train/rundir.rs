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

/// Atomic writes ([`crate::fsutil::write_atomic`]), under the name the other modules use.
pub use crate::fsutil::write_atomic;

/// Paths of one run.
#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// Uses (and creates) `root`, removing the temporaries a killed run left in it
    /// ([`crate::fsutil::remove_stale_temps_tree`]: half-written checkpoints, `latest.json`, samples).
    pub fn create(root: &Path) -> Result<Self> {
        for sub in ["checkpoints", "samples", "plots"] {
            fs::create_dir_all(root.join(sub))
                .with_context(|| format!("creating {}", root.join(sub).display()))?;
        }
        for p in crate::fsutil::remove_stale_temps_tree(root)? {
            eprintln!("repro: removed {}, left by a killed run", p.display());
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
            let kept: Vec<String> = read_jsonl_for_resume(path)?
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
        let line = format!("{value}\n");
        if crate::fsutil::fault_hit("log.torn") {
            // A crash in the middle of the line (fault-injection tests).
            let _ = self.file.write_all(&line.as_bytes()[..line.len() / 2]);
            let _ = self.file.flush();
            crate::fsutil::die();
        }
        self.file
            .write_all(line.as_bytes())
            .with_context(|| format!("writing {}", self.path.display()))?;
        self.file
            .flush()
            .with_context(|| format!("flushing {}", self.path.display()))
    }
}

/// Reads every line of a JSONL file (errors name the line).
pub fn read_jsonl(path: &Path) -> Result<Vec<Value>> {
    let (values, torn) = read_jsonl_lines(path)?;
    match torn {
        Some((line, e)) => Err(e).with_context(|| format!("{}:{line}: bad JSON", path.display())),
        None => Ok(values),
    }
}

/// Reads a JSONL file that a killed run may have left with a torn last line (the crash came in the
/// middle of writing it): that line is dropped with a warning on stderr. A bad line before the last
/// is still an error naming it.
pub fn read_jsonl_for_resume(path: &Path) -> Result<Vec<Value>> {
    let (values, torn) = read_jsonl_lines(path)?;
    if let Some((line, e)) = torn {
        eprintln!(
            "repro: {}:{line}: dropping the torn last line of a killed run ({e})",
            path.display()
        );
    }
    Ok(values)
}

/// A bad line: its 1-based number and the parse error.
type BadLine = (usize, serde_json::Error);

/// The parsed lines, and the number and error of a bad last line; a bad line before the last is an
/// error.
fn read_jsonl_lines(path: &Path) -> Result<(Vec<Value>, Option<BadLine>)> {
    let f = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut out = Vec::new();
    let mut bad: Option<BadLine> = None;
    for (i, line) in BufReader::new(f).split(b'\n').enumerate() {
        let line = line.with_context(|| format!("reading {}", path.display()))?;
        let text = String::from_utf8_lossy(&line);
        if text.trim().is_empty() {
            continue;
        }
        if let Some((n, e)) = bad.take() {
            return Err(e).with_context(|| format!("{}:{n}: bad JSON", path.display()));
        }
        match serde_json::from_str(&text) {
            Ok(v) => out.push(v),
            Err(e) => bad = Some((i + 1, e)),
        }
    }
    Ok((out, bad))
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
    fn resume_drops_a_torn_last_line_but_not_a_torn_middle_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.jsonl");
        fs::write(
            &path,
            "{\"event\":\"start\"}\n{\"step\":1,\"loss\":1.0}\n{\"step\":2,\"lo",
        )
        .unwrap();
        let err = format!("{:#}", read_jsonl(&path).unwrap_err());
        assert!(err.contains("log.jsonl:3: bad JSON"), "{err}");
        let mut log = JsonlLog::open(&path, Some(1)).unwrap();
        log.write(&json!({"step": 2, "loss": 2.0})).unwrap();
        let lines = read_jsonl(&path).unwrap();
        let steps: Vec<u64> = lines.iter().filter_map(|v| v["step"].as_u64()).collect();
        assert_eq!(steps, vec![1, 2]);
        // a bad line with good lines after it is damage, not a crash: still an error naming it
        fs::write(&path, "{\"step\":1}\n{\"st\n{\"step\":2}\n").unwrap();
        let err = format!("{:#}", JsonlLog::open(&path, Some(1)).err().unwrap());
        assert!(err.contains("log.jsonl:2: bad JSON"), "{err}");
        // invalid UTF-8 in the torn tail is dropped the same way
        fs::write(&path, b"{\"step\":1}\n{\"step\":2,\"x\":\"\xe2\x82").unwrap();
        assert_eq!(read_jsonl_for_resume(&path).unwrap().len(), 1);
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
