//! The robot's side of a remote learner (`node.learner: remote`), on the node's learner thread
//! in place of the agent's updates: it acts on the newest policy snapshot it holds and never
//! waits for the learner; it numbers every executed step and sends it on
//! `node.remote.topics.transitions`, keeping it in its [`Sender`]'s outbox until the learner's
//! checkpoint holds it; a thread of its own puts snapshot chunks together (the acting thread
//! only swaps the finished policy in), refusing another spec's or another
//! learner's (named, once), and judges the link by the learner's heartbeat
//! (`node.remote.link_timeout_ms`): a lost link is logged once, and while it lasts, or while
//! the snapshot is older than `node.remote.max_snapshot_age_s`, acting follows
//! `node.remote.on_learner_lost`.

use super::ZERO_WHILE_LOST;
use crate::apc::{ActMode, Policy};
use crate::config::Config;
use crate::config::node::OnLearnerLost;
use crate::fleet::sender::Sender;
use crate::fleet::snapshot::Assembler;
use crate::msgs::{LearnerStatus, PolicySnapshot, Transition as TransitionMsg};
use crate::ros::learner::{LearnerStats, Reply, Request, lock};
use anyhow::Result;
use ros2_client::{Publisher, Subscription};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Steps sent again at most per poll (every 5 ms): a burst that fits a socket's buffer.
const RESEND_WINDOW: usize = 256;

/// The robot's DDS entities for its learner, made on the node.
pub struct RobotLink {
    /// Steps out.
    pub transitions: Publisher<TransitionMsg>,
    /// Snapshot chunks in.
    pub snapshots: Subscription<PolicySnapshot>,
    /// The learner's heartbeat in.
    pub status: Subscription<LearnerStatus>,
}

impl RobotLink {
    /// The three topics of `config.node.remote` on `node`.
    pub fn new(node: &mut ros2_client::Node, config: &Config) -> Result<Self> {
        let t = &config.node.remote.topics;
        Ok(Self {
            transitions: crate::ros::io::publisher_never_waiting(node, &t.transitions)?,
            snapshots: crate::ros::io::subscription(node, &t.snapshot)?,
            status: crate::ros::io::subscription(node, &t.learner)?,
        })
    }
}

/// The link's state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkState {
    /// No heartbeat from the learner yet.
    #[default]
    Waiting,
    /// Heartbeats come.
    Up,
    /// None for `link_timeout_ms`.
    Lost,
}

impl LinkState {
    /// As TrainingStatus and the logs name it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Waiting => "waiting",
            Self::Up => "up",
            Self::Lost => "lost",
        }
    }
}

/// How acting goes now.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Acting {
    /// As the node's acting mode says.
    #[default]
    Normal,
    /// Deterministically.
    Deterministic,
    /// The zero command.
    Zero,
}

/// The remote link as the node reports it (TrainingStatus, /diagnostics, summary.json).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RemoteStats {
    /// The learner followed.
    pub learner_id: String,
    /// This robot's id in its steps.
    pub robot_id: String,
    /// The link.
    pub link: LinkState,
    /// Snapshots taken (whole, of this spec and learner).
    pub snapshots: u64,
    /// The version (update rounds) acted with; 0 before the first snapshot.
    pub version: u64,
    /// Seconds since the snapshot acted with arrived (None before the first).
    pub snapshot_age_s: Option<f64>,
    /// Snapshots refused (another spec, a bad chunk, weights that do not fit).
    pub refused_snapshots: u64,
    /// Steps sent (each once; resent ones in `resent`).
    pub sent: u64,
    /// Steps sent again.
    pub resent: u64,
    /// Steps not sent when they were made (the send window full: the learner gone or far
    /// behind); they went from the outbox later, or are in `held`.
    pub unsent: u64,
    /// Steps waiting for the learner's checkpoint.
    pub held: u64,
    /// Steps dropped from the full outbox before the learner had them.
    pub dropped: u64,
    /// Each interval without a learner, in seconds (the last one may still be open).
    pub lost_intervals_s: Vec<f64>,
    /// From a snapshot's stamp (the learner's clock, just after its update round) to this
    /// robot acting with it (this robot's clock: the two must agree, as on one machine or
    /// under PTP / chrony).
    pub snapshot_delay: Option<crate::ros::latency::LatencyReport>,
    /// How acting goes while the link is lost or the snapshot too old.
    #[serde(skip)]
    pub acting: Acting,
}

