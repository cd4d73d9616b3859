//! One environment namespace of the node: its subscriptions (forwarded into the event channel),
//! its command publisher with the command's limiters, and its lock-step assembler and step
//! machine; and how the config's command becomes a mapping and limiters.

use super::super::io::{self, Incoming, Input, Role};
use super::Event;
use super::steps::{Assembler, Liveness, Parts, Steps};
use crate::config::Config;
use crate::features::command::{Command, CommandMapping, CommandType, PlanarLayout};
use crate::features::spec::{InputType, Value};
use crate::msgs::{
    ActorSelection, Float64MultiArray, JointState, Odometry, StepFeedback, Twist, TwistStamped,
};
use crate::robot::Robot;
use crate::task_features::TaskFeatures;
use anyhow::{Context as _, Result};
use ros2_client::{Node, Publisher};
use std::collections::HashMap;
use std::time::Instant;
use tokio::sync::mpsc::UnboundedSender;

pub(super) fn load_robot(config: &Config) -> Result<Robot> {
    crate::task_features::robot_of(config).map_err(anyhow::Error::msg)
}

/// The joint limiter of `node.command.limit_joints` (none for planar commands or when off);
/// `log`: say which limits apply (once per node, not per environment).
pub(super) fn joint_limiter(
    config: &Config,
    log: bool,
) -> Result<Option<crate::features::joint_limits::JointLimiter>> {
    let c = &config.node.command;
    if matches!(c.kind, CommandType::Twist | CommandType::TwistStamped)
        || !c.limits_joints(config.node.mode)
    {
        return Ok(None);
    }
    let robot = load_robot(config)?;
    let text = match &c.joint_limits {
        Some(path) => Some((
            path.as_str(),
            std::fs::read_to_string(path)
                .with_context(|| format!("node.command.joint_limits: cannot read {path}"))?,
        )),
        None => None,
    };
    let (limits, ignored) = crate::features::joint_limits::joint_limits(
        &robot,
        text.as_ref().map(|(f, t)| (*f, t.as_str())),
    )
    .map_err(|e| anyhow::anyhow!("node.command.joint_limits: {e}"))?;
    if log {
        let with_range = limits.iter().filter(|l| l.position.is_some()).count();
        let with_accel = limits.iter().filter(|l| l.acceleration.is_some()).count();
        tracing::info!(
            "joint limits: {} joints, {with_range} with a position range, {with_accel} with an \
             acceleration limit, every command cut to them every {:.3} s",
            limits.len(),
            1.0 / config.node.rate_hz
        );
        if !ignored.is_empty() {
            tracing::warn!("joint limits not enforced: {}", ignored.join(", "));
        }
        if TaskFeatures::from_config(config)
            .map_err(anyhow::Error::msg)?
            .joint_state_input()
            .is_none()
        {
            tracing::warn!(
                "joint position limits need the joint states, which these features do not read: \
                 only velocity and acceleration limits apply"
            );
        }
    }
    Ok(Some(crate::features::joint_limits::JointLimiter::new(
        limits,
        1.0 / config.node.rate_hz,
    )))
}

pub(super) fn command_mapping(config: &Config) -> Result<CommandMapping> {
    let c = &config.node.command;
    Ok(match c.kind {
        CommandType::Twist | CommandType::TwistStamped => CommandMapping::Planar {
            layout: c.layout.unwrap_or(PlanarLayout::Holonomic),
        },
        CommandType::Float64MultiArray | CommandType::JointState => {
            CommandMapping::joints(load_robot(config)?, c.scale, &c.joints)
                .map_err(anyhow::Error::msg)?
        }
    })
}

pub(super) enum CommandPublisher {
    Twist(Publisher<Twist>),
    TwistStamped(Publisher<TwistStamped>),
    Float64MultiArray(Publisher<Float64MultiArray>),
    JointState(Publisher<JointState>),
}

impl CommandPublisher {
    /// Subscribers matched to the command topic (of its type: another type does not match).
    pub(super) fn subscribers(&self, node: &Node) -> usize {
        match self {
            Self::Twist(p) => p.get_subscription_count(node),
            Self::TwistStamped(p) => p.get_subscription_count(node),
            Self::Float64MultiArray(p) => p.get_subscription_count(node),
            Self::JointState(p) => p.get_subscription_count(node),
        }
    }

    pub(super) fn publish(&self, command: Command) -> Result<(), String> {
        match (self, command) {
            (Self::Twist(p), Command::Twist(m)) => p.publish(m).map_err(|e| format!("{e:?}")),
            (Self::TwistStamped(p), Command::TwistStamped(m)) => {
                p.publish(m).map_err(|e| format!("{e:?}"))
            }
            (Self::Float64MultiArray(p), Command::Float64MultiArray(m)) => {
                p.publish(m).map_err(|e| format!("{e:?}"))
            }
            (Self::JointState(p), Command::JointState(m)) => {
                p.publish(m).map_err(|e| format!("{e:?}"))
            }
            (_, other) => Err(format!("command {other:?} does not fit the publisher")),
        }
    }
}

