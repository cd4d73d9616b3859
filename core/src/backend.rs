//! The one place where the compute backend is chosen.
//!
//! burn 0.22 carries the backend in the [`Device`], so the rest of the crate is written against
//! plain `Tensor<D>` and only this module knows which backends were compiled in. The default
//! build has the pure-Rust `flex` CPU backend only; `tch` (libtorch), `cuda` and `wgpu` are cargo
//! features of the same names.

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

/// A compute backend, as named in the config's `backend` key.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// burn's pure-Rust CPU backend (always available).
    #[default]
    Flex,
    /// libtorch through burn-tch (cargo feature `tch`).
    Tch,
    /// CUDA through CubeCL (cargo feature `cuda`).
    Cuda,
    /// wgpu: Vulkan / Metal / WebGPU (cargo feature `wgpu`).
    Wgpu,
}

/// The backend was named in the config but not compiled into this binary.
#[derive(Debug, thiserror::Error)]
#[error("backend `{0:?}` is not compiled into this build: rebuild with `--features {1}`")]
pub struct BackendUnavailable(pub BackendKind, pub &'static str);

impl BackendKind {
    /// The plain (inference) device of this backend.
    pub fn device(self) -> Result<Device, BackendUnavailable> {
        match self {
            BackendKind::Flex => Ok(Device::flex()),
            #[cfg(feature = "tch")]
            BackendKind::Tch => {
                #[allow(deprecated)]
                // burn 0.22 deprecates tch; it is still the fastest CPU trainer here
                Ok(Device::libtorch())
            }
            #[cfg(not(feature = "tch"))]
            BackendKind::Tch => Err(BackendUnavailable(self, "tch")),
            #[cfg(feature = "cuda")]
            BackendKind::Cuda => Ok(Device::cuda(0)),
            #[cfg(not(feature = "cuda"))]
            BackendKind::Cuda => Err(BackendUnavailable(self, "cuda")),
            #[cfg(feature = "wgpu")]
            BackendKind::Wgpu => Ok(Device::wgpu(Default::default())),
            #[cfg(not(feature = "wgpu"))]
            BackendKind::Wgpu => Err(BackendUnavailable(self, "wgpu")),
        }
    }
}

/// Prepares `device` for `learners` learners updated on one OS thread each (`parallel`): with
/// libtorch, one intra-op thread per learner, so the learners' threads do not fight over the
/// cores (unless `OMP_NUM_THREADS` says otherwise). Nothing to do for the other backends.
pub fn prepare(device: &Device, learners: usize, parallel: bool) {
    #[cfg(feature = "tch")]
    if parallel && learners > 1 && std::env::var_os("OMP_NUM_THREADS").is_none() {
        if device.clone().inner() == Device::libtorch() {
            tch::set_num_threads(1);
        }
    }
    #[cfg(not(feature = "tch"))]
    let _ = (device, learners, parallel);
}

/// The device the unit tests run on: flex, without autodiff.
pub fn test_device() -> Device {
    Device::flex()
}
