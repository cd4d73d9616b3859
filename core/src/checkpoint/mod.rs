//! Whole-agent checkpoints: every actor's networks, target critics, optimiser states, alpha,
//! counters, the random generators' states and the agent's spec, in one file written
//! atomically (write a temporary file beside it, fsync, rename, fsync the folder), so a crash
//! mid-save leaves the previous checkpoint as it was.
//!
//! Layout: `APCCKPT1` | header length (u64 LE) | header (JSON) | sections (burnpack bytes of
//! each module and optimiser, in the header's order) | CRC-32 of everything before it (u32 LE).
//! The (frozen, separately stored) priors are not in it; each prior's weights are fingerprinted
//! so a checkpoint is never resumed against a different prior. The replay memory goes in a file
//! of its own beside it ([`save_replay`], `agent.replay`), optional and tied to the
//! checkpoint's step.
//!
//! The container is hand-written because burn's burnpack stores one module or one optimiser
//! per file, and an agent is many of both that must be replaced together or not at all.

use crate::apc::AgentSpec;
use crate::apc::{Agent, Counters};
use crate::flow::Prior;
use crate::nn::adam;
use crate::rng::ChaCha8Rng;
use crate::sac::{BurnState, Sac, ScalarAdam};
use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::ModuleOptimizer;
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, Tensor};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

mod replay;
pub use replay::{load_replay, replay_file, save_replay};

const MAGIC: &[u8; 8] = b"APCCKPT1";
const FORMAT: u32 = 1;

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// File-system failure.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not an apc_rl checkpoint.
    #[error("{path}: not an apc_rl checkpoint (bad magic bytes)")]
    NotACheckpoint {
        /// The file.
        path: PathBuf,
    },
    /// The file is shorter than its header says (an interrupted copy or write).
    #[error("{path}: checkpoint truncated: {found} bytes, expected {expected}")]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Bytes expected.
        expected: u64,
        /// Bytes found.
        found: u64,
    },
    /// The contents fail their checksum or cannot be decoded.
    #[error("{path}: checkpoint corrupt: {reason}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// The checkpoint was written under another config.
    #[error(
        "{path}: checkpoint was written with a different config: `{key}` is {saved} in the checkpoint and {current} now"
    )]
    ConfigMismatch {
        /// The file.
        path: PathBuf,
        /// First differing key (dotted path).
        key: String,
        /// Its value in the checkpoint.
        saved: String,
        /// Its value in the current config.
        current: String,
    },
    /// A replay file that does not belong to the agent's checkpoint.
    #[error("{path}: replay does not match the checkpoint: {reason}")]
    ReplayMismatch {
        /// The file.
        path: PathBuf,
        /// What differs.
        reason: String,
    },
    /// The agent's actors differ from the checkpoint's.
    #[error("{path}: checkpoint actors do not match the agent: {reason}")]
    ActorMismatch {
        /// The file.
        path: PathBuf,
        /// What differs.
        reason: String,
    },
}

#[derive(Serialize, Deserialize)]
struct Header {
    format: u32,
    config: serde_json::Value,
    counters: Counters,
    act_rng: ChaCha8Rng,
    update_rng: ChaCha8Rng,
    actors: Vec<ActorHeader>,
    sections: Vec<(String, u64)>,
}

#[derive(Serialize, Deserialize)]
struct ActorHeader {
    name: String,
    prior_fingerprint: u32,
    log_alpha: f64,
    alpha_optim: ScalarAdam,
    updates: u64,
    #[serde(default)]
    shared_latents: u64,
    #[serde(alias = "clipped_latents")]
    out_of_bound_latents: u64,
    dropped_latents: u64,
}

/// A CRC-32 of a prior's weights (0 for the identity).
pub fn prior_fingerprint(prior: &Prior) -> u32 {
    struct Hash(crc32fast::Hasher);
    impl ModuleVisitor for Hash {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let data = param.val().into_data().convert::<f32>();
            if let Ok(values) = data.as_slice::<f32>() {
                for v in values {
                    self.0.update(&v.to_le_bytes());
                }
            }
        }
    }
    match prior {
        Prior::Identity { .. } => 0,
        Prior::Flow(flow, _) => {
            let mut h = Hash(crc32fast::Hasher::new());
            flow.visit(&mut h);
            h.0.finalize()
        }
    }
}

