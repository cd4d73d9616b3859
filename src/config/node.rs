//! The `node:` section of a run config: what `apc run` subscribes to and publishes, how it
//! turns messages into observations and actions into commands, its control mode and its safety
//! limits. Plain data (no ROS types), so it is checked by `apc check` like every other section.

use super::names;
use crate::apc::{ActMode, Warmup};
use crate::features::command::{CommandType, PlanarLayout};
use crate::task::TaskConfig;

mod features;
pub use features::{FeaturesConfig, InputConfig};
mod remote;
pub use remote::{Encoding, LearnerPlace, OnLearnerLost, RemoteConfig, RemoteTopics};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// How the node paces itself.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ControlMode {
    /// Simulation: act on each stamped observation, answer with a command carrying its stamp,
    /// learn from the StepFeedback that follows; the configured updates run before the next
    /// command.
    #[default]
    Lockstep,
    /// Hardware: a fixed-rate timer acts on the newest observation; learning runs beside it.
    FreeRunning,
}

/// Lock-step: when a step's update rounds run relative to the next command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum UpdateTiming {
    /// Before the next command (the paper's order: the command of step t + 1 is chosen by the
    /// policy updated on step t; the simulator waits for the updates).
    #[default]
    BeforeAct,
    /// After it: the learner answers a waiting observation first and runs the owed rounds while
    /// the simulator steps, so the command is not delayed by learning (the policy acting at
    /// t + 1 lacks step t's updates). The same number of rounds per step either way.
    AfterAct,
}

/// How many update rounds a free-running node's learner runs ([`NodeConfig::free_running_updates`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FreeRunningUpdates {
    /// Whenever the learner thread has nothing else to do: as many rounds as the CPU allows
    /// (the update-to-data ratio follows the machine and the control rate).
    #[default]
    WhenIdle,
    /// `node.updates_per_step` rounds per `apc.update_every` stored steps, as in lock-step and
    /// in `apc learn`: the same update-to-data ratio on any machine while the learner keeps up.
    PerStep,
}

/// The scheduling priority of the learner's update rounds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum UpdatePriority {
    /// `background` where a round runs beside work the node must serve (free-running, and
    /// lock-step `after_act`: the next command and the simulator go first), `normal` where the
    /// step waits for the round anyway (lock-step `before_act`). Measured (docs/PERFORMANCE.md):
    /// under `SCHED_IDLE` a round gets only the CPU that every other process leaves, so with
    /// anything else busy on the machine a `before_act` node learned 10x slower.
    #[default]
    Auto,
    /// Below everything else (Linux `SCHED_IDLE`; nice +19 where that is refused): the control
    /// loop, DDS and other processes take a core from the updates the moment they wake, so
    /// learning never delays a command; learning gets what CPU is left.
    Background,
    /// The node's own priority: learning competes with everything else for the cores.
    Normal,
}

impl UpdatePriority {
    /// What `self` means for a node in `mode` with `timing` (never `Auto`).
    pub fn resolve(self, mode: ControlMode, timing: UpdateTiming) -> Self {
        match (self, mode, timing) {
            (Self::Auto, ControlMode::Lockstep, UpdateTiming::BeforeAct) => Self::Normal,
            (Self::Auto, _, _) => Self::Background,
            (p, _, _) => p,
        }
    }
}

/// DDS reliability.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Reliability {
    /// Resent until acknowledged (ROS 2's default).
    #[default]
    Reliable,
    /// Sent once (ROS 2's sensor-data profile).
    BestEffort,
}

/// DDS durability.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Durability {
    /// Only messages published after the subscription matched.
    #[default]
    Volatile,
    /// A late subscriber gets the last messages (latched topics such as /track).
    TransientLocal,
}

/// The QoS of one topic (ROS 2's default: reliable, volatile, keep-last 10).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QosConfig {
    /// Reliability.
    pub reliability: Reliability,
    /// Durability.
    pub durability: Durability,
    /// Keep-last depth.
    pub depth: usize,
}

