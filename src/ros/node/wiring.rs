//! The node's DDS wiring: DDS (secured or not), the ROS 2 node with its parameters, services,
//! lifecycle interface (`node.lifecycle`) and /rosout, and the node-wide topics (status,
//! /diagnostics, /clock, the software stop); the node from start to shutdown around the event
//! loop ([`super::event_loop`]); the software stop's state.

use super::super::lifecycle::Lifecycle;
use super::super::{
    RunOptions, RunSummary, io, learner, params, rosout, security, services, wake_latency,
};
use super::Event;
use super::event_loop::Loop;
use crate::config::Config;
use crate::msgs::{Bool, Clock, DiagnosticArray, TrainingStatus};
use anyhow::{Context as _, Result};
use ros2_client::{Context, NodeName, NodeOptions, Publisher, Subscription};
use std::future::Future;
use std::sync::atomic::AtomicI64;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::mpsc::{UnboundedSender, unbounded_channel};

/// The node from start to shutdown ([`super::run`]).
pub(super) async fn control_loop(
    options: RunOptions,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<RunSummary> {
    let config = options.config.clone();
    // what can be refused is refused before DDS starts (a managed node checks again when it
    // is configured)
    super::configured::check(&options, &config)?;
    // the process's CPU from here to the end (RunSummary::cpu)
    let cpu = crate::ros::cpu::CpuClock::start();
    let _wake_latency = hold_wake_latency(config.node.cpu_dma_latency_us);
    let (tx, rx) = unbounded_channel::<Event>();
    let base = Base::start(&options, &config, &tx)?;
    let mut lp = Loop::new(base, rx, tx, options);
    let outcome = lp.run(shutdown).await;
    let (mut summary, base, last_checkpoint) = lp.finish(outcome.is_err()).await;
    summary.cpu = Some(cpu.used());
    base.close();
    outcome?;
    last_checkpoint.map_err(|why| {
        anyhow::anyhow!("{why}; the checkpoint on disk, if any, is the one before it")
    })?;
    Ok(summary)
}

/// `node.cpu_dma_latency_us`: held until the node returns; a request that cannot be made is
/// said, and the node runs on.
fn hold_wake_latency(us: Option<u32>) -> Option<wake_latency::WakeLatency> {
    let us = us?;
    match wake_latency::request(us) {
        Ok(held) => {
            tracing::info!(
                "CPU wake-up latency held at {us} us while the node runs (node.cpu_dma_latency_us)"
            );
            Some(held)
        }
        Err(e) => {
            tracing::warn!(
                "node.cpu_dma_latency_us: {us} us not applied ({e}); it needs root or write \
                 access to {}; the node runs with the CPUs' own idle states",
                wake_latency::PM_QOS_FILE
            );
            None
        }
    }
}

/// What lives from the node's start to its end, configured or not.
pub(super) struct Base {
    pub(super) status_pub: Publisher<TrainingStatus>,
    pub(super) diagnostics_pub: Publisher<DiagnosticArray>,
    /// use_sim_time: the newest /clock, in nanoseconds.
    pub(super) sim_time: Option<Arc<AtomicI64>>,
    pub(super) enable_sub: Subscription<Bool>,
    pub(super) enable: Enable,
    /// `node.lifecycle`: the managed node's state and interface.
    pub(super) lifecycle: Option<Lifecycle>,
    /// The config as the parameters have set it (what a configure starts from).
    pub(super) live: Arc<Mutex<Config>>,
    pub(super) node: ros2_client::Node,
    /// Last: DDS outlives the node.
    _context: Context,
}

impl Base {
    /// DDS, the node with its parameters, services, lifecycle interface and /rosout, and the
    /// node-wide topics; service and parameter calls go to `tx`.
    fn start(options: &RunOptions, config: &Config, tx: &UnboundedSender<Event>) -> Result<Self> {
        let nc = &config.node;
        if let Some(e) = &options.enclave {
            tracing::info!(
                "DDS Security: enclave {} ({}): peers must authenticate with the keystore's CA; \
                 discovery and data are encrypted as its governance says",
                e.name,
                e.dir.display()
            );
        }
        io::announce_type_hashes();
        let context = Context::with_options(security::context_options(
            options.domain_id,
            options.enclave.as_ref(),
        ))
        .context("cannot start DDS")?;
        // Every config value a ROS parameter; the settable ones validated as the config file
        // is, against the config as it stands (earlier changes included), then sent to the
        // control loop.
        let live = Arc::new(Mutex::new(config.clone()));
        let mut node_options = NodeOptions::new().enable_rosout(true);
        for (name, value) in params::declared(config) {
            let described = params::descriptor(&name, &value);
            node_options = node_options
                .declare_parameter(&name, value)
                .describe_parameter(described);
        }
        let validating = live.clone();
        let setting = live.clone();
        let param_tx = tx.clone();
        let node_options = node_options
            .parameter_validator(Box::new(move |name, value| {
                params::check(&learner::lock(&validating), name, value).map(|_| ())
            }))
            .parameter_set_action(Box::new(move |name, value| {
                let mut current = learner::lock(&setting);
                let updated = params::check(&current, name, value)?;
                if updated == *current {
                    return Ok(()); // a declaration, or a value set to what it is
                }
                *current = updated;
                param_tx
                    .send(Event::Parameter(name.to_string(), value.clone()))
                    .map_err(|_| "the node is shutting down".to_string())
            }));
        let mut node = context
            .new_node(
                NodeName::new(
                    if nc.namespace.is_empty() {
                        "/"
                    } else {
                        &nc.namespace
                    },
                    &nc.name,
                )
                .with_context(|| format!("node {}", nc.fully_qualified_name()))?,
                node_options,
            )
            .context("cannot create the ROS 2 node")?;
        // tracing mirrored to /rosout from here on
        rosout::attach(
            ros2_client::RosoutRaw::rosout_writer(&node.logging_handle()),
            rosout::logger_name(&nc.fully_qualified_name()),
        );
        let svc_tx = tx.clone();
        services::start(&mut node, &nc.fully_qualified_name(), move |call| {
            svc_tx.send(Event::Service(call)).is_ok()
        })?;
        let lifecycle = if nc.lifecycle {
            let lc_tx = tx.clone();
            Some(Lifecycle::start(
                &mut node,
                &nc.fully_qualified_name(),
                move |call| lc_tx.send(Event::Lifecycle(call)).is_ok(),
            )?)
        } else {
            None
        };
        let spinner = node.spinner().context("cannot start the node's spinner")?;
        tokio::spawn(async move {
            if let Err(e) = spinner.spin().await {
                tracing::warn!("node spinner stopped: {e:?}");
            }
        });
        let status_pub: Publisher<TrainingStatus> =
            io::publisher(&mut node, &nc.node_topic(&nc.topics.status))?;
        let diagnostics_pub: Publisher<DiagnosticArray> = io::publisher(
            &mut node,
            &crate::config::node::TopicConfig {
                name: nc.topic_name("", "/diagnostics"),
                qos: Default::default(),
            },
        )?;
        let sim_time = if nc.use_sim_time {
            Some(subscribe_clock(&mut node, config)?)
        } else {
            None
        };
        let enable_topic = nc.node_topic(&nc.enable.topic);
        let enable_sub = io::subscription::<Bool>(&mut node, &enable_topic)?;
        let enable = Enable::new(nc.enable.required, enable_topic.name.clone());
        if lifecycle.is_some() {
            tracing::info!(
                "node {} on domain {}: a managed lifecycle node, unconfigured: configure and \
                 activate it through {}/change_state",
                nc.fully_qualified_name(),
                options.domain_id,
                nc.fully_qualified_name()
            );
        }
        Ok(Self {
            status_pub,
            diagnostics_pub,
            sim_time,
            enable_sub,
            enable,
            lifecycle,
            live,
            node,
            _context: context,
        })
    }

    /// Ends the node: its topics and /rosout's mirror before the node, the node before DDS.
    fn close(self) {
        let Self {
            status_pub,
            diagnostics_pub,
            enable_sub,
            lifecycle,
            node,
            _context,
            ..
        } = self;
        drop((status_pub, diagnostics_pub, enable_sub, lifecycle));
        rosout::detach();
        drop(node);
        drop(_context);
    }
}

/// use_sim_time: ROS time from /clock (sensor-data QoS, as rclcpp's clock subscribes), kept in
/// the returned nanoseconds (0 until it arrives).
fn subscribe_clock(node: &mut ros2_client::Node, config: &Config) -> Result<Arc<AtomicI64>> {
    let nc = &config.node;
    let clock = io::subscription::<Clock>(
        node,
        &crate::config::node::TopicConfig {
            name: nc.topic_name("", "/clock"),
            qos: crate::config::node::QosConfig {
                reliability: crate::config::node::Reliability::BestEffort,
                durability: crate::config::node::Durability::Volatile,
                depth: 1,
            },
        },
    )?;
    let now = Arc::new(AtomicI64::new(0));
    let writer = now.clone();
    tokio::spawn(async move {
        let stream = clock.async_stream();
        futures::pin_mut!(stream);
        while let Some(r) = futures::StreamExt::next(&mut stream).await {
            if let Ok((c, _)) = r {
                writer.store(c.clock.as_nanos(), std::sync::atomic::Ordering::Relaxed);
            }
        }
    });
    tracing::info!("use_sim_time: stamps in ROS time from /clock (0 until it arrives)");
    Ok(now)
}

/// The software stop's state (`node.enable`): what the node obeys, and the log when it changes.
pub(super) struct Enable {
    pub(super) required: bool,
    topic: String,
    /// The newest value received.
    pub(super) value: Option<bool>,
    /// What the stop allows now.
    pub(super) enabled: bool,
}

impl Enable {
    fn new(required: bool, topic: String) -> Self {
        if required {
            tracing::warn!(
                "{topic}: holding the zero command until it says true (node.enable.required)"
            );
        }
        Self {
            required,
            topic,
            value: None,
            enabled: !required,
        }
    }

    /// The state after `latest` (a value received since the last call) with `publishers`
    /// matched: `required`, only `true` from a publisher still there enables; otherwise only
    /// `false` disables.
    pub(super) fn update(&mut self, latest: Option<bool>, publishers: usize) -> bool {
        if latest.is_some() {
            self.value = latest;
        }
        let enabled = if self.required {
            self.value == Some(true) && publishers > 0
        } else {
            self.value != Some(false)
        };
        if enabled != self.enabled {
            if enabled {
                tracing::warn!("{}: true: enabled, acting again", self.topic);
            } else if self.required && publishers == 0 && self.value == Some(true) {
                tracing::error!(
                    "{}: its publisher is gone: disabled, zero command on every tick",
                    self.topic
                );
            } else {
                tracing::error!("{}: false: stopped, zero command on every tick", self.topic);
            }
        }
        self.enabled = enabled;
        enabled
    }
}

/// The watchdog checks four times per timeout.
pub(super) fn watchdog_interval(timeout: Duration) -> tokio::time::Interval {
    let mut w = tokio::time::interval((timeout / 4).max(Duration::from_millis(1)));
    w.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    w
}

pub(super) fn progress_bar(max_steps: Option<u64>) -> indicatif::ProgressBar {
    let pb = match max_steps {
        Some(n) => indicatif::ProgressBar::new(n),
        None => indicatif::ProgressBar::new_spinner(),
    };
    pb.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} steps ({per_sec}) {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    pb
}
