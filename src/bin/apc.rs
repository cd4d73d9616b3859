//! `apc`: the apc_rl command line.
//!
//! `apc run` is the ROS 2 node; `apc check` checks configs; `apc sim` trains on the built-in
//! point-mass task without ROS; `apc bench` prints benchmark figures.

use anyhow::{Context, Result, bail};
use apc_rl::apc::{Agent, EpisodeRecord, Method, evaluate, train};
use apc_rl::config::Config;
use apc_rl::env::{PointMass, PointMassConfig};
use apc_rl::flow::{RealNvp, fit};
use apc_rl::rng::stream;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Parser)]
#[command(name = "apc", version, about = "Adaptive Policy Composition for ROS 2 robots", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[path = "apc/bags.rs"]
mod bags;
#[path = "apc/bench.rs"]
mod bench;
#[path = "apc/demo.rs"]
mod demo;
#[path = "apc/experiment.rs"]
mod experiment;
#[path = "apc/samples.rs"]
mod samples;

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
    Launch {
        /// The launch file (YAML: env, grace_s, processes: [{name, cmd, env, cwd, delay_s, until_exit}]).
        file: PathBuf,
    },
    /// Inspect rosbag2 bags.
    Bag {
        #[command(subcommand)]
        what: BagCommand,
    },
    /// Fit flow priors on demonstration bags: one per bag (OUT/<bag name>/), or one on all of
    /// them with --joint (or a single bag) in OUT. Prints loss and held-out NLL per epoch.
    Pretrain {
        /// Demonstration bag directories.
        #[arg(long, required = true)]
        bag: Vec<PathBuf>,
        /// Task config (features, command topic, flow settings).
        #[arg(long)]
        config: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Fit one prior on all bags together.
        #[arg(long)]
        joint: bool,
        /// Override flow.epochs (exactly that many: flow.min_steps is then not applied).
        #[arg(long)]
        epochs: Option<usize>,
        /// Override flow.patience (early stop after N epochs without a better held-out NLL).
        #[arg(long)]
        patience: Option<usize>,
        /// Oldest observation (ms before a command) that still counts as current.
        #[arg(long, default_value_t = 50.0)]
        tolerance_ms: f64,
    },
    /// Look inside a pre-trained prior.
    Prior {
        #[command(subcommand)]
        what: PriorCommand,
    },
    /// Record the topics a config's node reads and writes into a rosbag2 directory (MCAP,
    /// metadata version 8), until Ctrl-C or --duration.
    Record {
        /// Task config (its node: section names the topics).
        #[arg(long)]
        config: PathBuf,
        /// The bag directory to create.
        #[arg(long)]
        out: PathBuf,
        /// Stop after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
    },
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
    Run(RunArgs),
    /// Check configuration files: parse, reject unknown keys, range-check every value.
    Check {
        /// YAML files to check.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Also print each resolved config (defaults filled in).
        #[arg(long)]
        show: bool,
    },
    /// Train on the built-in point-mass task (pure Rust, no ROS): a quick look at the learning core.
    ///
    /// The task is a 2-D point mass pushed towards a goal (observation x, y, vx, vy; action a
    /// force). Priors for APC / PARROT are fitted on a scripted expert's demonstrations, either
    /// for the task's own goal (aligned) or for the opposite corner (misaligned).
    Sim {
        /// Task config (its sac, flow and apc sections are used; obs 4 / action 2).
        #[arg(long, default_value = "config/pointmaze.yaml")]
        config: PathBuf,
        /// Environment steps to train for.
        #[arg(long, default_value_t = 5000)]
        steps: u64,
        /// Override the config's method (apc, sac, parrot, il, qfilter).
        #[arg(long)]
        method: Option<String>,
        /// Which expert the prior (and IL demonstrations) come from.
        #[arg(long, default_value = "aligned", value_parser = ["aligned", "misaligned"])]
        prior: String,
        /// Override network widths for speed, e.g. 64,64 (the paper's are 512,256).
        #[arg(long, value_delimiter = ',')]
        hidden: Option<Vec<usize>>,
        /// Override the seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Folder for episodes.csv, config.yaml and agent.ckpt.
        #[arg(long)]
        out: Option<PathBuf>,
    },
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
fn logging_to(default: &str, stderr: bool) {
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
fn init_logging() {
    logging(
        "info,rustdds=warn,rustdds::dds::pubsub=off,ros2_client=warn,ros2_client::distributions=error",
    );
}

/// Warnings only, so the demo's progress bar stays readable.
fn init_logging_quiet() {
    logging("warn,rustdds=error,rustdds::dds::pubsub=off,ros2_client=error");
}

/// The async runtime of the ROS commands: two workers (the machine has two cores).
pub fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

/// `apc run`'s options.
#[derive(clap::Args)]
struct RunArgs {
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
    /// Write what the run did (steps, episodes, rejections, zero commands, limits, the
    /// checkpoint, latencies) to FILE as JSON when it ends.
    #[arg(long, value_name = "FILE")]
    summary: Option<PathBuf>,
    /// Show a progress bar.
    #[arg(long)]
    progress: bool,
}

fn run_node(args: RunArgs, ros_args: &apc_rl::ros::args::RosArgs) -> Result<()> {
    let RunArgs {
        config: config_path,
        resume,
        checkpoint_dir,
        steps,
        episodes_csv,
        summary: summary_json,
        progress,
    } = args;
    let mut config = Config::load(&config_path)?;
    // The ROS arguments apply before anything starts; a bad one is an error naming it.
    let applied = ros_args.apply(&mut config)?;
    let stderr = ros_args.stdout_logs != Some(false); // --disable-stdout-logs: /rosout only
    match ros_args.log_filter(&config.node.name) {
        Some(level) => logging_to(
            &format!(
                "{level},rustdds=warn,rustdds::dds::pubsub=off,ros2_client=warn,ros2_client::distributions=error"
            ),
            stderr,
        ),
        None => logging_to(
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
    options.progress = progress;
    let runtime = runtime()?;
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
    if let Some(total) = summary.latency.total {
        println!("observation -> command (node): {total}");
        if let (Some(wait), Some(act)) = (summary.latency.learner_wait, summary.latency.act) {
            println!("  waiting for the learner: {wait}\n  acting: {act}");
        }
    }
    runtime.shutdown_timeout(std::time::Duration::from_secs(1));
    Ok(())
}

fn main() {
    // ROS 2's own arguments (`--ros-args ... [--]`, e.g. from launch_ros) are taken out before
    // clap sees the rest; only `apc run` accepts them.
    let (args, ros) = apc_rl::ros::args::split(std::env::args().collect());
    let cli = Cli::parse_from(args);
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
        Command::Launch { file } => {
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
        Command::Pretrain {
            bag,
            config,
            out,
            joint,
            epochs,
            patience,
            tolerance_ms,
        } => bags::pretrain(&bag, &config, &out, joint, epochs, patience, tolerance_ms),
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
        Command::Record {
            config,
            out,
            duration,
        } => {
            init_logging();
            let config = Config::load(&config)?;
            // DDS Security as `apc run` takes it (the enclave from ROS_SECURITY_ENCLAVE_OVERRIDE,
            // else `/`), so a secured robot's topics can be recorded.
            let enclave = apc_rl::ros::security::SecuritySettings::from_env()
                .resolve(None)
                .map_err(anyhow::Error::msg)?;
            let runtime = runtime()?;
            let summary = runtime.block_on(apc_rl::ros::record::record(
                &config,
                &out,
                duration.map(std::time::Duration::from_secs_f64),
                apc_rl::ros::domain_from_env()?.unwrap_or(0),
                enclave.as_ref(),
                async {
                    let _ = tokio::signal::ctrl_c().await;
                },
            ))?;
            for (topic, n) in &summary.counts {
                println!("{topic}: {n}");
            }
            println!("{}", out.display());
            runtime.shutdown_timeout(std::time::Duration::from_secs(1));
            Ok(())
        }
        Command::Run(args) => run_node(args, ros_args),
        Command::Check { files, show } => {
            let mut failed = 0;
            for f in &files {
                // The features too: their robot description and their width.
                let checked = Config::load(f).map_err(|e| e.to_string()).and_then(|c| {
                    apc_rl::feature_config::TaskFeatures::from_config(&c)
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
                        if show {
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
                bail!("{failed} of {} config file(s) are invalid", files.len());
            }
            Ok(())
        }
        Command::Sim {
            config,
            steps,
            method,
            prior,
            hidden,
            seed,
            out,
        } => sim(config, steps, method, &prior, hidden, seed, out),
        Command::Bench { what } => bench::run(what),
    }
}

fn parse_method(s: &str) -> Result<Method> {
    serde_yaml::from_str(s)
        .with_context(|| format!("unknown method `{s}` (apc, sac, parrot, il, qfilter)"))
}

fn sim(
    config_path: PathBuf,
    steps: u64,
    method: Option<String>,
    prior_kind: &str,
    hidden: Option<Vec<usize>>,
    seed: Option<u64>,
    out: Option<PathBuf>,
) -> Result<()> {
    let mut config = Config::load(&config_path)?;
    if let Some(m) = method {
        config.apc.method = parse_method(&m)?;
    }
    if let Some(h) = hidden {
        config.sac.actor_hidden = h.clone();
        config.sac.critic_hidden = h;
    }
    if let Some(s) = seed {
        config.seed = s;
    }
    if config.task.obs_dim != 4 || config.task.action_dim != 2 {
        bail!(
            "{}: the point-mass task needs obs_dim 4 and action_dim 2",
            config_path.display()
        );
    }
    config.validate(&config_path.display().to_string())?;
    let device = config.backend.device()?;
    let task = PointMassConfig {
        max_steps: config.task.max_episode_steps.min(200),
        ..PointMassConfig::default()
    };
    let expert_task = match prior_kind {
        "misaligned" => PointMassConfig {
            goal: [-task.goal[0], -task.goal[1]],
            ..task.clone()
        },
        _ => task.clone(),
    };
    eprintln!(
        "apc sim: method {:?}, {steps} steps, seed {}, backend {:?}",
        config.apc.method, config.seed, config.backend
    );
    eprintln!("resolved config:\n{}", config.to_yaml());

    let needs_prior = matches!(config.apc.method, Method::Apc | Method::Parrot);
    let needs_demos = matches!(config.apc.method, Method::Il | Method::Qfilter);
    let demos = PointMass::expert_demonstrations(&expert_task, 30, config.seed);
    let mut priors: Vec<(String, RealNvp)> = Vec::new();
    if needs_prior {
        let bar = ProgressBar::new(config.flow.epochs as u64);
        bar.set_style(ProgressStyle::with_template(
            "fitting {prefix} prior [{bar:30}] {pos}/{len} epochs  {msg}",
        )?);
        bar.set_prefix(prior_kind.to_string());
        let (flow, report) = fit(
            &config.flow,
            &demos,
            &device,
            &mut stream(config.seed, "fit"),
            |e| {
                bar.set_message(format!(
                    "loss {:.3}  held-out NLL {:.3}",
                    e.train_loss,
                    e.heldout_nll.unwrap_or(f64::NAN)
                ));
                bar.inc(1);
            },
        )?;
        bar.finish();
        eprintln!(
            "prior: {} pairs ({} held out), held-out NLL {:.3} -> {:.3} (best epoch {})",
            report.train_len + report.heldout_len,
            report.heldout_len,
            report.initial_heldout_nll.unwrap_or(f64::NAN),
            report.best_heldout_nll().unwrap_or(f64::NAN),
            report.best_epoch
        );
        priors.push((prior_kind.to_string(), flow));
    }
    let mut agent = Agent::new(
        config.apc.clone(),
        config.sac.clone(),
        4,
        2,
        config.task.action_bound,
        priors,
        needs_demos.then_some(demos),
        &device,
        config.seed,
    )?;
    let mut env = PointMass::new(task, stream(config.seed, "env"));
    let names = agent.actor_names();
    let bar = ProgressBar::new(steps);
    bar.set_style(ProgressStyle::with_template(
        "[{elapsed_precise}] [{bar:30}] {pos}/{len} steps {per_sec}  {msg}",
    )?);
    let start = Instant::now();
    let mut recent: std::collections::VecDeque<bool> = Default::default();
    // The node's episodes.csv format (one format, one name), env `sim`.
    let mut csv = format!("{}\n", apc_rl::ros::run_logs::EPISODES_HEADER);
    let episodes = train(&mut agent, &mut env, steps, |e: &EpisodeRecord| {
        recent.push_back(e.success);
        if recent.len() > 20 {
            recent.pop_front();
        }
        let rate = recent.iter().filter(|&&s| s).count() as f64 / recent.len() as f64;
        let favoured = apc_rl::apc::favoured_actor(&names, &e.chosen);
        bar.set_position(e.end_step);
        bar.set_message(format!(
            "ep {}  return {:.1}  success(20) {:.0}%  selector: {favoured}",
            e.episode,
            e.episode_return,
            100.0 * rate
        ));
        let chosen: Vec<String> = e.chosen.iter().map(u64::to_string).collect();
        csv.push_str(
            &apc_rl::ros::run_logs::EpisodeRow {
                env: "sim".into(),
                episode: e.episode as u64,
                end_step: e.end_step,
                length: e.length as u64,
                episode_return: e.episode_return,
                success: u8::from(e.success),
                chosen_per_actor: chosen.join(";"),
                mean_q: String::new(),
                mean_log_pi: String::new(),
                latents_out_of_bound: String::new(),
            }
            .to_line(),
        );
    })?;
    bar.finish();
    let secs = start.elapsed().as_secs_f64();
    let eval = evaluate(&mut agent, &mut env, 10)?;
    let successes = episodes.iter().filter(|e| e.success).count();
    println!(
        "trained {steps} steps in {secs:.1} s ({:.1} steps/s): {} episodes, {successes} successful",
        steps as f64 / secs,
        episodes.len()
    );
    println!(
        "evaluation (10 deterministic episodes): mean return {:.2}, success {}/10",
        eval.iter().map(|e| e.episode_return).sum::<f64>() / 10.0,
        eval.iter().filter(|e| e.success).count()
    );
    if let Some(dir) = out {
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        std::fs::write(dir.join("episodes.csv"), csv)?;
        std::fs::write(dir.join("config.yaml"), config.to_yaml())?;
        apc_rl::checkpoint::save(&agent, &config.agent_spec(), dir.join("agent.ckpt"))?;
        println!(
            "wrote {}/{{episodes.csv,config.yaml,agent.ckpt}}",
            dir.display()
        );
    }
    Ok(())
}
