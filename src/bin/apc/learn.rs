//! `apc learn`: the learner for robots that act in remote mode (`apc run --learner remote`),
//! in a process of its own, on this machine or another (docs/FLEET.md).

use anyhow::Result;
use apc_rl::config::Config;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// `apc learn`'s options.
#[derive(clap::Args)]
pub struct LearnArgs {
    /// The run file: the same as the robots' (the agent spec and priors must agree; its
    /// `node.remote` section names this learner and its topics).
    #[arg(long)]
    config: PathBuf,
    /// Write checkpoints (with the replay memory and robots.json, what each robot's steps it
    /// holds) to DIR/agent.ckpt.
    #[arg(long, value_name = "DIR")]
    checkpoint_dir: PathBuf,
    /// Resume from DIR/agent.ckpt, its replay memory and robots.json.
    #[arg(long, value_name = "DIR")]
    resume: Option<PathBuf>,
    /// Stop once this many steps are stored (default: run until Ctrl-C or SIGTERM).
    #[arg(long)]
    steps: Option<u64>,
    /// Write what the learner did (per robot: steps received, stored, dropped as duplicates,
    /// missing; snapshots and their size) to FILE as JSON when it ends.
    #[arg(long, value_name = "FILE")]
    summary: Option<PathBuf>,
    /// The SROS2 enclave (else ROS_SECURITY_ENCLAVE_OVERRIDE and the ROS_SECURITY_* variables).
    #[arg(long)]
    enclave: Option<String>,
    /// Append a row of health to FILE (CSV) every `--health-period` seconds: steps stored,
    /// update rounds, snapshots, steps that met a full inbox, resident memory and the
    /// allocator's bytes in use and free (bench/soak.sh reads it).
    #[arg(long, value_name = "FILE")]
    health_csv: Option<PathBuf>,
    /// The health log's period in seconds (at least 0.1).
    #[arg(
        long,
        value_name = "S",
        default_value_t = 60.0,
        requires = "health_csv"
    )]
    health_period: f64,
    /// Steps the learner holds between the wire and its store at most (tests make it small).
    #[arg(long, hide = true, default_value_t = apc_rl::ros::fleet::learner::INBOX_LIMIT)]
    inbox_limit: usize,
}

pub fn learn(args: LearnArgs) -> Result<()> {
    crate::logging_to(
        "info,rustdds=warn,rustdds::dds::pubsub=off,ros2_client=warn,ros2_client::distributions=error",
        true,
    );
    if !(args.health_period.is_finite() && args.health_period >= 0.1) {
        anyhow::bail!(
            "--health-period must be at least 0.1 s, got {}",
            args.health_period
        );
    }
    let config = Config::load(&args.config)?;
    let stop = Arc::new(AtomicBool::new(false));
    // Ctrl-C or SIGTERM: the learner finishes its step, checkpoints and stops.
    let flag = stop.clone();
    let signals = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    std::thread::spawn(move || {
        signals.block_on(async {
            use tokio::signal::unix::{SignalKind, signal};
            let Ok(mut term) = signal(SignalKind::terminate()) else {
                return;
            };
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
            flag.store(true, Ordering::Relaxed);
        });
    });
    let options = apc_rl::ros::fleet::learner::LearnOptions {
        config,
        checkpoint_dir: args.checkpoint_dir,
        resume: args.resume,
        domain_id: apc_rl::ros::domain_from_env()?.unwrap_or(0),
        enclave: apc_rl::ros::security::SecuritySettings::from_env()
            .resolve(args.enclave.as_deref())
            .map_err(anyhow::Error::msg)?,
        max_steps: args.steps,
        inbox_limit: args.inbox_limit,
        health: args
            .health_csv
            .map(|p| (p, Duration::from_secs_f64(args.health_period))),
    };
    let summary = apc_rl::ros::fleet::learner::learn(options, stop.clone())?;
    if let Some(path) = &args.summary {
        std::fs::write(path, serde_json::to_vec_pretty(&summary)?)?;
    }
    println!(
        "steps {}, update rounds {}, snapshots {} ({} bytes in {} chunks), refused {}{}",
        summary.steps,
        summary.update_rounds,
        summary.snapshots,
        summary.snapshot_bytes,
        summary.snapshot_chunks,
        summary.refused,
        if stop.load(Ordering::Relaxed) {
            " (stopped by a signal)"
        } else {
            ""
        }
    );
    if summary.inbox_full > 0 {
        println!(
            "steps that came while the inbox was full ({}): {} (sent again by their robots)",
            args.inbox_limit, summary.inbox_full
        );
    }
    for (id, r) in &summary.robots.robots {
        println!(
            "robot {id}: received {}, stored {}, duplicates {}, missing {}",
            r.received, r.stored, r.duplicates, r.missing
        );
    }
    Ok(())
}
