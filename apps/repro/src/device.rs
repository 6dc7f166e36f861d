//! Device selection (`--device auto|cpu|cuda|cuda:N`).
//!
//! tch links `libtorch_cuda.so` only when a symbol of it is used, and the linker's `--as-needed` drops it
//! otherwise, so a binary built against the CUDA wheel would report no GPU. We load the CUDA backend at run
//! time with `dlopen` before asking libtorch about devices; on a CPU-only machine the load fails quietly (or
//! succeeds and finds no device) and everything runs on the CPU.

use std::ffi::CString;
use std::os::raw::{c_char, c_int, c_void};

use anyhow::{Context, bail};
use tch::Device;

unsafe extern "C" {
    fn dlopen(filename: *const c_char, flag: c_int) -> *mut c_void;
}

const RTLD_NOW: c_int = 2;
const RTLD_GLOBAL: c_int = 0x100;

/// Loads libtorch's CUDA backend once; returns whether the library could be loaded.
pub fn load_cuda_backend() -> bool {
    static LOADED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *LOADED.get_or_init(|| {
        let Ok(name) = CString::new("libtorch_cuda.so") else {
            return false;
        };
        // SAFETY: dlopen with a valid NUL-terminated name; the handle is intentionally kept for the process.
        let handle = unsafe { dlopen(name.as_ptr(), RTLD_NOW | RTLD_GLOBAL) };
        !handle.is_null()
    })
}

/// Parses a `--device` value: `auto` (CUDA device 0 when available, else CPU), `cpu`, `cuda`, `cuda:N`.
pub fn parse_device(spec: &str) -> anyhow::Result<Device> {
    let spec = spec.trim().to_ascii_lowercase();
    match spec.as_str() {
        "cpu" => Ok(Device::Cpu),
        "auto" => {
            load_cuda_backend();
            Ok(if tch::Cuda::is_available() {
                Device::Cuda(0)
            } else {
                Device::Cpu
            })
        }
        _ => {
            let index = match spec.strip_prefix("cuda") {
                Some("") => 0,
                Some(rest) => rest
                    .strip_prefix(':')
                    .and_then(|n| n.parse::<usize>().ok())
                    .with_context(|| {
                        format!("--device {spec:?}: expected cuda:N with a device index")
                    })?,
                None => bail!("--device {spec:?}: expected one of auto, cpu, cuda, cuda:N"),
            };
            if !load_cuda_backend() || !tch::Cuda::is_available() {
                bail!("--device {spec}: no CUDA device is available to libtorch on this machine");
            }
            let count = tch::Cuda::device_count() as usize;
            if index >= count {
                bail!("--device {spec}: only {count} CUDA device(s) present");
            }
            Ok(Device::Cuda(index))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_cpu_and_rejects_garbage() {
        assert_eq!(parse_device("cpu").unwrap(), Device::Cpu);
        assert_eq!(parse_device(" CPU ").unwrap(), Device::Cpu);
        let err = parse_device("gpu").unwrap_err().to_string();
        assert!(
            err.contains("gpu") && err.contains("auto, cpu, cuda"),
            "{err}"
        );
        let err = parse_device("cuda:x").unwrap_err().to_string();
        assert!(err.contains("cuda:N"), "{err}");
    }

    #[test]
    fn auto_falls_back_to_cpu_without_a_gpu() {
        let d = parse_device("auto").unwrap();
        if tch::Cuda::is_available() {
            assert_eq!(d, Device::Cuda(0));
        } else {
            assert_eq!(d, Device::Cpu);
            assert!(parse_device("cuda").is_err());
        }
    }
}