impl Default for QosConfig {
    fn default() -> Self {
        Self {
            reliability: Reliability::Reliable,
            durability: Durability::Volatile,
            depth: 10,
        }
    }
}

/// One topic: its name (relative names go under the environment's namespace) and QoS.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopicConfig {
    /// Topic name, e.g. `/odom`. Inside an environment namespace `/env0` it becomes `/env0/odom`.
    pub name: String,
    /// Its QoS.
    #[serde(default)]
    pub qos: QosConfig,
}

impl TopicConfig {
    fn named(name: &str) -> Self {
        Self {
            name: name.into(),
            qos: QosConfig::default(),
        }
    }

    fn latched(name: &str) -> Self {
        Self {
            name: name.into(),
            qos: QosConfig {
                durability: Durability::TransientLocal,
                depth: 1,
                ..QosConfig::default()
            },
        }
    }
}

/// Every topic the node may use; which ones it does depends on `features` and `command`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Topics {
    /// nav_msgs/Odometry of the robot base (PointMaze, CarRacing).
    pub odom: TopicConfig,
    /// sensor_msgs/JointState of the arm (FrankaKitchen).
    pub joint_states: TopicConfig,
    /// sensor_msgs/JointState of the objects' joints (FrankaKitchen).
    pub object_states: TopicConfig,
    /// nav_msgs/Odometry of the kettle (FrankaKitchen).
    pub kettle_odom: TopicConfig,
    /// nav_msgs/Path of the track's centre line (CarRacing), transient-local.
    pub track: TopicConfig,
    /// apc_rl/StepFeedback: reward, terminated, truncated, success.
    pub step: TopicConfig,
    /// apc_rl/ActorSelection, published on every decision.
    pub selection: TopicConfig,
    /// apc_rl/TrainingStatus, published every `status_period_s`.
    pub status: TopicConfig,
}

impl Default for Topics {
    fn default() -> Self {
        Self {
            odom: TopicConfig::named("odom"),
            joint_states: TopicConfig::named("joint_states"),
            object_states: TopicConfig::named("object_states"),
            kettle_odom: TopicConfig::named("kettle/odom"),
            track: TopicConfig::latched("track"),
            step: TopicConfig::named("apc/step"),
            selection: TopicConfig::named("apc/selection"),
            status: TopicConfig::named("apc/status"),
        }
    }
}

/// Where the command goes and what it is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandConfig {
    /// Message type: `twist_stamped` / `joint_state` (stamped: lock-step needs one) or `twist` /
    /// `float64_multi_array` (unstamped). Free-running takes `twist`, `twist_stamped` (Jazzy's
    /// diff_drive_controller) or `float64_multi_array`.
    #[serde(rename = "type")]
    pub kind: CommandType,
    /// Topic (and QoS).
    pub topic: TopicConfig,
    /// Planar commands: which action component goes where.
    #[serde(default)]
    pub layout: Option<PlanarLayout>,
    /// Joint commands: the robot description whose joints (order, velocity limits) apply.
    #[serde(default)]
    pub urdf: Option<String>,
    /// Joint commands: joint velocity = `scale * action` (rad/s or m/s per unit action).
    #[serde(default = "unit")]
    pub scale: f64,
    /// Joint commands: the order of the command's entries, as the controller's `joints:` list
    /// gives it (ros2_control forward_command_controller); empty: the URDF's order.
    #[serde(default)]
    pub joints: Vec<String>,
    /// Planar commands: speed and acceleration limits (each `null` for none).
    #[serde(default)]
    pub limits: crate::features::limits::PlanarLimits,
    /// Joint commands: cut each command to the joints' position range (a joint never passes a
    /// limit within the next control period `1 / rate_hz`), velocity and acceleration limits,
    /// from the URDF and `joint_limits`, before it is published and stored. `null`: on in
    /// free-running mode (a robot), off in lock-step (the simulator enforces its joint ranges,
    /// and the paper's runs store the policy's action; velocities are still clamped to the
    /// URDF's on the wire).
    #[serde(default)]
    pub limit_joints: Option<bool>,
    /// Joint commands: a ros2_control-style `joint_limits` YAML whose limits, where stricter,
    /// replace the URDF's (position, velocity, acceleration, deceleration).
    #[serde(default)]
    pub joint_limits: Option<String>,
    /// `header.frame_id` of TwistStamped commands: the frame the velocity is expressed in
    /// (REP 105: the robot's base frame).
    #[serde(default = "base_link")]
    pub frame_id: String,
}

