//! Pre-trained priors on disk: a directory holding `prior.yaml` (what the flow is, what it was
//! fitted on, how well) and `weights.bpk` (the flow's parameters, burnpack bytes), both written
//! atomically, the weights first, so a reader never sees a description without its weights.
//!
//! `apc pretrain` writes these; `apc run` loads them by the paths in `apc.priors`.

use super::{FlowConfig, RealNvp};
use burn::module::Module;
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, Device};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

const FORMAT: u32 = 1;
const DESCRIPTION: &str = "prior.yaml";
const WEIGHTS: &str = "weights.bpk";

/// What `prior.yaml` says of a stored prior.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorInfo {
    /// Layout version of the directory.
    pub format: u32,
    /// State width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// The architecture (and fitting settings) it was built with.
    pub flow: FlowConfig,
    /// Where its demonstrations came from (bag paths, or a generator's name).
    #[serde(default)]
    pub sources: Vec<String>,
    /// SHA-like hash (CRC-32 hex) of the (state, action) pairs it was fitted on.
    #[serde(default)]
    pub data_hash: String,
    /// Number of (state, action) pairs fitted on.
    #[serde(default)]
    pub pairs: usize,
    /// Best held-out negative log-likelihood, when fitting held data out.
    #[serde(default)]
    pub heldout_nll: Option<f64>,
    /// Epochs run.
    #[serde(default)]
    pub epochs: usize,
    /// Optimiser steps taken.
    #[serde(default)]
    pub steps: usize,
    /// Whether the fit had stopped improving (see `FitReport::converged`); `None` when unknown.
    #[serde(default)]
    pub converged: Option<bool>,
}

/// Why a prior could not be stored or loaded.
#[derive(Debug, thiserror::Error)]
pub enum PriorStoreError {
    /// File-system failure.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The description is malformed.
    #[error("{path}: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// Writes `flow` with its description into directory `dir` (created if needed).
pub fn save_prior(dir: &Path, flow: &RealNvp, info: &PriorInfo) -> Result<(), PriorStoreError> {
    let invalid = |reason: String| PriorStoreError::Invalid {
        path: dir.to_path_buf(),
        reason,
    };
    if info.obs_dim != flow.obs_dim() || info.act_dim != flow.act_dim() {
        return Err(invalid(format!(
            "description says {} -> {} but the flow maps {} -> {}",
            info.obs_dim,
            info.act_dim,
            flow.obs_dim(),
            flow.act_dim()
        )));
    }
    let bytes = flow
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| invalid(format!("cannot serialise the weights: {e:?}")))?;
    let write = |path: PathBuf, bytes: &[u8]| {
        crate::atomic_file::write(&path, bytes)
            .map_err(|source| PriorStoreError::Io { path, source })
    };
    write(dir.join(WEIGHTS), &bytes)?;
    let yaml = serde_yaml::to_string(info).map_err(|e| invalid(e.to_string()))?;
    write(dir.join(DESCRIPTION), yaml.as_bytes())?;
    Ok(())
}

/// Reads the description of the prior in `dir`.
pub fn prior_info(dir: &Path) -> Result<PriorInfo, PriorStoreError> {
    let path = dir.join(DESCRIPTION);
    let text = std::fs::read_to_string(&path).map_err(|source| PriorStoreError::Io {
        path: path.clone(),
        source,
    })?;
    let info: PriorInfo = serde_yaml::from_str(&text).map_err(|e| PriorStoreError::Invalid {
        path: path.clone(),
        reason: e.to_string(),
    })?;
    if info.format != FORMAT {
        return Err(PriorStoreError::Invalid {
            path,
            reason: format!("format {} is not the supported {FORMAT}", info.format),
        });
    }
    Ok(info)
}

/// Loads the prior in `dir` onto `device`.
pub fn load_prior(dir: &Path, device: &Device) -> Result<(RealNvp, PriorInfo), PriorStoreError> {
    let info = prior_info(dir)?;
    let path = dir.join(WEIGHTS);
    let bytes = std::fs::read(&path).map_err(|source| PriorStoreError::Io {
        path: path.clone(),
        source,
    })?;
    let invalid = |reason: String| PriorStoreError::Invalid {
        path: path.clone(),
        reason,
    };
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes))
        .map_err(|e| invalid(format!("{e:?}")))?;
    let mut rng = crate::rng::stream(0, "prior/load");
    let flow = RealNvp::new(&info.flow, info.obs_dim, info.act_dim, device, &mut rng)
        .try_load_record(record)
        .map_err(|e| invalid(format!("weights do not fit the description: {e:?}")))?;
    Ok((flow, info))
}

/// A fresh description for `flow`, to be completed by the caller.
pub fn describe(flow: &RealNvp, config: &FlowConfig) -> PriorInfo {
    PriorInfo {
        format: FORMAT,
        obs_dim: flow.obs_dim(),
        act_dim: flow.act_dim(),
        flow: config.clone(),
        sources: Vec::new(),
        data_hash: String::new(),
        pairs: 0,
        heldout_nll: None,
        epochs: 0,
        steps: 0,
        converged: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::test_device;

    fn small() -> FlowConfig {
        FlowConfig {
            couplings: 2,
            hidden: vec![8],
            ..FlowConfig::default()
        }
    }

    #[test]
    fn a_stored_prior_loads_with_the_same_map() {
        let device = test_device();
        let cfg = small();
        let flow = RealNvp::new_random(&cfg, 3, 2, &device, &mut crate::rng::stream(1, "t"));
        let dir = tempfile::tempdir().unwrap();
        let mut info = describe(&flow, &cfg);
        info.pairs = 12;
        save_prior(dir.path(), &flow, &info).unwrap();
        let (loaded, got) = load_prior(dir.path(), &device).unwrap();
        assert_eq!(got, info);
        let prior = super::super::Prior::from_flow(flow);
        let again = super::super::Prior::from_flow(loaded);
        let (a, _) = prior.forward(&[0.3, -0.2], &[0.1, 0.2, 0.3]);
        let (b, _) = again.forward(&[0.3, -0.2], &[0.1, 0.2, 0.3]);
        assert_eq!(a, b);
        assert_ne!(a, vec![0.3, -0.2], "a random flow is not the identity");
    }

    #[test]
    fn missing_or_mismatched_files_are_named_errors() {
        let device = test_device();
        let dir = tempfile::tempdir().unwrap();
        let err = load_prior(dir.path(), &device).unwrap_err().to_string();
        assert!(err.contains("prior.yaml"), "{err}");

        let cfg = small();
        let flow = RealNvp::new_random(&cfg, 3, 2, &device, &mut crate::rng::stream(1, "t"));
        let mut info = describe(&flow, &cfg);
        save_prior(dir.path(), &flow, &info).unwrap();
        info.flow.hidden = vec![16];
        std::fs::write(
            dir.path().join("prior.yaml"),
            serde_yaml::to_string(&info).unwrap(),
        )
        .unwrap();
        let err = load_prior(dir.path(), &device).unwrap_err().to_string();
        assert!(err.contains("weights do not fit"), "{err}");
    }
}
