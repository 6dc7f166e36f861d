//! Checkpoints: one folder per saved step, committed by a rename, pointed to by `latest.json`.
//!
//! ```text
//! checkpoints/step-00000500/<net>.safetensors      one file per network (VarStore, all variables incl. BN stats)
//! checkpoints/step-00000500/adam_<opt>.safetensors Adam moments m and v (named m/<var>, v/<var>): g, d, f (flow)
//! checkpoints/step-00000500/state.json             step, optimiser steps and hyper-parameters, RNG state, losses
//! checkpoints/latest.json                          {"step": 500, "dir": "step-00000500"}
//! ```
//! The folder is written under a temporary name and renamed when complete; `latest.json` is then
//! replaced atomically. A run killed at any moment therefore finds the previous complete checkpoint.
//! The last [`KEEP_CHECKPOINTS`] folders are kept.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use tch::nn::VarStore;

use super::adam::{Adam, AdamState};
use super::rundir::write_atomic;

/// How many step folders survive pruning.
pub const KEEP_CHECKPOINTS: usize = 2;

/// `checkpoints/latest.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Latest {
    /// Step of the latest complete checkpoint.
    pub step: u64,
    /// Its folder name inside `checkpoints/`.
    pub dir: String,
}

/// The random state needed to continue a run exactly. All randomness of the trainer is derived
/// from `seed` and the step (data order per epoch, augmentation and dropout per step), so the
/// state is the seed plus the position.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RngState {
    /// Master seed.
    pub seed: u64,
    /// Next step to run.
    pub next_step: u64,
}

/// `state.json` of a checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainState {
    /// Format version of this file.
    pub format: u32,
    /// Steps completed.
    pub step: u64,
    /// Variant name.
    pub variant: String,
    /// Generator optimiser.
    pub adam_g: AdamState,
    /// Discriminator optimiser (absent when the variant has no discriminator).
    pub adam_d: Option<AdamState>,
    /// Flow-net optimiser of GeoNet's second stage (absent without `[flow]`, and in checkpoints
    /// written before the key existed).
    #[serde(default)]
    pub adam_f: Option<AdamState>,
    /// RNG state.
    pub rng: RngState,
    /// Networks saved, in order.
    pub nets: Vec<String>,
    /// Loss terms of the last completed step.
    pub last_losses: serde_json::Value,
}

/// Current format version.
pub const FORMAT: u32 = 1;

fn step_dir_name(step: u64) -> String {
    format!("step-{step:08}")
}

/// The optimisers of a checkpoint: generator, discriminator, flow net.
pub struct Optimisers<'a> {
    /// Generator (depth, pose, clear-image nets).
    pub g: &'a Adam,
    /// Discriminator.
    pub d: Option<&'a Adam>,
    /// Flow net (GeoNet's second stage).
    pub f: Option<&'a Adam>,
}

/// Saves a checkpoint of `nets` and the optimisers; returns its folder.
pub fn save(
    ckpt_root: &Path,
    state: &TrainState,
    nets: &[(&str, &VarStore)],
    adam: &Optimisers<'_>,
) -> Result<PathBuf> {
    fs::create_dir_all(ckpt_root).with_context(|| format!("creating {}", ckpt_root.display()))?;
    crate::fsutil::remove_stale_temps(ckpt_root)?;
    let name = step_dir_name(state.step);
    let tmp = crate::fsutil::tmp_dir_for(&ckpt_root.join(&name));
    if tmp.exists() {
        fs::remove_dir_all(&tmp).ok();
    }
    fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    for (net, vs) in nets {
        let path = tmp.join(format!("{net}.safetensors"));
        vs.save(&path)
            .with_context(|| format!("saving {}", path.display()))?;
    }
    crate::fsutil::fault_point("ckpt.nets");
    let mut state = state.clone();
    state.adam_g = adam.g.save(&tmp.join("adam_g.safetensors"))?;
    state.adam_d = match adam.d {
        Some(a) => Some(a.save(&tmp.join("adam_d.safetensors"))?),
        None => None,
    };
    state.adam_f = match adam.f {
        Some(a) => Some(a.save(&tmp.join("adam_f.safetensors"))?),
        None => None,
    };
    state.nets = nets.iter().map(|(n, _)| n.to_string()).collect();
    let json = serde_json::to_vec_pretty(&state)?;
    fs::write(tmp.join("state.json"), json)
        .with_context(|| format!("writing {}/state.json", tmp.display()))?;
    crate::fsutil::fault_point("ckpt.state");
    let final_dir = ckpt_root.join(&name);
    if final_dir.exists() {
        fs::remove_dir_all(&final_dir)
            .with_context(|| format!("replacing {}", final_dir.display()))?;
    }
    fs::rename(&tmp, &final_dir)
        .with_context(|| format!("renaming {} -> {}", tmp.display(), final_dir.display()))?;
    crate::fsutil::fault_point("ckpt.renamed");
    let latest = Latest {
        step: state.step,
        dir: name,
    };
    write_atomic(
        &ckpt_root.join("latest.json"),
        &serde_json::to_vec_pretty(&latest)?,
    )?;
    prune(ckpt_root)?;
    Ok(final_dir)
}

fn prune(ckpt_root: &Path) -> Result<()> {
    let mut dirs: Vec<String> = fs::read_dir(ckpt_root)?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("step-"))
        .collect();
    dirs.sort();
    if dirs.len() > KEEP_CHECKPOINTS {
        for old in &dirs[..dirs.len() - KEEP_CHECKPOINTS] {
            fs::remove_dir_all(ckpt_root.join(old)).ok();
        }
    }
    Ok(())
}

