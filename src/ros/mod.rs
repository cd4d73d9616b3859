//! The ROS 2 node (`apc run`): topics in, APC decisions and velocity commands out, learning
//! online, safe on bad input.
//!
//! On the wire it is an ordinary ROS 2 node (ros2-client on tokio): topics `rt/...`, types
//! `pkg::msg::dds_::Type_`, QoS per topic from the config. One tokio task runs the control loop
//! over one event channel (subscriptions, learner replies, watchdog, status and control timers);
//! the agent lives on the learner thread ([`learner`]).
//!
//! Lock-step (simulation), per environment namespace: the observation topics and the
//! StepFeedback of one stamp are gathered; the feedback's reward closes the previous step's
//! transition; the learner acts (after the previous step's updates) and the command goes out
//! stamped with the observation's stamp. Free-running (hardware): a timer at `rate_hz` acts on
//! the newest observation with the learner's latest policy snapshot.
//!
//! Safety: a non-finite value, a wrong array length, a missing or unknown joint or an
//! undecodable message is rejected with a rate-limited warning naming it, counted in
//! TrainingStatus, and answered with the zero command; the transitions on either side of it are
//! not stored. A watchdog publishes the zero command when the newest observation is older than
//! `watchdog_timeout_ms`. A non-finite action is never published.

pub mod args;
pub mod diagnostics;
pub mod domain;
pub mod io;
pub mod latency;
pub mod learner;
pub mod params;
pub mod probe;
pub mod record;
pub mod rosout;
pub mod run_logs;
pub mod security;
pub mod services;

use crate::apc::{ActMode, Decision, Policy};
use crate::config::Config;
use crate::features::car::Track;
use crate::features::command::{Command, CommandMapping, CommandType, PlanarLayout};
use crate::features::{FeatureError, Features};
use crate::msgs::{
    ActorSelection, Bool, Clock, DiagnosticArray, Float64MultiArray, Header, JointState, Odometry,
    StepFeedback, Time, TrainingStatus, Twist, TwistStamped,
};
use crate::node_config::ControlMode;
use crate::replay::Transition;
use crate::robot::Robot;
use anyhow::{Context as _, Result, bail};
use io::{Incoming, Input, Role};
use learner::{Learner, Reply, Request};
use ros2_client::{Context, Node, NodeName, NodeOptions, Publisher};
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::future::Future;
use std::io::Write as _;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tokio::sync::mpsc::{UnboundedReceiver, UnboundedSender, unbounded_channel};

/// How `apc run` was asked to run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The resolved config.
    pub config: Config,
    /// Resume from `DIR/agent.ckpt` (and keep checkpointing there unless `checkpoint_dir`).
    pub resume: Option<PathBuf>,
    /// Where checkpoints go (overrides `node.checkpoint.dir`).
    pub checkpoint_dir: Option<PathBuf>,
    /// Stop after this many environment steps (transitions) of this run.
    pub max_steps: Option<u64>,
    /// Append one row per finished episode to this CSV.
    pub episodes_csv: Option<PathBuf>,
    /// Append one row per decision (the selector's choice and probabilities) to this CSV.
    pub selection_csv: Option<PathBuf>,
    /// Stop after this long.
    pub max_duration: Option<Duration>,
    /// Demonstrations for the IL and QFilter baselines (`apc.method: il | qfilter`).
    pub demos: Option<crate::flow::DemoSet>,
    /// DDS domain (ROS_DOMAIN_ID).
    pub domain_id: u16,
    /// Show a progress bar on the terminal.
    pub progress: bool,
    /// DDS Security: the enclave the node's participant is secured with
    /// ([`security::SecuritySettings::resolve`]); `None`: unsecured.
    pub enclave: Option<security::Enclave>,
    /// Fault injection for tests: the learner thread panics once this many steps are stored.
    #[doc(hidden)]
    pub inject_learner_panic_at: Option<u64>,
}

impl RunOptions {
    /// Options for `config` with nothing else set, on domain 0 (callers set `domain_id` from
    /// [`domain_from_env`]).
    pub fn new(config: Config) -> Self {
        Self {
            config,
            resume: None,
            checkpoint_dir: None,
            max_steps: None,
            episodes_csv: None,
            selection_csv: None,
            max_duration: None,
            demos: None,
            domain_id: 0,
            progress: false,
            enclave: None,
            inject_learner_panic_at: None,
        }
    }
}

pub use domain::{DomainError, domain_from_env};
pub use io::wall_clock_ns;

impl RunSummary {
    /// Writes the summary as JSON to `path`, atomically.
    pub fn write(&self, path: &std::path::Path) -> Result<()> {
        let json = serde_json::to_vec_pretty(self)?;
        crate::checkpoint::write_atomically(path, &json)
            .with_context(|| format!("cannot write {}", path.display()))
    }

    /// Reads a summary [`RunSummary::write`] wrote.
    pub fn read(path: &std::path::Path) -> Result<Self> {
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_slice(&bytes)
            .with_context(|| format!("{}: not a run summary", path.display()))
    }
}

/// What a run did; `summary.json` in a run folder (`apc run --summary FILE`, the demo and the
/// experiments), for tools and tests to read instead of log text.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunSummary {
    /// The agent's steps at the end (a resumed run counts on from its checkpoint).
    pub agent_steps: u64,
    /// Transitions sent to the learner in this run.
    pub transitions: u64,
    /// The agent's update rounds at the end (one update of every actor each).
    pub update_rounds: u64,
    /// Episodes finished in this run.
    pub episodes: u64,
    /// Commands published from actions.
    pub commands: u64,
    /// Zero commands published (watchdog, rejected input, non-finite action).
    pub zero_commands: u64,
    /// Rejected inputs by kind (`non_finite`, `wrong_length`, `missing_joint`, ...).
    pub rejected: BTreeMap<String, u64>,
    /// Times an environment's inputs went stale.
    pub stale: u64,
    /// Zero commands held by the software stop (`~/enable` false, or not yet true).
    pub disabled: u64,
    /// Commands cut by `node.command.limits` or the joint limiter.
    pub limited: u64,
    /// The last checkpoint written.
    pub checkpoint: Option<PathBuf>,
    /// Lock-step: the node's observation -> command latency.
    pub latency: latency::LatencySummary,
}

/// The checkpoint file inside a checkpoint directory.
pub fn checkpoint_file(dir: &std::path::Path) -> PathBuf {
    dir.join("agent.ckpt")
}

#[allow(clippy::large_enum_variant)]
enum Event {
    In(Incoming),
    Learner(Reply),
    /// A parameter client set a settable parameter (validated: [`params::check`]).
    Parameter(String, ros2_client::ParameterValue),
    /// A call of one of the node's services ([`services`]).
    Service(services::Pending),
}

