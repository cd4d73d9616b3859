//! A lock-step robot stand-in that times a node over DDS: it publishes one observation of the
//! config's task (the observation topics, then the StepFeedback), waits for the command stamped
//! with it, and records the time from the feedback's publication to the command's arrival on
//! its own clock, paced at a robot's rate. `apc bench dds` runs it against `apc run` in another
//! process, so the figure is the node plus DDS on loopback, with no simulator or Python in it
//! (the bridge's `--latency-csv` gives the end-to-end figure with MuJoCo and Cyclone DDS).
//!
//! The observations are finite pseudo-random states of the right shape (one message of each
//! of the features' inputs, with the joints they read), the rewards small random numbers: the node
//! learns on them exactly as on a simulator's, which is what is being timed.

use super::io::{self, wall_clock_ns};
use super::latency::{Latency, LatencyReport};
use crate::config::Config;
use crate::features::command::CommandType;
use crate::features::spec::InputType;
use crate::msgs::{Header, JointState, Odometry, StepFeedback, Time, TwistStamped};
use crate::task_features::TaskFeatures;
use anyhow::{Context as _, Result, bail};
use futures::StreamExt;
use rand::Rng;
use ros2_client::Publisher;
use std::time::{Duration, Instant};

/// What to run.
#[derive(Clone, Debug)]
pub struct ProbeOptions {
    /// The node's config (its features, topics and command are what the probe speaks).
    pub config: Config,
    /// Observations answered before stopping (the episodes' last observations not counted).
    pub steps: u64,
    /// Pace: one observation every `1 / rate_hz` seconds (0: as soon as answered).
    pub rate_hz: f64,
    /// Steps per episode (the last observation is truncated and needs no command).
    pub episode_len: u32,
    /// DDS domain.
    pub domain_id: u16,
    /// How long to wait for one command before counting a timeout and going on.
    pub command_timeout: Duration,
    /// How long to wait for the node to subscribe.
    pub discovery_timeout: Duration,
}

/// What the probe measured.
#[derive(Clone, Debug)]
pub struct ProbeReport {
    /// Feedback published -> its command received.
    pub latency: LatencyReport,
    /// Observations whose command did not come within the timeout.
    pub timeouts: u64,
    /// Commands that arrived for another stamp (late or duplicated).
    pub stray: u64,
}

/// The probe's publisher of one observation input.
enum Obs {
    Odometry(Publisher<Odometry>),
    /// With the joints the features read from it.
    JointState(Publisher<JointState>, Vec<String>),
}

enum Cmd {
    Twist(ros2_client::Subscription<TwistStamped>),
    Joint(ros2_client::Subscription<JointState>),
}