fn module_bytes<M: Module>(m: &M) -> Result<Vec<u8>, String> {
    m.clone()
        .into_record()
        .into_bytes()
        .map(|b| b.to_vec())
        .map_err(|e| format!("{e:?}"))
}

fn optim_bytes(o: &ModuleOptimizer) -> Result<Vec<u8>, String> {
    o.into_bytes()
        .map(|b| b.to_vec())
        .map_err(|e| format!("{e:?}"))
}

/// Writes `agent` (built from `spec`) to `path` atomically.
pub fn save(
    agent: &Agent,
    spec: &AgentSpec,
    path: impl AsRef<Path>,
) -> Result<(), CheckpointError> {
    let path = path.as_ref();
    let corrupt = |reason: String| CheckpointError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let mut sections: Vec<(String, Vec<u8>)> = Vec::new();
    let mut actors = Vec::new();
    for (i, a) in agent.actors.iter().enumerate() {
        let s = &a.sac;
        let burn = s.burn_state().map_err(corrupt)?;
        sections.push((
            format!("actor{i}/actor"),
            module_bytes(&burn.actor).map_err(corrupt)?,
        ));
        sections.push((
            format!("actor{i}/critic"),
            module_bytes(&burn.critic).map_err(corrupt)?,
        ));
        sections.push((
            format!("actor{i}/critic_target"),
            module_bytes(&burn.critic_target).map_err(corrupt)?,
        ));
        sections.push((
            format!("actor{i}/actor_optim"),
            optim_bytes(&burn.actor_optim).map_err(corrupt)?,
        ));
        sections.push((
            format!("actor{i}/critic_optim"),
            optim_bytes(&burn.critic_optim).map_err(corrupt)?,
        ));
        actors.push(ActorHeader {
            name: a.name.clone(),
            prior_fingerprint: prior_fingerprint(&a.prior),
            log_alpha: s.log_alpha,
            alpha_optim: s.alpha_optim.clone(),
            updates: s.updates,
            shared_latents: a.shared_latents,
            out_of_bound_latents: a.out_of_bound_latents,
            dropped_latents: a.dropped_latents,
        });
    }
    if let Some(sel) = &agent.selector {
        sections.push((
            "selector/policy".into(),
            module_bytes(&sel.policy).map_err(corrupt)?,
        ));
        sections.push((
            "selector/critics".into(),
            module_bytes(&sel.critics).map_err(corrupt)?,
        ));
        sections.push((
            "selector/targets".into(),
            module_bytes(&sel.targets).map_err(corrupt)?,
        ));
        sections.push((
            "selector/policy_optim".into(),
            optim_bytes(&sel.policy_optim).map_err(corrupt)?,
        ));
        sections.push((
            "selector/critic_optim".into(),
            optim_bytes(&sel.critic_optim).map_err(corrupt)?,
        ));
    }
    let header = Header {
        format: FORMAT,
        config: serde_json::to_value(spec).map_err(|e| corrupt(e.to_string()))?,
        counters: agent.counters.clone(),
        act_rng: agent.act_rng.clone(),
        update_rng: agent.update_rng.clone(),
        actors,
        sections: sections
            .iter()
            .map(|(n, b)| (n.clone(), b.len() as u64))
            .collect(),
    };
    let header = serde_json::to_vec(&header).map_err(|e| corrupt(e.to_string()))?;
    // Streamed into the file: the sections are not copied into one buffer first.
    write_with_crc(path, |w| {
        w.write_all(MAGIC)?;
        w.write_all(&(header.len() as u64).to_le_bytes())?;
        w.write_all(&header)?;
        for (_, bytes) in &sections {
            w.write_all(bytes)?;
        }
        Ok(())
    })
}