fn base_link() -> String {
    "base_link".into()
}

fn unit() -> f64 {
    1.0
}

impl CommandConfig {
    /// Whether joint commands go through the joint limiter in `mode` (see `limit_joints`).
    pub fn limits_joints(&self, mode: ControlMode) -> bool {
        self.limit_joints
            .unwrap_or(mode == ControlMode::FreeRunning)
    }
}

impl Default for CommandConfig {
    fn default() -> Self {
        Self {
            kind: CommandType::TwistStamped,
            topic: TopicConfig::named("cmd_vel"),
            layout: Some(PlanarLayout::Holonomic),
            urdf: None,
            scale: 1.0,
            limit_joints: None,
            joint_limits: None,
            joints: Vec::new(),
            limits: Default::default(),
            frame_id: base_link(),
        }
    }
}

/// The software stop: a latched std_msgs/Bool the node obeys (not a replacement for a hardware
/// emergency stop).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnableConfig {
    /// Hardware: hold the zero command until `true` arrives, and whenever the enable publisher
    /// is lost. Otherwise (simulation) the node starts enabled and only a `false` stops it.
    pub required: bool,
    /// The topic, by default the node's private `~/enable`, reliable and transient-local so a
    /// late-starting node still reads the latest value.
    pub topic: TopicConfig,
}

impl Default for EnableConfig {
    fn default() -> Self {
        Self {
            required: false,
            topic: TopicConfig::latched("~/enable"),
        }
    }
}

/// How the node acts: training or evaluation, and what it does during the warm-up.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActingConfig {
    /// `explore` (training: sampled latents and a sampled actor) or `deterministic`
    /// (evaluation: each actor's mean latent and the arbitrator's most probable actor; no
    /// warm-up acting). `~/set_explore` switches at run time.
    pub mode: ActMode,
    /// Run update rounds (`false`: evaluate only; steps are still stored). `~/set_learning`
    /// switches at run time.
    pub learn: bool,
    /// What acting does before learning starts: `auto` (free-running, i.e. on a robot:
    /// `priors` when the agent has one, else `zero`; lock-step: `random`), `random` (a random
    /// actor's base-distribution latent: the prior-free actor acts uniformly at random; refused
    /// in free-running mode), `priors` (a random prior's flow: actions as the demonstrations),
    /// `zero` (hold still) or `policy` (the untrained actors through the arbitrator).
    pub warmup: WarmupChoice,
}

impl Default for ActingConfig {
    fn default() -> Self {
        Self {
            mode: ActMode::Explore,
            learn: true,
            warmup: WarmupChoice::Auto,
        }
    }
}

impl ActingConfig {
    /// The warm-up acting for a node in `mode` whose agent has a prior actor or not.
    pub fn warmup(&self, mode: ControlMode, has_priors: bool) -> Warmup {
        match self.warmup {
            WarmupChoice::Auto => match mode {
                ControlMode::Lockstep => Warmup::Random,
                ControlMode::FreeRunning if has_priors => Warmup::Priors,
                ControlMode::FreeRunning => Warmup::Zero,
            },
            WarmupChoice::Random => Warmup::Random,
            WarmupChoice::Priors => Warmup::Priors,
            WarmupChoice::Zero => Warmup::Zero,
            WarmupChoice::Policy => Warmup::Policy,
        }
    }
}

/// `node.acting.warmup` as written: [`Warmup`] or `auto`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum WarmupChoice {
    /// By the control mode (see [`ActingConfig::warmup`]).
    #[default]
    Auto,
    /// [`Warmup::Random`].
    Random,
    /// [`Warmup::Priors`].
    Priors,
    /// [`Warmup::Zero`].
    Zero,
    /// [`Warmup::Policy`].
    Policy,
}

