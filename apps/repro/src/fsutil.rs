//! File helpers of the app, in one place: atomic writes under one temporary-name scheme, directory
//! listings that never return a temporary, and the removal of the temporaries that killed runs leave.
//!
//! A file `DIR/NAME` is written as `DIR/.NAME.tmp-PID-N` (hidden, and never ending in NAME's
//! extension, so no reader that picks files by extension can mistake it for output), then renamed
//! over `DIR/NAME`. A folder written as a whole (a checkpoint) uses `DIR/.NAME.tmp-PID`. A killed
//! run leaves such names behind; [`remove_stale_temps`] deletes those whose process is gone,
//! including the names of earlier builds (`.NAME.PID.part.EXT`, `.tmp-PID-NAME`).

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context, Result};

/// The tag of every temporary name: `.NAME.tmp-PID-N`.
pub const TMP_TAG: &str = ".tmp-";

/// Distinguishes the temporaries of concurrent writes (worker threads) of one process.
static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".to_string())
}

fn parent(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// A fresh temporary sibling of `path` for a file: `DIR/.NAME.tmp-PID-N`.
pub fn tmp_file_for(path: &Path) -> PathBuf {
    let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    parent(path).join(format!(
        ".{}{TMP_TAG}{}-{n}",
        file_name(path),
        std::process::id()
    ))
}

/// The temporary sibling of a folder written as a whole: `DIR/.NAME.tmp-PID`.
pub fn tmp_dir_for(path: &Path) -> PathBuf {
    parent(path).join(format!(
        ".{}{TMP_TAG}{}",
        file_name(path),
        std::process::id()
    ))
}

/// Writes `bytes` to `path` through a temporary sibling ([`tmp_file_for`]) and a rename, creating
/// the folder; a reader never sees a half-written file and a failed write leaves nothing behind.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_all_atomic(&[(path.to_path_buf(), bytes.to_vec())])
}

/// Writes several files as one step: every temporary is written first (and all are removed again if
/// any fails, so nothing is written), then each is renamed into place in the given order (the last
/// one can mark the group finished).
pub fn write_all_atomic(files: &[(PathBuf, Vec<u8>)]) -> Result<()> {
    let mut written: Vec<(PathBuf, &Path)> = Vec::with_capacity(files.len());
    let mut stage = || -> Result<()> {
        for (path, bytes) in files {
            let dir = parent(path);
            fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
            let tmp = tmp_file_for(path);
            let mut f = fs::File::create(&tmp)
                .with_context(|| format!("{}: cannot create", tmp.display()))?;
            written.push((tmp.clone(), path));
            f.write_all(bytes)
                .with_context(|| format!("{}: cannot write", tmp.display()))?;
            f.sync_all().ok();
        }
        Ok(())
    };
    if let Err(e) = stage() {
        for (tmp, _) in &written {
            let _ = fs::remove_file(tmp);
        }
        return Err(e);
    }
    fault_point("write.staged");
    for (i, (tmp, path)) in written.iter().enumerate() {
        if i > 0 {
            fault_point("write.between_renames");
        }
        if let Err(e) = fs::rename(tmp, path) {
            for (t, _) in &written[i..] {
                let _ = fs::remove_file(t);
            }
            return Err(e).with_context(|| {
                format!(
                    "{}: cannot rename {} into place",
                    path.display(),
                    tmp.display()
                )
            });
        }
    }
    Ok(())
}

/// Encodes an image as PNG bytes (in memory, so the file itself goes through [`write_atomic`]).
pub fn png_bytes(img: &image::DynamicImage, what: &Path) -> Result<Vec<u8>> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .with_context(|| format!("{}: cannot encode PNG", what.display()))?;
    Ok(out.into_inner())
}

/// Writes an image as a PNG, atomically.
pub fn write_png(path: &Path, img: &image::DynamicImage) -> Result<()> {
    write_atomic(path, &png_bytes(img, path)?)
}

/// Whether a file name is hidden (starts with `.`): temporaries always are, and readers skip them.
pub fn is_hidden(name: &str) -> bool {
    name.starts_with('.')
}

