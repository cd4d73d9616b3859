//! The ROS 2 layer: the node of `apc run` ([`node`]) and what it is built from (topics and
//! QoS on ros2-client, `--ros-args`, parameters, services, /rosout, /diagnostics, DDS Security,
//! the learner thread, run logs), and the recorder, the latency probe and the large-sample
//! probe that share its plumbing.
//! Everything here speaks DDS; the learning core below it ([`crate::apc`]) does not.

pub mod args;
pub mod cpu;
pub mod diagnostics;
pub mod domain;
pub mod fleet;
pub mod health_log;
pub mod io;
pub mod latency;
pub mod learner;
pub mod lifecycle;
pub mod node;
pub mod params;
pub mod probe;
pub mod record;
pub mod rosout;
pub mod run_logs;
pub mod security;
pub mod services;
pub mod sizes;
pub mod wake_latency;
pub mod warn;

use crate::config::Config;
use anyhow::{Context as _, Result};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

/// How `apc run` was asked to run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The resolved config.
    pub config: Config,
    /// Resume from `DIR/agent.ckpt` (and keep checkpointing there unless `checkpoint_dir`).
    pub resume: Option<PathBuf>,
    /// Where checkpoints go (overrides `node.checkpoint.dir`).
    pub checkpoint_dir: Option<PathBuf>,
    /// Stop after this many environment steps (transitions) of this run.
    pub max_steps: Option<u64>,
    /// Append one row per finished episode to this CSV.
    pub episodes_csv: Option<PathBuf>,
    /// Append one row per decision (the selector's choice and probabilities) to this CSV.
    pub selection_csv: Option<PathBuf>,
    /// Append one row per window of decisions (`apc::windows`: the arbitrator's share, Q and
    /// gap, shared latents, clamped actions, log pi per actor) to this CSV.
    pub windows_csv: Option<PathBuf>,
    /// Append one row per `health_period` (resident memory, control latency, command gaps,
    /// counts: [`health_log`]) to this CSV.
    pub health_csv: Option<PathBuf>,
    /// The time between `health_csv` rows.
    pub health_period: Duration,
    /// Stop after this long.
    pub max_duration: Option<Duration>,
    /// Demonstrations for the IL and QFilter baselines (`apc.method: il | qfilter`).
    pub demos: Option<crate::flow::DemoSet>,
    /// DDS domain (ROS_DOMAIN_ID).
    pub domain_id: u16,
    /// Show a progress bar on the terminal.
    pub progress: bool,
    /// DDS Security: the enclave the node's participant is secured with
    /// ([`security::SecuritySettings::resolve`]); `None`: unsecured.
    pub enclave: Option<security::Enclave>,
    /// Fault injection for tests: the learner thread panics once this many steps are stored.
    #[doc(hidden)]
    pub inject_learner_panic_at: Option<u64>,
}

impl RunOptions {
    /// Options for `config` with nothing else set, on domain 0 (callers set `domain_id` from
    /// [`domain_from_env`]).
    pub fn new(config: Config) -> Self {
        Self {
            config,
            resume: None,
            checkpoint_dir: None,
            max_steps: None,
            episodes_csv: None,
            selection_csv: None,
            windows_csv: None,
            health_csv: None,
            health_period: Duration::from_secs(60),
            max_duration: None,
            demos: None,
            domain_id: 0,
            progress: false,
            enclave: None,
            inject_learner_panic_at: None,
        }
    }
}

pub use domain::{DomainError, domain_from_env};
pub use io::wall_clock_ns;
pub use node::run;

impl RunSummary {
    /// Writes the summary as JSON to `path`, atomically.
    pub fn write(&self, path: &std::path::Path) -> Result<()> {
        let json = serde_json::to_vec_pretty(self)?;
        crate::checkpoint::write_atomically(path, &json)
            .with_context(|| format!("cannot write {}", path.display()))
    }

    /// Reads a summary [`RunSummary::write`] wrote.
    pub fn read(path: &std::path::Path) -> Result<Self> {
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_slice(&bytes)
            .with_context(|| format!("{}: not a run summary", path.display()))
    }
}

/// What a run did; `summary.json` in a run folder (`apc run --summary FILE`, the demo and the
/// experiments), for tools and tests to read instead of log text.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunSummary {
    /// The agent's steps at the end (a resumed run counts on from its checkpoint).
    pub agent_steps: u64,
    /// Transitions sent to the learner in this run.
    pub transitions: u64,
    /// The agent's update rounds at the end (one update of every actor each).
    pub update_rounds: u64,
    /// Episodes finished in this run.
    pub episodes: u64,
    /// Commands published from actions.
    pub commands: u64,
    /// Zero commands published (watchdog, rejected input, non-finite action).
    pub zero_commands: u64,
    /// Rejected inputs by kind (`non_finite`, `wrong_length`, `missing_joint`, ...).
    pub rejected: BTreeMap<String, u64>,
    /// Times an environment's inputs went stale.
    pub stale: u64,
    /// Free-running: commands whose step was not stored, no step feedback having come before
    /// the next tick (the environment steps with the newest command; a share of them means the
    /// environment steps slower than `rate_hz`, or the two clocks beat).
    #[serde(default)]
    pub superseded: u64,
    /// Zero commands held by the software stop (`~/enable` false, or not yet true).
    pub disabled: u64,
    /// Commands cut by `node.command.limits` or the joint limiter.
    pub limited: u64,
    /// Status periods (`node.status_period_s`) in which an environment was sent commands while
    /// no subscriber of the command's type was matched on its topic (each also warned about).
    #[serde(default)]
    pub unheard: u64,
    /// The last checkpoint written.
    pub checkpoint: Option<PathBuf>,
    /// The node's observation -> command latency (lock-step) and control tick -> command
    /// latency (free-running).
    pub latency: latency::LatencySummary,
    /// Transitions per second from the first one stored while learning to the last, or to the
    /// end of the last update round where owed rounds (`after_act`) ran on after it (all
    /// environments together); none when learning never started in this run.
    #[serde(default)]
    pub learning_steps_per_s: Option<f64>,
    /// Mean wall time of this run's update rounds (one update of every actor), milliseconds.
    #[serde(default)]
    pub update_round_ms: Option<f64>,
    /// `node.learner: remote`: the link to the learner (snapshots received, the newest
    /// version, the intervals without a learner, steps sent, resent and dropped).
    #[serde(default)]
    pub remote: Option<fleet::robot::RemoteStats>,
    /// The process's CPU time against the run's wall time (all threads: acting, DDS, learning
    /// when local).
    #[serde(default)]
    pub cpu: Option<cpu::CpuUse>,
}

/// The checkpoint file inside a checkpoint directory.
pub fn checkpoint_file(dir: &std::path::Path) -> PathBuf {
    dir.join("agent.ckpt")
}

/// The checkpoint `--resume DIR` names, or an error saying there is none.
pub fn resume_file(dir: &std::path::Path) -> anyhow::Result<PathBuf> {
    let f = checkpoint_file(dir);
    if !f.exists() {
        anyhow::bail!(
            "--resume {}: no checkpoint at {}",
            dir.display(),
            f.display()
        );
    }
    Ok(f)
}