/// Checkpointing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CheckpointConfig {
    /// Directory for `agent.ckpt`; null = no checkpoints (a run folder sets one).
    pub dir: Option<String>,
    /// Write one every this many environment steps (0 = only on shutdown).
    pub every_steps: u64,
    /// Save the replay memory beside each checkpoint (`agent.replay`) and load it on resume,
    /// so a resumed run continues exactly; off, a resumed run starts with an empty memory.
    pub replay: bool,
}

impl Default for CheckpointConfig {
    fn default() -> Self {
        Self {
            dir: None,
            every_steps: 10_000,
            replay: true,
        }
    }
}

/// The `node:` section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NodeConfig {
    /// ROS node name (`--ros-args -r __node:=NAME`).
    pub name: String,
    /// The node's namespace, `""` for the root (`--ros-args -r __ns:=/robot1`): relative
    /// environment namespaces and relative topic names resolve under it.
    pub namespace: String,
    /// Topic remappings `from: to` (`--ros-args -r from:=to`), applied to fully resolved names;
    /// both sides resolve as ROS 2 resolves them (relative under the node's namespace, `~/` under
    /// the node's name).
    pub remap: BTreeMap<String, String>,
    /// Lock-step (simulation) or free-running (hardware).
    pub mode: ControlMode,
    /// Free-running control rate.
    pub rate_hz: f64,
    /// One namespace per environment instance (`""` = the root), all feeding one agent.
    pub environments: Vec<String>,
    /// Zero command when the newest observation is older than this.
    pub watchdog_timeout_ms: u64,
    /// Lock-step: update rounds (one update per actor each) per environment step.
    pub updates_per_step: u32,
    /// Free-running: update rounds whenever the learner is idle, or `updates_per_step` per
    /// stored step.
    pub free_running_updates: FreeRunningUpdates,
    /// Lock-step: run a step's update rounds before or after the next command.
    pub update_timing: UpdateTiming,
    /// Lock-step, `after_act`: owed update rounds start this many microseconds after the first
    /// command that releases them, so that the command's way to the robot does not share the
    /// cores with a round; later requests do not put them off further. 0: at once.
    pub after_act_delay_us: u32,
    /// The update rounds' scheduling priority.
    pub update_priority: UpdatePriority,
    /// Free-running: the control thread's policy is refreshed every this many update rounds.
    pub snapshot_every: u64,
    /// Hold a CPU wake-up latency request of this many microseconds while the node runs (Linux
    /// PM QoS, `/dev/cpu_dma_latency`; 0: idle CPUs poll instead of sleeping). Unset: none.
    pub cpu_dma_latency_us: Option<u32>,
    /// Lock-step: while the learner waits for the next observation and no update round comes
    /// before its act, it reads the acting copy of the networks through the caches every this
    /// many microseconds, so that the act finds the weights there (`Agent::warm_acting`; about
    /// 7 % of a core at 2000 on this project's VM, two actors at the paper's sizes). 0: off.
    pub keep_warm_us: u32,
    /// TrainingStatus period.
    pub status_period_s: f64,
    /// Rejected-input warnings: at most one per kind per this many seconds.
    pub warn_period_s: f64,
    /// Observation features.
    pub features: FeaturesConfig,
    /// The command output.
    pub command: CommandConfig,
    /// Topic names and QoS.
    pub topics: Topics,
    /// Checkpoints.
    pub checkpoint: CheckpointConfig,
    /// The software stop.
    pub enable: EnableConfig,
    /// Training or evaluation, and the warm-up's acting.
    pub acting: ActingConfig,
    /// Stamp what the node publishes in ROS time from `/clock` (rosgraph_msgs/Clock), as ROS 2's
    /// `use_sim_time` parameter asks (`--ros-args -p use_sim_time:=true` sets this); 0 until the
    /// first `/clock` arrives. Otherwise the wall clock.
    pub use_sim_time: bool,
    /// A managed lifecycle node (rclcpp_lifecycle's states, services and transition events):
    /// it starts unconfigured and acts only once configured and activated through
    /// `~/change_state` (docs/ROS.md, "Lifecycle"). Off: it configures and activates itself.
    pub lifecycle: bool,
    /// Where the agent learns: here, or in an `apc learn` process (`remote`).
    pub learner: LearnerPlace,
    /// The link to a remote learner (`learner: remote`), and `apc learn`'s settings.
    pub remote: RemoteConfig,
}