/// Runs the probe until `options.steps` observations were answered (or timed out).
pub async fn run(options: ProbeOptions) -> Result<ProbeReport> {
    let config = &options.config;
    let nc = &config.node;
    let features = TaskFeatures::from_config(config).map_err(anyhow::Error::msg)?;
    let (_context, mut node) = io::start_node(options.domain_id, "apc_latency_probe", None)?;
    let ns = &nc.environment_namespace(nc.environments.first().map_or("", String::as_str));
    let t = &nc.topics;
    let mut obs = Vec::new();
    for (i, input) in features.inputs.iter().enumerate() {
        let topic = nc.topic(ns, &input.topic);
        obs.push(match input.kind {
            InputType::Odometry => Obs::Odometry(io::publisher(&mut node, &topic)?),
            InputType::JointState => Obs::JointState(
                io::publisher(&mut node, &topic)?,
                features.spec.joint_names(i),
            ),
            InputType::Path => bail!(
                "the latency probe publishes odometry and joint states, not a path ({})",
                input.name
            ),
        });
    }
    let step: Publisher<StepFeedback> = io::publisher(&mut node, &nc.topic(ns, &t.step))?;
    let cmd = match nc.command.kind {
        CommandType::TwistStamped => Cmd::Twist(io::subscription(
            &mut node,
            &nc.topic(ns, &nc.command.topic),
        )?),
        CommandType::JointState => Cmd::Joint(io::subscription(
            &mut node,
            &nc.topic(ns, &nc.command.topic),
        )?),
        other => bail!(
            "node.command.type {other:?} carries no stamp: lock-step latency needs twist_stamped or joint_state"
        ),
    };

    // Discovery: the node must read the feedback and the probe must read the commands.
    tokio::time::timeout(options.discovery_timeout, async {
        step.wait_for_subscription(&node).await;
        match &cmd {
            Cmd::Twist(s) => s.wait_for_publisher(&node).await,
            Cmd::Joint(s) => s.wait_for_publisher(&node).await,
        }
    })
    .await
    .context("the node never subscribed to the probe's topics (is `apc run` up on this domain?)")?;
    tokio::time::sleep(Duration::from_millis(500)).await;

    let mut rng = crate::rng::stream(config.seed, "probe");
    let mut latency = Latency::default();
    let (mut answered, mut timeouts, mut stray) = (0u64, 0u64, 0u64);
    let mut episode = 0u32;
    let period = (options.rate_hz > 0.0).then(|| Duration::from_secs_f64(1.0 / options.rate_hz));
    let mut next = Instant::now();
    let mut commands = match &cmd {
        Cmd::Twist(s) => s
            .async_stream()
            .map(|r| r.ok().map(|(m, _)| m.header.stamp.as_nanos()))
            .boxed(),
        Cmd::Joint(s) => s
            .async_stream()
            .map(|r| r.ok().map(|(m, _)| m.header.stamp.as_nanos()))
            .boxed(),
    };
    'run: loop {
        for k in 0..=options.episode_len {
            let last = k == options.episode_len;
            let stamp = wall_clock_ns();
            let header = Header {
                stamp: Time::from_nanos(stamp),
                frame_id: String::new(),
            };
            publish_observation(&obs, &header, &mut rng)?;
            step.publish(StepFeedback {
                header,
                reward: if k == 0 {
                    0.0
                } else {
                    rng.random_range(-0.1..0.1)
                },
                terminated: false,
                truncated: last,
                success: false,
                episode,
                step: k,
            })
            .map_err(|e| anyhow::anyhow!("cannot publish the feedback: {e:?}"))?;
            let sent = Instant::now();
            if last {
                break;
            }
            let deadline = sent + options.command_timeout;
            loop {
                match tokio::time::timeout_at(deadline.into(), commands.next()).await {
                    Ok(Some(Some(s))) if s == stamp => {
                        latency.record(sent.elapsed());
                        answered += 1;
                        break;
                    }
                    Ok(Some(_)) => stray += 1,
                    Ok(None) => bail!("the command subscription ended"),
                    Err(_) => {
                        timeouts += 1;
                        tracing::warn!(
                            "no command for stamp {stamp} within {:?}",
                            options.command_timeout
                        );
                        break;
                    }
                }
            }
            if answered + timeouts >= options.steps {
                break 'run;
            }
            if let Some(p) = period {
                next += p;
                tokio::time::sleep_until(next.into()).await;
            }
        }
        episode += 1;
    }
    drop(commands);
    Ok(ProbeReport {
        latency: latency.report().unwrap_or_default(),
        timeouts,
        stray,
    })
}

fn publish_observation<R: Rng>(obs: &[Obs], header: &Header, rng: &mut R) -> Result<()> {
    let mut uniform =
        |n: usize| -> Vec<f64> { (0..n).map(|_| rng.random_range(-0.5..0.5)).collect() };
    // Odometry at random position (x, y, z) moving at random (vx, vy).
    let odometry = |v: Vec<f64>| {
        let mut m = Odometry {
            header: header.clone(),
            ..Default::default()
        };
        let p = &mut m.pose.pose.position;
        (p.x, p.y, p.z) = (v[0], v[1], v[2]);
        let t = &mut m.twist.twist.linear;
        (t.x, t.y) = (v[3], v[4]);
        m
    };
    for o in obs {
        match o {
            Obs::Odometry(p) => p.publish(odometry(uniform(5))).map_err(publish_error)?,
            Obs::JointState(p, names) => {
                let n = names.len();
                p.publish(JointState {
                    header: header.clone(),
                    name: names.clone(),
                    position: uniform(n),
                    velocity: uniform(n),
                    effort: uniform(n),
                })
                .map_err(publish_error)?
            }
        }
    }
    Ok(())
}

fn publish_error<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("cannot publish an observation: {e:?}")
}