/// The process id inside a temporary name of this or an earlier build, `None` for any other name:
/// `.NAME.tmp-PID`, `.NAME.tmp-PID-N`, `.tmp-PID-NAME`, `.NAME.PID.part.EXT`.
pub fn temp_pid(name: &str) -> Option<u32> {
    if !is_hidden(name) {
        return None;
    }
    let digits = |s: &str| -> Option<u32> {
        let d: String = s.chars().take_while(char::is_ascii_digit).collect();
        if d.is_empty() { None } else { d.parse().ok() }
    };
    if let Some(rest) = name.strip_prefix(TMP_TAG) {
        return digits(rest);
    }
    if let Some(at) = name.rfind(TMP_TAG) {
        let rest = &name[at + TMP_TAG.len()..];
        let pid = digits(rest)?;
        let tail = &rest[pid.to_string().len()..];
        let counter_ok = tail.is_empty()
            || tail
                .strip_prefix('-')
                .is_some_and(|c| !c.is_empty() && c.chars().all(|ch| ch.is_ascii_digit()));
        return counter_ok.then_some(pid);
    }
    if let Some(at) = name.find(".part.") {
        let head = &name[..at];
        let pid_text = &head[head.rfind('.')? + 1..];
        return digits(pid_text).filter(|p| p.to_string() == pid_text);
    }
    None
}

/// Whether process `pid` may still be writing: this process, or any process that `/proc` lists.
/// Without `/proc` every process counts as alive (nothing is removed).
pub fn pid_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let proc_dir = Path::new("/proc");
    !proc_dir.is_dir() || proc_dir.join(pid.to_string()).exists()
}

/// Removes the temporaries of dead processes directly inside `dir` (files and whole temporary
/// folders); returns what was removed. A missing `dir` removes nothing.
pub fn remove_stale_temps(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut removed = Vec::new();
    let Ok(rd) = fs::read_dir(dir) else {
        return Ok(removed);
    };
    for entry in rd.filter_map(|e| e.ok()) {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = temp_pid(&name) else {
            continue;
        };
        if pid_alive(pid) {
            continue;
        }
        let path = entry.path();
        let res = if entry.file_type().is_ok_and(|t| t.is_dir()) {
            fs::remove_dir_all(&path)
        } else {
            fs::remove_file(&path)
        };
        res.with_context(|| format!("{}: cannot remove a stale temporary", path.display()))?;
        removed.push(path);
    }
    Ok(removed)
}

/// [`remove_stale_temps`] in `root` and every folder below it (symbolic links are not followed).
pub fn remove_stale_temps_tree(root: &Path) -> Result<Vec<PathBuf>> {
    let mut removed = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        removed.extend(remove_stale_temps(&dir)?);
        let Ok(rd) = fs::read_dir(&dir) else {
            continue;
        };
        for e in rd.filter_map(|e| e.ok()) {
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                stack.push(e.path());
            }
        }
    }
    Ok(removed)
}

/// Sorted regular files of `dir` whose extension is `ext` (any case), hidden names excluded.
pub fn list_files(dir: &Path, ext: &str) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = fs::read_dir(dir)
        .with_context(|| format!("listing {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension().is_some_and(|e| e.eq_ignore_ascii_case(ext))
                && !p
                    .file_name()
                    .is_some_and(|n| is_hidden(&n.to_string_lossy()))
        })
        .collect();
    v.sort();
    Ok(v)
}

/// The environment variable that arms a fault point (tests only): `POINT` or `POINT@K` makes the
/// process kill itself with SIGKILL at the K-th (default: first) time it reaches `POINT`.
pub const FAULT_ENV: &str = "FOGVO_FAULT";

/// Whether this call is the armed hit of fault point `point` (see [`FAULT_ENV`]); `false` whenever
/// the variable is unset, which is every run but the fault-injection tests.
pub fn fault_hit(point: &str) -> bool {
    static ARMED: std::sync::OnceLock<Option<(String, u64)>> = std::sync::OnceLock::new();
    static HITS: AtomicU64 = AtomicU64::new(0);
    let armed = ARMED.get_or_init(|| {
        let v = std::env::var(FAULT_ENV).ok()?;
        let (name, k) = match v.split_once('@') {
            Some((n, k)) => (n.to_string(), k.parse().ok()?),
            None => (v, 1),
        };
        Some((name, k))
    });
    match armed {
        Some((name, k)) if name == point => HITS.fetch_add(1, Ordering::SeqCst) + 1 == *k,
        _ => false,
    }
}

