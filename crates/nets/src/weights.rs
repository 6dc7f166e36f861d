//! Loading and saving network weights as safetensors, with a report of missing and unexpected
//! names, partial loading and input-channel expansion of stacked-frame convolutions.

use crate::error::{NetsError, Result};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use tch::{Tensor, nn::VarStore};

/// Name of a ResNet stem convolution's weight inside an encoder path.
pub const CONV1_WEIGHT: &str = "conv1.weight";
/// Suffix of the batch-norm counters torchvision saves and tch does not use.
pub const NUM_BATCHES_TRACKED: &str = "num_batches_tracked";

/// How [`load_safetensors`] maps a file onto a [`VarStore`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LoadOptions {
    /// Prepended to every file name to form the store's name, e.g. `"encoder."` to load a
    /// torchvision ResNet file into a [`crate::DepthNet`]'s encoder. Only store variables under this
    /// prefix count as missing.
    pub store_prefix: String,
    /// Only file tensors whose names start with this are used, with it stripped (e.g. `"features."`).
    pub file_prefix: String,
    /// Whether any missing variable under `store_prefix` is an error.
    pub strict: bool,
    /// Store names whose tensor may be loaded from one with `C` input channels when the store has
    /// `n * C`: the file's kernel is repeated `n` times along dim 1 and divided by `n`
    /// (so stacking n identical frames gives the single-frame response).
    pub expand_input_channels: Vec<String>,
}

impl LoadOptions {
    /// Loads a torchvision ResNet state dict (`conv1.weight`, `layer1.0.conv1.weight`, ...) into the
    /// encoder at `store_prefix` (e.g. `"encoder."`), expanding `conv1` for stacked frames.
    pub fn torchvision_encoder(store_prefix: &str) -> Self {
        LoadOptions {
            store_prefix: store_prefix.to_string(),
            file_prefix: String::new(),
            strict: true,
            expand_input_channels: vec![format!("{store_prefix}{CONV1_WEIGHT}")],
        }
    }
}

/// What [`load_safetensors`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LoadReport {
    /// Store variables set from the file (including expanded ones).
    pub loaded: Vec<String>,
    /// Store variables set by input-channel expansion.
    pub expanded: Vec<String>,
    /// Store variables under the prefix with no tensor in the file (left as they were).
    pub missing: Vec<String>,
    /// File tensors (mapped names) the store has no variable for, excluding `num_batches_tracked`.
    pub unexpected: Vec<String>,
}

impl std::fmt::Display for LoadReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} loaded ({} expanded), {} missing, {} unexpected",
            self.loaded.len(),
            self.expanded.len(),
            self.missing.len(),
            self.unexpected.len()
        )?;
        if let Some(m) = self.missing.first() {
            write!(f, "; first missing: {m}")?;
        }
        if let Some(u) = self.unexpected.first() {
            write!(f, "; first unexpected: {u}")?;
        }
        Ok(())
    }
}

/// Reads all tensors of a safetensors file (on the CPU).
pub fn read_safetensors(file: &Path) -> Result<BTreeMap<String, Tensor>> {
    let named = Tensor::read_safetensors(file).map_err(|source| NetsError::WeightsIo {
        file: file.to_path_buf(),
        source,
    })?;
    Ok(named.into_iter().collect())
}

