//! The learner thread: it owns the [`Agent`], stores transitions, runs the gradient updates and
//! writes checkpoints, so the node's control loop never runs a gradient step itself.
//!
//! - Lock-step: requests are served strictly in arrival order. A transition is stored and its
//!   `updates_per_step` update rounds run before the next act request is served: the command of
//!   step t + 1 waits for the updates of step t (the simulator is paused meanwhile), which keeps
//!   the paper's one update per actor per step.
//!   With `node.update_timing: after_act` the rounds are owed instead: they run once the act
//!   request that follows the stored step has been answered, and only while no request is
//!   waiting, so the updates overlap the simulator's step (same rounds per step; the command
//!   waits for learning only if it arrives while a round is still running). They start
//!   `node.after_act_delay_us` after the command that releases them, so that the command's way
//!   out (the node's DDS writer, the wire, the robot's receive) does not share the cores with
//!   a round.
//! - With `node.update_priority: background` (what `auto`, the default, means in free-running
//!   mode and with `after_act`), each update round runs on a thread of its own below every other
//!   ([`crate::apc::background_priority`]), so that this thread's next act, the control loop,
//!   DDS and a simulator on the same machine take a core from learning the moment they need
//!   one. With `before_act` (`auto` there means `normal`) the step waits for its round anyway,
//!   and the round runs here at the node's priority.
//! - Free-running: the control loop acts on a [`Policy`] snapshot; this thread stores what it is
//!   sent and otherwise updates as fast as it can, refreshing the snapshot every
//!   `snapshot_every` rounds; with `node.free_running_updates: per_step` it runs only the rounds
//!   its stored steps are owed (`updates_per_step` per due step), between requests.

use crate::apc::{ActMode, Agent, Decision, Policy};
use crate::checkpoint;
use crate::config::Config;
use crate::config::node::{ControlMode, FreeRunningUpdates, UpdatePriority, UpdateTiming};
use crate::flow::store::load_prior;
use crate::replay::Transition;
use anyhow::{Context, Result};
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Locks `m` even if a thread panicked while holding it: the counters and the policy snapshot
/// stay usable, and the control loop never panics on a poisoned lock.
pub fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// What the control loop asks of the learner.
pub enum Request {
    /// Act on `obs` for environment `env`, whose observation carried `stamp` (nanoseconds).
    Act {
        /// Environment index.
        env: usize,
        /// The observation's stamp.
        stamp: i64,
        /// The observation.
        obs: Vec<f32>,
        /// When the request was sent (its wait for this thread is measured from here).
        sent: std::time::Instant,
    },
    /// Store an executed step.
    Observe {
        /// The step.
        transition: Transition,
        /// The decision that chose its action.
        decision: Decision,
    },
    /// Write a checkpoint to this file.
    Checkpoint(PathBuf),
    /// Set the arbitrator's temperature (the `apc.eta` parameter, already validated).
    SetEta(f64),
    /// Pause (`false`) or resume (`true`) the update rounds (`~/set_learning`); steps are
    /// still stored while paused.
    SetLearning(bool),
    /// Explore (`true`: sampled latents and actor) or act deterministically (`false`: each
    /// actor's mean latent, the arbitrator's most probable actor) (`~/set_explore`).
    SetExplore(bool),
    /// Finish: write a last checkpoint to this file if given, then stop.
    Stop(Option<PathBuf>),
}

/// What the learner sends back.
#[derive(Debug)]
pub enum Reply {
    /// The action for an [`Request::Act`].
    Acted {
        /// Environment index.
        env: usize,
        /// The stamp it answers.
        stamp: i64,
        /// The observation acted on.
        obs: Vec<f32>,
        /// The action and the decision, or why there is none.
        result: Result<(Vec<f32>, Decision), String>,
        /// When the request was sent (its [`Request::Act::sent`]).
        sent: Instant,
        /// When this thread began the act (from `sent`: the request's wait for it, an update
        /// round still running).
        started: Instant,
        /// When the act ended (the reply's way back is measured from here).
        acted: Instant,
    },
    /// A checkpoint was written (or not).
    Checkpointed {
        /// The file.
        path: PathBuf,
        /// Steps it holds, or the error.
        result: Result<u64, String>,
    },
}

