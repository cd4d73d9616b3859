//! The ROS 2 commands: `apc run` (the node) and `apc record`.

use anyhow::Result;
use apc_rl::config::Config;
use std::path::PathBuf;

/// `apc run`'s options.
#[derive(clap::Args)]
pub struct RunArgs {
    /// Task config with a `node:` section.
    #[arg(long)]
    config: PathBuf,
    /// Resume from the checkpoint in this directory (DIR/agent.ckpt) and keep
    /// checkpointing there.
    #[arg(long, value_name = "DIR")]
    resume: Option<PathBuf>,
    /// Write checkpoints to DIR/agent.ckpt (overrides node.checkpoint.dir).
    #[arg(long, value_name = "DIR")]
    checkpoint_dir: Option<PathBuf>,
    /// Stop after this many environment steps (default: run until Ctrl-C).
    #[arg(long)]
    steps: Option<u64>,
    /// Append one row per finished episode to this CSV file.
    #[arg(long, value_name = "FILE")]
    episodes_csv: Option<PathBuf>,
    /// Append one row per window of 5,000 decisions to this CSV file: per actor the share
    /// chosen, the mean Q at the decisions and the gap, the reward-shared latents outside the
    /// bound and their mean |z|, the clamped actions, mean log pi (docs/RUNNING.md).
    #[arg(long, value_name = "FILE")]
    windows_csv: Option<PathBuf>,
    /// Append one row per --health-period to this CSV file: resident memory, the control
    /// latency's p50 / p99 / max over the period, the longest gap between two commands and the
    /// gaps over the watchdog, steps, update rounds, commands (docs/NODE.md, "Health log").
    #[arg(long, value_name = "FILE")]
    health_csv: Option<PathBuf>,
    /// Seconds between --health-csv rows.
    #[arg(long, value_name = "SECONDS", default_value_t = 60.0)]
    health_period: f64,
    /// Write what the run did (steps, episodes, rejections, zero commands, limits, the
    /// checkpoint, latencies) to FILE as JSON when it ends.
    #[arg(long, value_name = "FILE")]
    summary: Option<PathBuf>,
    /// Show a progress bar.
    #[arg(long)]
    progress: bool,
    /// Where the agent learns (overrides node.learner): `local`, on this node's learner
    /// thread, or `remote`, in an `apc learn` process that this node sends its steps to and
    /// takes policy snapshots from (docs/FLEET.md).
    #[arg(long, value_enum)]
    learner: Option<Learner>,
}

/// `--learner`.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum Learner {
    Local,
    Remote,
}