/// Loads the safetensors `file` into `vs` as `options` say; see [`LoadOptions`] and [`LoadReport`].
///
/// Fails with [`NetsError::WeightShape`] when a tensor's shape differs from its variable's (other
/// than an allowed input-channel expansion), and with [`NetsError::MissingWeights`] in strict mode.
/// Nothing is written unless every shape check passed.
pub fn load_safetensors(
    vs: &mut VarStore,
    file: &Path,
    options: &LoadOptions,
) -> Result<LoadReport> {
    let tensors = read_safetensors(file)?;
    let vars = vs.variables();
    let mut report = LoadReport::default();
    let mut plan: Vec<(Tensor, Tensor)> = Vec::new();
    let mut used = BTreeSet::new();
    for (file_name, src) in &tensors {
        let Some(stripped) = file_name.strip_prefix(options.file_prefix.as_str()) else {
            continue;
        };
        let name = format!("{}{}", options.store_prefix, stripped);
        let Some(var) = vars.get(&name) else {
            if !file_name.ends_with(NUM_BATCHES_TRACKED) {
                report.unexpected.push(name);
            }
            continue;
        };
        let (want, have) = (var.size(), src.size());
        let value = if want == have {
            src.shallow_clone()
        } else if let Some(n) =
            expansion_factor(&want, &have).filter(|_| options.expand_input_channels.contains(&name))
        {
            report.expanded.push(name.clone());
            src.f_repeat([1, n, 1, 1])?.f_div_scalar(n as f64)?
        } else {
            return Err(NetsError::WeightShape {
                file: file.to_path_buf(),
                name: file_name.clone(),
                var: name,
                expected: want,
                found: have,
            });
        };
        used.insert(name.clone());
        report.loaded.push(name);
        plan.push((var.shallow_clone(), value));
    }
    report.missing = vars
        .keys()
        .filter(|k| k.starts_with(options.store_prefix.as_str()) && !used.contains(*k))
        .cloned()
        .collect();
    report.missing.sort();
    if options.strict && !report.missing.is_empty() {
        return Err(NetsError::MissingWeights {
            file: file.to_path_buf(),
            names: report.missing,
        });
    }
    tch::no_grad(|| -> Result<()> {
        for (mut var, value) in plan {
            var.f_copy_(&value)?;
        }
        Ok(())
    })?;
    Ok(report)
}

/// `Some(n)` when `want` is `have` with dim 1 multiplied by an integer n > 1 (a 4-D kernel).
fn expansion_factor(want: &[i64], have: &[i64]) -> Option<i64> {
    let same_rest =
        want.len() == 4 && have.len() == 4 && want[0] == have[0] && want[2..] == have[2..];
    (same_rest && have[1] > 0 && want[1] % have[1] == 0 && want[1] > have[1])
        .then(|| want[1] / have[1])
}

/// Saves every variable of `vs` to the safetensors `file` atomically (a temporary file renamed).
pub fn save_safetensors(vs: &VarStore, file: &Path) -> Result<()> {
    let vars: BTreeMap<String, Tensor> = vs.variables().into_iter().collect();
    let named: Vec<(String, Tensor)> = vars
        .into_iter()
        .map(|(k, v)| {
            Ok((
                k,
                v.f_detach()?
                    .f_to_device(tch::Device::Cpu)?
                    .f_contiguous()?,
            ))
        })
        .collect::<Result<_>>()?;
    let tmp = temp_name(file);
    Tensor::write_safetensors(&named, &tmp).map_err(|source| NetsError::WeightsIo {
        file: tmp.clone(),
        source,
    })?;
    std::fs::rename(&tmp, file).map_err(|source| NetsError::Rename {
        from: tmp,
        to: file.to_path_buf(),
        source,
    })
}

fn temp_name(file: &Path) -> PathBuf {
    let mut name = file
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".partial");
    file.with_file_name(name)
}

/// Where a network's weights came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WeightsInit {
    /// No file was given: the network keeps its random initialisation.
    Random,
    /// Loaded from a file.
    Loaded(LoadReport),
}

/// Loads `file` into `vs` if one is given; otherwise says on stderr that `network` starts from
/// random weights and returns [`WeightsInit::Random`].
pub fn load_or_random(
    vs: &mut VarStore,
    file: Option<&Path>,
    network: &str,
    options: &LoadOptions,
) -> Result<WeightsInit> {
    match file {
        Some(f) => {
            let report = load_safetensors(vs, f, options)?;
            eprintln!("fogvo-nets: {network}: loaded {} ({report})", f.display());
            Ok(WeightsInit::Loaded(report))
        }
        None => {
            eprintln!("fogvo-nets: {network}: no weights file given, starting from RANDOM weights");
            Ok(WeightsInit::Random)
        }
    }
}
