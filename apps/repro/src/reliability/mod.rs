//! Interrupted, repeated and hostile runs of the real `repro` command line (issue 17).
//!
//! * [`bad_input`]: the bad-input table: exit status, the file / line / key in the message, nothing
//!   partial written, no backtrace with `RUST_BACKTRACE=1`.
//! * [`faults`]: SIGKILL of `repro fog` and `repro train` at fixed points (`FOGVO_FAULT`, see
//!   [`crate::fsutil::fault_point`]), then resume: the result is the uninterrupted run's.
//! * [`fuzz`]: the text parsers (calib, times, poses, raw timestamps, the training config) on
//!   arbitrary and mutated bytes, a fixed number of cases, no panic.
//!
//! A child process is this test executable re-run with [`CHILD_ENV`] set, which makes
//! [`child_entry`] call `run_cli` exactly as `main` does and exit with its status; [`run`] also
//! offers the same call in this process, where a second of libtorch start-up per case is not needed.

mod bad_input;
mod faults;
mod fuzz;

use std::path::{Path, PathBuf};
use std::process::Command;

/// Environment variable holding the child's arguments, separated by `\x1f`.
pub const CHILD_ENV: &str = "FOGVO_REPRO_CHILD_ARGS";

/// The child's entry: returns at once unless [`CHILD_ENV`] is set, then runs and exits.
#[test]
fn child_entry() {
    let Ok(args) = std::env::var(CHILD_ENV) else {
        return;
    };
    let argv = std::iter::once("repro".to_string()).chain(
        args.split('\x1f')
            .filter(|a| !a.is_empty())
            .map(String::from),
    );
    std::process::exit(crate::run_cli(argv));
}

/// What a child run gave.
#[derive(Debug)]
pub struct Outcome {
    /// Exit status (`None`: killed by a signal).
    pub code: Option<i32>,
    /// Standard output.
    pub stdout: String,
    /// Standard error.
    pub stderr: String,
}

/// Runs `repro ARGS` in a child process with `RUST_BACKTRACE=1` and the extra environment `env`.
pub fn repro<S: AsRef<str>>(args: &[S], env: &[(&str, &str)]) -> Outcome {
    let joined: Vec<&str> = args.iter().map(AsRef::as_ref).collect();
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.args(["--exact", "reliability::child_entry", "--nocapture", "-q"])
        .args(["--test-threads", "1"])
        .env(CHILD_ENV, joined.join("\x1f"))
        .env("RUST_BACKTRACE", "1")
        .env_remove(crate::fsutil::FAULT_ENV);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd.output().unwrap();
    Outcome {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Environment variable: when set, [`run`] always uses a child process.
pub const ALL_CHILD_ENV: &str = "FOGVO_TEST_ALL_CHILD";

/// Runs `repro ARGS` through `run_cli_to`, the function `main` calls, in this process (stderr is
/// the text `main` would print there), or in a child process of the real entry point when `child`
/// or [`ALL_CHILD_ENV`] is set. A child process costs about a second: libtorch's start-up.
pub fn run<S: AsRef<str>>(args: &[S], child: bool) -> Outcome {
    if child || std::env::var_os(ALL_CHILD_ENV).is_some() {
        return repro(args, &[]);
    }
    let mut err = Vec::new();
    let argv = std::iter::once("repro").chain(args.iter().map(AsRef::as_ref));
    let code = crate::run_cli_to(argv, &mut err);
    Outcome {
        code: Some(code),
        stdout: String::new(),
        stderr: String::from_utf8_lossy(&err).into_owned(),
    }
}

/// Every file below `root` (relative paths, sorted); missing root: none.
pub fn tree(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(root).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

/// Temporary files and folders (any scheme, live or dead) anywhere below `root`.
pub fn temporaries(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            if crate::fsutil::temp_pid(&name).is_some() {
                out.push(p.clone());
            }
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    out
}

/// A tiny odometry tree `root/sequences/00` (`frames` RGB frames of 48x32 on camera 2, calib,
/// times, poses) and dense depth PNGs mirroring it under `depth_root`.
pub fn tiny_odometry(root: &Path, depth_root: &Path, frames: usize) {
    let seq = root.join("sequences/00");
    std::fs::create_dir_all(seq.join("image_2")).unwrap();
    let p = "40 0 24 0 0 40 16 0 0 0 1 0";
    std::fs::write(
        seq.join("calib.txt"),
        format!("P0: {p}\nP1: {p}\nP2: {p}\nP3: {p}\n"),
    )
    .unwrap();
    let mut times = String::new();
    let mut poses = String::new();
    for i in 0..frames {
        let img = image::RgbImage::from_fn(48, 32, |x, y| {
            image::Rgb([(x * 5) as u8, (y * 7) as u8, (40 + 20 * i) as u8])
        });
        img.save(seq.join(format!("image_2/{i:06}.png"))).unwrap();
        let d = fogvo_haze::Plane::from_fn(48, 32, |x, y| 5.0 + x as f32 + 2.0 * y as f32).unwrap();
        crate::kitti::images::save_depth_png(
            &depth_root.join(format!("sequences/00/image_2/{i:06}.png")),
            &d,
        )
        .unwrap();
        times.push_str(&format!("{:e}\n", i as f64 * 0.1));
        poses.push_str(&format!("1 0 0 0 0 1 0 0 0 0 1 {}\n", i as f64 * 0.5));
    }
    std::fs::write(seq.join("times.txt"), times).unwrap();
    std::fs::create_dir_all(root.join("poses")).unwrap();
    std::fs::write(root.join("poses/00.txt"), poses).unwrap();
}
