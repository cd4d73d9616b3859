//! `node.learner` and `node.remote`: where the agent learns, and, when a learner in another
//! process does (`apc learn`), the robot's link to it (docs/FLEET.md). `apc learn` reads the
//! same section: the learner's id, its heartbeat and snapshot periods, the topics.

use super::{ControlMode, Durability, QosConfig, Reliability, TopicConfig};
use serde::{Deserialize, Serialize};

/// How the weights are written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Encoding {
    /// 4 bytes a weight, exact.
    #[default]
    F32,
    /// 2 bytes a weight, rounded to nearest even (the robot acts on the rounded weights).
    Bf16,
}

impl Encoding {
    /// The name the message carries.
    pub fn name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::Bf16 => "bf16",
        }
    }

    /// The encoding a message names.
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "f32" => Some(Self::F32),
            "bf16" => Some(Self::Bf16),
            _ => None,
        }
    }

    /// Bytes per weight.
    pub fn width(self) -> usize {
        match self {
            Self::F32 => 4,
            Self::Bf16 => 2,
        }
    }
}

/// Where the agent learns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LearnerPlace {
    /// In this process, on the node's learner thread.
    #[default]
    Local,
    /// In an `apc learn` process, possibly on another machine: this node acts on the newest
    /// snapshot it holds and sends every step there.
    Remote,
}

/// What a robot acts with while it has no learner (no heartbeat within `link_timeout_ms`) or
/// its snapshot is older than `max_snapshot_age_s`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnLearnerLost {
    /// `keep` in lock-step (simulation), `deterministic` free-running (hardware).
    #[default]
    Auto,
    /// Go on acting, exploring, with the last snapshot.
    Keep,
    /// The last snapshot's deterministic policy (each actor's mean latent, the arbitrator's
    /// most probable actor).
    Deterministic,
    /// The zero command.
    Zero,
}

impl OnLearnerLost {
    /// `Auto` resolved for `mode`.
    pub fn resolve(self, mode: ControlMode) -> Self {
        match (self, mode) {
            (Self::Auto, ControlMode::Lockstep) => Self::Keep,
            (Self::Auto, ControlMode::FreeRunning) => Self::Deterministic,
            (other, _) => other,
        }
    }
}

/// The robot–learner topics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RemoteTopics {
    /// apc_rl/Transition, every robot to the learner: best effort, because the steps carry
    /// their own delivery (numbered, kept by the robot until the learner's checkpoint holds
    /// them, sent again when the heartbeat says they are missing), and a reliable DDS writer
    /// would hold its send window for a killed learner's reader until the participant's
    /// lease ran out (a minute of no steps reaching a restarted learner).
    pub transitions: TopicConfig,
    /// apc_rl/PolicySnapshot chunks, the learner to every robot.
    pub snapshot: TopicConfig,
    /// apc_rl/LearnerStatus, the learner's heartbeat.
    pub learner: TopicConfig,
}

fn reliable(name: &str, depth: usize) -> TopicConfig {
    TopicConfig {
        name: name.into(),
        qos: QosConfig {
            reliability: Reliability::Reliable,
            durability: Durability::Volatile,
            depth,
        },
    }
}

impl Default for RemoteTopics {
    fn default() -> Self {
        Self {
            transitions: TopicConfig {
                name: "/apc/transitions".into(),
                qos: QosConfig {
                    reliability: Reliability::BestEffort,
                    durability: Durability::Volatile,
                    depth: 5000,
                },
            },
            snapshot: reliable("/apc/snapshot", 64),
            learner: reliable("/apc/learner", 1),
        }
    }
}

/// `node.remote`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RemoteConfig {
    /// This robot's id in its steps; `""`: the node's fully qualified name (`/robot1/apc`).
    pub robot_id: String,
    /// The learner this robot follows (another's snapshots are ignored, with a warning), and
    /// `apc learn`'s own id.
    pub learner_id: String,
    /// Steps kept until the learner says it stored them; when full, the oldest are dropped
    /// (and counted).
    pub buffer: usize,
    /// A step unconfirmed for this long is sent again.
    pub resend_after_ms: u64,
    /// No heartbeat from the learner for this long: the link is lost.
    pub link_timeout_ms: u64,
    /// A snapshot older than this acts as `on_learner_lost` says (0: no limit).
    pub max_snapshot_age_s: f64,
    /// What the robot acts with while the learner is lost.
    pub on_learner_lost: OnLearnerLost,
    /// The learner's heartbeat period.
    pub status_period_ms: u64,
    /// The learner sends a snapshot at most this often (after an update round).
    pub snapshot_period_ms: u64,
    /// Snapshot chunks are at most this many KiB (readers on Fast DDS lose larger bursts).
    pub chunk_kib: usize,
    /// Weights on the wire: f32 (exact) or bf16 (half the bytes, rounded).
    pub encoding: Encoding,
    /// The topics.
    pub topics: RemoteTopics,
}

impl Default for RemoteConfig {
    fn default() -> Self {
        Self {
            robot_id: String::new(),
            learner_id: "apc_learner".into(),
            buffer: 100_000,
            resend_after_ms: 1000,
            link_timeout_ms: 1000,
            max_snapshot_age_s: 0.0,
            on_learner_lost: OnLearnerLost::Auto,
            status_period_ms: 100,
            snapshot_period_ms: 500,
            chunk_kib: 256,
            encoding: Encoding::F32,
            topics: RemoteTopics::default(),
        }
    }
}

impl RemoteConfig {
    /// Checks the section; `check(key, ok, reason)` records the first failure.
    pub(crate) fn validate(&self, check: &mut dyn FnMut(&str, bool, &str)) {
        let id_ok = |s: &str| {
            s.chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '/' | '-'))
        };
        check(
            "node.remote.robot_id",
            id_ok(&self.robot_id),
            "letters, digits, `_`, `-` and `/` only (\"\": the node's name)",
        );
        check(
            "node.remote.learner_id",
            !self.learner_id.is_empty() && id_ok(&self.learner_id),
            "must be a non-empty id of letters, digits, `_`, `-` and `/`",
        );
        check(
            "node.remote.link_timeout_ms",
            self.link_timeout_ms > self.status_period_ms,
            "must be longer than node.remote.status_period_ms (the heartbeat)",
        );
    }
}