impl Default for NodeConfig {
    fn default() -> Self {
        Self {
            name: "apc".into(),
            namespace: String::new(),
            remap: BTreeMap::new(),
            mode: ControlMode::Lockstep,
            rate_hz: 20.0,
            environments: vec![String::new()],
            watchdog_timeout_ms: 100,
            updates_per_step: 1,
            free_running_updates: FreeRunningUpdates::WhenIdle,
            update_timing: UpdateTiming::BeforeAct,
            after_act_delay_us: 3000,
            update_priority: UpdatePriority::Auto,
            snapshot_every: 20,
            cpu_dma_latency_us: None,
            keep_warm_us: 2000,
            status_period_s: 1.0,
            warn_period_s: 5.0,
            features: FeaturesConfig::Pointmaze,
            command: CommandConfig::default(),
            topics: Topics::default(),
            checkpoint: CheckpointConfig::default(),
            enable: EnableConfig::default(),
            acting: ActingConfig::default(),
            use_sim_time: false,
            lifecycle: false,
            learner: LearnerPlace::Local,
            remote: RemoteConfig::default(),
        }
    }
}

impl NodeConfig {
    /// Checks the section against the task; `check(key, ok, reason)` records the first failure.
    pub(crate) fn validate(&self, task: &TaskConfig, check: &mut dyn FnMut(&str, bool, &str)) {
        check(
            "node.name",
            names::is_node_name(&self.name),
            "must be a ROS node name: letters, digits and underscores",
        );
        check(
            "node.environments",
            !self.environments.is_empty(),
            "must name at least one environment namespace (\"\" for the root)",
        );
        let mut ns = self.environments.clone();
        ns.sort();
        check(
            "node.environments",
            ns.windows(2).all(|w| w[0] != w[1]),
            "namespaces must be unique",
        );
        check(
            "node.namespace",
            self.namespace.is_empty() || names::is_absolute(&self.namespace),
            &format!(
                "`{}` is not a ROS namespace: empty (the root) or absolute like /robot1",
                self.namespace
            ),
        );
        check(
            "node.environments",
            self.environments
                .iter()
                .all(|n| n.is_empty() || names::is_absolute(n) || names::is_relative(n)),
            "each must be empty, relative like env0 (under node.namespace) or absolute like /env0 \
             (letters, digits, underscores, / between parts)",
        );
        for (from, to) in &self.remap {
            check(
                "node.remap",
                names::is_topic_name(from) && names::is_topic_name(to),
                &format!("`{from}: {to}`: both sides must be ROS names like odom, /odom or ~/odom"),
            );
        }
        self.remote.validate(check);
        check(
            "node.acting.warmup",
            !(self.mode == ControlMode::FreeRunning && self.acting.warmup == WarmupChoice::Random),
            "`random` would act uniformly at random on the robot (free_running is the hardware \
             mode); use auto, priors, zero or policy",
        );
        let stamped = self.command.kind.is_stamped();
        match self.mode {
            ControlMode::Lockstep => check(
                "node.command.type",
                stamped,
                "lock-step needs a stamped command (twist_stamped or joint_state)",
            ),
            ControlMode::FreeRunning => check(
                "node.command.type",
                self.command.kind != CommandType::JointState,
                "free-running sends twist, twist_stamped or float64_multi_array (joint_state \
                 commands answer lock-step observations)",
            ),
        }
        let planar = matches!(
            self.command.kind,
            CommandType::Twist | CommandType::TwistStamped
        );
        check(
            "node.command.limits",
            planar || !self.command.limits.any(),
            "limits apply to planar (Twist) commands; joint limits come from the URDF and \
             node.command.joint_limits",
        );
        check(
            "node.command.joint_limits",
            !planar || (self.command.joint_limits.is_none() && self.command.limit_joints.is_none()),
            "joint limits apply to joint commands; planar commands take node.command.limits",
        );
        if planar {
            check(
                "node.command.layout",
                self.command.layout.is_some(),
                "planar commands need a layout (holonomic or steer_throttle)",
            );
            check(
                "task.action_dim",
                task.action_dim == 2,
                &format!(
                    "a planar command takes 2 actions, the task has {}",
                    task.action_dim
                ),
            );
        } else {
            check(
                "node.command.urdf",
                self.command.urdf.is_some(),
                "joint commands need the robot description (a URDF path)",
            );
        }
        // The features' width; with joints from the URDF it is checked when the robot
        // description is read (`task_features::TaskFeatures::from_config`).
        let (inputs, terms) = self.features.expand(&self.topics);
        let infos: Vec<_> = inputs.iter().map(InputConfig::info).collect();
        let urdf = terms.iter().any(|t| {
            matches!(
                t,
                crate::features::spec::TermSpec::Joints {
                    names: crate::features::spec::JointNames::Keyword(_),
                    ..
                }
            )
        });
        if !urdf {
            match crate::features::spec::FeatureSpec::resolve(&infos, &terms, None) {
                Ok(spec) => check(
                    "task.obs_dim",
                    task.obs_dim == spec.dim(),
                    &format!(
                        "node.features make {} values, the task says {}",
                        spec.dim(),
                        task.obs_dim
                    ),
                ),
                Err(e) => check("node.features", false, &e),
            }
        }
        if let FeaturesConfig::Custom { inputs, .. } = &self.features {
            for i in inputs {
                check(
                    &format!("node.features.inputs.{}.topic", i.name),
                    !i.topic.name.is_empty(),
                    "needs a name",
                );
            }
        }
        let topics = [
            ("node.command.topic", &self.command.topic),
            ("node.topics.odom", &self.topics.odom),
            ("node.topics.joint_states", &self.topics.joint_states),
            ("node.topics.object_states", &self.topics.object_states),
            ("node.topics.kettle_odom", &self.topics.kettle_odom),
            ("node.topics.track", &self.topics.track),
            ("node.topics.step", &self.topics.step),
            ("node.topics.selection", &self.topics.selection),
            ("node.topics.status", &self.topics.status),
            ("node.enable.topic", &self.enable.topic),
        ];
        let namespaced = self.environments.iter().any(|e| !e.is_empty());
        for (key, t) in topics {
            check(
                key,
                names::is_topic_name(&t.name),
                &format!(
                    "`{}` is not a ROS topic name like odom (relative), /odom or ~/odom",
                    t.name
                ),
            );
            check(
                key,
                matches!(key, "node.topics.status" | "node.enable.topic")
                    || !namespaced
                    || !t.name.starts_with('/'),
                &format!(
                    "`{}` is absolute, so the environment namespaces {:?} do not apply to it \
                     (every environment would share it): write it relative, `{}`",
                    t.name,
                    self.environments,
                    t.name.trim_start_matches('/')
                ),
            );
            check(
                &format!("{key}.qos.depth"),
                t.qos.depth >= 1,
                "must be at least 1",
            );
        }
    }
}