/// What the assembling thread ([`assemble`]) hands the acting thread.
pub enum Taken {
    /// A whole snapshot of this spec and learner, as a policy to act with.
    Policy {
        /// The policy with the snapshot's networks.
        policy: Box<Policy>,
        /// Its version (the learner's update rounds).
        version: u64,
        /// Its stamp (the learner's clock, ns).
        stamp_ns: i64,
        /// Weights in it.
        weights: usize,
    },
    /// A chunk or snapshot refused: logged once per `key` (`""`: counted only).
    Refused {
        /// What it is logged once under.
        key: String,
        /// What was wrong.
        message: String,
    },
    /// Nothing came (the acting thread being gone ends the assembling one).
    Nothing,
}

/// Puts snapshot chunks together and makes each whole one a policy (`base`'s flows with the
/// snapshot's networks), to be run on a thread of its own, so that the thread that acts only
/// swaps it in; returns once `out`'s receiver is gone.
pub fn assemble(
    chunks: Subscription<PolicySnapshot>,
    base: Policy,
    learner_id: String,
    spec_hash: String,
    out: std::sync::mpsc::Sender<Taken>,
) {
    let mut assembler = Assembler::default();
    let mut idle = 0u32;
    loop {
        let Ok(Some((chunk, _))) = chunks.take() else {
            std::thread::sleep(Duration::from_millis(2));
            // once a second: is the acting thread still there?
            idle += 1;
            if idle.is_multiple_of(500) && out.send(Taken::Nothing).is_err() {
                return;
            }
            continue;
        };
        if chunk.learner_id != learner_id {
            continue; // warned about by its heartbeat
        }
        if chunk.spec_hash != spec_hash {
            if chunk.chunk == 0 {
                // named by the heartbeat's check
                let _ = out.send(Taken::Refused {
                    key: String::new(),
                    message: String::new(),
                });
            }
            continue;
        }
        let (info, values) = match assembler.offer(chunk) {
            Ok(Some(whole)) => whole,
            Ok(None) => continue,
            Err(e) => {
                let _ = out.send(Taken::Refused {
                    key: "chunk".into(),
                    message: format!("a snapshot chunk refused: {e}"),
                });
                continue;
            }
        };
        let taken = match base.with_learner_params(&values, info.learning, info.version) {
            Ok(policy) => Taken::Policy {
                policy: Box::new(policy),
                version: info.version,
                stamp_ns: info.header.stamp.as_nanos(),
                weights: values.len(),
            },
            Err(e) => Taken::Refused {
                key: "fit".into(),
                message: format!(
                    "snapshot {} refused, acting on the last good one: {e}",
                    info.version
                ),
            },
        };
        if out.send(taken).is_err() {
            return;
        }
    }
}

/// How acting goes with the link in `link` and the snapshot acted with `age_s` old (`None`
/// before the first): normally while the link is up and the snapshot within
/// `max_snapshot_age_s`, else as `on_learner_lost` says for the control `mode`.
fn acting_for(
    link: LinkState,
    age_s: Option<f64>,
    remote: &crate::config::node::RemoteConfig,
    mode: crate::config::node::ControlMode,
) -> Acting {
    let too_old =
        remote.max_snapshot_age_s > 0.0 && age_s.is_some_and(|age| age > remote.max_snapshot_age_s);
    if link != LinkState::Lost && !too_old {
        return Acting::Normal;
    }
    match remote.on_learner_lost.resolve(mode) {
        OnLearnerLost::Deterministic => Acting::Deterministic,
        OnLearnerLost::Zero => Acting::Zero,
        _ => Acting::Normal,
    }
}

/// The robot side's thread (see the module docs).
pub(crate) struct RobotWorker {
    transitions: Publisher<TransitionMsg>,
    status: Subscription<LearnerStatus>,
    snapshots: std::sync::mpsc::Receiver<Taken>,
    config: Config,
    spec_hash: String,
    /// The robot's own agent's policy: its flows, with untrained networks; a snapshot's
    /// networks go into it.
    base: Policy,
    current: Policy,
    /// Its steps on their way: numbered, held until the learner's checkpoint has them.
    sender: Sender,
    last_heartbeat: Option<Instant>,
    snapshot_at: Option<Instant>,
    lost_since: Option<Instant>,
    stats: Arc<Mutex<LearnerStats>>,
    policy: Arc<Mutex<Policy>>,
    act_mode: ActMode,
    rng: rand_chacha::ChaCha8Rng,
    warned: BTreeSet<String>,
    remote: RemoteStats,
    delay: crate::ros::latency::Latency,
}

