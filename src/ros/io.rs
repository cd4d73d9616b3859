//! ROS 2 plumbing on ros2-client: topics with configured QoS, typed publishers, and
//! subscriptions forwarded into the node's one event channel.

use crate::config::node::{Durability, QosConfig, Reliability, TopicConfig};
use crate::msgs::{JointState, Odometry, Path, RosMessage, StepFeedback};
use anyhow::{Context, Result};
use futures::StreamExt;
use ros2_client::Gid;
use ros2_client::qos::{self, History, WhenFull};
use ros2_client::{MessageTypeName, Name, Node, Publisher, QosProfile};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::collections::HashSet;
use std::time::{Duration, Instant};
use tokio::sync::mpsc::UnboundedSender;

/// Nanoseconds since the Unix epoch, now.
pub fn wall_clock_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// A header stamped with the wall clock now, without a frame (the fleet's messages).
pub fn wall_header() -> crate::msgs::Header {
    crate::msgs::Header {
        stamp: crate::msgs::Time::from_nanos(wall_clock_ns()),
        frame_id: String::new(),
    }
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
    announce_type_hashes();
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

/// Every type hash apc_rl knows ([`crate::msgs::type_hashes`]) in the USER_DATA of every
/// endpoint of its type created from now on (RustDDS's per-type USER_DATA, vendor/README.md),
/// as Jazzy's rmw announces it; called before a node's first endpoint.
pub fn announce_type_hashes() {
    use crate::msgs::type_hashes::{TYPE_HASHES, dds_type_name, user_data};
    for (ros_type, _) in TYPE_HASHES {
        ros2_client::dds::rustdds::dds::user_data::set_for_type(
            &dds_type_name(ros_type),
            user_data(ros_type),
        );
    }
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

/// A publisher of `M` on `topic` whose reliable `publish` never waits: with its send window
/// full of samples no reader has acknowledged (a reader gone, or far behind) it fails at once
/// ([`ros2_client::WriteError::WouldBlock`]) instead of blocking for 100 ms. For writers on a
/// control path that keep what they could not send (the fleet's steps).
pub fn publisher_never_waiting<M: RosMessage + Serialize>(
    node: &mut Node,
    topic: &TopicConfig,
) -> Result<Publisher<M>> {
    let t = create_topic::<M>(node, topic)?;
    let mut profile = qos_profile(&topic.qos);
    if topic.qos.reliability == Reliability::Reliable {
        profile = profile.reliability_reliable(WhenFull::Fail);
    }
    node.create_publisher(&t, Some(profile))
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
    /// The features' input of this index (`task_features::TaskFeatures::inputs`).
    Input(usize),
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
    /// See [`FirstDelivery`] for how it is told apart without comparing clocks.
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

/// The quiet gap that ends a writer's first delivery.
const FIRST_DELIVERY_GAP: Duration = Duration::from_millis(15);
/// The longest a writer's first delivery is collected (a writer that publishes faster than
/// [`FIRST_DELIVERY_GAP`] never falls quiet).
const FIRST_DELIVERY_MAX: Duration = Duration::from_millis(60);

/// Tells a volatile topic's history from live data without comparing two machines' clocks.
///
/// A writer's history reaches a reader that joins late in one delivery, right after the two
/// match, oldest first. So of the samples a writer delivers in its first burst (what arrives
/// until [`FIRST_DELIVERY_GAP`] passes quietly), only the newest is kept: the rest were written
/// before it, most of them before this node subscribed. The newest is kept because it is the
/// robot's current state (in lock-step: the step the simulator is waiting on). Every later
/// sample is live. Nothing here reads a source timestamp, so a robot whose clock is off by any
/// amount loses no input (an earlier rule, "written before we subscribed by the sender's
/// clock", dropped all of it while the sender's clock lagged behind ours).
#[derive(Debug, Default)]
pub struct FirstDelivery {
    seen: HashSet<Gid>,
}

impl FirstDelivery {
    /// Whether `writer` has not delivered anything yet.
    pub fn is_new(&self, writer: Gid) -> bool {
        !self.seen.contains(&writer)
    }

    /// For each sample of one delivery (writer and sequence number; `None`: not a sample, such
    /// as a decoding error), whether it is history: a sample of a writer new in this delivery
    /// other than that writer's newest. Marks the delivery's writers as seen.
    pub fn history(&mut self, delivery: &[Option<(Gid, i64)>]) -> Vec<bool> {
        let mut newest: std::collections::HashMap<Gid, i64> = Default::default();
        for (w, seq) in delivery.iter().flatten() {
            if self.is_new(*w) {
                let n = newest.entry(*w).or_insert(*seq);
                *n = (*n).max(*seq);
            }
        }
        let old = delivery
            .iter()
            .map(|s| s.is_some_and(|(w, seq)| newest.get(&w).is_some_and(|n| seq < *n)))
            .collect();
        self.seen.extend(newest.into_keys());
        old
    }
}

/// Subscribes to `topic` (its name fully resolved) and forwards every message as an [`Incoming`];
/// the forwarding task (which owns the subscription) ends when its handle is aborted.
#[allow(clippy::too_many_arguments)]
pub fn subscribe<M, F, E>(
    node: &mut Node,
    topic: &TopicConfig,
    env: usize,
    role: Role,
    wrap: fn(M) -> Input,
    tx: UnboundedSender<E>,
    event: F,
) -> Result<tokio::task::AbortHandle>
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
    // Volatile topics carry live data only; transient-local ones (such as /track) are wanted
    // from the past.
    let volatile = topic.qos.durability == Durability::Volatile;
    let task = tokio::spawn(async move {
        let stream = sub.async_stream();
        futures::pin_mut!(stream);
        let mut history = FirstDelivery::default();
        while let Some(first) = stream.next().await {
            let mut batch = vec![first];
            // A writer seen for the first time: collect the rest of its first delivery.
            if volatile
                && batch[0]
                    .as_ref()
                    .is_ok_and(|(_, i)| history.is_new(i.publisher_gid()))
            {
                let deadline = tokio::time::Instant::now() + FIRST_DELIVERY_MAX;
                loop {
                    let wait = FIRST_DELIVERY_GAP
                        .min(deadline.saturating_duration_since(tokio::time::Instant::now()));
                    match tokio::time::timeout(wait, stream.next()).await {
                        Ok(Some(r)) => batch.push(r),
                        _ => break,
                    }
                }
            }
            let ids: Vec<Option<(Gid, i64)>> = batch
                .iter()
                .map(|r| {
                    r.as_ref()
                        .ok()
                        .map(|(_, i)| (i.publisher_gid(), i.sequence_number()))
                })
                .collect();
            let old = if volatile {
                history.history(&ids)
            } else {
                vec![false; ids.len()]
            };
            for (r, old) in batch.into_iter().zip(old) {
                let incoming = match r {
                    Ok(_) if old => Incoming::Historical {
                        env,
                        topic: full.clone(),
                    },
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
                    return;
                }
            }
        }
    });
    Ok(task.abort_handle())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn w(k: u8) -> Gid {
        Gid::from([k; 16])
    }

    #[test]
    fn of_a_new_writers_first_delivery_only_the_newest_sample_is_live() {
        let mut f = FirstDelivery::default();
        // Writer 1's history (sequence numbers 3..=6) arrives together with writer 2's first
        // sample and a decoding error.
        let first = [
            Some((w(1), 3)),
            Some((w(1), 4)),
            Some((w(2), 9)),
            None,
            Some((w(1), 6)),
            Some((w(1), 5)),
        ];
        assert_eq!(
            f.history(&first),
            vec![true, true, false, false, false, true]
        );
        assert!(!f.is_new(w(1)) && !f.is_new(w(2)) && f.is_new(w(3)));
        // Afterwards every sample of a known writer is live, even one that arrives out of order.
        assert_eq!(
            f.history(&[Some((w(1), 7)), Some((w(1), 2)), Some((w(2), 10))]),
            vec![false, false, false]
        );
        // A writer that appears later gets the same treatment as the first ones.
        assert_eq!(
            f.history(&[Some((w(3), 1)), Some((w(3), 2)), Some((w(1), 8))]),
            vec![true, false, false]
        );
    }

    #[test]
    fn a_lone_first_sample_is_live() {
        let mut f = FirstDelivery::default();
        assert_eq!(f.history(&[Some((w(5), 40))]), vec![false]);
        assert_eq!(f.history(&[Some((w(5), 41))]), vec![false]);
    }
}
