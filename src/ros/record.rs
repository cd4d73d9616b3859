//! `apc record`: subscribes to the topics a config names and writes them to a rosbag2
//! directory ([`crate::bag::writer`]), flushing every second so a killed recorder loses at most
//! the last second.

use super::io;
use crate::bag::metadata::offered_qos_v8;
use crate::bag::writer::BagWriter;
use crate::config::Config;
use crate::config::node::{Durability, Reliability, TopicConfig};
use crate::features::command::CommandType;
use crate::msgs::{
    ActorSelection, Float64MultiArray, JointState, Odometry, Path, RosMessage, StepFeedback,
    TrainingStatus, Twist, TwistStamped,
};
use anyhow::{Context as _, Result};
use futures::StreamExt;
use ros2_client::Node;
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::future::Future;
use std::path::Path as FsPath;
use std::time::{Duration, Instant};
use tokio::sync::mpsc::{UnboundedSender, unbounded_channel};

/// What a recording did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordSummary {
    /// Messages written per topic.
    pub counts: std::collections::BTreeMap<String, u64>,
}

struct Sample {
    topic: String,
    log_time: i64,
    data: Vec<u8>,
}

fn spawn<M>(node: &mut Node, topic: &TopicConfig, tx: UnboundedSender<Sample>) -> Result<()>
where
    M: RosMessage + DeserializeOwned + Serialize + Send + Sync + 'static,
{
    let t = node
        .create_topic(
            &io::topic_name(&topic.name)?,
            ros2_client::MessageTypeName::new(M::PACKAGE, M::NAME),
            &io::qos_profile(&topic.qos),
        )
        .context("cannot create a topic")?;
    let sub = node
        .create_subscription::<M>(&t, Some(io::qos_profile(&topic.qos)))
        .context("cannot subscribe")?;
    let name = topic.name.clone();
    tokio::spawn(async move {
        let stream = sub.async_stream();
        futures::pin_mut!(stream);
        while let Some(r) = stream.next().await {
            match r {
                // Re-encoding the decoded message gives the bytes on the wire (CDR is canonical
                // for these types; checked against Cyclone DDS in the msgs tests).
                Ok((m, _)) => match crate::bag::cdr::encode(&m) {
                    Ok(data) => {
                        if tx
                            .send(Sample {
                                topic: name.clone(),
                                log_time: io::wall_clock_ns(),
                                data,
                            })
                            .is_err()
                        {
                            break;
                        }
                    }
                    Err(e) => tracing::warn!("{name}: cannot re-encode a message: {e}"),
                },
                Err(e) => tracing::warn!("{name}: undecodable message skipped: {e:?}"),
            }
        }
    });
    Ok(())
}

/// `(topic config, ros type)` of everything `config` makes the node read and write, every name
/// fully resolved: each environment's topics, then the node's TrainingStatus once.
pub fn recorded_topics(config: &Config) -> Vec<(TopicConfig, &'static str)> {
    let nc = &config.node;
    let mut v = Vec::new();
    for env in &nc.environments {
        let ns = nc.environment_namespace(env);
        for (topic, ty) in environment_topics(config) {
            v.push((nc.topic(&ns, &topic), ty));
        }
    }
    v.push((
        nc.node_topic(&nc.topics.status),
        "apc_rl/msg/TrainingStatus",
    ));
    v
}

/// `(topic config, ros type)` of one environment's topics, as configured (not resolved).
fn environment_topics(config: &Config) -> Vec<(TopicConfig, &'static str)> {
    let t = &config.node.topics;
    let (inputs, _) = crate::task_features::expand(&config.node.features, t);
    let mut v: Vec<(TopicConfig, &'static str)> = inputs
        .into_iter()
        .map(|i| (i.topic, i.kind.ros_name()))
        .collect();
    let command = match config.node.command.kind {
        CommandType::Twist => "geometry_msgs/msg/Twist",
        CommandType::TwistStamped => "geometry_msgs/msg/TwistStamped",
        CommandType::Float64MultiArray => "std_msgs/msg/Float64MultiArray",
        CommandType::JointState => "sensor_msgs/msg/JointState",
    };
    v.push((config.node.command.topic.clone(), command));
    v.push((t.step.clone(), "apc_rl/msg/StepFeedback"));
    v.push((t.selection.clone(), "apc_rl/msg/ActorSelection"));
    v
}

/// Records until `duration` passes or `shutdown` resolves; on a secured domain with `enclave`.
pub async fn record(
    config: &Config,
    out: &FsPath,
    duration: Option<Duration>,
    domain_id: u16,
    enclave: Option<&super::security::Enclave>,
    shutdown: impl Future<Output = ()>,
) -> Result<RecordSummary> {
    let mut writer = BagWriter::create(out)?;
    let (_context, mut node) = io::start_node(domain_id, "apc_record", enclave)?;
    let (tx, mut rx) = unbounded_channel::<Sample>();
    for (topic, ty) in recorded_topics(config) {
        let q = &topic.qos;
        writer.add_topic(
            &topic.name,
            ty,
            &offered_qos_v8(
                q.reliability == Reliability::Reliable,
                q.durability == Durability::TransientLocal,
                q.depth,
            ),
        )?;
        let tx = tx.clone();
        match ty {
            "nav_msgs/msg/Odometry" => spawn::<Odometry>(&mut node, &topic, tx)?,
            "nav_msgs/msg/Path" => spawn::<Path>(&mut node, &topic, tx)?,
            "sensor_msgs/msg/JointState" => spawn::<JointState>(&mut node, &topic, tx)?,
            "geometry_msgs/msg/Twist" => spawn::<Twist>(&mut node, &topic, tx)?,
            "geometry_msgs/msg/TwistStamped" => spawn::<TwistStamped>(&mut node, &topic, tx)?,
            "std_msgs/msg/Float64MultiArray" => spawn::<Float64MultiArray>(&mut node, &topic, tx)?,
            "apc_rl/msg/StepFeedback" => spawn::<StepFeedback>(&mut node, &topic, tx)?,
            "apc_rl/msg/ActorSelection" => spawn::<ActorSelection>(&mut node, &topic, tx)?,
            _ => spawn::<TrainingStatus>(&mut node, &topic, tx)?,
        }
        tracing::info!("recording {} ({ty})", topic.name);
    }
    drop(tx);
    let mut summary = RecordSummary::default();
    let started = Instant::now();
    let mut flush = tokio::time::interval(Duration::from_secs(1));
    let deadline = async {
        match duration {
            Some(d) => tokio::time::sleep(d).await,
            None => std::future::pending().await,
        }
    };
    tokio::pin!(deadline);
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            _ = &mut deadline => break,
            _ = flush.tick() => writer.flush()?,
            Some(s) = rx.recv() => {
                writer.write(&s.topic, s.log_time, &s.data)?;
                *summary.counts.entry(s.topic).or_default() += 1;
            }
        }
    }
    while let Ok(s) = rx.try_recv() {
        writer.write(&s.topic, s.log_time, &s.data)?;
        *summary.counts.entry(s.topic).or_default() += 1;
    }
    let n = writer.message_count();
    writer.finish()?;
    tracing::info!(
        "{}: {n} messages in {:.1} s",
        out.display(),
        started.elapsed().as_secs_f64()
    );
    drop(node);
    Ok(summary)
}