impl RobotWorker {
    pub(crate) fn new(
        link: RobotLink,
        config: Config,
        spec_hash: String,
        base: Policy,
        stats: Arc<Mutex<LearnerStats>>,
        policy: Arc<Mutex<Policy>>,
    ) -> Self {
        let r = &config.node.remote;
        let robot_id = if r.robot_id.is_empty() {
            config.node.fully_qualified_name()
        } else {
            r.robot_id.clone()
        };
        tracing::info!(
            "learner: remote (`{}`), this robot `{robot_id}`, agent spec {spec_hash}; acting on \
             its own untrained networks until the first snapshot",
            r.learner_id
        );
        // A run numbers its steps on from its start time in microseconds, so that a restarted
        // robot's steps come after its last run's at the learner.
        let first_seq = (crate::ros::io::wall_clock_ns() / 1000).max(1) as u64;
        let (taken_tx, snapshots) = std::sync::mpsc::channel();
        {
            let (chunks, base, id, hash) = (
                link.snapshots,
                base.clone(),
                r.learner_id.clone(),
                spec_hash.clone(),
            );
            if let Err(e) = std::thread::Builder::new()
                .name("apc-snapshots".into())
                .spawn(move || assemble(chunks, base, id, hash, taken_tx))
            {
                tracing::error!(
                    "cannot start the snapshot thread ({e}): acting on the untrained networks"
                );
            }
        }
        let remote = RemoteStats {
            learner_id: r.learner_id.clone(),
            robot_id: robot_id.clone(),
            ..RemoteStats::default()
        };
        Self {
            sender: Sender::new(
                &robot_id,
                &r.learner_id,
                &spec_hash,
                first_seq,
                r.buffer,
                Duration::from_millis(r.resend_after_ms),
            ),
            transitions: link.transitions,
            status: link.status,
            snapshots,
            spec_hash,
            current: base.clone(),
            base,
            last_heartbeat: None,
            snapshot_at: None,
            lost_since: None,
            stats,
            policy,
            act_mode: config.node.acting.mode,
            rng: crate::rng::stream(config.seed, "node/remote-act"),
            warned: BTreeSet::new(),
            remote,
            delay: Default::default(),
            config,
        }
    }

    pub(crate) fn run(&mut self, rx: Receiver<Request>, reply: impl Fn(Reply)) {
        loop {
            match rx.recv_timeout(Duration::from_millis(5)) {
                Ok(Request::Stop(_)) | Err(RecvTimeoutError::Disconnected) => {
                    self.flush();
                    return;
                }
                Ok(request) => self.serve(request, &reply),
                Err(RecvTimeoutError::Timeout) => {}
            }
            self.poll(Instant::now());
        }
    }

    /// Before the node stops: waits, while the learner is there and its count of this
    /// robot's steps moved within twice `node.remote.resend_after_ms`, until it says it
    /// received every step sent (the last ones are still on their way), sending again what
    /// it lacks; what it never confirms is named in the log.
    fn flush(&mut self) {
        let patience = 2 * Duration::from_millis(self.config.node.remote.resend_after_ms);
        let mut until = Instant::now() + patience;
        let last = self.sender.last_seq();
        let mut seen = self.sender.received();
        while self.remote.link == LinkState::Up
            && self.sender.received() < last
            && Instant::now() < until
        {
            std::thread::sleep(Duration::from_millis(5));
            self.poll(Instant::now());
            if self.sender.received() > seen {
                seen = self.sender.received();
                until = Instant::now() + patience;
            }
        }
        let received = self.sender.received();
        if received < last {
            tracing::warn!(
                "stopping with {} step(s) the learner has not confirmed (it received up to {} of {last})",
                last - received,
                received
            );
        }
        self.publish_stats();
    }

