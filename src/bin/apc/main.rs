//! `apc`: the apc_rl command line.
//!
//! `apc run` is the ROS 2 node; `apc check` checks configs; `apc sim` trains on the built-in
//! point-mass task without ROS; `apc bench` prints benchmark figures.

use anyhow::{Context, Result, bail};
use apc_rl::config::Config;
use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "apc", version, about = "Adaptive Policy Composition for ROS 2 robots", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

mod args;
mod bags;
mod bench;
mod demo;
mod experiment;
mod learn;
mod lifecycle;
mod node;
mod samples;
mod sim;

#[derive(Subcommand)]
enum BagCommand {
    /// Topics, types, counts and duration of a rosbag2 directory; with --config, what the
    /// demonstration alignment would keep for that task.
    Info {
        /// The bag directory (metadata.yaml + .mcap or .db3).
        dir: PathBuf,
        /// Task config whose features and command topic to align.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Oldest observation (ms before a command) that still counts as current.
        #[arg(long, default_value_t = 50.0)]
        tolerance_ms: f64,
    },
}

#[derive(Subcommand)]
enum PriorCommand {
    /// Print N actions a ~ T(z; s), z ~ N(0, base variance), one CSV row each.
    Sample {
        /// The prior directory (prior.yaml + weights.bpk).
        #[arg(long)]
        prior: PathBuf,
        /// The state, comma-separated (obs_dim values).
        #[arg(long, allow_hyphen_values = true)]
        state: String,
        /// How many samples.
        #[arg(short, long, default_value_t = 10)]
        n: usize,
        /// Seed of the latent draws.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Print the latent z = T~(a; s) of an action and its log-likelihood log p(a | s).
    Encode {
        /// The prior directory.
        #[arg(long)]
        prior: PathBuf,
        /// The state, comma-separated.
        #[arg(long, allow_hyphen_values = true)]
        state: String,
        /// The action, comma-separated.
        #[arg(long, allow_hyphen_values = true)]
        action: String,
    },
}

#[derive(Subcommand)]
enum Command {
    /// The demo: pre-train (or reuse) a prior from a shipped bag, start the simulator bridge in
    /// lock-step, train APC through ROS 2 for a time budget with a progress bar, and write a run
    /// folder (config, checkpoint, episodes.csv, selection.csv, PNG plots).
    ///
    /// Default: PointMaze with goal top_left and the prior of the bottom_right demonstrations
    /// (a misaligned prior), 10 minutes.
    Demo(demo::DemoOptions),
    /// Run one of the paper's experiments as a suite of runs through the bridge and the node,
    /// and write results.csv, results.md and bar charts.
    ///
    /// Suites: misaligned (PointMaze, prior from bottom_right, goals top_left / top_right /
    /// bottom_left; APC, SAC, PARROT, IL, QFilter), aligned (each goal with its own prior),
    /// suboptimal (CarRacing with the sub-optimal driver's bag), ablation (CarRacing: arbitrator
    /// vs learned selector, reward sharing off), kitchen (microwave with each task's prior),
    /// tiny (two short runs, a check of the runner).
    Experiment(experiment::ExperimentOptions),
    /// Start the processes a launch file describes (bridges, the node, a recorder); stop them
    /// all on Ctrl-C, when one fails, or when one marked `until_exit` finishes.
    Launch(LaunchArgs),
    /// Inspect rosbag2 bags.
    Bag {
        #[command(subcommand)]
        what: BagCommand,
    },
    /// Fit flow priors on demonstration bags: one per bag (OUT/<bag name>/), or one on all of
    /// them with --joint (or a single bag) in OUT. Prints loss and held-out NLL per epoch.
    Pretrain(bags::PretrainArgs),
    /// Look inside a pre-trained prior.
    Prior {
        #[command(subcommand)]
        what: PriorCommand,
    },
    /// Record the topics a config's node reads and writes into a rosbag2 directory (MCAP,
    /// metadata version 8), until Ctrl-C or --duration.
    Record(node::RecordArgs),
    /// Run the ROS 2 node: subscribe to the robot's topics, act with APC, publish commands,
    /// learn online, checkpoint.
    ///
    /// Topics, features, command type, control mode (lockstep for simulation, free_running for
    /// hardware) and safety limits come from the config's `node:` section. Logs go to stderr
    /// (RUST_LOG=debug for more); the DDS domain is ROS_DOMAIN_ID (default 0).
    ///
    /// ROS 2 arguments follow the others, as launch_ros passes them: `--ros-args -r __ns:=/robot1
    /// -r __node:=apc -r cmd_vel:=/base/cmd_vel -p apc.eta:=0.5 --params-file params.yaml
    /// --log-level debug [--]`. A parameter is a config value under its dotted key; the result
    /// is validated like the config file (docs/ROS.md).
    Run(node::RunArgs),
    /// The learner for robots in remote mode (`apc run --learner remote`), in a process of its
    /// own, on this machine or another: it takes every robot's steps over DDS (each stored
    /// once), runs the update rounds, publishes policy snapshots and a heartbeat, and writes
    /// checkpoints with the replay memory and what it holds of each robot (docs/FLEET.md).
    Learn(learn::LearnArgs),
    /// A managed node's lifecycle (`node.lifecycle: true`): its state, or a transition
    /// (configure, activate, deactivate, cleanup, shutdown), as `ros2 lifecycle get|set` does.
    Lifecycle {
        #[command(subcommand)]
        what: lifecycle::LifecycleCommand,
    },
    /// Check configuration files: parse, reject unknown keys, range-check every value.
    Check(CheckArgs),
    /// Train on the built-in point-mass task (pure Rust, no ROS): a quick look at the learning core.
    ///
    /// The task is a 2-D point mass pushed towards a goal (observation x, y, vx, vy; action a
    /// force). Priors for APC / PARROT are fitted on a scripted expert's demonstrations, either
    /// for the task's own goal (aligned) or for the opposite corner (misaligned).
    Sim(sim::SimArgs),
    /// Benchmarks of the learning core; they print figures, they assert nothing.
    Bench {
        #[command(subcommand)]
        what: bench::Bench,
    },
}

/// Logs to stderr: `RUST_LOG` when set, else `default`.
fn logging(default: &str) {
    logging_to(default, true);
}

/// Logs through `tracing`: to stderr when `stderr`, and to /rosout once `apc run`'s node is up
/// (`apc_rl::ros::rosout`).
pub fn logging_to(default: &str, stderr: bool) {
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::registry()
        .with(filter)
        .with(stderr.then(|| tracing_subscriber::fmt::layer().with_writer(std::io::stderr)))
        .with(apc_rl::ros::rosout::layer())
        .try_init();
}

/// Info-level logs, DDS internals quiet.
pub fn init_logging() {
    logging(
        "info,rustdds=warn,rustdds::dds::pubsub=off,ros2_client=warn,ros2_client::distributions=error",
    );
}

/// Warnings only, so the demo's progress bar stays readable.
fn init_logging_quiet() {
    logging("warn,rustdds=error,rustdds::dds::pubsub=off,ros2_client=error");
}

/// The async runtime of the ROS commands (tokio's default: one worker per core).
pub fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

fn main() {
    // ROS 2's own arguments (`--ros-args ... [--]`, e.g. from launch_ros) are taken out before
    // clap sees the rest; only `apc run` accepts them.
    let (args, ros) = apc_rl::ros::args::split(std::env::args().collect());
    let cli = Cli::parse_from(args);
    // Every command but the node learns, or may: an update round's buffers stay mapped for the
    // next round. The node decides when it starts its learner (a robot whose learner is
    // remote keeps the allocator's defaults). Logging is not up yet: said on stderr.
    if !matches!(cli.command, Command::Run(_)) && !apc_core::memory::keep_freed_memory() {
        eprintln!(
            "warning: the allocator refused its thresholds: every update round faults its buffers in again"
        );
    }
    let result = apc_rl::ros::args::RosArgs::parse(&ros)
        .map_err(anyhow::Error::from)
        .and_then(|ros_args| {
            if !ros.is_empty() && !matches!(cli.command, Command::Run(_)) {
                bail!("--ros-args: only `apc run` (the ROS 2 node) takes ROS arguments");
            }
            run(cli, &ros_args)
        });
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli, ros_args: &apc_rl::ros::args::RosArgs) -> Result<()> {
    match cli.command {
        Command::Demo(options) => {
            init_logging_quiet();
            demo::demo(&options).map(|_| ())
        }
        Command::Experiment(options) => {
            init_logging_quiet();
            experiment::experiment(&options).map(|_| ())
        }
        Command::Launch(LaunchArgs { file }) => {
            let f = apc_rl::launch::LaunchFile::load(&file)?;
            let runtime = runtime()?;
            let out = runtime.block_on(apc_rl::launch::launch(&f, async {
                let _ = tokio::signal::ctrl_c().await;
            }))?;
            println!("{}", out.reason);
            Ok(())
        }
        Command::Bag {
            what:
                BagCommand::Info {
                    dir,
                    config,
                    tolerance_ms,
                },
        } => bags::info(&dir, config.as_deref(), tolerance_ms),
        Command::Pretrain(args) => bags::pretrain(&args),
        Command::Prior {
            what:
                PriorCommand::Sample {
                    prior,
                    state,
                    n,
                    seed,
                },
        } => bags::sample(&prior, &state, n, seed),
        Command::Prior {
            what:
                PriorCommand::Encode {
                    prior,
                    state,
                    action,
                },
        } => bags::encode(&prior, &state, &action),
        Command::Record(args) => node::record(args),
        Command::Run(args) => node::run_node(args, ros_args),
        Command::Learn(args) => learn::learn(args),
        Command::Lifecycle { what } => lifecycle::lifecycle(what),
        Command::Check(args) => check(&args),
        Command::Sim(args) => sim::sim(args),
        Command::Bench { what } => bench::run(what),
    }
}

/// `apc check`'s options.
#[derive(clap::Args)]
struct CheckArgs {
    /// YAML files to check.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Also print each resolved config (defaults filled in).
    #[arg(long)]
    show: bool,
    /// Print the key reference of docs/CONFIG.md instead: every key as src/config/keys.rs
    /// declares it (range, settable, meaning) with its default and the files' values where
    /// they differ from it.
    #[arg(long)]
    keys: bool,
}

/// Checks config files: each parsed, range-checked and its features resolved.
fn check(args: &CheckArgs) -> Result<()> {
    if args.keys {
        let mut configs = Vec::new();
        let mut task = None;
        for f in &args.files {
            let c = Config::load(f)?;
            task.get_or_insert_with(|| c.task.clone());
            let name = f.file_stem().map(|s| s.to_string_lossy().into_owned());
            configs.push((name.unwrap_or_default(), serde_json::to_value(&c)?));
        }
        let defaults = task.map(Config::defaults_for).map(serde_json::to_value);
        let defaults = defaults.transpose()?.unwrap_or_default();
        print!("{}", apc_rl::config::keys::markdown(&defaults, &configs));
        return Ok(());
    }
    let mut failed = 0;
    for f in &args.files {
        // The features too: their robot description and their width.
        let checked = Config::load(f).map_err(|e| e.to_string()).and_then(|c| {
            apc_rl::task_features::TaskFeatures::from_config(&c)
                .map(|features| (c, features))
                .map_err(|e| format!("{}: {e}", f.display()))
        });
        match checked {
            Ok((c, features)) => {
                println!(
                    "{}: ok (task {}, obs {} from {}, action {}, method {:?}, {} prior(s))",
                    f.display(),
                    c.task.name,
                    c.task.obs_dim,
                    features
                        .inputs
                        .iter()
                        .map(|i| i.name.as_str())
                        .collect::<Vec<_>>()
                        .join(" + "),
                    c.task.action_dim,
                    c.apc.method,
                    c.apc.priors.len()
                );
                if args.show {
                    println!("{}", c.to_yaml());
                }
            }
            Err(e) => {
                eprintln!("{e}");
                failed += 1;
            }
        }
    }
    if failed > 0 {
        bail!(
            "{failed} of {} config file(s) are invalid",
            args.files.len()
        );
    }
    Ok(())
}

/// `apc launch`'s options.
#[derive(clap::Args)]
struct LaunchArgs {
    /// The launch file (YAML: env, grace_s, processes: [{name, cmd, env, cwd, delay_s, until_exit}]).
    file: PathBuf,
}