/// Writes what `fill` writes to `path` atomically, streamed ([`crate::atomic_file::write_with`]),
/// and after it the CRC-32 of it all (u32 LE): the layout of checkpoints and replay files.
fn write_with_crc(
    path: &Path,
    fill: impl FnOnce(&mut Crc<'_>) -> std::io::Result<()>,
) -> Result<(), CheckpointError> {
    crate::atomic_file::write_with(path, |inner| {
        let mut w = Crc {
            inner,
            hasher: crc32fast::Hasher::new(),
        };
        fill(&mut w)?;
        let crc = w.hasher.finalize();
        w.inner.write_all(&crc.to_le_bytes())
    })
    .map_err(|source| io_error(path, source))
}

fn io_error(path: &Path, source: std::io::Error) -> CheckpointError {
    CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A writer that hashes what passes through it ([`write_with_crc`]).
struct Crc<'a> {
    inner: &'a mut dyn Write,
    hasher: crc32fast::Hasher,
}

impl Write for Crc<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hasher.update(&buf[..n]);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Writes `bytes` to `path` so that a reader sees either the old file or the new one, whole
/// ([`crate::atomic_file`]).
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    crate::atomic_file::write(path, bytes).map_err(|source| io_error(path, source))
}

/// The named sections of a checkpoint being loaded.
struct Sections<'a> {
    path: &'a Path,
    bytes: std::collections::HashMap<String, &'a [u8]>,
}

impl Sections<'_> {
    fn corrupt(&self, reason: String) -> CheckpointError {
        CheckpointError::Corrupt {
            path: self.path.to_path_buf(),
            reason,
        }
    }

    fn get(&self, name: &str) -> Result<Bytes, CheckpointError> {
        self.bytes
            .get(name)
            .map(|b| Bytes::from_bytes_vec(b.to_vec()))
            .ok_or_else(|| self.corrupt(format!("section `{name}` missing")))
    }

    /// A copy of `like` with the weights of section `name`.
    fn module<M: Module>(&self, like: &M, name: &str) -> Result<M, CheckpointError> {
        let record = ModuleRecord::from_bytes(self.get(name)?)
            .map_err(|e| self.corrupt(format!("{name}: {e:?}")))?;
        like.clone()
            .try_load_record(record)
            .map_err(|e| self.corrupt(format!("{name}: {e:?}")))
    }

    /// The Adam state of section `name`.
    fn optimizer(&self, name: &str) -> Result<ModuleOptimizer, CheckpointError> {
        adam()
            .init()
            .from_bytes(self.get(name)?)
            .map_err(|e| self.corrupt(format!("{name}: {e:?}")))
    }
}

/// The first key (dotted path) where two JSON values differ.
/// The [`AgentSpec`] part of a stored config: checkpoints store only the spec, but older ones
/// stored the whole run config (the node's section, the backend, the flow fitting), which may
/// change between a checkpoint and its resume: a policy trained in simulation resumes on a
/// hardware config. `sac.engine`, `sac.precision` and `sac.act_precision` are left out too: both
/// engines compute the same gradients, and the stored state is f32 under either precision (the
/// acting copy is made from it), so a run may resume under any of them.
fn agent_part(config: &serde_json::Value) -> serde_json::Value {
    let mut part = serde_json::Map::new();
    for key in ["task", "seed", "sac", "apc"] {
        if let Some(v) = config.get(key) {
            part.insert(key.into(), v.clone());
        }
    }
    if let Some(serde_json::Value::Object(sac)) = part.get_mut("sac") {
        sac.remove("engine");
        sac.remove("precision");
        sac.remove("act_precision");
    }
    serde_json::Value::Object(part)
}

/// The first key (dotted path) where `a` (saved) and `b` (current) differ. A key the saved
/// config lacks (it predates the key) matches when the current value is the key's default in
/// `defaults`.
fn first_difference(
    a: &serde_json::Value,
    b: &serde_json::Value,
    defaults: Option<&serde_json::Value>,
    prefix: &str,
) -> Option<(String, String, String)> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                let default = defaults.and_then(|d| d.get(k));
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => first_difference(p, q, default, &key),
                    (None, Some(q)) if default == Some(q) => None,
                    (p, q) => Some((key, show(p), show(q))),
                }
            })
        }
        _ if a == b => None,
        _ => Some((prefix.to_string(), a.to_string(), b.to_string())),
    }
}

fn show(v: Option<&serde_json::Value>) -> String {
    v.map_or_else(|| "absent".into(), |v| v.to_string())
}