    fn serve(&mut self, request: Request, reply: &impl Fn(Reply)) {
        match request {
            Request::Act {
                env,
                stamp,
                obs,
                sent,
            } => {
                let started = Instant::now();
                let result = match self.acting() {
                    Acting::Zero => Err(ZERO_WHILE_LOST.to_string()),
                    acting => {
                        let mode = if acting == Acting::Deterministic {
                            ActMode::Deterministic
                        } else {
                            self.act_mode
                        };
                        self.current
                            .act(&obs, mode, &mut self.rng)
                            .map_err(|e| e.to_string())
                    }
                };
                reply(Reply::Acted {
                    env,
                    stamp,
                    obs,
                    result,
                    sent,
                    started,
                    acted: Instant::now(),
                });
            }
            Request::Observe {
                transition,
                decision,
            } => {
                let msg = self.sender.step(
                    crate::ros::io::wall_header(),
                    &transition,
                    &decision,
                    Instant::now(),
                );
                // With the send window full (the learner gone or far behind) the step is not
                // sent now; it stays in the outbox and goes once the learner asks for it.
                if self.transitions.publish(msg).is_err() {
                    self.remote.unsent += 1;
                }
                self.remote.sent += 1;
                self.publish_stats();
            }
            Request::Checkpoint(path) => reply(Reply::Checkpointed {
                path,
                result: Err(
                    "node.learner is remote: the learner (apc learn) writes the checkpoints".into(),
                ),
            }),
            Request::SetEta(eta) => {
                self.base.eta = eta;
                self.current.eta = eta;
                *lock(&self.policy) = self.current.clone();
            }
            Request::SetLearning(_) => tracing::warn!(
                "~/set_learning: node.learner is remote; the learner's updates are its own"
            ),
            Request::SetExplore(on) => self.act_mode = ActMode::explore(on),
            Request::Stop(_) => {}
        }
    }

    fn acting(&self) -> Acting {
        acting_for(
            self.remote.link,
            self.snapshot_at.map(|t| t.elapsed().as_secs_f64()),
            &self.config.node.remote,
            self.config.node.mode,
        )
    }

    /// Snapshot chunks, heartbeats, the link's state and the steps to send again.
    fn poll(&mut self, now: Instant) {
        while let Ok(taken) = self.snapshots.try_recv() {
            self.take_snapshot(taken);
        }
        while let Ok(Some((status, _))) = self.status.take() {
            self.take_status(status, now);
        }
        let timeout = Duration::from_millis(self.config.node.remote.link_timeout_ms);
        let alive = self
            .last_heartbeat
            .is_some_and(|t| now.saturating_duration_since(t) < timeout);
        match (self.remote.link, alive) {
            (LinkState::Up, false) => {
                tracing::error!(
                    "learner `{}` lost: no heartbeat for {} ms; acting on snapshot {} ({:?}), \
                     keeping up to {} steps for it",
                    self.remote.learner_id,
                    timeout.as_millis(),
                    self.remote.version,
                    self.config
                        .node
                        .remote
                        .on_learner_lost
                        .resolve(self.config.node.mode),
                    self.config.node.remote.buffer
                );
                self.remote.link = LinkState::Lost;
                self.lost_since = Some(now);
                self.remote.lost_intervals_s.push(0.0);
            }
            (LinkState::Lost, true) | (LinkState::Waiting, true) => {
                if let Some(since) = self.lost_since.take() {
                    tracing::warn!(
                        "learner `{}` back after {:.1} s; sending it the steps it lacks",
                        self.remote.learner_id,
                        now.duration_since(since).as_secs_f64()
                    );
                } else {
                    tracing::info!("learner `{}` found", self.remote.learner_id);
                }
                self.remote.link = LinkState::Up;
            }
            _ => {}
        }
        if let (Some(since), Some(last)) =
            (self.lost_since, self.remote.lost_intervals_s.last_mut())
        {
            *last = now.duration_since(since).as_secs_f64();
        }
        if self.remote.link == LinkState::Up {
            for msg in self.sender.resends(now, RESEND_WINDOW) {
                if self.transitions.publish(msg).is_err() {
                    break;
                }
            }
        }
        self.publish_stats();
    }

