//! The node of `apc run`: topics in, APC decisions and commands out, learning online, safe on
//! bad input.
//!
//! On the wire it is an ordinary ROS 2 node (ros2-client on tokio): topics `rt/...`, types
//! `pkg::msg::dds_::Type_`, QoS per topic from the config. One tokio task runs the control loop
//! over one event channel (subscriptions, learner replies, watchdog, status and control timers);
//! the agent lives on the learner thread ([`learner`]).
//!
//! Lock-step (simulation), per environment namespace: the observation topics and the
//! StepFeedback of one stamp are gathered; the feedback's reward closes the previous step's
//! transition; the learner acts (after the previous step's updates) and the command goes out
//! stamped with the observation's stamp. Free-running (hardware): a timer at `rate_hz` acts on
//! the newest observation with the learner's latest policy snapshot.
//!
//! Safety: a non-finite value, a wrong array length, a missing or unknown joint or an
//! undecodable message is rejected with a rate-limited warning naming it, counted in
//! TrainingStatus, and answered with the zero command; the transitions on either side of it are
//! not stored. A watchdog publishes the zero command when the newest observation is older than
//! `watchdog_timeout_ms`. A non-finite action is never published.

//!
//! In parts: [`wiring`] starts DDS, the node with its parameters, services and lifecycle
//! interface, and ends them; [`event_loop`] runs the one loop over events and timers and the
//! lifecycle transitions; [`configured`] is the learner and the environments while configured;
//! [`env`] is one environment namespace (its subscriptions and command publisher); [`mode`]
//! is whether it acts (waiting, stopped, enabled, faulted), one state machine;
//! [`steps`] is the step machine, pure and unit-tested, that lock-step and free-running share;
//! [`inputs`] feeds it the events and carries out what it asks; [`outputs`] publishes commands,
//! selections, status and diagnostics; [`requests`] answers parameters, services and
//! checkpoints.

mod configured;
mod env;
mod episodes;
mod event_loop;
mod inputs;
mod mode;
mod outputs;
mod requests;
mod steps;
mod wiring;

use super::io::{Incoming, Role};
use super::learner::Reply;
use super::run_logs::CsvLog;
use super::warn::Warner;
use super::{RunOptions, RunSummary, latency, services};
use crate::apc::{ActMode, Policy};
use crate::config::Config;
use crate::features::command::CommandMapping;
use crate::task_features::TaskFeatures;
use anyhow::Result;
use env::EnvState;
use std::collections::VecDeque;
use std::future::Future;
use std::path::PathBuf;

#[allow(clippy::large_enum_variant)]
enum Event {
    In(Incoming),
    Learner(Reply),
    /// A parameter client set a settable parameter (validated: [`params::check`]).
    Parameter(String, ros2_client::ParameterValue),
    /// A call of one of the node's services ([`services`]).
    Service(services::Pending),
    /// A `~/change_state` call of a lifecycle node ([`super::lifecycle`]).
    Lifecycle(super::lifecycle::Pending),
}

/// Runs the node until `shutdown` resolves or `max_steps` is reached; writes a last
/// checkpoint on the way out when checkpoints are configured.
///
/// The control loop runs as a task of the current tokio runtime (not on the thread that awaits
/// this), so that a message received on a runtime worker wakes it on that same worker: one
/// cross-thread wake-up less per observation.
pub async fn run(
    options: RunOptions,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<RunSummary> {
    match tokio::spawn(wiring::control_loop(options, shutdown)).await {
        Ok(r) => r,
        Err(e) if e.is_panic() => std::panic::resume_unwind(e.into_panic()),
        Err(e) => Err(anyhow::anyhow!("the control loop was cancelled: {e}")),
    }
}

/// The node's state between events: every environment, the logs, the counts.
struct Controller {
    config: Config,
    features: TaskFeatures,
    /// The per-step inputs ([`step_roles`]), and with the step's feedback: what a lock-step
    /// observation needs.
    step_roles: Vec<Role>,
    needs: Vec<Role>,
    mapping: CommandMapping,
    envs: Vec<EnvState>,
    actor_names: Vec<String>,
    summary: RunSummary,
    warn: Warner,
    checkpoint_dir: Option<PathBuf>,
    csv: Option<CsvLog>,
    selection_csv: Option<CsvLog>,
    recent: VecDeque<bool>,
    last_return: f64,
    rng: crate::rng::ChaCha8Rng,
    policy: Option<Policy>,
    policy_rounds: u64,
    /// Free-running acting: explore or deterministic (`~/set_explore`).
    act_mode: ActMode,
    /// Waiting, stopped, enabled or faulted ([`mode`]): whether the node acts.
    mode: mode::NodeMode,
    /// `~/set_learning false` was called (and not undone).
    learning_paused: bool,
    /// use_sim_time: the newest /clock, in nanoseconds.
    sim_time: Option<std::sync::Arc<std::sync::atomic::AtomicI64>>,
    /// Rejected and stale counts at the last /diagnostics report.
    reported: (u64, u64),
    /// `~/save_checkpoint` calls waiting for their checkpoint.
    pending_saves: Vec<(PathBuf, tokio::sync::oneshot::Sender<(bool, String)>)>,
    max_steps: Option<u64>,
    progress: Option<indicatif::ProgressBar>,
    /// Steps the agent had before this run (a resumed checkpoint's).
    step_offset: u64,
    /// Lock-step: observation -> command latencies.
    latencies: latency::Latencies,
    /// `--health-csv`: the open log and its period's control latencies.
    health_log: Option<super::health_log::HealthLog>,
    /// The first transition stored while learning (when, and this run's count then), and the
    /// time of the latest: the run's learning throughput.
    learning_clock: Option<(std::time::Instant, u64)>,
    last_store: Option<std::time::Instant>,
}

impl Controller {
    /// The node acts on its observations (its mode is `enabled`); otherwise the zero command,
    /// nothing stored.
    fn acting(&self) -> bool {
        self.mode.acting()
    }
}

/// The per-step inputs an observation needs (latched ones are held, not awaited each step).
fn step_roles(features: &TaskFeatures) -> Vec<Role> {
    features
        .step_inputs()
        .into_iter()
        .map(Role::Input)
        .collect()
}

/// One log line: how the node acts (training or evaluation) and, while the warm-up lasts, what
/// its commands are.
fn acting_summary(config: &Config, resumed_steps: u64) -> String {
    let a = &config.node.acting;
    let mode = match a.mode {
        ActMode::Explore => "explore (sampled latents, sampled actor)",
        ActMode::Deterministic => "deterministic (mean latents, the most probable actor)",
    };
    let learning = if a.learn { "on" } else { "off (evaluation)" };
    let starts = config.apc.learning_starts;
    let warmup = if resumed_steps >= starts || a.mode == ActMode::Deterministic {
        "none".to_string()
    } else {
        let what = match config.warmup() {
            crate::apc::Warmup::Random => "random (a random actor's base latent: uniform actions)",
            crate::apc::Warmup::Priors => "priors (a random prior's flow: actions as demonstrated)",
            crate::apc::Warmup::Zero => "zero (holds still)",
            crate::apc::Warmup::Policy => "policy (the untrained actors)",
        };
        format!("{what} for the first {} steps", starts - resumed_steps)
    };
    format!("acting: {mode}; learning {learning}; warm-up: {warmup}")
}
