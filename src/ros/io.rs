//! ROS 2 plumbing on ros2-client: topics with configured QoS, typed publishers, and
//! subscriptions forwarded into the node's one event channel.

use crate::msgs::{JointState, Odometry, Path, RosMessage, StepFeedback};
use crate::node_config::{Durability, QosConfig, Reliability, TopicConfig};
use anyhow::{Context, Result};
use futures::StreamExt;
use ros2_client::qos::{self, History, WhenFull};
use ros2_client::{MessageTypeName, Name, Node, Publisher, QosProfile};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::time::Instant;
use tokio::sync::mpsc::UnboundedSender;

/// Nanoseconds since the Unix epoch, now.
pub fn wall_clock_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// The ros2-client QoS profile of a configured one.
pub fn qos_profile(c: &QosConfig) -> QosProfile {
    let q = QosProfile::publisher_default();
    let q = match c.reliability {
        Reliability::Reliable => q.reliability_reliable(WhenFull::DEFAULT),
        Reliability::BestEffort => q.reliability_best_effort(),
    };
    q.durability(match c.durability {
        Durability::Volatile => qos::Durability::Volatile,
        Durability::TransientLocal => qos::Durability::TransientLocal,
    })
    .history(History::KeepLast { depth: c.depth })
}

/// A ros2-client [`Name`] for a fully resolved topic name (`NodeConfig::topic`).
pub fn topic_name(full: &str) -> Result<Name> {
    let (ns, base) = full.rsplit_once('/').unwrap_or(("", full));
    let ns = if ns.is_empty() { "/" } else { ns };
    Name::new(ns, base).with_context(|| format!("`{full}` is not a valid ROS 2 topic name"))
}

fn create_topic<M: RosMessage>(
    node: &mut Node,
    topic: &TopicConfig,
) -> Result<ros2_client::dds::rustdds::Topic> {
    let name = topic_name(&topic.name)?;
    node.create_topic(
        &name,
        MessageTypeName::new(M::PACKAGE, M::NAME),
        &qos_profile(&topic.qos),
    )
    .with_context(|| format!("cannot create topic {}", topic.name))
}

/// DDS on `domain` (secured with `enclave` when given) and a ROS 2 node `name` on it, its
/// spinner running on the current tokio runtime (discovery, graph events). Keep the context
/// alive as long as the node.
pub fn start_node(
    domain: u16,
    name: &str,
    enclave: Option<&super::security::Enclave>,
) -> Result<(ros2_client::Context, Node)> {
    let context =
        ros2_client::Context::with_options(super::security::context_options(domain, enclave))
            .context("cannot start DDS")?;
    let mut node = context
        .new_node(
            ros2_client::NodeName::new("/", name).with_context(|| format!("node name `{name}`"))?,
            ros2_client::NodeOptions::new(),
        )
        .with_context(|| format!("cannot create the ROS 2 node `{name}`"))?;
    let spinner = node
        .spinner()
        .with_context(|| format!("cannot start the spinner of `{name}`"))?;
    tokio::spawn(async move {
        let _ = spinner.spin().await;
    });
    Ok((context, node))
}

/// A publisher of `M` on `topic` (its name fully resolved: `NodeConfig::topic`).
pub fn publisher<M: RosMessage + Serialize>(
    node: &mut Node,
    topic: &TopicConfig,
) -> Result<Publisher<M>> {
    let t = create_topic::<M>(node, topic)?;
    node.create_publisher(&t, Some(qos_profile(&topic.qos)))
        .with_context(|| format!("cannot publish on {}", topic.name))
}

/// A plain subscription to `M` on `topic` (its name fully resolved; for the latency probe: the
/// node's own inputs go through [`subscribe`]).
pub fn subscription<M: RosMessage + DeserializeOwned + 'static>(
    node: &mut Node,
    topic: &TopicConfig,
) -> Result<ros2_client::Subscription<M>> {
    let t = create_topic::<M>(node, topic)?;
    node.create_subscription::<M>(&t, Some(qos_profile(&topic.qos)))
        .with_context(|| format!("cannot subscribe to {}", topic.name))
}

/// Which input a message is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    /// nav_msgs/Odometry of the base.
    Odom,
    /// sensor_msgs/JointState of the arm.
    JointStates,
    /// sensor_msgs/JointState of the objects.
    ObjectStates,
    /// nav_msgs/Odometry of the kettle.
    KettleOdom,
    /// nav_msgs/Path of the track.
    Track,
    /// apc_rl/StepFeedback.
    Step,
}

/// A received input message. (Odometry is the big one, 736 bytes; each message is moved a
/// couple of times on its way to the control loop, which costs less than boxing it.)
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Input {
    /// Odometry.
    Odometry(Odometry),
    /// Joint states.
    JointState(JointState),
    /// A path.
    Path(Path),
    /// Step feedback.
    Step(StepFeedback),
}

/// What arrives on the node's event channel from the subscriptions.
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Incoming {
    /// A decoded message.
    Message {
        /// Environment index.
        env: usize,
        /// Which input.
        role: Role,
        /// The message.
        input: Input,
        /// When it arrived.
        at: Instant,
    },
    /// A message written before the subscription existed (a volatile topic's writer history,
    /// which some DDS implementations resend to a reader that joins late): not live data.
    Historical {
        /// Environment index.
        env: usize,
        /// The topic.
        topic: String,
    },
    /// A message that could not be decoded.
    Undecodable {
        /// Environment index.
        env: usize,
        /// Which input.
        role: Role,
        /// The topic.
        topic: String,
        /// The decoder's error.
        error: String,
    },
}

/// Subscribes to `topic` (its name fully resolved) and forwards every message as an [`Incoming`].
#[allow(clippy::too_many_arguments)]
pub fn subscribe<M, F, E>(
    node: &mut Node,
    topic: &TopicConfig,
    env: usize,
    role: Role,
    wrap: fn(M) -> Input,
    tx: UnboundedSender<E>,
    event: F,
) -> Result<()>
where
    M: RosMessage + DeserializeOwned + Send + Sync + 'static,
    F: Fn(Incoming) -> E + Send + 'static,
    E: Send + 'static,
{
    let t = create_topic::<M>(node, topic)?;
    let full = topic.name.clone();
    let sub = node
        .create_subscription::<M>(&t, Some(qos_profile(&topic.qos)))
        .with_context(|| format!("cannot subscribe to {full}"))?;
    // Volatile topics carry live data only: a sample written before this subscription existed
    // is history. (Transient-local topics such as /track are wanted from the past.)
    let not_before = (topic.qos.durability == Durability::Volatile).then(wall_clock_ns);
    tokio::spawn(async move {
        let stream = sub.async_stream();
        futures::pin_mut!(stream);
        while let Some(r) = stream.next().await {
            let incoming = match r {
                Ok((_, info))
                    if not_before.is_some_and(|nb| {
                        info.source_timestamp().is_some_and(|ts| ts.to_nanos() < nb)
                    }) =>
                {
                    Incoming::Historical {
                        env,
                        topic: full.clone(),
                    }
                }
                Ok((m, _info)) => Incoming::Message {
                    env,
                    role,
                    input: wrap(m),
                    at: Instant::now(),
                },
                Err(e) => Incoming::Undecodable {
                    env,
                    role,
                    topic: full.clone(),
                    error: format!("{e:?}"),
                },
            };
            if tx.send(event(incoming)).is_err() {
                break;
            }
        }
    });
    Ok(())
}