/// The latest complete checkpoint, if any, after removing the temporaries of killed runs.
///
/// `latest.json` names it. When that folder is gone or unreadable (a run killed while it replaced a
/// folder of the same step), the newest `step-*` folder whose `state.json` reads is used instead,
/// with a warning; a bad `latest.json` with no readable folder at all is an error.
pub fn latest(ckpt_root: &Path) -> Result<Option<(PathBuf, TrainState)>> {
    crate::fsutil::remove_stale_temps(ckpt_root)?;
    let path = ckpt_root.join("latest.json");
    if !path.is_file() {
        return Ok(None);
    }
    let named = (|| -> Result<(PathBuf, TrainState)> {
        let latest: Latest = serde_json::from_slice(
            &fs::read(&path).with_context(|| format!("reading {}", path.display()))?,
        )
        .with_context(|| format!("parsing {}", path.display()))?;
        let dir = ckpt_root.join(&latest.dir);
        let state = read_state(&dir)?;
        if state.step != latest.step {
            bail!(
                "{}: step {} does not match latest.json's {}",
                dir.display(),
                state.step,
                latest.step
            );
        }
        Ok((dir, state))
    })();
    let err = match named {
        Ok(found) => return Ok(Some(found)),
        Err(e) => e,
    };
    let mut dirs: Vec<PathBuf> = fs::read_dir(ckpt_root)
        .with_context(|| format!("listing {}", ckpt_root.display()))?
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("step-"))
        .map(|e| e.path())
        .collect();
    dirs.sort();
    for dir in dirs.iter().rev() {
        if let Ok(state) = read_state(dir) {
            eprintln!(
                "repro: {err:#}; using the newest readable checkpoint {}",
                dir.display()
            );
            return Ok(Some((dir.clone(), state)));
        }
    }
    Err(err)
}

/// Reads `state.json` of a checkpoint folder.
pub fn read_state(dir: &Path) -> Result<TrainState> {
    let path = dir.join("state.json");
    let state: TrainState = serde_json::from_slice(
        &fs::read(&path).with_context(|| format!("reading {}", path.display()))?,
    )
    .with_context(|| format!("parsing {}", path.display()))?;
    if state.format != FORMAT {
        bail!(
            "{}: checkpoint format {} (this build reads {FORMAT})",
            path.display(),
            state.format
        );
    }
    Ok(state)
}

/// Loads one network's variables from a checkpoint folder.
pub fn load_net(dir: &Path, net: &str, vs: &mut VarStore) -> Result<()> {
    let path = dir.join(format!("{net}.safetensors"));
    vs.load(&path)
        .with_context(|| format!("loading {}", path.display()))
}

/// Tensor names of batch norm's running statistics: saved with the networks, but buffers, not
/// parameters.
const BUFFER_SUFFIXES: [&str; 3] = ["running_mean", "running_var", "num_batches_tracked"];

/// The parameter count of every network saved in a checkpoint folder, read from the safetensors
/// headers alone (nothing is loaded): `(net, n)` for each `<net>.safetensors` but the optimiser
/// states (`adam_*`) and the weight averages (`*_ema`, copies of nets already counted), in name
/// order, with `n = sum_k prod(shape_k)` over its tensors `k` that are not batch norm's running
/// statistics.
pub fn parameter_counts(dir: &Path) -> Result<Vec<(String, u64)>> {
    let mut files: Vec<PathBuf> = fs::read_dir(dir)
        .with_context(|| format!("listing {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "safetensors"))
        .filter(|p| {
            p.file_stem().is_some_and(|n| {
                let n = n.to_string_lossy();
                !n.starts_with("adam_") && !n.ends_with("_ema")
            })
        })
        .collect();
    files.sort();
    files
        .iter()
        .map(|path| {
            let net = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            Ok((net, safetensors_parameters(path)?))
        })
        .collect()
}

/// [`parameter_counts`] of one file: its header is an 8-byte little-endian length `n`, then `n`
/// bytes of JSON mapping each tensor name to its `dtype`, `shape` and `data_offsets`.
fn safetensors_parameters(path: &Path) -> Result<u64> {
    use std::io::Read;
    let mut file = fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut len = [0u8; 8];
    file.read_exact(&mut len)
        .with_context(|| format!("{}: no safetensors header", path.display()))?;
    let len = u64::from_le_bytes(len);
    let size = file.metadata().map(|m| m.len()).unwrap_or(0);
    if len > size.saturating_sub(8) {
        bail!(
            "{}: safetensors header of {len} bytes in a file of {size}",
            path.display()
        );
    }
    let mut header = vec![0u8; len as usize];
    file.read_exact(&mut header)
        .with_context(|| format!("reading the header of {}", path.display()))?;
    let header: serde_json::Map<String, serde_json::Value> = serde_json::from_slice(&header)
        .with_context(|| format!("parsing the safetensors header of {}", path.display()))?;
    let mut total = 0u64;
    for (name, info) in &header {
        if name == "__metadata__" || BUFFER_SUFFIXES.iter().any(|b| name.ends_with(b)) {
            continue;
        }
        let shape = info
            .get("shape")
            .and_then(|s| s.as_array())
            .with_context(|| format!("{}: tensor {name} has no shape", path.display()))?;
        let mut n = 1u64;
        for d in shape {
            n *= d
                .as_u64()
                .with_context(|| format!("{}: tensor {name}: bad shape", path.display()))?;
        }
        total += n;
    }
    Ok(total)
}

/// Restores an optimiser from a checkpoint folder.
pub fn load_adam(dir: &Path, which: &str, state: &AdamState, adam: &mut Adam) -> Result<()> {
    adam.load(state, &dir.join(format!("adam_{which}.safetensors")))
}