/// Runs the node until `shutdown` resolves or `max_steps` is reached; writes a last
/// checkpoint on the way out when checkpoints are configured.
///
/// The control loop runs as a task of the current tokio runtime (not on the thread that awaits
/// this), so that a message received on a runtime worker wakes it on that same worker: one
/// cross-thread wake-up less per observation.
pub async fn run(
    options: RunOptions,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<RunSummary> {
    match tokio::spawn(control_loop(options, shutdown)).await {
        Ok(r) => r,
        Err(e) if e.is_panic() => std::panic::resume_unwind(e.into_panic()),
        Err(e) => Err(anyhow::anyhow!("the control loop was cancelled: {e}")),
    }
}

async fn control_loop(
    options: RunOptions,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<RunSummary> {
    let config = options.config.clone();
    let nc = &config.node;
    let features = Features::from_config(&config).map_err(anyhow::Error::msg)?;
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
    let resume = match &options.resume {
        Some(dir) => {
            let f = checkpoint_file(dir);
            if !f.exists() {
                bail!(
                    "--resume {}: no checkpoint at {}",
                    dir.display(),
                    f.display()
                );
            }
            Some(f)
        }
        None => None,
    };

    let (tx, mut rx) = unbounded_channel::<Event>();
    let reply_tx = tx.clone();
    let mut learner = Learner::start(
        config.clone(),
        resume,
        options.demos.clone(),
        options.inject_learner_panic_at,
        move |r| {
            // Fails only once the control loop is gone (shutting down): nothing to tell.
            let _ = reply_tx.send(Event::Learner(r));
        },
    )?;
    let actor_names = learner::lock(&learner.stats).actor_names.clone();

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

    let mut envs = Vec::new();
    let env_namespaces: Vec<String> = nc
        .environments
        .iter()
        .map(|e| nc.environment_namespace(e))
        .collect();
    for (i, ns) in env_namespaces.iter().enumerate() {
        envs.push(EnvState::new(i, ns, &mut node, &config, &features, &tx)?);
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
        features,
        mapping,
        envs,
        actor_names,
        summary: RunSummary::default(),
        latencies: latency::Latencies::default(),
        warn: Warner::new(Duration::from_secs_f64(nc.warn_period_s)),
        checkpoint_dir,
        csv: match &options.episodes_csv {
            Some(p) => Some(EpisodeCsv::open(p, run_logs::EPISODES_HEADER)?),
            None => None,
        },
        selection_csv: match &options.selection_csv {
            Some(p) => Some(EpisodeCsv::open(p, run_logs::SELECTION_HEADER)?),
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
    ctl.summary.agent_steps = learner::lock(&learner.stats).steps;
    ctl.summary.update_rounds = learner::lock(&learner.stats).update_rounds;
    ctl.summary.latency = ctl.latencies.summary();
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

/// The per-step inputs an observation needs (besides the latched track).
fn roles(features: &Features) -> &'static [Role] {
    match features {
        Features::Pointmaze | Features::Car(_) => &[Role::Odom],
        Features::Kitchen(_) => &[Role::JointStates, Role::ObjectStates, Role::KettleOdom],
    }
}

fn load_robot(config: &Config) -> Result<Robot> {
    crate::features::robot_of(config).map_err(anyhow::Error::msg)
}

/// The joint limiter of `node.command.limit_joints` (none for planar commands or when off);
/// `log`: say which limits apply (once per node, not per environment).
fn joint_limiter(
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
        if !roles(&Features::from_config(config).map_err(anyhow::Error::msg)?)
            .contains(&Role::JointStates)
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

fn command_mapping(config: &Config) -> Result<CommandMapping> {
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

enum CommandPublisher {
    Twist(Publisher<Twist>),
    TwistStamped(Publisher<TwistStamped>),
    Float64MultiArray(Publisher<Float64MultiArray>),
    JointState(Publisher<JointState>),
}

impl CommandPublisher {
    fn publish(&self, command: Command) -> Result<(), String> {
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

/// The inputs of one stamp (lock-step) or the newest of each (free-running).
#[derive(Default, Debug, Clone)]
struct Parts {
    odom: Option<(Odometry, Instant)>,
    joints: Option<(JointState, Instant)>,
    objects: Option<(JointState, Instant)>,
    kettle: Option<(Odometry, Instant)>,
    step: Option<(StepFeedback, Instant)>,
}

impl Parts {
    fn has(&self, role: Role) -> bool {
        match role {
            Role::Odom => self.odom.is_some(),
            Role::JointStates => self.joints.is_some(),
            Role::ObjectStates => self.objects.is_some(),
            Role::KettleOdom => self.kettle.is_some(),
            Role::Step => self.step.is_some(),
            Role::Track => true,
        }
    }

    fn arrived(&self, role: Role) -> Option<Instant> {
        match role {
            Role::Odom => self.odom.as_ref().map(|x| x.1),
            Role::JointStates => self.joints.as_ref().map(|x| x.1),
            Role::ObjectStates => self.objects.as_ref().map(|x| x.1),
            Role::KettleOdom => self.kettle.as_ref().map(|x| x.1),
            Role::Step => self.step.as_ref().map(|x| x.1),
            Role::Track => None,
        }
    }

    fn put(&mut self, input: Input, role: Role, at: Instant) {
        match (role, input) {
            (Role::Odom, Input::Odometry(m)) => self.odom = Some((m, at)),
            (Role::KettleOdom, Input::Odometry(m)) => self.kettle = Some((m, at)),
            (Role::JointStates, Input::JointState(m)) => self.joints = Some((m, at)),
            (Role::ObjectStates, Input::JointState(m)) => self.objects = Some((m, at)),
            (Role::Step, Input::Step(m)) => self.step = Some((m, at)),
            _ => {}
        }
    }
}

fn stamp_of(input: &Input) -> Option<i64> {
    match input {
        Input::Odometry(m) => Some(m.header.stamp.as_nanos()),
        Input::JointState(m) => Some(m.header.stamp.as_nanos()),
        Input::Step(m) => Some(m.header.stamp.as_nanos()),
        Input::Path(_) => None,
    }
}

struct Pending {
    obs: Vec<f32>,
    action: Vec<f32>,
    decision: Decision,
}

struct EnvState {
    namespace: String,
    command: CommandPublisher,
    /// The command's topic, fully resolved.
    command_topic: String,
    /// Planar commands with `node.command.limits`: the limiter.
    limiter: Option<crate::features::limits::Limiter>,
    /// Joint commands with `node.command.limit_joints`: the limiter, and the joints' positions
    /// (the robot's order) of the observation being answered.
    joint_limiter: Option<crate::features::joint_limits::JointLimiter>,
    joint_positions: Option<Vec<f64>>,
    selection: Publisher<ActorSelection>,
    topics: HashMap<Role, String>,
    /// Lock-step: partial observations by stamp.
    partial: BTreeMap<i64, Parts>,
    /// Free-running: the newest of each input; feedback since the last tick.
    latest: Parts,
    feedback: Vec<StepFeedback>,
    track: Option<Track>,
    /// Lock-step: a complete observation waiting for the track.
    deferred: Option<(i64, Parts)>,
    pending: Option<Pending>,
    awaiting: Option<i64>,
    /// When the observation of `awaiting` was complete (its last topic received).
    awaiting_since: Option<Instant>,
    newest_stamp: i64,
    last_activity: Option<Instant>,
    stale: bool,
    episode_return: f64,
    episode_len: usize,
    episode: u64,
    chosen: Vec<u64>,
}

impl EnvState {
    fn new(
        index: usize,
        ns: &str,
        node: &mut Node,
        config: &Config,
        features: &Features,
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
        let wrap = |i: Incoming| Event::In(i);
        let mut roles: Vec<Role> = roles(features).to_vec();
        roles.push(Role::Step);
        if matches!(features, Features::Car(_)) {
            roles.push(Role::Track);
        }
        for role in roles {
            let (topic, sub) = match role {
                Role::Odom => (&t.odom, 0),
                Role::JointStates => (&t.joint_states, 1),
                Role::ObjectStates => (&t.object_states, 1),
                Role::KettleOdom => (&t.kettle_odom, 0),
                Role::Track => (&t.track, 2),
                Role::Step => (&t.step, 3),
            };
            let topic = &nc.topic(ns, topic);
            topics.insert(role, topic.name.clone());
            match sub {
                0 => io::subscribe::<Odometry, _, _>(
                    node,
                    topic,
                    index,
                    role,
                    Input::Odometry,
                    tx.clone(),
                    wrap,
                )?,
                1 => io::subscribe::<JointState, _, _>(
                    node,
                    topic,
                    index,
                    role,
                    Input::JointState,
                    tx.clone(),
                    wrap,
                )?,
                2 => io::subscribe::<crate::msgs::Path, _, _>(
                    node,
                    topic,
                    index,
                    role,
                    Input::Path,
                    tx.clone(),
                    wrap,
                )?,
                _ => io::subscribe::<StepFeedback, _, _>(
                    node,
                    topic,
                    index,
                    role,
                    Input::Step,
                    tx.clone(),
                    wrap,
                )?,
            }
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
            partial: BTreeMap::new(),
            latest: Parts::default(),
            feedback: Vec::new(),
            track: None,
            deferred: None,
            pending: None,
            awaiting: None,
            awaiting_since: None,
            newest_stamp: i64::MIN,
            last_activity: None,
            stale: false,
            episode_return: 0.0,
            episode_len: 0,
            episode: 0,
            chosen: Vec::new(),
        })
    }

    fn topic(&self, role: Role) -> &str {
        self.topics.get(&role).map_or("?", String::as_str)
    }
}

/// Rate-limited warnings: at most one per key per period, with the count of those held back.
struct Warner {
    period: Duration,
    last: HashMap<String, (Instant, u64)>,
}

impl Warner {
    fn new(period: Duration) -> Self {
        Self {
            period,
            last: HashMap::new(),
        }
    }

    fn warn(&mut self, key: &str, message: &str) {
        let now = Instant::now();
        match self.last.get_mut(key) {
            Some((at, held)) if now.duration_since(*at) < self.period => *held += 1,
            Some((at, held)) => {
                tracing::warn!("{message} ({} more like it not shown)", *held);
                *at = now;
                *held = 0;
            }
            None => {
                tracing::warn!("{message}");
                self.last.insert(key.to_string(), (now, 0));
            }
        }
    }
}

struct EpisodeCsv {
    file: std::fs::File,
    path: PathBuf,
}

impl EpisodeCsv {
    fn open(path: &std::path::Path, header: &str) -> Result<Self> {
        if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let new = !path.exists() || std::fs::metadata(path)?.len() == 0;
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        if new {
            writeln!(file, "{header}")?;
        }
        Ok(Self {
            file,
            path: path.to_path_buf(),
        })
    }

    /// Appends one whole row (one write: a process killed mid-row leaves no torn line); a
    /// failure (a full disk) is returned as a message naming the file, for a rate-limited
    /// warning: the robot's control does not stop for a log.
    fn append(&mut self, row: &str) -> Result<(), String> {
        self.file
            .write_all(row.as_bytes())
            .map_err(|e| format!("cannot write {}: {e}", self.path.display()))
    }
}

/// `xs` as one CSV field: `;`-separated, `digits` decimals.
fn joined(xs: &[f64], digits: usize) -> String {
    let v: Vec<String> = xs.iter().map(|x| format!("{x:.digits$}")).collect();
    v.join(";")
}

struct Controller {
    config: Config,
    features: Features,
    mapping: CommandMapping,
    envs: Vec<EnvState>,
    actor_names: Vec<String>,
    summary: RunSummary,
    warn: Warner,
    checkpoint_dir: Option<PathBuf>,
    csv: Option<EpisodeCsv>,
    selection_csv: Option<EpisodeCsv>,
    recent: VecDeque<bool>,
    last_return: f64,
    rng: crate::rng::ChaCha8Rng,
    policy: Option<Policy>,
    policy_rounds: u64,
    /// Free-running acting: explore or deterministic (`~/set_explore`).
    act_mode: ActMode,
    /// The software stop allows acting (`node.enable`); false: zero commands, nothing stored.
    enabled: bool,
    /// `~/set_learning false` was called (and not undone).
    learning_paused: bool,
    /// use_sim_time: the newest /clock, in nanoseconds.
    sim_time: Option<std::sync::Arc<std::sync::atomic::AtomicI64>>,
    /// Rejected and stale counts at the last /diagnostics report.
    reported: (u64, u64),
    /// `~/save_checkpoint` calls waiting for their checkpoint.
    pending_saves: Vec<(PathBuf, tokio::sync::oneshot::Sender<(bool, String)>)>,
    max_steps: Option<u64>,
    progress: Option<indicatif::ProgressBar>,
    /// Steps the agent had before this run (a resumed checkpoint's).
    step_offset: u64,
    /// Lock-step: observation -> command latencies.
    latencies: latency::Latencies,
}

impl Controller {
    /// Handles one event; `Ok(true)` when the run is done.
    /// Applies a settable parameter (validated by [`params::check`]) and logs it; returns the
    /// new watchdog timeout when that changed.
    fn set_parameter(
        &mut self,
        name: &str,
        value: &ros2_client::ParameterValue,
        learner: &Learner,
    ) -> Option<Duration> {
        let updated = match params::check(&self.config, name, value) {
            Ok(c) => c,
            Err(e) => {
                tracing::error!("parameter {name}: {e}");
                return None;
            }
        };
        let (old, new) = (&self.config, &updated);
        let mut timeout = None;
        match name {
            "apc.eta" => {
                tracing::info!("parameter apc.eta: {} -> {}", old.apc.eta, new.apc.eta);
                let _ = learner.requests.send(Request::SetEta(new.apc.eta));
                if let Some(p) = &mut self.policy {
                    p.eta = new.apc.eta;
                }
            }
            "node.watchdog_timeout_ms" => {
                tracing::info!(
                    "parameter node.watchdog_timeout_ms: {} -> {}",
                    old.node.watchdog_timeout_ms,
                    new.node.watchdog_timeout_ms
                );
                timeout = Some(Duration::from_millis(new.node.watchdog_timeout_ms));
            }
            "node.warn_period_s" => {
                tracing::info!(
                    "parameter node.warn_period_s: {} -> {}",
                    old.node.warn_period_s,
                    new.node.warn_period_s
                );
                self.warn.period = Duration::from_secs_f64(new.node.warn_period_s);
            }
            other => tracing::error!("parameter {other}: no run-time effect defined"),
        }
        self.config = updated;
        timeout
    }

    fn handle(&mut self, event: Event, learner: &Learner) -> Result<bool> {
        match event {
            Event::In(Incoming::Historical { env, topic }) => {
                self.summary.stale += 1;
                let ns = &self.envs[env].namespace;
                self.warn.warn(
                    "historical",
                    &format!(
                        "{ns}: {topic}: ignored a sample written before this node subscribed (DDS history)"
                    ),
                );
            }
            Event::In(Incoming::Undecodable {
                env,
                role: _,
                topic,
                error,
            }) => {
                self.reject(
                    env,
                    "undecodable",
                    &format!("{topic}: cannot decode: {error}"),
                );
                if self.config.node.mode == ControlMode::Lockstep {
                    let e = &mut self.envs[env];
                    e.pending = None;
                }
            }
            Event::In(Incoming::Message {
                env,
                role,
                input,
                at,
            }) => {
                if let Input::Path(path) = &input {
                    let topic = self.envs[env].topic(Role::Track).to_string();
                    match Track::from_path(&topic, path) {
                        Ok(track) => {
                            tracing::info!("{topic}: track of {} points", path.poses.len());
                            self.envs[env].track = Some(track);
                            // An observation that came before its map waited for it.
                            if let Some((stamp, parts)) = self.envs[env].deferred.take() {
                                return Ok(self.lockstep_step(env, stamp, parts, learner));
                            }
                        }
                        Err(e) => self.reject_feature(env, &e),
                    }
                    return Ok(false);
                }
                let e = &mut self.envs[env];
                if e.stale {
                    tracing::info!("{}: inputs resumed", e.namespace);
                    e.stale = false;
                }
                e.last_activity = Some(at);
                match self.config.node.mode {
                    ControlMode::FreeRunning => {
                        if let Input::Step(fb) = &input {
                            e.feedback.push(fb.clone());
                        }
                        e.latest.put(input, role, at);
                    }
                    ControlMode::Lockstep => {
                        let Some(stamp) = stamp_of(&input) else {
                            return Ok(false);
                        };
                        if stamp <= e.newest_stamp {
                            self.summary.stale += 1;
                            let topic = e.topic(role).to_string();
                            self.warn.warn(
                                "old_stamp",
                                &format!(
                                    "{topic}: message stamped {stamp} ns is older than the step already answered; ignored"
                                ),
                            );
                            return Ok(false);
                        }
                        e.partial.entry(stamp).or_default().put(input, role, at);
                        let complete = {
                            let parts = &e.partial[&stamp];
                            roles(&self.features).iter().all(|r| parts.has(*r))
                                && parts.has(Role::Step)
                        };
                        if complete {
                            let parts = e.partial.remove(&stamp).unwrap_or_default();
                            // Anything older can never complete now.
                            let older: Vec<i64> =
                                e.partial.range(..stamp).map(|(k, _)| *k).collect();
                            for k in older {
                                e.partial.remove(&k);
                            }
                            e.newest_stamp = stamp;
                            // DDS does not order topics: the latched track may come after the
                            // first observation. In lock-step the simulator waits, so does this.
                            if matches!(self.features, Features::Car(_)) && e.track.is_none() {
                                e.deferred = Some((stamp, parts));
                                return Ok(false);
                            }
                            return Ok(self.lockstep_step(env, stamp, parts, learner));
                        }
                        while e.partial.len() > 16 {
                            e.partial.pop_first();
                        }
                    }
                }
            }
            Event::Learner(Reply::Acted {
                env,
                stamp,
                obs,
                result,
                waited,
                acting,
            }) => {
                let e = &mut self.envs[env];
                if e.awaiting != Some(stamp) {
                    return Ok(false);
                }
                e.awaiting = None;
                let complete = e.awaiting_since.take();
                e.last_activity = Some(Instant::now());
                let header = Header {
                    stamp: Time::from_nanos(stamp),
                    frame_id: String::new(),
                };
                self.answer(env, &header, obs, result);
                if let Some(t) = complete {
                    self.latencies.total.record(t.elapsed());
                    self.latencies.learner_wait.record(waited);
                    self.latencies.act.record(acting);
                }
            }
            Event::Learner(Reply::Checkpointed { path, result }) => {
                // A checkpoint that cannot be written (a full disk): the safe state and a
                // non-zero exit rather than learning on with nothing saved.
                if let Err(why) = self.checkpointed(path, result) {
                    return Err(self.fail_safe(&why));
                }
            }
            // applied by the control loop, which owns the watchdog (`set_parameter`)
            Event::Parameter(..) => {}
            Event::Service((call, reply)) => self.service(call, reply, learner),
        }
        Ok(false)
    }

    /// A checkpoint's outcome: logged, answered to a waiting `~/save_checkpoint`; a failure is
    /// returned as the message naming the file and the cause.
    fn checkpointed(&mut self, path: PathBuf, result: Result<u64, String>) -> Result<(), String> {
        let answer = match &result {
            Ok(steps) => (
                true,
                format!("checkpoint {} at step {steps}", path.display()),
            ),
            Err(e) => (false, format!("checkpoint {} failed: {e}", path.display())),
        };
        if let Some(i) = self.pending_saves.iter().position(|(p, _)| *p == path) {
            let (_, reply) = self.pending_saves.remove(i);
            let _ = reply.send(answer.clone());
        }
        match result {
            Ok(_) => {
                tracing::info!("{}", answer.1);
                self.summary.checkpoint = Some(path);
                Ok(())
            }
            Err(_) => {
                tracing::error!("{}", answer.1);
                Err(answer.1)
            }
        }
    }

    /// Answers a service call ([`services`]); a checkpoint is answered once it is written.
    fn service(
        &mut self,
        call: services::Call,
        reply: tokio::sync::oneshot::Sender<(bool, String)>,
        learner: &Learner,
    ) {
        use services::Call;
        let sent = |r: Request| learner.requests.send(r).is_ok();
        // a SetBool's answer: what it switched to, logged, or why it could not
        let switched = |ok: bool, service: &str, what: &str| {
            if ok {
                tracing::info!("{service}: {what}");
                (true, what.to_string())
            } else {
                (false, "the learner has stopped".to_string())
            }
        };
        let answer = match call {
            Call::SaveCheckpoint => match &self.checkpoint_dir {
                None => (
                    false,
                    "no checkpoint directory: start apc run with --checkpoint-dir DIR or set \
                     node.checkpoint.dir"
                        .to_string(),
                ),
                Some(dir) => {
                    let file = checkpoint_file(dir);
                    if sent(Request::Checkpoint(file.clone())) {
                        tracing::info!("~/save_checkpoint: writing {}", file.display());
                        self.pending_saves.push((file, reply));
                        return;
                    }
                    (false, "the learner has stopped".to_string())
                }
            },
            Call::SetLearning(on) => {
                let what = if on {
                    "learning resumed"
                } else {
                    "learning paused"
                };
                let ok = sent(Request::SetLearning(on));
                if ok {
                    self.learning_paused = !on;
                }
                switched(ok, "~/set_learning", what)
            }
            Call::SetExplore(on) => {
                let what = if on {
                    "exploring (sampled latents and actor)"
                } else {
                    "acting deterministically (mean latents, most probable actor)"
                };
                let ok = sent(Request::SetExplore(on));
                if ok {
                    self.act_mode = if on {
                        ActMode::Explore
                    } else {
                        ActMode::Deterministic
                    };
                }
                switched(ok, "~/set_explore", what)
            }
        };
        let _ = reply.send(answer);
    }

    /// One complete lock-step observation; `true` when the step budget is spent.
    fn lockstep_step(&mut self, env: usize, stamp: i64, parts: Parts, learner: &Learner) -> bool {
        let Some((fb, _)) = parts.step.clone() else {
            return false;
        };
        let header = Header {
            stamp: fb.header.stamp,
            frame_id: String::new(),
        };
        let first = fb.step == 0;
        if first {
            let e = &mut self.envs[env];
            e.pending = None;
            e.episode_return = 0.0;
            e.episode_len = 0;
            e.chosen = vec![0; self.actor_names.len()];
        }
        let ended = fb.terminated || fb.truncated;
        if !self.enabled {
            // Software stop: the zero command, nothing stored or learnt across it.
            self.envs[env].pending = None;
            self.summary.disabled += 1;
            if ended {
                self.end_episode(env, &fb, learner);
            } else {
                self.publish_zero(env, &header);
            }
            return false;
        }
        if !fb.reward.is_finite() {
            let topic = self.envs[env].topic(Role::Step).to_string();
            self.reject(env, "non_finite", &format!("{topic}: reward is not finite"));
            self.envs[env].pending = None;
            if !ended {
                self.publish_zero(env, &header);
            }
            return false;
        }
        if !first {
            let e = &mut self.envs[env];
            e.episode_return += fb.reward;
            e.episode_len += 1;
        }
        let obs = match self.observation(env, &parts) {
            Ok(obs) => {
                self.note_positions(env, &parts);
                obs
            }
            Err(err) => {
                self.reject_feature(env, &err);
                self.envs[env].pending = None;
                if !ended {
                    self.publish_zero(env, &header);
                }
                if ended {
                    self.end_episode(env, &fb, learner);
                }
                return false;
            }
        };
        let mut done = false;
        if let Some(p) = self.envs[env].pending.take()
            && !first
        {
            done = self.store(
                learner,
                Transition {
                    obs: p.obs,
                    action: p.action,
                    reward: fb.reward as f32,
                    next_obs: obs.clone(),
                    terminated: fb.terminated,
                    truncated: fb.truncated,
                },
                p.decision,
            );
        }
        if ended {
            self.end_episode(env, &fb, learner);
            return done;
        }
        if done {
            // Budget spent: answer with zero so the simulator is not left waiting for nothing.
            self.publish_zero(env, &header);
            return true;
        }
        if learner
            .requests
            .send(Request::Act {
                env,
                stamp,
                obs,
                sent: Instant::now(),
            })
            .is_err()
        {
            // The learner is gone; the health check ends the run within one tick.
            tracing::error!("the learner thread is gone: no action for step {stamp}");
            self.publish_zero(env, &header);
            return false;
        }
        let e = &mut self.envs[env];
        e.awaiting = Some(stamp);
        e.awaiting_since = roles(&self.features)
            .iter()
            .chain([&Role::Step])
            .filter_map(|r| parts.arrived(*r))
            .max();
        false
    }

    /// Sends a transition to the learner; `true` when the step budget is spent.
    fn store(&mut self, learner: &Learner, transition: Transition, decision: Decision) -> bool {
        if learner
            .requests
            .send(Request::Observe {
                transition,
                decision,
            })
            .is_err()
        {
            tracing::error!("the learner thread is gone: a transition was not stored");
            return false;
        }
        self.summary.transitions += 1;
        let steps = learner.resumed_steps + self.summary.transitions;
        let every = self.config.node.checkpoint.every_steps;
        if every > 0
            && steps.is_multiple_of(every)
            && let Some(dir) = &self.checkpoint_dir
        {
            let _ = learner
                .requests
                .send(Request::Checkpoint(checkpoint_file(dir)));
        }
        if let Some(pb) = &self.progress {
            pb.set_position(self.summary.transitions);
        }
        self.max_steps
            .is_some_and(|m| self.summary.transitions >= m)
    }

    fn end_episode(&mut self, env: usize, fb: &StepFeedback, learner: &Learner) {
        let e = &mut self.envs[env];
        let ret = e.episode_return;
        let len = e.episode_len;
        tracing::info!(
            "{} episode {}: return {ret:.2}, {len} steps, {}",
            e.namespace,
            fb.episode,
            if fb.success {
                "success"
            } else if fb.terminated {
                "terminated"
            } else {
                "truncated"
            }
        );
        if let Some(csv) = &mut self.csv {
            let chosen: Vec<String> = e.chosen.iter().map(u64::to_string).collect();
            // The learner's latest per-actor figures (NaN before its first update).
            let (mean_q, mean_log_pi, out_of_bound) = {
                let s = learner::lock(&learner.stats);
                (
                    joined(&s.mean_q, 3),
                    joined(&s.mean_log_pi, 4),
                    joined(&s.latents_out_of_bound, 4),
                )
            };
            let row = run_logs::EpisodeRow {
                env: e.namespace.clone(),
                episode: u64::from(fb.episode),
                end_step: self.step_offset + self.summary.transitions,
                length: len as u64,
                episode_return: ret,
                success: u8::from(fb.success),
                chosen_per_actor: chosen.join(";"),
                mean_q,
                mean_log_pi,
                latents_out_of_bound: out_of_bound,
            }
            .to_line();
            if let Err(m) = csv.append(&row) {
                self.warn.warn("episodes_csv", &m);
            }
        }
        e.episode += 1;
        e.episode_return = 0.0;
        e.episode_len = 0;
        let chosen_last = std::mem::replace(&mut e.chosen, vec![0; self.actor_names.len()]);
        e.pending = None;
        self.summary.episodes += 1;
        self.recent.push_back(fb.success);
        while self.recent.len() > 20 {
            self.recent.pop_front();
        }
        self.last_return = ret;
        if let Some(pb) = &self.progress {
            let favoured = crate::apc::favoured_actor(&self.actor_names, &chosen_last);
            pb.set_message(format!(
                "episodes {} | success {:.0}% (last 20) | return {ret:.1} | favours {favoured}",
                self.summary.episodes,
                100.0 * self.success_rate()
            ));
        }
    }

    fn success_rate(&self) -> f64 {
        if self.recent.is_empty() {
            return 0.0;
        }
        self.recent.iter().filter(|s| **s).count() as f64 / self.recent.len() as f64
    }

    /// With the joint limiter: remembers the joints' positions of the observation in `parts`
    /// (the robot's order; none when a joint is missing or not finite) for its command.
    fn note_positions(&mut self, env: usize, parts: &Parts) {
        let CommandMapping::Joints { robot, .. } = &self.mapping else {
            return;
        };
        let e = &mut self.envs[env];
        if e.joint_limiter.is_none() {
            return;
        }
        e.joint_positions = parts.joints.as_ref().and_then(|(js, _)| {
            robot
                .joints
                .iter()
                .map(|j| {
                    let i = js.name.iter().position(|n| *n == j.name)?;
                    js.position.get(i).copied().filter(|p| p.is_finite())
                })
                .collect()
        });
    }

    fn observation(&self, env: usize, parts: &Parts) -> Result<Vec<f32>, FeatureError> {
        let e = &self.envs[env];
        let missing = |role: Role| FeatureError::Invalid {
            topic: e.topic(role).to_string(),
            reason: "no message yet".into(),
        };
        let obs: Vec<f64> = match &self.features {
            Features::Pointmaze => {
                let (odom, _) = parts.odom.as_ref().ok_or_else(|| missing(Role::Odom))?;
                crate::features::pointmaze::observation(e.topic(Role::Odom), odom)?.to_vec()
            }
            Features::Kitchen(k) => {
                let j = parts
                    .joints
                    .as_ref()
                    .ok_or_else(|| missing(Role::JointStates))?;
                let o = parts
                    .objects
                    .as_ref()
                    .ok_or_else(|| missing(Role::ObjectStates))?;
                let kt = parts
                    .kettle
                    .as_ref()
                    .ok_or_else(|| missing(Role::KettleOdom))?;
                k.observation(
                    (e.topic(Role::JointStates), &j.0),
                    (e.topic(Role::ObjectStates), &o.0),
                    (e.topic(Role::KettleOdom), &kt.0),
                )?
            }
            Features::Car(c) => {
                let (odom, _) = parts.odom.as_ref().ok_or_else(|| missing(Role::Odom))?;
                let track = e.track.as_ref().ok_or_else(|| missing(Role::Track))?;
                c.observation(e.topic(Role::Odom), odom, track)?
            }
        };
        Ok(obs.into_iter().map(|x| x as f32).collect())
    }

    /// Publishes the answer to an observation: the action's command (remembered as the pending
    /// step), or the zero command when there is no usable action.
    fn answer(
        &mut self,
        env: usize,
        header: &Header,
        obs: Vec<f32>,
        result: Result<(Vec<f32>, Decision), String>,
    ) {
        match result {
            Ok((mut action, mut decision)) => {
                // node.command.limits: the command and the stored step are the limited action
                if let Some(l) = &mut self.envs[env].limiter {
                    let mut a: Vec<f64> = action.iter().map(|&x| f64::from(x)).collect();
                    let hits = l.apply(&mut a);
                    if hits.speed || hits.accel {
                        self.summary.limited += 1;
                        decision.action_clamped = true;
                        action = a.iter().map(|&x| x as f32).collect();
                    }
                }
                // node.command.limit_joints: likewise, in joint velocities
                let e = &mut self.envs[env];
                if let Some(l) = &mut e.joint_limiter {
                    let scale = self.config.node.command.scale;
                    let mut v: Vec<f64> = action.iter().map(|&x| f64::from(x) * scale).collect();
                    if l.apply(&mut v, e.joint_positions.as_deref()).any() {
                        self.summary.limited += 1;
                        decision.action_clamped = true;
                        action = v.iter().map(|&x| (x / scale) as f32).collect();
                    }
                }
                if self.publish_action(env, header, &action, &decision) {
                    self.envs[env].pending = Some(Pending {
                        obs,
                        action,
                        decision,
                    });
                }
            }
            Err(err) => {
                self.reject(env, "non_finite_action", &format!("no action: {err}"));
                self.publish_zero(env, header);
            }
        }
    }

    /// Publishes the command for `action` and the decision; `false` when it had to be zero.
    fn publish_action(
        &mut self,
        env: usize,
        header: &Header,
        action: &[f32],
        decision: &Decision,
    ) -> bool {
        let kind = self.config.node.command.kind;
        let action64: Vec<f64> = action.iter().map(|&a| f64::from(a)).collect();
        let header = &self.command_header(header);
        match self.mapping.command(kind, &action64, header) {
            Ok(mapped) => {
                let e = &mut self.envs[env];
                if let Err(err) = e.command.publish(mapped.command) {
                    tracing::error!("{}: cannot publish the command: {err}", e.namespace);
                }
                self.summary.commands += 1;
                if e.chosen.len() < self.actor_names.len() {
                    e.chosen.resize(self.actor_names.len(), 0);
                }
                if let Some(c) = e.chosen.get_mut(decision.chosen) {
                    *c += 1;
                }
                let sel = ActorSelection {
                    header: header.clone(),
                    chosen: decision.chosen as u32,
                    actor_names: self.actor_names.clone(),
                    probabilities: decision.probabilities.clone(),
                    q_values: decision.q_values.clone(),
                    warmup: decision.warmup,
                    action_clamped: decision.action_clamped || mapped.clamped,
                };
                if let Some(csv) = &mut self.selection_csv {
                    let row = run_logs::SelectionRow {
                        env: e.namespace.clone(),
                        episode: e.episode,
                        step: e.episode_len as u64,
                        chosen: sel.chosen,
                        warmup: u8::from(sel.warmup),
                        probabilities: joined(&sel.probabilities, 4),
                        q_values: joined(&sel.q_values, 3),
                    }
                    .to_line();
                    if let Err(m) = csv.append(&row) {
                        self.warn.warn("selection_csv", &m);
                    }
                }
                if let Err(err) = e.selection.publish(sel) {
                    self.warn.warn(
                        "publish_selection",
                        &format!("{}: cannot publish ActorSelection: {err:?}", e.namespace),
                    );
                }
                true
            }
            Err(err) => {
                self.reject(env, "non_finite_action", &format!("action refused: {err}"));
                self.publish_zero(env, header);
                false
            }
        }
    }

    /// A fault the node cannot recover from (the learner thread is gone, a checkpoint cannot be
    /// written): every environment gets the zero command, nothing more is stored or learned,
    /// and the run ends with an error naming the cause and the last good checkpoint.
    fn fail_safe(&mut self, why: &str) -> anyhow::Error {
        tracing::error!("{why}: zero command on every environment, learning stopped");
        for env in 0..self.envs.len() {
            let header = Header {
                stamp: Time::from_nanos(self.envs[env].newest_stamp.max(0)),
                frame_id: String::new(),
            };
            self.publish_zero(env, &header);
            self.envs[env].awaiting = None;
            self.envs[env].pending = None;
        }
        let last = self
            .checkpoint_dir
            .as_ref()
            .map(|d| checkpoint_file(d))
            .filter(|f| f.exists());
        anyhow::anyhow!(
            "{why}; the robot was sent the zero command and learning stopped; {}",
            match last {
                Some(f) => format!("the last good checkpoint is {}", f.display()),
                None => "no checkpoint had been written".to_string(),
            }
        )
    }

    /// The header a command goes out with: the stamp it answers (lock-step) or the time it was
    /// made (free-running), and for TwistStamped the configured frame.
    fn command_header(&self, header: &Header) -> Header {
        Header {
            stamp: header.stamp,
            frame_id: match self.config.node.command.kind {
                CommandType::TwistStamped => self.config.node.command.frame_id.clone(),
                _ => header.frame_id.clone(),
            },
        }
    }

    fn publish_zero(&mut self, env: usize, header: &Header) {
        let kind = self.config.node.command.kind;
        let header = &self.command_header(header);
        match self.mapping.zero(kind, header) {
            Ok(zero) => {
                let e = &mut self.envs[env];
                if let Some(l) = &mut e.limiter {
                    l.stopped();
                }
                if let Some(l) = &mut e.joint_limiter {
                    l.stopped();
                }
                if let Err(err) = e.command.publish(zero) {
                    tracing::error!("{}: cannot publish the zero command: {err}", e.namespace);
                }
                self.summary.zero_commands += 1;
            }
            Err(err) => tracing::error!("cannot build the zero command: {err}"),
        }
    }

    fn reject_feature(&mut self, env: usize, err: &FeatureError) {
        self.reject(env, err.kind(), &err.to_string());
    }

    fn reject(&mut self, env: usize, kind: &str, message: &str) {
        *self.summary.rejected.entry(kind.to_string()).or_default() += 1;
        let ns = &self.envs[env].namespace;
        self.warn.warn(
            &format!("{env}/{kind}"),
            &format!("{ns}: rejected input ({kind}): {message}; zero command"),
        );
    }

    /// Lock-step watchdog: zero when an environment that had been talking falls silent.
    fn watchdog(&mut self, timeout: Duration) {
        let now = Instant::now();
        for env in 0..self.envs.len() {
            let e = &self.envs[env];
            let Some(last) = e.last_activity else {
                continue;
            };
            if e.stale || e.awaiting.is_some() || now.duration_since(last) < timeout {
                continue;
            }
            let header = Header {
                stamp: Time::from_nanos(e.newest_stamp.max(0)),
                frame_id: String::new(),
            };
            tracing::warn!(
                "{}: no observation for {:.0} ms (watchdog {} ms): zero command",
                e.namespace,
                now.duration_since(last).as_secs_f64() * 1e3,
                timeout.as_millis()
            );
            // The pending transition stays: in lock-step a slow simulator step is not lost
            // data, and the next observation (if it comes) still closes it. The stamp order
            // restarts: a simulator started again counts its stamps from its own clock, which
            // may be behind the simulated time of the one that stopped.
            let e = &mut self.envs[env];
            e.stale = true;
            e.newest_stamp = i64::MIN;
            e.partial.clear();
            self.summary.stale += 1;
            self.publish_zero(env, &header);
        }
    }

    /// Free-running control tick: act on the newest observation of every environment.
    fn control_tick(&mut self, learner: &Learner, timeout: Duration) -> bool {
        let rounds = learner::lock(&learner.stats).update_rounds;
        if self.policy.is_none() || rounds != self.policy_rounds {
            self.policy = Some(learner::lock(&learner.policy).clone());
            self.policy_rounds = rounds;
        }
        let now = Instant::now();
        let header = Header {
            stamp: Time::from_nanos(self.now_ns()),
            frame_id: String::new(),
        };
        let mut done = false;
        for env in 0..self.envs.len() {
            if !self.enabled {
                // Software stop: the zero command on every tick, nothing stored across it.
                self.envs[env].pending = None;
                self.envs[env].feedback.clear();
                self.summary.disabled += 1;
                self.publish_zero(env, &header);
                continue;
            }
            let roles = roles(&self.features);
            let e = &self.envs[env];
            let fresh = roles.iter().all(|r| {
                e.latest
                    .arrived(*r)
                    .is_some_and(|t| now.duration_since(t) < timeout)
            });
            if !fresh {
                if e.last_activity.is_some() {
                    if !e.stale {
                        tracing::warn!(
                            "{}: newest observation older than {} ms: zero command",
                            e.namespace,
                            timeout.as_millis()
                        );
                        self.summary.stale += 1;
                        self.envs[env].stale = true;
                    }
                    self.envs[env].pending = None;
                    self.publish_zero(env, &header);
                }
                continue;
            }
            let parts = self.envs[env].latest.clone();
            let feedback = std::mem::take(&mut self.envs[env].feedback);
            let obs = match self.observation(env, &parts) {
                Ok(obs) => {
                    self.note_positions(env, &parts);
                    obs
                }
                Err(err) => {
                    self.reject_feature(env, &err);
                    self.envs[env].pending = None;
                    self.publish_zero(env, &header);
                    continue;
                }
            };
            // Close the previous tick's transition with the feedback that arrived since.
            if let Some(p) = self.envs[env].pending.take()
                && !feedback.is_empty()
            {
                let reward: f64 = feedback.iter().map(|f| f.reward).sum();
                let ended = feedback.iter().find(|f| f.terminated || f.truncated);
                let reset = feedback.iter().any(|f| f.step == 0);
                if reward.is_finite() {
                    let e = &mut self.envs[env];
                    e.episode_return += reward;
                    e.episode_len += feedback.len();
                    match ended {
                        Some(f) if f.terminated => {
                            done |= self.store(
                                learner,
                                Transition {
                                    next_obs: p.obs.clone(),
                                    obs: p.obs,
                                    action: p.action,
                                    reward: reward as f32,
                                    terminated: true,
                                    truncated: false,
                                },
                                p.decision,
                            );
                        }
                        None if !reset => {
                            done |= self.store(
                                learner,
                                Transition {
                                    obs: p.obs,
                                    action: p.action,
                                    reward: reward as f32,
                                    next_obs: obs.clone(),
                                    terminated: false,
                                    truncated: false,
                                },
                                p.decision,
                            );
                        }
                        _ => {}
                    }
                    if let Some(f) = ended {
                        let f = f.clone();
                        self.end_episode(env, &f, learner);
                    }
                } else {
                    self.reject(env, "non_finite", "step feedback reward is not finite");
                }
            }
            let Some(policy) = &self.policy else {
                continue;
            };
            let result = policy
                .act(&obs, self.act_mode, &mut self.rng)
                .map_err(|e| e.to_string());
            self.answer(env, &header, obs, result);
        }
        done
    }

    /// ROS time: the newest /clock with use_sim_time, the wall clock otherwise.
    fn now_ns(&self) -> i64 {
        match &self.sim_time {
            Some(t) => t.load(std::sync::atomic::Ordering::Relaxed),
            None => io::wall_clock_ns(),
        }
    }

    /// The node's health on /diagnostics ([`diagnostics`]); `failure`: the learner has died.
    fn publish_diagnostics(
        &mut self,
        learner: &Learner,
        publisher: &Publisher<DiagnosticArray>,
        failure: Option<&str>,
    ) {
        let s = learner::lock(&learner.stats).clone();
        let rejected: u64 = self.summary.rejected.values().sum();
        let stale = self.summary.stale;
        let health = diagnostics::Health {
            enabled: self.enabled,
            rejected: (rejected, rejected - self.reported.0.min(rejected)),
            stale: (stale, stale - self.reported.1.min(stale)),
            zero_commands: self.summary.zero_commands,
            limited: self.summary.limited,
            steps: s.steps,
            update_rounds: s.update_rounds,
            learning: s.steps >= s.learning_starts,
            paused: self.learning_paused,
            learner_failure: failure.map(String::from),
        };
        self.reported = (rejected, stale);
        let header = Header {
            stamp: Time::from_nanos(self.now_ns()),
            frame_id: String::new(),
        };
        let report = diagnostics::report(&self.config.node.fully_qualified_name(), header, &health);
        if let Err(err) = publisher.publish(report) {
            self.warn.warn(
                "publish_diagnostics",
                &format!("cannot publish /diagnostics: {err:?}"),
            );
        }
    }

    fn publish_status(&mut self, learner: &Learner, publisher: &Publisher<TrainingStatus>) {
        let s = learner::lock(&learner.stats).clone();
        let after_warmup = s.steps.saturating_sub(s.learning_starts);
        let status = TrainingStatus {
            header: Header {
                stamp: Time::from_nanos(self.now_ns()),
                frame_id: String::new(),
            },
            steps: s.steps,
            episodes: self.summary.episodes,
            actor_names: s.actor_names.clone(),
            updates: s.updates.clone(),
            critic_loss: s.critic_loss.clone(),
            actor_loss: s.actor_loss.clone(),
            alpha: s.alpha.clone(),
            latents_out_of_bound: s.latents_out_of_bound.clone(),
            updates_per_step: if after_warmup == 0 {
                0.0
            } else {
                s.update_rounds as f64 / after_warmup as f64
            },
            success_rate: self.success_rate(),
            episode_return: self.last_return,
            rejected_inputs: self.summary.rejected.values().sum(),
            zero_commands: self.summary.zero_commands,
            stale_inputs: self.summary.stale,
            limited_commands: self.summary.limited,
        };
        tracing::debug!(
            "status: steps {} episodes {} success {:.2} rejected {} zero {}",
            status.steps,
            status.episodes,
            status.success_rate,
            status.rejected_inputs,
            status.zero_commands
        );
        if let Err(err) = publisher.publish(status) {
            self.warn.warn(
                "publish_status",
                &format!("cannot publish TrainingStatus: {err:?}"),
            );
        }
    }
}

/// One log line: how the node acts (training or evaluation) and, while the warm-up lasts, what
/// its commands are.
fn acting_summary(config: &Config, resumed_steps: u64) -> String {
    let a = &config.node.acting;
    let mode = match a.mode {
        ActMode::Explore => "explore (sampled latents, sampled actor)",
        ActMode::Deterministic => "deterministic (mean latents, the most probable actor)",
    };
    let learning = if a.learn { "on" } else { "off (evaluation)" };
    let starts = config.apc.learning_starts;
    let warmup = if resumed_steps >= starts || a.mode == ActMode::Deterministic {
        "none".to_string()
    } else {
        let what = match config.warmup() {
            crate::apc::Warmup::Random => "random (a random actor's base latent: uniform actions)",
            crate::apc::Warmup::Priors => "priors (a random prior's flow: actions as demonstrated)",
            crate::apc::Warmup::Zero => "zero (holds still)",
            crate::apc::Warmup::Policy => "policy (the untrained actors)",
        };
        format!("{what} for the first {} steps", starts - resumed_steps)
    };
    format!("acting: {mode}; learning {learning}; warm-up: {warmup}")
}

#[cfg(test)]
mod tests {
    use super::EpisodeCsv;

    #[test]
    fn a_csv_row_that_cannot_be_written_is_a_message_naming_the_file() {
        let path = std::path::PathBuf::from("/dev/full");
        let Ok(file) = std::fs::OpenOptions::new().append(true).open(&path) else {
            return; // no /dev/full on this system
        };
        let mut csv = EpisodeCsv { file, path };
        let err = csv.append("a,b\n").unwrap_err();
        assert!(
            err.contains("/dev/full") && err.contains("cannot write"),
            "{err}"
        );
        // And opening one there fails with the same naming, never a panic.
        let err = EpisodeCsv::open(std::path::Path::new("/dev/full"), "h").err();
        assert!(err.is_some());
    }
}