/// The learner's counters, shared with the node for TrainingStatus.
#[derive(Clone, Debug, Default)]
pub struct LearnerStats {
    /// Actor names.
    pub actor_names: Vec<String>,
    /// Steps stored (including those of a resumed checkpoint).
    pub steps: u64,
    /// Update rounds done (one update per actor each).
    pub update_rounds: u64,
    /// Update rounds done in this run and the wall time they took, in seconds (the round
    /// itself: sampling, every actor's update, the acting snapshot; not a wait for a request).
    pub round_time: (u64, f64),
    /// When the latest update round ended (with `after_act` the owed rounds may end after the
    /// last step was stored: the run's learning throughput counts to whichever is later).
    pub last_round_end: Option<std::time::Instant>,
    /// Updates per actor.
    pub updates: Vec<u64>,
    /// Latest critic loss per actor (NaN before the first).
    pub critic_loss: Vec<f64>,
    /// Latest actor loss per actor.
    pub actor_loss: Vec<f64>,
    /// Latest mean `min(Q1, Q2)` of the replayed actions per actor.
    pub mean_q: Vec<f64>,
    /// Latest mean log-probability of each actor's fresh actions (its policy's entropy, negated).
    pub mean_log_pi: Vec<f64>,
    /// Entropy coefficient per actor.
    pub alpha: Vec<f64>,
    /// Per actor: the share of its reward-shared latents that fell outside the latent bound
    /// (NaN before the first; 0 for the prior-free actor, whose latent is the action).
    pub latents_out_of_bound: Vec<f64>,
    /// Steps at which learning started (the warm-up length).
    pub learning_starts: u64,
    /// Transitions the agent refused.
    pub refused: u64,
    /// `node.learner: remote`: the link to the learner.
    pub remote: Option<super::fleet::robot::RemoteStats>,
}

/// A running learner thread.
pub struct Learner {
    /// Requests go here.
    pub requests: Sender<Request>,
    /// Shared counters.
    pub stats: Arc<Mutex<LearnerStats>>,
    /// Free-running: the newest acting snapshot.
    pub policy: Arc<Mutex<Policy>>,
    /// Steps the agent had when it started (from a checkpoint).
    pub resumed_steps: u64,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Learner {
    /// Builds the agent (priors from `config.apc.priors`, resumed from `resume` if given) on a
    /// new thread; replies go through `reply`. With `link` (`node.learner: remote`) the thread
    /// acts for the learner at the link's other end instead of learning
    /// ([`super::fleet::robot`]).
    pub fn start(
        config: Config,
        resume: Option<PathBuf>,
        demos: Option<crate::flow::DemoSet>,
        fault: Option<u64>,
        windows_csv: Option<PathBuf>,
        link: Option<super::fleet::robot::RobotLink>,
        reply: impl Fn(Reply) + Send + 'static,
    ) -> Result<Self> {
        if link.is_some() && config.apc.selector == crate::apc::SelectorKind::Learned {
            anyhow::bail!(
                "node.learner: remote needs apc.selector: arbitrator (a learned selector is not in \
                 a policy snapshot)"
            );
        }
        let spec_hash = match &link {
            Some(_) => Some(crate::fleet::spec::spec_hash(&config)?),
            None => None,
        };
        // Opened here, so that a folder that cannot be written is an error before anything
        // starts.
        let windows_csv = windows_csv
            .map(|p| super::run_logs::CsvLog::open(&p, super::run_logs::WINDOWS_HEADER))
            .transpose()?;
        // A node that learns keeps its update rounds' freed buffers (`apc_core::memory`); a
        // robot whose learner is remote keeps the allocator's defaults.
        if link.is_none() && !apc_core::memory::keep_freed_memory() {
            tracing::warn!(
                "the allocator refused its thresholds: every update round faults its buffers in again"
            );
        }
        let (requests, rx) = std::sync::mpsc::channel();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("apc-learner".into())
            .spawn(move || {
                let mut agent = match build_agent(&config, resume.as_ref(), demos) {
                    Ok(agent) => agent,
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return;
                    }
                };
                if let (Some(link), Some(hash)) = (link, spec_hash) {
                    let stats = Arc::new(Mutex::new(LearnerStats {
                        actor_names: agent.actor_names(),
                        learning_starts: agent.config().learning_starts,
                        ..LearnerStats::default()
                    }));
                    let base = agent.policy();
                    let policy = Arc::new(Mutex::new(base.clone()));
                    let mut worker = super::fleet::robot::RobotWorker::new(
                        link,
                        config,
                        hash,
                        base,
                        stats.clone(),
                        policy.clone(),
                    );
                    let _ = ready_tx.send(Ok((stats, policy, 0)));
                    worker.run(rx, reply);
                    return;
                }
                let update_priority = config
                    .node
                    .update_priority
                    .resolve(config.node.mode, config.node.update_timing);
                // Background rounds keep their work on their own thread (see
                // `Agent::set_side_by_side`).
                agent.set_side_by_side(update_priority != UpdatePriority::Background);
                let stats = Arc::new(Mutex::new(LearnerStats::default()));
                let policy = Arc::new(Mutex::new(agent.policy()));
                let (learn, act_mode) = (config.node.acting.learn, config.node.acting.mode);
                let mut worker = Worker {
                    mode: config.node.mode,
                    updates_per_step: config.node.updates_per_step,
                    free_running_updates: config.node.free_running_updates,
                    update_timing: config.node.update_timing,
                    update_priority,
                    owed_rounds: 0,
                    hold_owed: false,
                    owed_from: None,
                    after_act_delay: Duration::from_micros(config.node.after_act_delay_us.into()),
                    snapshot_every: config.node.snapshot_every,
                    keep_warm: (config.node.keep_warm_us > 0)
                        .then(|| Duration::from_micros(config.node.keep_warm_us.into())),
                    stats: stats.clone(),
                    policy: policy.clone(),
                    agent,
                    config,
                    last: Vec::new(),
                    fault,
                    paused: !learn,
                    act_mode,
                    windows_csv,
                    windows_warned: false,
                };
                worker.publish_stats();
                let _ = ready_tx.send(Ok((stats, policy, worker.agent.counters().steps)));
                worker.run(rx, reply);
            })
            .context("cannot start the learner thread")?;
        let (stats, policy, resumed_steps) = ready_rx
            .recv()
            .context("the learner thread ended before it was ready")??;
        Ok(Self {
            requests,
            stats,
            policy,
            resumed_steps,
            thread: Some(thread),
        })
    }