/// Kills this process with SIGKILL (no destructor, no flush), as a crash or `kill -9` would.
pub fn die() -> ! {
    let _ = std::process::Command::new("kill")
        .args(["-KILL", &std::process::id().to_string()])
        .status();
    loop {
        std::thread::sleep(std::time::Duration::from_secs(1));
    }
}

/// SIGKILLs the process here when [`FAULT_ENV`] arms `point` ([`fault_hit`]).
pub fn fault_point(point: &str) {
    if fault_hit(point) {
        die();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporaries_never_end_in_the_real_extension_and_carry_the_pid() {
        let p = Path::new("/x/000001.png");
        let t = tmp_file_for(p);
        let name = t.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with(".000001.png.tmp-"), "{name}");
        assert_ne!(t.extension().unwrap(), "png");
        assert_eq!(temp_pid(&name), Some(std::process::id()));
        let d = tmp_dir_for(Path::new("/c/step-00000004"));
        let dname = d.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(temp_pid(&dname), Some(std::process::id()));
    }

    #[test]
    fn temp_pid_knows_every_scheme_and_nothing_else() {
        assert_eq!(temp_pid(".latest.json.tmp-4242"), Some(4242));
        assert_eq!(temp_pid(".a.png.tmp-4242-7"), Some(4242));
        assert_eq!(temp_pid(".tmp-4242-depth.safetensors"), Some(4242));
        assert_eq!(temp_pid(".000001.png.4242.part.png"), Some(4242));
        assert_eq!(temp_pid(".step-00000004.tmp-99"), Some(99));
        for other in [
            "000001.png",
            ".hidden",
            ".a.tmp-x",
            ".a.tmp-12-",
            ".a.tmp-12x",
            ".a.b.part.png",
            "a.tmp-12",
            "",
        ] {
            assert_eq!(temp_pid(other), None, "{other}");
        }
    }

    #[test]
    fn stale_temps_of_dead_processes_go_live_ones_and_real_files_stay() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        // a process id that cannot exist (above the kernel's pid_max of 2^22)
        let dead = 4_194_304 + 17;
        let me = std::process::id();
        for name in [
            format!(".000001.png.{dead}.part.png"),
            format!(".latest.json.tmp-{dead}"),
            format!(".a.txt.tmp-{me}-0"),
            "000001.png".to_string(),
            ".keep".to_string(),
        ] {
            fs::write(d.join(&name), b"x").unwrap();
        }
        fs::create_dir_all(d.join(format!(".step-00000002.tmp-{dead}/sub"))).unwrap();
        fs::write(
            d.join(format!(".step-00000002.tmp-{dead}/sub/w.safetensors")),
            b"x",
        )
        .unwrap();
        fs::create_dir_all(d.join("seq")).unwrap();
        fs::write(d.join(format!("seq/.f.png.tmp-{dead}-3")), b"x").unwrap();
        let removed = remove_stale_temps_tree(d).unwrap();
        assert_eq!(removed.len(), 4, "{removed:?}");
        let mut left: Vec<String> = fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(
            left,
            vec![
                ".a.txt.tmp-".to_string() + &format!("{me}-0"),
                ".keep".into(),
                "000001.png".into(),
                "seq".into()
            ]
        );
        assert_eq!(fs::read_dir(d.join("seq")).unwrap().count(), 0);
        // readers skip hidden names whatever their extension
        fs::write(d.join(".x.png"), b"x").unwrap();
        assert_eq!(list_files(d, "png").unwrap(), vec![d.join("000001.png")]);
    }

    #[test]
    fn a_group_write_that_fails_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let ok = dir.path().join("a/one.png");
        // a folder cannot be created below a regular file
        fs::write(dir.path().join("file"), b"x").unwrap();
        let bad = dir.path().join("file/sub/two.png");
        let err =
            write_all_atomic(&[(ok.clone(), b"1".to_vec()), (bad, b"2".to_vec())]).unwrap_err();
        assert!(format!("{err:#}").contains("file/sub"), "{err:#}");
        assert!(!ok.exists());
        assert_eq!(fs::read_dir(dir.path().join("a")).unwrap().count(), 0);
        write_all_atomic(&[(ok.clone(), b"1".to_vec())]).unwrap();
        assert_eq!(fs::read(&ok).unwrap(), b"1");
        assert_eq!(fs::read_dir(dir.path().join("a")).unwrap().count(), 1);
    }
}