/// One environment namespace.
pub(super) struct EnvState {
    pub(super) namespace: String,
    pub(super) command: CommandPublisher,
    /// The command's topic, fully resolved.
    pub(super) command_topic: String,
    /// Planar commands with `node.command.limits`: the limiter.
    pub(super) limiter: Option<crate::features::limits::Limiter>,
    /// Joint commands with `node.command.limit_joints`: the limiter, and the joints' positions
    /// (the robot's order) of the observation being answered.
    pub(super) joint_limiter: Option<crate::features::joint_limits::JointLimiter>,
    pub(super) joint_positions: Option<Vec<f64>>,
    pub(super) selection: Publisher<ActorSelection>,
    pub(super) topics: HashMap<Role, String>,
    /// Lock-step: the messages of each stamp until its observation is complete.
    pub(super) assembler: Assembler,
    /// Free-running: the newest of each input; feedback since the last tick.
    pub(super) latest: Parts,
    pub(super) feedback: Vec<StepFeedback>,
    /// The newest message of each latched input (a Path as its track), by input index.
    pub(super) latched: Vec<Option<Value>>,
    /// The episode: the pending step, return, length, actor choices.
    pub(super) steps: Steps,
    /// When it last spoke, stale inputs, the observation awaiting its action or a latched input.
    pub(super) liveness: Liveness,
    /// Commands published since the last check for a subscriber ([`Controller::check_listeners`]).
    ///
    /// [`Controller::check_listeners`]: super::Controller::check_listeners
    pub(super) unchecked_commands: u64,
    /// The gaps between its commands (`--health-csv`).
    pub(super) gaps: crate::ros::health_log::CommandGaps,
    /// The subscriptions' forwarding tasks: ended with the environment (a lifecycle cleanup).
    readers: Vec<tokio::task::AbortHandle>,
}

impl Drop for EnvState {
    fn drop(&mut self) {
        for r in &self.readers {
            r.abort();
        }
    }
}

impl EnvState {
    /// Publishes `command` on this environment's command topic, counted for the next check for
    /// a subscriber.
    pub(super) fn publish_command(&mut self, command: Command) -> Result<(), String> {
        self.unchecked_commands += 1;
        self.gaps.sent(Instant::now());
        self.command.publish(command)
    }

    /// Subscribes environment `index` (namespace `ns`) and creates its publishers, for an agent
    /// of `actors` actors.
    pub(super) fn new(
        index: usize,
        ns: &str,
        actors: usize,
        node: &mut Node,
        config: &Config,
        features: &TaskFeatures,
        tx: &UnboundedSender<Event>,
    ) -> Result<Self> {
        let nc = &config.node;
        let t = &nc.topics;
        let c = &nc.command;
        let command = match c.kind {
            CommandType::Twist => {
                CommandPublisher::Twist(io::publisher(node, &nc.topic(ns, &c.topic))?)
            }
            CommandType::TwistStamped => {
                CommandPublisher::TwistStamped(io::publisher(node, &nc.topic(ns, &c.topic))?)
            }
            CommandType::Float64MultiArray => {
                CommandPublisher::Float64MultiArray(io::publisher(node, &nc.topic(ns, &c.topic))?)
            }
            CommandType::JointState => {
                CommandPublisher::JointState(io::publisher(node, &nc.topic(ns, &c.topic))?)
            }
        };
        let selection = io::publisher(node, &nc.topic(ns, &t.selection))?;
        let mut topics = HashMap::new();
        let mut readers = Vec::new();
        let wrap = |i: Incoming| Event::In(i);
        let kinds = features
            .inputs
            .iter()
            .enumerate()
            .map(|(i, input)| (Role::Input(i), &input.topic, Some(input.kind)))
            .chain([(Role::Step, &t.step, None)]);
        for (role, topic, kind) in kinds {
            let topic = &nc.topic(ns, topic);
            topics.insert(role, topic.name.clone());
            let tx = tx.clone();
            let reader = match kind {
                Some(InputType::Odometry) => io::subscribe::<Odometry, _, _>(
                    node,
                    topic,
                    index,
                    role,
                    Input::Odometry,
                    tx,
                    wrap,
                )?,
                Some(InputType::JointState) => io::subscribe::<JointState, _, _>(
                    node,
                    topic,
                    index,
                    role,
                    Input::JointState,
                    tx,
                    wrap,
                )?,
                Some(InputType::Path) => io::subscribe::<crate::msgs::Path, _, _>(
                    node,
                    topic,
                    index,
                    role,
                    Input::Path,
                    tx,
                    wrap,
                )?,
                None => io::subscribe::<StepFeedback, _, _>(
                    node,
                    topic,
                    index,
                    role,
                    Input::Step,
                    tx,
                    wrap,
                )?,
            };
            readers.push(reader);
        }
        Ok(Self {
            namespace: if ns.is_empty() { "/".into() } else { ns.into() },
            command,
            command_topic: nc.topic_name(ns, &c.topic.name),
            limiter: (c.limits.any()
                && matches!(c.kind, CommandType::Twist | CommandType::TwistStamped))
            .then(|| {
                crate::features::limits::Limiter::new(
                    c.limits,
                    c.layout.unwrap_or(PlanarLayout::Holonomic),
                    1.0 / nc.rate_hz,
                )
            }),
            joint_limiter: joint_limiter(config, index == 0)?,
            joint_positions: None,
            selection,
            topics,
            assembler: Assembler::new(),
            latest: Parts::default(),
            feedback: Vec::new(),
            latched: vec![None; features.inputs.len()],
            steps: Steps::new(actors),
            liveness: Liveness::default(),
            unchecked_commands: 0,
            gaps: Default::default(),
            readers,
        })
    }

    /// Whether every latched input of `features` (the track) has come.
    pub(super) fn holds_every_latched(&self, features: &TaskFeatures) -> bool {
        self.latched
            .iter()
            .zip(&features.inputs)
            .all(|(held, input)| !input.latched || held.is_some())
    }

    /// The topic of `role`, fully resolved.
    pub(super) fn topic(&self, role: Role) -> &str {
        self.topics.get(&role).map_or("?", String::as_str)
    }
}
