//! glibc allocator settings per command (`mallopt`, `malloc.h`).
//!
//! With glibc's defaults a block above the dynamic mmap threshold (128 KiB, growing to at most 32 MiB)
//! is `mmap`ed and unmapped again on `free`, and free memory at the top of the heap is trimmed back to the
//! kernel. A process that allocates and frees the same large buffers over and over then pays a page
//! fault and the zeroing of a fresh page for every 4 KiB it touches, each time:
//! - `repro synth` frees a few image-sized buffers per frame (0.1-1 MB: render output, fog planes, PNG
//!   bytes): about 8 % of its CPU time (docs/SYNTH.md);
//! - a training step allocates and frees hundreds of feature maps and gradients of up to tens of MB:
//!   `perf` of 8 steps at 128x416 put 9 % of the samples in the kernel's `clear_page_erms` alone, and the
//!   settings below cut the system time of those 8 steps from 5.0 s to 1.5 s (docs/RESULTS.md section M).
//!
//! Neither setting changes a computed value; both trade returned memory for speed (the process keeps
//! its peak heap).

/// How a command uses memory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Profile {
    /// Frame-sized buffers (`repro synth`): blocks up to 32 MiB from the heap, 256 MiB kept untrimmed.
    Frames,
    /// libtorch tensors (training, evaluation): no block from `mmap` at all, and the heap never
    /// trimmed below 2 GiB of free memory, so freed tensors' pages are reused, not faulted in again.
    Tensors,
}

/// Applies `profile` to glibc's allocator; call it once, before the threads that allocate start
/// (`main`'s `dispatch` does, per command).
/// Returns whether glibc took every setting (a refused one keeps glibc's default: correct, only
/// slower). Elsewhere than on Linux with glibc this does nothing and returns `false`.
pub fn tune(profile: Profile) -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    return glibc::tune(profile);
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        let _ = profile;
        false
    }
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
mod glibc {
    use std::os::raw::c_int;

    use super::Profile;

    const M_TRIM_THRESHOLD: c_int = -1;
    const M_MMAP_THRESHOLD: c_int = -3;
    const M_MMAP_MAX: c_int = -4;

    unsafe extern "C" {
        fn mallopt(param: c_int, value: c_int) -> c_int;
    }

    pub(super) fn tune(profile: Profile) -> bool {
        let settings: &[(c_int, c_int)] = match profile {
            // glibc's largest mmap threshold is 32 MiB.
            Profile::Frames => &[(M_MMAP_THRESHOLD, 32 << 20), (M_TRIM_THRESHOLD, 256 << 20)],
            Profile::Tensors => &[(M_MMAP_MAX, 0), (M_TRIM_THRESHOLD, c_int::MAX)],
        };
        settings.iter().fold(true, |all, &(param, value)| {
            // SAFETY: `mallopt` only changes allocator tuning parameters and takes no pointers; it
            // is called before the worker threads start. It returns 1 on success, 0 on a refused
            // value (which leaves glibc's default).
            let accepted = unsafe { mallopt(param, value) } == 1;
            all && accepted
        })
    }
}

#[cfg(all(test, target_os = "linux", target_env = "gnu"))]
mod tests {
    use super::{Profile, tune};

    /// glibc takes both profiles' values (a value out of its range, such as an mmap threshold above
    /// 32 MiB, would be refused and the command would silently run with the slow defaults). The
    /// Tensors profile is applied last, as `repro` applies it to every command but `synth`.
    #[test]
    fn glibc_takes_every_allocator_setting() {
        assert!(tune(Profile::Frames));
        assert!(tune(Profile::Tensors));
        // Allocation still works with mmap off: a 64 MiB block comes from the heap.
        let big = vec![1u8; 64 << 20];
        assert_eq!(big.iter().map(|&b| u64::from(b)).sum::<u64>(), 64 << 20);
    }
}