impl NodeConfig {
    /// The node's fully qualified name, e.g. `/apc` or `/robot1/apc`.
    pub fn fully_qualified_name(&self) -> String {
        names::resolve(&self.namespace, &self.name)
    }

    /// An environment's namespace, resolved: `""` is the node's namespace, a relative one is
    /// under it, an absolute one is itself. `""` stands for the root.
    pub fn environment_namespace(&self, environment: &str) -> String {
        let ns = if environment.is_empty() {
            self.namespace.clone()
        } else {
            names::resolve(&self.namespace, environment)
        };
        if ns == "/" { String::new() } else { ns }
    }

    /// Expands a name as ROS 2 does for this node: `~` and `~/x` under the node's fully
    /// qualified name, relative names under `namespace`, absolute names unchanged.
    fn expand(&self, namespace: &str, name: &str) -> String {
        match names::TopicName::parse(name) {
            Some(n) => n.resolve(namespace, &self.fully_qualified_name()),
            // not a topic name (the config check refuses those): joined as it is
            None => names::resolve(namespace, name),
        }
    }

    /// The topic `name` of the environment whose resolved namespace is `env_ns`, fully
    /// resolved, then remapped by `node.remap` (whose names expand under the node's namespace).
    pub fn topic_name(&self, env_ns: &str, name: &str) -> String {
        let resolved = self.expand(env_ns, name);
        for (from, to) in &self.remap {
            if self.expand(&self.namespace, from) == resolved {
                return self.expand(&self.namespace, to);
            }
        }
        resolved
    }

