//! The node's DDS wiring and event loop: DDS (secured or not), the ROS 2 node with its
//! parameters, services and /rosout, the learner thread, every environment's topics, and the
//! one loop over events, timers and the shutdown signal; the software stop's state.

use super::super::io;
use super::super::learner::{self, Learner, Reply};
use super::super::{
    RunOptions, RunSummary, checkpoint_file, latency, params, resume_file, rosout, run_logs,
    security, services, wake_latency,
};
use super::env::{EnvState, command_mapping};
use super::{Controller, Event, acting_summary};
use crate::feature_config::TaskFeatures;
use crate::msgs::{Bool, Clock, DiagnosticArray, TrainingStatus};
use crate::node_config::ControlMode;
use crate::ros::run_logs::CsvLog;
use crate::ros::warn::Warner;
use anyhow::{Context as _, Result, bail};
use ros2_client::{Context, NodeName, NodeOptions, Publisher};
use std::collections::VecDeque;
use std::future::Future;
use std::path::PathBuf;
use std::time::Duration;
use tokio::sync::mpsc::{UnboundedReceiver, unbounded_channel};

/// The node from start to shutdown ([`super::run`]).
pub(super) async fn control_loop(
    options: RunOptions,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<RunSummary> {
    let config = options.config.clone();
    let nc = &config.node;
    let features = TaskFeatures::from_config(&config).map_err(anyhow::Error::msg)?;
    let mapping = command_mapping(&config)?;
    if mapping.action_dim() != config.task.action_dim {
        bail!(
            "node.command: the command takes {} actions but task.action_dim is {}",
            mapping.action_dim(),
            config.task.action_dim
        );
    }
    let checkpoint_dir = options
        .checkpoint_dir
        .clone()
        .or_else(|| options.resume.clone())
        .or_else(|| nc.checkpoint.dir.as_ref().map(PathBuf::from));
    let remote = nc.learner == crate::node_config::LearnerPlace::Remote;
    if remote && options.resume.is_some() {
        bail!("--resume: node.learner is remote, and the learner (apc learn --resume) resumes");
    }
    let checkpoint_dir = if remote {
        if checkpoint_dir.is_some() {
            tracing::info!(
                "node.learner is remote: the learner writes the checkpoints; none are written here"
            );
        }
        None
    } else {
        checkpoint_dir
    };
    let resume = options.resume.as_deref().map(resume_file).transpose()?;
    // the process's CPU from here to the end (RunSummary::cpu)
    let cpu = crate::ros::cpu::CpuClock::start();

    // held until the node returns; a request that cannot be made is said, and the node runs on
    let _wake_latency = nc.cpu_dma_latency_us.and_then(|us| {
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
    });
    let (tx, mut rx) = unbounded_channel::<Event>();

    if let Some(e) = &options.enclave {
        tracing::info!(
            "DDS Security: enclave {} ({}): peers must authenticate with the keystore's CA; \
             discovery and data are encrypted as its governance says",
            e.name,
            e.dir.display()
        );
    }
    let context = Context::with_options(security::context_options(
        options.domain_id,
        options.enclave.as_ref(),
    ))
    .context("cannot start DDS")?;
    // Every config value a ROS parameter; the settable ones validated as the config file is,
    // against the config as it stands (earlier changes included), then sent to the control loop.
    let live = std::sync::Arc::new(std::sync::Mutex::new(config.clone()));
    let mut node_options = NodeOptions::new().enable_rosout(true);
    for (name, value) in params::declared(&config) {
        node_options = node_options.declare_parameter(&name, value);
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
    let spinner = node.spinner().context("cannot start the node's spinner")?;
    tokio::spawn(async move {
        if let Err(e) = spinner.spin().await {
            tracing::warn!("node spinner stopped: {e:?}");
        }
    });

    // node.learner: remote: the learner's topics on this node, read and written on the
    // learner thread's place
    let link = match nc.learner {
        crate::node_config::LearnerPlace::Local => None,
        crate::node_config::LearnerPlace::Remote => Some(
            super::super::fleet::robot::RobotLink::new(&mut node, &config)?,
        ),
    };
    let reply_tx = tx.clone();
    let mut learner = Learner::start(
        config.clone(),
        resume,
        options.demos.clone(),
        options.inject_learner_panic_at,
        options.windows_csv.clone(),
        link,
        move |r| {
            // Fails only once the control loop is gone (shutting down): nothing to tell.
            let _ = reply_tx.send(Event::Learner(r));
        },
    )?;
    let actor_names = learner::lock(&learner.stats).actor_names.clone();

    let mut envs = Vec::new();
    let env_namespaces: Vec<String> = nc
        .environments
        .iter()
        .map(|e| nc.environment_namespace(e))
        .collect();
    for (i, ns) in env_namespaces.iter().enumerate() {
        envs.push(EnvState::new(
            i,
            ns,
            actor_names.len(),
            &mut node,
            &config,
            &features,
            &tx,
        )?);
    }
    let status_pub: Publisher<TrainingStatus> =
        io::publisher(&mut node, &nc.node_topic(&nc.topics.status))?;
    let diagnostics_pub: Publisher<DiagnosticArray> = io::publisher(
        &mut node,
        &crate::node_config::TopicConfig {
            name: nc.topic_name("", "/diagnostics"),
            qos: Default::default(),
        },
    )?;
    // use_sim_time: ROS time from /clock (sensor-data QoS, as rclcpp's clock subscribes)
    let sim_time = if nc.use_sim_time {
        let clock = io::subscription::<Clock>(
            &mut node,
            &crate::node_config::TopicConfig {
                name: nc.topic_name("", "/clock"),
                qos: crate::node_config::QosConfig {
                    reliability: crate::node_config::Reliability::BestEffort,
                    durability: crate::node_config::Durability::Volatile,
                    depth: 1,
                },
            },
        )?;
        let now = std::sync::Arc::new(std::sync::atomic::AtomicI64::new(0));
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
        Some(now)
    } else {
        None
    };
    let enable_topic = nc.node_topic(&nc.enable.topic);
    let enable_sub = io::subscription::<Bool>(&mut node, &enable_topic)?;
    let mut enable = Enable::new(nc.enable.required, enable_topic.name.clone());
    tracing::info!(
        "node {} on domain {}: {} environment(s) {:?}, {:?} mode, actors {:?}, command {:?} on {}",
        nc.fully_qualified_name(),
        options.domain_id,
        envs.len(),
        env_namespaces,
        nc.mode,
        actor_names,
        nc.command.kind,
        envs.iter()
            .map(|e| e.command_topic.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    if learner.resumed_steps > 0 {
        tracing::info!("resumed at step {}", learner.resumed_steps);
    }
    tracing::info!("{}", acting_summary(&config, learner.resumed_steps));

    let mut ctl = Controller {
        config: config.clone(),
        step_roles: super::step_roles(&features),
        needs: super::step_roles(&features)
            .into_iter()
            .chain([super::Role::Step])
            .collect(),
        features,
        mapping,
        envs,
        actor_names,
        summary: RunSummary::default(),
        latencies: latency::Latencies::default(),
        learning_clock: None,
        last_store: None,
        warn: Warner::new(Duration::from_secs_f64(nc.warn_period_s)),
        checkpoint_dir,
        csv: match &options.episodes_csv {
            Some(p) => Some(CsvLog::open(p, run_logs::EPISODES_HEADER)?),
            None => None,
        },
        selection_csv: match &options.selection_csv {
            Some(p) => Some(CsvLog::open(p, run_logs::SELECTION_HEADER)?),
            None => None,
        },
        recent: VecDeque::new(),
        last_return: f64::NAN,
        rng: crate::rng::stream(config.seed, "node/act"),
        policy: None,
        policy_rounds: u64::MAX,
        max_steps: options.max_steps,
        act_mode: config.node.acting.mode,
        enabled: !nc.enable.required,
        sim_time,
        learning_paused: !config.node.acting.learn,
        reported: (0, 0),
        pending_saves: Vec::new(),
        progress: options.progress.then(|| progress_bar(options.max_steps)),
        step_offset: learner.resumed_steps,
    };

    let mut timeout = Duration::from_millis(nc.watchdog_timeout_ms);
    let mut watchdog = watchdog_interval(timeout);
    // The learner's health: a dead learner thread is found within one tick.
    let mut health = tokio::time::interval(Duration::from_millis(50));
    health.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut status = tokio::time::interval(Duration::from_secs_f64(nc.status_period_s));
    status.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut control = tokio::time::interval(Duration::from_secs_f64(1.0 / nc.rate_hz));
    control.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let free_running = nc.mode == ControlMode::FreeRunning;
    let budget = async {
        match options.max_duration {
            Some(d) => tokio::time::sleep(d).await,
            None => std::future::pending().await,
        }
    };
    tokio::pin!(budget);
    tokio::pin!(shutdown);

    let outcome: Result<()> = loop {
        tokio::select! {
            biased;
            _ = &mut shutdown => {
                tracing::info!("shutting down");
                break Ok(());
            }
            _ = &mut budget => {
                tracing::info!("time budget spent");
                break Ok(());
            }
            Some(event) = rx.recv() => {
                if let Event::Parameter(name, value) = &event {
                    if let Some(t) = ctl.set_parameter(name, value, &learner) {
                        timeout = t;
                        watchdog = watchdog_interval(timeout);
                    }
                    continue;
                }
                match ctl.handle(event, &learner) {
                    Ok(true) => break Ok(()),
                    Ok(false) => {}
                    Err(e) => break Err(e),
                }
            }
            _ = control.tick(), if free_running => {
                if ctl.control_tick(&learner, timeout) {
                    break Ok(());
                }
            }
            _ = watchdog.tick(), if !free_running => ctl.watchdog(timeout),
            _ = health.tick() => {
                if let Some(why) = learner.failure() {
                    ctl.publish_diagnostics(&learner, &diagnostics_pub, Some(&why));
                    break Err(ctl.fail_safe(&why));
                }
                let mut latest = None;
                while let Ok(Some((m, _))) = enable_sub.take() {
                    latest = Some(m.data);
                }
                // Asked only once a value has come (ros2-client logs an error for a reader that
                // no writer has matched yet), and only where a lost publisher matters.
                let publishers = if enable.required && (latest.is_some() || enable.value.is_some()) {
                    enable_sub.get_publisher_count(&node)
                } else {
                    0
                };
                ctl.enabled = enable.update(latest, publishers);
            }
            _ = status.tick() => {
                ctl.check_listeners(&node);
                ctl.publish_status(&learner, &status_pub);
                ctl.publish_diagnostics(&learner, &diagnostics_pub, None);
            }
        }
    };

    // Last checkpoint, then stop the learner; its reply (if any) is drained below.
    let last = ctl.checkpoint_dir.as_ref().map(|d| checkpoint_file(d));
    learner.stop(last);
    let last_checkpoint = drain(&mut rx, &mut ctl);
    ctl.publish_status(&learner, &status_pub);
    let (last_round_end, (rounds, secs)) = {
        let stats = learner::lock(&learner.stats);
        ctl.summary.agent_steps = stats.steps;
        ctl.summary.update_rounds = stats.update_rounds;
        ctl.summary.remote = stats.remote.clone();
        (stats.last_round_end, stats.round_time)
    };
    ctl.summary.latency = ctl.latencies.summary();
    if let (Some((from, n0)), Some(stored)) = (ctl.learning_clock, ctl.last_store) {
        // Owed rounds (`after_act`) that ran after the last store are part of the work.
        let to = last_round_end.map_or(stored, |r| r.max(stored));
        let secs = to.duration_since(from).as_secs_f64();
        let n = ctl.summary.transitions - n0;
        ctl.summary.learning_steps_per_s = (secs > 0.0 && n > 0).then(|| n as f64 / secs);
    }
    ctl.summary.update_round_ms = (rounds > 0).then(|| 1e3 * secs / rounds as f64);
    ctl.summary.cpu = Some(cpu.used());
    if let Some(pb) = &ctl.progress {
        pb.finish_and_clear();
    }
    // A fault ended the run after the zero commands went out: give DDS a moment to deliver
    // them (and resend what was lost) before their writers are destroyed.
    if outcome.is_err() {
        tokio::time::sleep(Duration::from_millis(300)).await;
    }
    // Publishers before the node, the node before its DDS context.
    let summary = std::mem::take(&mut ctl.summary);
    drop(ctl);
    drop(status_pub);
    rosout::detach();
    drop(node);
    outcome?;
    last_checkpoint.map_err(|why| {
        anyhow::anyhow!("{why}; the checkpoint on disk, if any, is the one before it")
    })?;
    Ok(summary)
}

/// The software stop's state (`node.enable`): what the node obeys, and the log when it changes.
struct Enable {
    required: bool,
    topic: String,
    /// The newest value received.
    value: Option<bool>,
    enabled: bool,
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
    fn update(&mut self, latest: Option<bool>, publishers: usize) -> bool {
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
fn watchdog_interval(timeout: Duration) -> tokio::time::Interval {
    let mut w = tokio::time::interval((timeout / 4).max(Duration::from_millis(1)));
    w.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    w
}

/// The events left after the learner stopped; a failed last checkpoint is returned.
fn drain(rx: &mut UnboundedReceiver<Event>, ctl: &mut Controller) -> Result<(), String> {
    let mut outcome = Ok(());
    while let Ok(event) = rx.try_recv() {
        if let Event::Learner(Reply::Checkpointed { path, result }) = event
            && let Err(why) = ctl.checkpointed(path, result)
        {
            outcome = Err(why);
        }
    }
    outcome
}

fn progress_bar(max_steps: Option<u64>) -> indicatif::ProgressBar {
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