pub fn run_node(args: RunArgs, ros_args: &apc_rl::ros::args::RosArgs) -> Result<()> {
    let RunArgs {
        config: config_path,
        resume,
        checkpoint_dir,
        steps,
        episodes_csv,
        windows_csv,
        health_csv,
        health_period,
        summary: summary_json,
        progress,
        learner,
    } = args;
    let mut config = Config::load(&config_path)?;
    match learner {
        Some(Learner::Local) => config.node.learner = apc_rl::config::node::LearnerPlace::Local,
        Some(Learner::Remote) => config.node.learner = apc_rl::config::node::LearnerPlace::Remote,
        None => {}
    }
    // The ROS arguments apply before anything starts; a bad one is an error naming it.
    let applied = ros_args.apply(&mut config)?;
    let stderr = ros_args.stdout_logs != Some(false); // --disable-stdout-logs: /rosout only
    match ros_args.log_filter(&config.node.name) {
        Some(level) => crate::logging_to(
            &format!(
                "{level},rustdds=warn,rustdds::dds::pubsub=off,ros2_client=warn,ros2_client::distributions=error"
            ),
            stderr,
        ),
        None => crate::logging_to(
            "info,rustdds=warn,rustdds::dds::pubsub=off,ros2_client=warn,ros2_client::distributions=error",
            stderr,
        ),
    }
    for line in &applied {
        tracing::info!("--ros-args: {line}");
    }
    let mut options = apc_rl::ros::RunOptions::new(config);
    options.domain_id = apc_rl::ros::domain_from_env()?.unwrap_or(0);
    options.enclave = apc_rl::ros::security::SecuritySettings::from_env()
        .resolve(ros_args.enclave.as_deref())
        .map_err(anyhow::Error::msg)?;
    options.resume = resume;
    options.checkpoint_dir = checkpoint_dir;
    options.max_steps = steps;
    options.episodes_csv = episodes_csv;
    options.windows_csv = windows_csv;
    if !(health_period.is_finite() && health_period >= 0.1) {
        anyhow::bail!("--health-period {health_period}: at least 0.1 seconds");
    }
    options.health_csv = health_csv;
    options.health_period = std::time::Duration::from_secs_f64(health_period);
    options.progress = progress;
    let runtime = crate::runtime()?;
    let summary = runtime.block_on(apc_rl::ros::run(options, async {
        let _ = tokio::signal::ctrl_c().await;
    }))?;
    if let Some(path) = &summary_json {
        summary.write(path)?;
    }
    println!(
        "steps {} (this run {}), episodes {}, commands {}, zero commands {}, rejected {:?}, stale {}, stopped (~/enable) {}, limited {}{}",
        summary.agent_steps,
        summary.transitions,
        summary.episodes,
        summary.commands,
        summary.zero_commands,
        summary.rejected,
        summary.stale,
        summary.disabled,
        summary.limited,
        summary
            .checkpoint
            .map(|p| format!(", checkpoint {}", p.display()))
            .unwrap_or_default()
    );
    if let Some(rate) = summary.learning_steps_per_s {
        println!(
            "learning: {rate:.1} env steps/s{}",
            summary
                .update_round_ms
                .map(|ms| format!(", update rounds {ms:.2} ms each"))
                .unwrap_or_default()
        );
    }
    if let Some(total) = summary.latency.total {
        println!("observation -> command (node): {total}");
        let l = &summary.latency;
        let parts = [
            ("observation to the act request", l.request),
            ("waiting for the learner", l.learner_wait),
            ("acting", l.act),
            ("the reply to the command", l.reply),
        ];
        for (what, report) in parts {
            if let Some(r) = report {
                println!("  {what}: {r}");
            }
        }
    }
    if let Some(tick) = summary.latency.tick {
        println!("control tick -> command (node, free-running): {tick}");
    }
    runtime.shutdown_timeout(std::time::Duration::from_secs(1));
    Ok(())
}

/// `apc record`'s options.
#[derive(clap::Args)]
pub struct RecordArgs {
    /// Task config (its node: section names the topics).
    #[arg(long)]
    config: PathBuf,
    /// The bag directory to create.
    #[arg(long)]
    out: PathBuf,
    /// Stop after this many seconds.
    #[arg(long)]
    duration: Option<f64>,
}

/// Records the topics a config's node reads and writes (`apc record`).
pub fn record(args: RecordArgs) -> Result<()> {
    crate::init_logging();
    let config = Config::load(&args.config)?;
    // DDS Security as `apc run` takes it (the enclave from ROS_SECURITY_ENCLAVE_OVERRIDE, else
    // `/`), so a secured robot's topics can be recorded.
    let enclave = apc_rl::ros::security::SecuritySettings::from_env()
        .resolve(None)
        .map_err(anyhow::Error::msg)?;
    let runtime = crate::runtime()?;
    let summary = runtime.block_on(apc_rl::ros::record::record(
        &config,
        &args.out,
        args.duration.map(std::time::Duration::from_secs_f64),
        apc_rl::ros::domain_from_env()?.unwrap_or(0),
        enclave.as_ref(),
        async {
            let _ = tokio::signal::ctrl_c().await;
        },
    ))?;
    for (topic, n) in &summary.counts {
        println!("{topic}: {n}");
    }
    println!("{}", args.out.display());
    runtime.shutdown_timeout(std::time::Duration::from_secs(1));
    Ok(())
}
