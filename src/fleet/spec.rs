//! The agent spec's hash: SHA-256 of the spec (task, seed, SAC and APC settings) as JSON, with
//! each prior's folder replaced by the hash of its files (`prior.yaml`, `weights.bpk`), so that
//! a robot and a learner whose priors sit in different folders of different machines agree,
//! and any difference in a setting or a flow's weights shows. 16 hex digits (64 bits) are kept:
//! enough to tell configs apart, short enough for a log line.

use crate::config::Config;
use anyhow::{Context, Result};
use sha2::{Digest, Sha256};
use std::path::Path;

/// The files of a prior folder the hash reads.
const PRIOR_FILES: [&str; 2] = ["prior.yaml", "weights.bpk"];

/// The hash of `config`'s agent spec and its priors' files.
pub fn spec_hash(config: &Config) -> Result<String> {
    let mut spec = config.agent_spec();
    for prior in &mut spec.apc.priors {
        prior.path = folder_hash(Path::new(&prior.path))
            .with_context(|| format!("prior `{}` ({})", prior.name, prior.path))?;
    }
    let json = serde_json::to_vec(&spec).context("the agent spec as JSON")?;
    Ok(hex(&Sha256::digest(&json)[..8]))
}

fn folder_hash(dir: &Path) -> Result<String> {
    let mut h = Sha256::new();
    for name in PRIOR_FILES {
        let path = dir.join(name);
        let bytes =
            std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(&bytes);
    }
    Ok(hex(&h.finalize()))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::apc::PriorSpec;

    fn prior(dir: &Path, weights: &[u8]) {
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(dir.join("prior.yaml"), "dim: 2\n").unwrap();
        std::fs::write(dir.join("weights.bpk"), weights).unwrap();
    }

    #[test]
    fn the_hash_follows_settings_and_weights_but_not_where_a_prior_lies() {
        let tmp = tempfile::tempdir().unwrap();
        let (a, b, c) = (
            tmp.path().join("a"),
            tmp.path().join("b"),
            tmp.path().join("c"),
        );
        prior(&a, b"weights");
        prior(&b, b"weights");
        prior(&c, b"other weights");
        let shipped = || {
            Config::load(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/config/pointmaze.yaml"
            ))
            .unwrap()
        };
        let with = |dir: &Path, seed: u64| {
            let mut config = shipped();
            config.seed = seed;
            config.apc.priors = vec![PriorSpec {
                name: "p".into(),
                path: dir.to_string_lossy().into_owned(),
            }];
            spec_hash(&config).unwrap()
        };
        let h = with(&a, 0);
        assert_eq!(h.len(), 16);
        assert_eq!(h, with(&b, 0), "the same files in another folder");
        assert_ne!(h, with(&c, 0), "other weights");
        assert_ne!(h, with(&a, 1), "another seed");
        // The node's section is not the agent's.
        let mut config = shipped();
        let bare = spec_hash(&config).unwrap();
        config.node.rate_hz = 50.0;
        assert_eq!(spec_hash(&config).unwrap(), bare);
        // A missing prior is named.
        config.apc.priors = vec![PriorSpec {
            name: "gone".into(),
            path: tmp.path().join("none").to_string_lossy().into_owned(),
        }];
        let e = format!("{:#}", spec_hash(&config).unwrap_err());
        assert!(
            e.contains("prior `gone`") && e.contains("prior.yaml"),
            "{e}"
        );
    }
}