    /// Why the thread ended, if it has while it should be running (a panic, with its message):
    /// the node then goes to its safe state. `None` while it runs.
    pub fn failure(&mut self) -> Option<String> {
        if !self
            .thread
            .as_ref()
            .is_some_and(std::thread::JoinHandle::is_finished)
        {
            return None;
        }
        let ended = self.thread.take()?.join();
        Some(match ended {
            Ok(()) => "the learner thread ended".to_string(),
            Err(payload) => {
                let why = payload
                    .downcast_ref::<&str>()
                    .map(|s| (*s).to_string())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "no message".into());
                format!("the learner thread panicked: {why}")
            }
        })
    }

    /// Stops the thread (after a last checkpoint to `checkpoint`, if given) and waits for it.
    pub fn stop(&mut self, checkpoint: Option<PathBuf>) {
        let _ = self.requests.send(Request::Stop(checkpoint));
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Learner {
    fn drop(&mut self) {
        self.stop(None);
    }
}

pub(crate) fn build_agent(
    config: &Config,
    resume: Option<&PathBuf>,
    demos: Option<crate::flow::DemoSet>,
) -> Result<Agent> {
    let device = config
        .backend
        .device()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut priors = Vec::new();
    for spec in &config.apc.priors {
        let (flow, _info) = load_prior(std::path::Path::new(&spec.path), &device)
            .with_context(|| format!("prior `{}`", spec.name))?;
        priors.push((spec.name.clone(), flow));
    }
    let mut agent = Agent::from_spec(&config.agent_spec(), priors, demos, &device)?;
    agent.set_warmup(config.warmup())?;
    if let Some(path) = resume {
        checkpoint::load(&mut agent, &config.agent_spec(), path)?;
        let replay = checkpoint::replay_file(path);
        if !config.node.checkpoint.replay {
            tracing::warn!(
                "resumed at step {} with an empty replay memory (node.checkpoint.replay is off)",
                agent.counters().steps
            );
        } else if replay.exists() {
            checkpoint::load_replay(&mut agent, &replay).with_context(
                || "set node.checkpoint.replay: false to resume with an empty memory instead",
            )?;
            tracing::info!(
                "replay memory restored: {} transitions",
                agent.replay().len()
            );
        } else {
            tracing::warn!(
                "no replay memory at {}: resumed at step {} with an empty one",
                replay.display(),
                agent.counters().steps
            );
        }
    }
    Ok(agent)
}

struct Worker {
    mode: ControlMode,
    updates_per_step: u32,
    free_running_updates: FreeRunningUpdates,
    update_timing: UpdateTiming,
    update_priority: UpdatePriority,
    /// Lock-step, after_act, and free-running, per_step: update rounds stored steps are still
    /// owed.
    owed_rounds: u64,
    /// Lock-step, after_act: a step was stored and the act request that follows it has not
    /// been answered yet; the owed rounds wait for it.
    hold_owed: bool,
    /// Lock-step, after_act: the owed rounds wait until then (`node.after_act_delay_us`).
    owed_from: Option<Instant>,
    after_act_delay: Duration,
    snapshot_every: u64,
    /// Lock-step: the keep-warm period (`node.keep_warm_us`), when on.
    keep_warm: Option<Duration>,
    stats: Arc<Mutex<LearnerStats>>,
    policy: Arc<Mutex<Policy>>,
    agent: Agent,
    config: Config,
    last: Vec<Option<crate::sac::UpdateStats>>,
    /// Fault injection (tests): panic once this many steps are stored.
    fault: Option<u64>,
    /// `~/set_learning false`: no update rounds until resumed.
    paused: bool,
    /// How acting draws (`~/set_explore`).
    act_mode: ActMode,
    /// `windows.csv`: the arbitrator's figures per window of decisions.
    windows_csv: Option<super::run_logs::CsvLog>,
    /// A failed write of `windows.csv` was logged (once: learning goes on without it).
    windows_warned: bool,
}

impl Worker {
    fn run(&mut self, rx: Receiver<Request>, reply: impl Fn(Reply)) {
        loop {
            let request = match self.mode {
                ControlMode::Lockstep if self.owed_rounds > 0 && !self.hold_owed => {
                    let wait = self.owed_from.map_or(Duration::ZERO, |t| {
                        t.saturating_duration_since(Instant::now())
                    });
                    if !wait.is_zero() {
                        // `node.after_act_delay_us`: the command is still on its way out.
                        match rx.recv_timeout(wait) {
                            Ok(r) => r,
                            Err(RecvTimeoutError::Timeout) => continue,
                            Err(RecvTimeoutError::Disconnected) => return,
                        }
                    } else {
                        self.owed_from = None;
                        match rx.try_recv() {
                            Ok(r) => r,
                            Err(std::sync::mpsc::TryRecvError::Empty) => {
                                self.owed_rounds -= 1;
                                self.update_round();
                                self.publish_stats();
                                continue;
                            }
                            Err(_) => return,
                        }
                    }
                }
                ControlMode::Lockstep => match self.wait_lockstep(&rx) {
                    Some(r) => r,
                    None => return,
                },
                ControlMode::FreeRunning => {
                    let owed = match self.free_running_updates {
                        FreeRunningUpdates::WhenIdle => true,
                        FreeRunningUpdates::PerStep => self.owed_rounds > 0,
                    };
                    if self.agent.learning() && !self.paused && owed {
                        match rx.try_recv() {
                            Ok(r) => r,
                            Err(std::sync::mpsc::TryRecvError::Empty) => {
                                self.owed_rounds = self.owed_rounds.saturating_sub(1);
                                self.update_round();
                                continue;
                            }
                            Err(_) => return,
                        }
                    } else {
                        match rx.recv_timeout(Duration::from_millis(50)) {
                            Ok(r) => r,
                            Err(RecvTimeoutError::Timeout) => continue,
                            Err(_) => return,
                        }
                    }
                }
            };
            match request {
                Request::Act {
                    env,
                    stamp,
                    obs,
                    sent,
                } => {
                    let started = Instant::now();
                    let result = self
                        .agent
                        .act(&obs, self.act_mode)
                        .map_err(|e| e.to_string());
                    reply(Reply::Acted {
                        env,
                        stamp,
                        obs,
                        result,
                        sent,
                        started,
                        acted: Instant::now(),
                    });
                    self.hold_owed = false;
                    // The owed rounds start `after_act_delay` after the first command that
                    // releases them; later requests do not put them off further.
                    if self.owed_rounds > 0 && self.owed_from.is_none() {
                        self.owed_from = Some(Instant::now() + self.after_act_delay);
                    }
                }
                Request::Observe {
                    transition,
                    decision,
                } => {
                    if self
                        .fault
                        .is_some_and(|at| self.agent.counters().steps >= at)
                    {
                        panic!("fault injected at step {}", self.agent.counters().steps);
                    }
                    let was_learning = self.agent.learning();
                    if let Err(e) = self.agent.observe(&transition, &decision) {
                        tracing::warn!("transition refused by the agent: {e}");
                        lock(&self.stats).refused += 1;
                    } else {
                        // `apc.update_every`: with N environments, one round per N
                        // transitions (the authors' one round per vector step).
                        let due = if self.agent.update_due() {
                            self.updates_per_step
                        } else {
                            0
                        };
                        match (self.mode, self.update_timing, self.free_running_updates) {
                            (ControlMode::Lockstep, UpdateTiming::BeforeAct, _) => {
                                for _ in 0..due {
                                    self.update_round();
                                }
                            }
                            (ControlMode::Lockstep, UpdateTiming::AfterAct, _) => {
                                if due > 0 {
                                    self.owed_rounds += u64::from(due);
                                    self.hold_owed = true;
                                }
                            }
                            (ControlMode::FreeRunning, _, FreeRunningUpdates::PerStep) => {
                                if !self.paused {
                                    self.owed_rounds += u64::from(due);
                                }
                            }
                            (ControlMode::FreeRunning, _, FreeRunningUpdates::WhenIdle) => {}
                        }
                        if self.mode == ControlMode::FreeRunning
                            && !was_learning
                            && self.agent.learning()
                        {
                            self.refresh_policy();
                        }
                    }
                    self.write_windows();
                    self.publish_stats();
                }
                Request::Checkpoint(path) => {
                    let result = self.checkpoint(&path);
                    reply(Reply::Checkpointed { path, result });
                }
                // the control loop logs both switches when it sends them
                Request::SetLearning(on) => self.paused = !on,
                Request::SetExplore(on) => self.act_mode = ActMode::explore(on),
                Request::SetEta(eta) => match self.agent.set_eta(eta) {
                    // the acting snapshot follows, so free-running acts with it too
                    Ok(()) => self.refresh_policy(),
                    Err(e) => tracing::error!("{e}"),
                },
                Request::Stop(path) => {
                    // Owed rounds are run, so both update timings do the same rounds per step.
                    while self.owed_rounds > 0 {
                        self.owed_rounds -= 1;
                        self.update_round();
                    }
                    self.publish_stats();
                    if let Some(path) = path {
                        let result = self.checkpoint(&path);
                        reply(Reply::Checkpointed { path, result });
                    }
                    return;
                }
            }
        }
    }

    /// Lock-step: the next request (`None` once the node is gone). With `node.keep_warm_us`,
    /// and when the next act is not preceded by an update round (`after_act`, paused,
    /// evaluating), the acting copy of the networks is read through the caches every period
    /// while waiting, so that the act does not read it from memory on a core that has been
    /// idle (docs/PERFORMANCE.md). Acting is unchanged by it.
    fn wait_lockstep(&mut self, rx: &Receiver<Request>) -> Option<Request> {
        let Some(period) = self.keep_warm.filter(|_| self.acts_on_current_networks()) else {
            return rx.recv().ok();
        };
        // The first pass waits a period (an update round has just written the copy, and an act
        // request that follows its step's Observe at once is not held up by one), unless
        // there is no current copy to act on. A pass stops between two layers when a request
        // comes, and that request is served.
        let mut pass_now = !self.agent.acting_is_current();
        loop {
            if pass_now {
                let mut came = None;
                let mut go_on = || match rx.try_recv() {
                    Ok(r) => {
                        came = Some(r);
                        false
                    }
                    Err(e) => e == std::sync::mpsc::TryRecvError::Empty,
                };
                self.agent.warm_acting(&mut go_on);
                if came.is_some() {
                    return came;
                }
            }
            pass_now = true;
            match rx.recv_timeout(period) {
                Ok(r) => return Some(r),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return None,
            }
        }
    }

    /// Whether the next act reads the networks as they are now: the warm-up is over (or acting
    /// is deterministic) and no update round will run before it.
    fn acts_on_current_networks(&self) -> bool {
        let updates_first = self.update_timing == UpdateTiming::BeforeAct
            && self.updates_per_step > 0
            && !self.paused;
        !updates_first && (self.agent.learning() || self.act_mode == ActMode::Deterministic)
    }

    /// Writes the checkpoint, and the replay memory beside it first (so a checkpoint on disk
    /// never has an older memory than its own step beside it unless that write failed).
    fn checkpoint(&self, path: &std::path::Path) -> Result<u64, String> {
        if self.config.node.checkpoint.replay {
            checkpoint::save_replay(&self.agent, checkpoint::replay_file(path))
                .map_err(|e| e.to_string())?;
        }
        let saved = checkpoint::save(&self.agent, &self.config.agent_spec(), path)
            .map(|()| self.agent.counters().steps)
            .map_err(|e| e.to_string());
        apc_core::memory::release_free_memory();
        saved
    }

    fn update_round(&mut self) {
        if !self.agent.learning() || self.paused {
            return;
        }
        let started = std::time::Instant::now();
        let agent = &mut self.agent;
        let stats = match self.update_priority {
            // `Auto` is resolved when the worker starts
            UpdatePriority::Normal | UpdatePriority::Auto => agent.update(),
            // On a thread of its own at background priority (its workers inherit it), so that
            // this thread's next act, the control loop and DDS never wait for a core.
            UpdatePriority::Background => {
                let round = std::thread::scope(|scope| {
                    std::thread::Builder::new()
                        .name("apc-update".into())
                        .spawn_scoped(scope, || {
                            crate::apc::background_priority();
                            agent.update()
                        })
                        .map(|t| t.join())
                });
                match round {
                    Ok(Ok(stats)) => stats,
                    Ok(Err(_)) => {
                        tracing::error!("an update round panicked; learning goes on");
                        Vec::new()
                    }
                    Err(e) => {
                        tracing::warn!("cannot start an update thread ({e}); updating here");
                        self.agent.update()
                    }
                }
            }
        };
        {
            let mut shared = lock(&self.stats);
            shared.round_time.0 += 1;
            shared.round_time.1 += started.elapsed().as_secs_f64();
            shared.last_round_end = Some(std::time::Instant::now());
        }
        for (i, s) in stats.into_iter().enumerate() {
            if s.is_some() {
                if self.last.len() <= i {
                    self.last.resize(i + 1, None);
                }
                self.last[i] = s;
            }
        }
        if self.mode == ControlMode::FreeRunning {
            if self
                .agent
                .counters()
                .update_rounds
                .is_multiple_of(self.snapshot_every)
            {
                self.refresh_policy();
            }
            self.publish_stats();
        }
    }

    /// Appends the windows of decisions finished since the last call to `windows.csv`.
    fn write_windows(&mut self) {
        let windows = self.agent.take_windows();
        let Some(csv) = &mut self.windows_csv else {
            return;
        };
        for w in windows {
            if let Err(m) = csv.append(&super::run_logs::WindowRow::from(&w).to_line())
                && !self.windows_warned
            {
                tracing::warn!("{m} (windows.csv stops here; learning goes on)");
                self.windows_warned = true;
            }
        }
    }

    fn refresh_policy(&self) {
        *lock(&self.policy) = self.agent.policy();
    }

    fn publish_stats(&self) {
        let a = &self.agent;
        let mut s = lock(&self.stats);
        s.actor_names = a.actor_names();
        s.steps = a.counters().steps;
        s.update_rounds = a.counters().update_rounds;
        s.learning_starts = a.config().learning_starts;
        s.updates = a.actors.iter().map(|x| x.sac.updates()).collect();
        s.alpha = a.actors.iter().map(|x| x.sac.alpha()).collect();
        s.latents_out_of_bound = a.actors.iter().map(|x| x.out_of_bound_fraction()).collect();
        // One figure of each actor's latest update (NaN before its first).
        let latest = |f: fn(&crate::sac::UpdateStats) -> f32| -> Vec<f64> {
            (0..a.actors.len())
                .map(|i| {
                    self.last
                        .get(i)
                        .and_then(Option::as_ref)
                        .map_or(f64::NAN, |u| f64::from(f(u)))
                })
                .collect()
        };
        s.critic_loss = latest(|u| u.q_loss);
        s.actor_loss = latest(|u| u.actor_loss);
        s.mean_q = latest(|u| u.mean_q);
        s.mean_log_pi = latest(|u| u.mean_log_pi);
    }
}

#[cfg(test)]
mod tests;