    fn take_status(&mut self, s: LearnerStatus, now: Instant) {
        if s.learner_id != self.remote.learner_id {
            self.warn_once(
                &format!("learner {}", s.learner_id),
                &format!(
                    "another learner `{}` is on this domain; following `{}` (node.remote.learner_id)",
                    s.learner_id, self.remote.learner_id
                ),
            );
            return;
        }
        if s.spec_hash != self.spec_hash {
            self.warn_once(
                &format!("spec {}", s.spec_hash),
                &format!(
                    "learner `{}` learns agent spec {}, this robot's is {}: its snapshots are refused \
                     (start both from the same config and priors)",
                    s.learner_id, s.spec_hash, self.spec_hash
                ),
            );
            return;
        }
        self.last_heartbeat = Some(now);
        self.sender.heard(&s);
    }

    /// A snapshot the assembling thread finished (or refused).
    fn take_snapshot(&mut self, taken: Taken) {
        match taken {
            Taken::Nothing => {}
            Taken::Refused { key, message } => {
                self.remote.refused_snapshots += 1;
                if !key.is_empty() {
                    self.warn_once(&key, &message);
                }
            }
            Taken::Policy {
                policy,
                version,
                stamp_ns,
                weights,
            } => {
                if self.remote.snapshots == 0 {
                    tracing::info!(
                        "first snapshot from `{}`: version {version}, {weights} weights",
                        self.remote.learner_id
                    );
                }
                self.current = *policy;
                self.snapshot_at = Some(Instant::now());
                let delay_ns = crate::ros::io::wall_clock_ns() - stamp_ns;
                self.delay
                    .record(Duration::from_nanos(delay_ns.max(0) as u64));
                self.remote.snapshot_delay = self.delay.report();
                self.remote.snapshots += 1;
                self.remote.version = version;
                *lock(&self.policy) = self.current.clone();
                lock(&self.stats).update_rounds = version;
            }
        }
    }

    fn warn_once(&mut self, key: &str, message: &str) {
        if self.warned.insert(key.to_string()) {
            tracing::error!("{message}");
        }
    }

    fn publish_stats(&mut self) {
        let outbox = self.sender.outbox();
        self.remote.held = outbox.len() as u64;
        self.remote.dropped = outbox.dropped;
        self.remote.resent = outbox.resent;
        self.remote.snapshot_age_s = self.snapshot_at.map(|t| t.elapsed().as_secs_f64());
        self.remote.acting = self.acting();
        let mut s = lock(&self.stats);
        s.steps = self.remote.sent;
        s.remote = Some(self.remote.clone());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::node::{ControlMode, RemoteConfig};

    #[test]
    fn a_lost_learner_or_a_stale_snapshot_acts_as_on_learner_lost_says_for_the_mode() {
        let with = |lost: OnLearnerLost, max_age: f64| RemoteConfig {
            on_learner_lost: lost,
            max_snapshot_age_s: max_age,
            ..RemoteConfig::default()
        };
        let (lock, free) = (ControlMode::Lockstep, ControlMode::FreeRunning);
        let fresh = Some(0.1);
        // Up (or not heard yet) with a fresh snapshot, or no age limit: as the node acts.
        for lost in [
            OnLearnerLost::Keep,
            OnLearnerLost::Deterministic,
            OnLearnerLost::Zero,
            OnLearnerLost::Auto,
        ] {
            for link in [LinkState::Up, LinkState::Waiting] {
                assert_eq!(
                    acting_for(link, fresh, &with(lost, 0.0), free),
                    Acting::Normal
                );
                assert_eq!(
                    acting_for(link, Some(99.0), &with(lost, 0.0), free),
                    Acting::Normal
                );
                assert_eq!(
                    acting_for(link, None, &with(lost, 1.0), free),
                    Acting::Normal
                );
            }
        }
        // Lost, or the snapshot past its age: each choice, and auto by the control mode.
        for (lost, mode, expected) in [
            (OnLearnerLost::Keep, free, Acting::Normal),
            (OnLearnerLost::Deterministic, lock, Acting::Deterministic),
            (OnLearnerLost::Zero, lock, Acting::Zero),
            (OnLearnerLost::Auto, lock, Acting::Normal),
            (OnLearnerLost::Auto, free, Acting::Deterministic),
        ] {
            assert_eq!(
                acting_for(LinkState::Lost, fresh, &with(lost, 0.0), mode),
                expected,
                "{lost:?} lost, {mode:?}"
            );
            assert_eq!(
                acting_for(LinkState::Up, Some(2.0), &with(lost, 1.0), mode),
                expected,
                "{lost:?} past the age limit, {mode:?}"
            );
        }
    }
}
