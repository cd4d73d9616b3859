//! The replay memory beside a checkpoint: the shared ring and every actor's latent store (and
//! the learned selector's), so that a run resumed from a checkpoint samples from the same
//! memory as one that never stopped.
//!
//! Layout: `APCRPLY1` | bincode body (the agent's step count, actor names, the stores) |
//! CRC-32 of everything before it (u32 LE); written atomically like the checkpoint. The step
//! count ties the file to one checkpoint: loading it beside a checkpoint of another step, or for
//! other actors or widths, is a named error and leaves the agent untouched.

use super::{CheckpointError, write_with_crc};
use crate::apc::Agent;
use crate::replay::{LatentStore, SharedReplay};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"APCRPLY1";

/// The file beside checkpoint `checkpoint` (`agent.ckpt` -> `agent.replay`).
pub fn replay_file(checkpoint: &Path) -> PathBuf {
    checkpoint.with_extension("replay")
}

#[derive(Serialize)]
struct Borrowed<'a> {
    steps: u64,
    actors: Vec<&'a str>,
    shared: &'a SharedReplay,
    stores: Vec<&'a LatentStore>,
    selector: &'a LatentStore,
}

#[derive(Deserialize)]
struct Owned {
    steps: u64,
    actors: Vec<String>,
    shared: SharedReplay,
    stores: Vec<LatentStore>,
    selector: LatentStore,
}

/// Writes `agent`'s replay memory to `path` atomically, streamed: the memory is encoded
/// straight into the file's buffer (never whole in memory beside the stores it copies).
pub fn save_replay(agent: &Agent, path: impl AsRef<Path>) -> Result<(), CheckpointError> {
    let path = path.as_ref();
    let body = Borrowed {
        steps: agent.counters().steps,
        actors: agent.actors.iter().map(|a| a.name.as_str()).collect(),
        shared: agent.replay(),
        stores: agent.actors.iter().map(|a| &a.store).collect(),
        selector: &agent.selector_store,
    };
    write_with_crc(path, |w| {
        w.write_all(MAGIC)?;
        bincode::serde::encode_into_std_write(&body, w, bincode::config::standard())
            .map(|_| ())
            .map_err(|e| std::io::Error::other(format!("replay encoding: {e}")))
    })
}

/// Restores `agent`'s replay memory from `path`; the agent must hold the checkpoint of the same
/// step (load that first). On any error the agent is left as it was.
pub fn load_replay(agent: &mut Agent, path: impl AsRef<Path>) -> Result<(), CheckpointError> {
    let path = path.as_ref();
    let p = || path.to_path_buf();
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io { path: p(), source })?;
    if bytes.len() < 12 || &bytes[..8] != MAGIC {
        return Err(if MAGIC.starts_with(&bytes[..bytes.len().min(8)]) {
            CheckpointError::Truncated {
                path: p(),
                expected: 12,
                found: bytes.len() as u64,
            }
        } else {
            CheckpointError::NotACheckpoint { path: p() }
        });
    }
    let (data, tail) = bytes.split_at(bytes.len() - 4);
    let stored = u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]);
    let corrupt = |reason: String| CheckpointError::Corrupt { path: p(), reason };
    if crc32fast::hash(data) != stored {
        return Err(corrupt(
            "replay checksum mismatch (truncated or damaged file)".into(),
        ));
    }
    let (file, _): (Owned, usize) =
        bincode::serde::decode_from_slice(&data[8..], bincode::config::standard())
            .map_err(|e| corrupt(format!("replay: {e}")))?;
    let mismatch = |reason: String| CheckpointError::ReplayMismatch { path: p(), reason };
    let steps = agent.counters().steps;
    if file.steps != steps {
        return Err(mismatch(format!(
            "the replay was saved at step {} but the checkpoint is at step {steps}",
            file.steps
        )));
    }
    let names = agent.actor_names();
    if file.actors != names {
        return Err(mismatch(format!(
            "the replay's actors are {:?}, the agent's {names:?}",
            file.actors
        )));
    }
    let r = agent.replay();
    if (
        file.shared.obs_dim(),
        file.shared.act_dim(),
        file.shared.capacity(),
    ) != (r.obs_dim(), r.act_dim(), r.capacity())
    {
        return Err(mismatch(format!(
            "the replay holds observations of {}, actions of {} in {} slots; the agent {}, {} in {}",
            file.shared.obs_dim(),
            file.shared.act_dim(),
            file.shared.capacity(),
            r.obs_dim(),
            r.act_dim(),
            r.capacity()
        )));
    }
    if file.shared.next_id() != steps || file.stores.len() != agent.actors.len() {
        return Err(mismatch(format!(
            "the replay holds {} transitions for {} actors; the checkpoint has {steps} steps",
            file.shared.next_id(),
            file.stores.len()
        )));
    }
    if let Some((i, _)) = file
        .stores
        .iter()
        .zip(&agent.actors)
        .enumerate()
        .find(|(_, (s, a))| s.uses_actions() != a.store.uses_actions())
    {
        return Err(mismatch(format!(
            "actor `{}` stores its latents differently",
            names[i]
        )));
    }
    agent.set_replay(file.shared, file.stores, file.selector);
    Ok(())
}