/// The number of environment steps the checkpoint at `path` holds (reads its header only).
pub fn saved_steps(path: impl AsRef<Path>) -> Result<u64, CheckpointError> {
    use std::io::Read;
    let path = path.as_ref();
    let p = || path.to_path_buf();
    let io = |source| CheckpointError::Io { path: p(), source };
    let mut f = std::fs::File::open(path).map_err(io)?;
    let mut start = [0u8; 16];
    f.read_exact(&mut start).map_err(io)?;
    if &start[..8] != MAGIC {
        return Err(CheckpointError::NotACheckpoint { path: p() });
    }
    let len = u64::from_le_bytes(start[8..16].try_into().unwrap_or([0; 8]));
    let mut header = vec![0u8; usize::try_from(len).unwrap_or(0).min(1 << 30)];
    f.read_exact(&mut header).map_err(io)?;
    let header: Header = serde_json::from_slice(&header).map_err(|e| CheckpointError::Corrupt {
        path: p(),
        reason: format!("header: {e}"),
    })?;
    Ok(header.counters.steps)
}

/// Restores `agent` (built from `spec` and the same priors) from `path`. On any error the
/// agent is left exactly as it was.
pub fn load(
    agent: &mut Agent,
    spec: &AgentSpec,
    path: impl AsRef<Path>,
) -> Result<(), CheckpointError> {
    let path = path.as_ref();
    let p = || path.to_path_buf();
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io { path: p(), source })?;
    let found = bytes.len() as u64;
    if found < 16 {
        return Err(if bytes.starts_with(&MAGIC[..bytes.len().min(8)]) {
            CheckpointError::Truncated {
                path: p(),
                expected: 16,
                found,
            }
        } else {
            CheckpointError::NotACheckpoint { path: p() }
        });
    }
    if &bytes[..8] != MAGIC {
        return Err(CheckpointError::NotACheckpoint { path: p() });
    }
    let header_len = u64::from_le_bytes(bytes[8..16].try_into().unwrap_or([0; 8]));
    let header_end = 16u64.saturating_add(header_len);
    if header_end > found {
        return Err(CheckpointError::Truncated {
            path: p(),
            expected: header_end.saturating_add(4),
            found,
        });
    }
    let corrupt = |reason: String| CheckpointError::Corrupt { path: p(), reason };
    let header: Header = serde_json::from_slice(&bytes[16..header_end as usize])
        .map_err(|e| corrupt(format!("header: {e}")))?;
    let expected = header
        .sections
        .iter()
        .try_fold(header_end.saturating_add(4), |acc, s| acc.checked_add(s.1))
        .ok_or_else(|| corrupt("section lengths overflow".into()))?;
    if found < expected {
        return Err(CheckpointError::Truncated {
            path: p(),
            expected,
            found,
        });
    }
    if found > expected {
        return Err(corrupt(format!("{} bytes after the end", found - expected)));
    }
    let body_end = (expected - 4) as usize;
    let crc = u32::from_le_bytes(bytes[body_end..].try_into().unwrap_or([0; 4]));
    if crc != crc32fast::hash(&bytes[..body_end]) {
        return Err(corrupt("checksum mismatch".into()));
    }
    if header.format != FORMAT {
        return Err(corrupt(format!(
            "format {} (this build reads {FORMAT})",
            header.format
        )));
    }
    let current = serde_json::to_value(spec).map_err(|e| corrupt(e.to_string()))?;
    let defaults = serde_json::json!({
        "sac": crate::sac::SacConfig::default(),
        "apc": crate::apc::ApcConfig::default(),
    });
    if let Some((key, saved, current)) = first_difference(
        &agent_part(&header.config),
        &agent_part(&current),
        Some(&defaults),
        "",
    ) {
        return Err(CheckpointError::ConfigMismatch {
            path: p(),
            key,
            saved,
            current,
        });
    }
    let mismatch = |reason: String| CheckpointError::ActorMismatch { path: p(), reason };
    if header.actors.len() != agent.actors.len() {
        return Err(mismatch(format!(
            "{} actors saved, the agent has {}",
            header.actors.len(),
            agent.actors.len()
        )));
    }
    for (h, a) in header.actors.iter().zip(&agent.actors) {
        if h.name != a.name {
            return Err(mismatch(format!(
                "saved actor `{}` where the agent has `{}`",
                h.name, a.name
            )));
        }
        if h.prior_fingerprint != prior_fingerprint(&a.prior) {
            return Err(mismatch(format!(
                "the prior of actor `{}` has other weights than when saved",
                a.name
            )));
        }
    }
    let mut offset = header_end as usize;
    let mut section = std::collections::HashMap::new();
    for (name, len) in &header.sections {
        section.insert(name.clone(), &bytes[offset..offset + *len as usize]);
        offset += *len as usize;
    }
    let sections = Sections {
        path,
        bytes: section,
    };

    // Decode everything first, then swap in: a failure leaves the agent untouched.
    let mut restored = Vec::new();
    for (i, a) in agent.actors.iter().enumerate() {
        // The layouts the records are read into: the learner's current modules.
        let (actor, critic) = a.sac.modules();
        let burn = BurnState {
            actor: sections.module(&actor, &format!("actor{i}/actor"))?,
            critic: sections.module(&critic, &format!("actor{i}/critic"))?,
            critic_target: sections.module(&critic.valid(), &format!("actor{i}/critic_target"))?,
            actor_optim: sections.optimizer(&format!("actor{i}/actor_optim"))?,
            critic_optim: sections.optimizer(&format!("actor{i}/critic_optim"))?,
        };
        Sac::check(&burn).map_err(|e| sections.corrupt(format!("actor{i}: {e}")))?;
        restored.push(burn);
    }
    let selector = match &agent.selector {
        Some(sel) => Some((
            sections.module(&sel.policy, "selector/policy")?,
            sections.module(&sel.critics, "selector/critics")?,
            sections.module(&sel.targets, "selector/targets")?,
            sections.optimizer("selector/policy_optim")?,
            sections.optimizer("selector/critic_optim")?,
        )),
        None => None,
    };

    for ((slot, h), burn) in agent.actors.iter_mut().zip(&header.actors).zip(restored) {
        let s = &mut slot.sac;
        s.restore(burn);
        s.log_alpha = h.log_alpha;
        s.alpha_optim = h.alpha_optim.clone();
        s.updates = h.updates;
        slot.shared_latents = h.shared_latents;
        slot.out_of_bound_latents = h.out_of_bound_latents;
        slot.dropped_latents = h.dropped_latents;
    }
    if let (Some(sel), Some((policy, critics, targets, po, co))) =
        (agent.selector.as_mut(), selector)
    {
        sel.policy = policy;
        sel.critics = critics;
        sel.targets = targets;
        sel.policy_optim = po;
        sel.critic_optim = co;
    }
    agent.counters = header.counters;
    agent.acting = None;
    agent.act_rng = header.act_rng;
    agent.update_rng = header.update_rng;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::apc::{AgentSpec, ApcConfig};
    use crate::env::PointMassConfig;
    use crate::sac::SacConfig;

    #[test]
    fn a_key_the_saved_spec_lacks_matches_while_it_has_its_default() {
        let spec = AgentSpec {
            task: PointMassConfig::default().task(),
            seed: 0,
            sac: SacConfig::default(),
            apc: ApcConfig::default(),
        };
        // A checkpoint from before a key existed matches while the key has its default value.
        let mut header_only = serde_json::to_value(&spec).unwrap();
        header_only["apc"]
            .as_object_mut()
            .unwrap()
            .remove("clip_shared_latents");
        let defaults = serde_json::json!({"apc": ApcConfig::default()});
        let current = serde_json::to_value(&spec).unwrap();
        assert_eq!(
            first_difference(&header_only, &current, Some(&defaults), ""),
            None
        );
        let mut clipping = spec.clone();
        clipping.apc.clip_shared_latents = true;
        let (key, saved, _) = first_difference(
            &header_only,
            &serde_json::to_value(&clipping).unwrap(),
            Some(&defaults),
            "",
        )
        .unwrap();
        assert_eq!(
            (key.as_str(), saved.as_str()),
            ("apc.clip_shared_latents", "absent")
        );
    }
}
