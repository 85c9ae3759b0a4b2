//! Where a network runs: the CPU, or a CUDA GPU, checked before candle touches it, so a
//! machine without a GPU gets an error that says what is missing instead of a panic from deep
//! inside the CUDA loader.

use candle_core::Device;

use crate::error::{Result, TrainerError};

/// The `ordinal`-th CUDA GPU: refused with what is missing when this build has no CUDA, when
/// the machine has no NVIDIA driver, or when the GPU does not start.
pub fn cuda(ordinal: usize) -> Result<Device> {
    if !candle_core::utils::cuda_is_available() {
        return Err(TrainerError::config(
            "device",
            "--device cuda: this farm was built without CUDA (build with `--features cuda`; \
             scripts/gpu_check.sh builds and checks it on a GPU machine)",
        ));
    }
    if !driver_loads() {
        return Err(TrainerError::config(
            "device",
            "--device cuda: no NVIDIA driver on this machine (libcuda.so.1 does not load); \
             run on a machine with a GPU and its driver, or use --device cpu",
        ));
    }
    // The CUDA loader panics on some failures instead of returning them.
    match std::panic::catch_unwind(|| Device::new_cuda(ordinal)) {
        Ok(Ok(d)) => Ok(d),
        Ok(Err(e)) => Err(TrainerError::config(
            "device",
            format!("--device cuda: GPU {ordinal} did not start: {e}"),
        )),
        Err(_) => Err(TrainerError::config(
            "device",
            format!("--device cuda: GPU {ordinal} did not start (the CUDA runtime failed)"),
        )),
    }
}

/// Whether the NVIDIA driver's library loads (what every CUDA call needs first).
fn driver_loads() -> bool {
    #[cfg(unix)]
    {
        // SAFETY: a NUL-terminated name and valid flags; a handle that loaded is closed again at
        // once, and nothing from it is used.
        unsafe {
            let h = libc::dlopen(c"libcuda.so.1".as_ptr(), libc::RTLD_LAZY | libc::RTLD_LOCAL);
            if h.is_null() {
                return false;
            }
            libc::dlclose(h);
        }
        true
    }
    #[cfg(not(unix))]
    {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_build_or_machine_without_cuda_is_told_what_is_missing() {
        if candle_core::utils::cuda_is_available() && driver_loads() {
            return; // a GPU machine with a CUDA build: scripts/gpu_check.sh checks it
        }
        let err = cuda(0).expect_err("no CUDA here").to_string();
        assert!(err.contains("--device cuda"), "{err}");
        assert!(
            err.contains("--features cuda") || err.contains("no NVIDIA driver"),
            "{err}"
        );
    }
}