    /// `topic` of the environment `env_ns` with its name fully resolved ([`Self::topic_name`]).
    pub fn topic(&self, env_ns: &str, topic: &TopicConfig) -> TopicConfig {
        TopicConfig {
            name: self.topic_name(env_ns, &topic.name),
            qos: topic.qos,
        }
    }

    /// The node-level topic `topic` (TrainingStatus), resolved under the node's namespace.
    pub fn node_topic(&self, topic: &TopicConfig) -> TopicConfig {
        self.topic(&self.namespace, topic)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_priority_is_normal_only_where_the_step_waits_for_its_round() {
        use ControlMode::{FreeRunning, Lockstep};
        use UpdateTiming::{AfterAct, BeforeAct};
        let auto = UpdatePriority::Auto;
        assert_eq!(auto.resolve(Lockstep, BeforeAct), UpdatePriority::Normal);
        assert_eq!(auto.resolve(Lockstep, AfterAct), UpdatePriority::Background);
        assert_eq!(
            auto.resolve(FreeRunning, BeforeAct),
            UpdatePriority::Background
        );
        for p in [UpdatePriority::Background, UpdatePriority::Normal] {
            for (m, t) in [
                (Lockstep, BeforeAct),
                (Lockstep, AfterAct),
                (FreeRunning, AfterAct),
            ] {
                assert_eq!(p.resolve(m, t), p, "an explicit priority is kept");
            }
        }
        assert_eq!(NodeConfig::default().update_priority, auto);
    }

    #[test]
    fn a_namespaced_node_resolves_environments_private_names_and_remaps() {
        let mut nc = NodeConfig {
            namespace: "/robot1".into(),
            environments: vec!["".into(), "env0".into(), "/sim/env1".into()],
            ..NodeConfig::default()
        };
        assert_eq!(nc.fully_qualified_name(), "/robot1/apc");
        let envs: Vec<String> = nc
            .environments
            .iter()
            .map(|e| nc.environment_namespace(e))
            .collect();
        assert_eq!(envs, ["/robot1", "/robot1/env0", "/sim/env1"]);
        assert_eq!(nc.topic_name(&envs[1], "odom"), "/robot1/env0/odom");
        assert_eq!(nc.topic_name(&envs[2], "cmd_vel"), "/sim/env1/cmd_vel");
        assert_eq!(nc.topic_name(&envs[1], "~/enable"), "/robot1/apc/enable");
        assert_eq!(nc.topic_name(&envs[0], "/clock"), "/clock");
        assert_eq!(
            nc.node_topic(&Topics::default().status).name,
            "/robot1/apc/status"
        );
        // remaps match fully resolved names; their relative sides expand under the node's namespace
        nc.remap.insert("cmd_vel".into(), "/base/cmd_vel".into());
        nc.remap
            .insert("/robot1/env0/odom".into(), "wheel/odom".into());
        assert_eq!(nc.topic_name(&envs[0], "cmd_vel"), "/base/cmd_vel");
        assert_eq!(nc.topic_name(&envs[1], "cmd_vel"), "/robot1/env0/cmd_vel");
        assert_eq!(nc.topic_name(&envs[1], "odom"), "/robot1/wheel/odom");
        let root = NodeConfig::default();
        assert_eq!(root.environment_namespace(""), "");
        assert_eq!(root.topic_name("", "odom"), "/odom");
        assert_eq!(root.fully_qualified_name(), "/apc");
    }
}
