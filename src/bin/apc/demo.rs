//! `apc demo`: APC trained through ROS 2 in simulation, end to end, with nothing but this
//! repository: pre-train (or reuse) the priors from shipped bags (PointMaze by default: one
//! aligned with the goal and one misaligned, so the arbitrator has a choice to make), start the
//! simulator bridge in lock-step, run the node with a progress bar for a time budget, then write
//! the run folder (resolved config, checkpoint, episodes.csv, selection.csv, PNG plots).

use anyhow::{Context, Result, bail};
use apc_rl::apc::PriorSpec;
use apc_rl::bag::Bag;
use apc_rl::bag::dataset;
use apc_rl::config::Config;
use apc_rl::flow::store::prior_info;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// Options of the command (also its command-line arguments).
#[derive(clap::Args, Debug)]
pub struct DemoOptions {
    /// The simulated robot.
    #[arg(long, value_enum, default_value_t = crate::args::TaskArg::Pointmaze)]
    pub task: crate::args::TaskArg,
    /// PointMaze goal (top_left, top_right, bottom_left, bottom_right) or FrankaKitchen task.
    #[arg(long)]
    pub goal: Option<String>,
    /// Shipped bag (in bags/) whose demonstrations make a prior; repeat it for several priors,
    /// one actor each. Default: PointMaze composes the goal's own bag (aligned) and the opposite
    /// corner's (misaligned); FrankaKitchen the slide-cabinet and light-switch bags, the task's
    /// own first; CarRacing the driver's bag.
    #[arg(long = "prior-bag")]
    pub prior_bags: Vec<String>,
    /// Training time budget in minutes.
    #[arg(long, default_value_t = 10.0)]
    pub minutes: f64,
    /// Stop earlier after this many environment steps.
    #[arg(long)]
    pub steps: Option<u64>,
    #[command(flatten)]
    pub training: TrainingArgs,
    /// Folder for run folders.
    #[arg(long, default_value = "runs")]
    pub runs: PathBuf,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// What `apc demo` and `apc experiment` both let a user change about training.
#[derive(clap::Args, Clone, Debug)]
pub struct TrainingArgs {
    /// SAC hidden widths (the paper's are 512,256; smaller trains faster here). Default: 256,256
    /// with the shipped configs, the config's own (512,256) with --paper.
    #[arg(long, value_delimiter = ',')]
    pub hidden: Option<Vec<usize>>,
    /// Train as the APC authors train: config/paper/<task>.yaml (their discount, Polyak
    /// coefficient, episode length, warm-up, flow conditioner and fitting, IL weight), and as
    /// many simulators as its node.environments lists (5 PointMaze, 10 FrankaKitchen), with one
    /// update round per vector step (apc.update_every).
    #[arg(long)]
    pub paper: bool,
    /// Override apc.learning_starts.
    #[arg(long)]
    pub learning_starts: Option<u64>,
    /// Override flow.epochs when a prior has to be fitted (exactly that many: flow.min_steps is
    /// then not applied).
    #[arg(long)]
    pub flow_epochs: Option<usize>,
    /// Override apc.eta, the arbitrator's temperature (smaller: the actor with the higher Q
    /// estimate is chosen more surely).
    #[arg(long)]
    pub eta: Option<f64>,
    /// Override node.update_timing (lock-step): the rounds before the next command (the
    /// paper's order) or after it, while the simulators step.
    #[arg(long, value_enum)]
    pub update_timing: Option<crate::args::UpdateTimingArg>,
    /// Override sac.precision: bf16 runs the SAC update's large matrix products on Intel AMX
    /// tiles (bf16 operands, f32 sums; docs/CONFIG.md).
    #[arg(long, value_enum)]
    pub precision: Option<crate::args::PrecisionArg>,
    /// Override sac.act_precision: bf16 keeps the acting copy's policy and critic weights as
    /// bf16 (half the bytes an act reads; f32 sums, any CPU; docs/CONFIG.md).
    #[arg(long, value_enum)]
    pub act_precision: Option<crate::args::PrecisionArg>,
    /// Override apc.critic: every actor its own critics (per_actor) or one shared critic over
    /// actions, a round updating it and only the latest decision's actor (docs/CONFIG.md).
    #[arg(long, value_enum)]
    pub critic: Option<crate::args::CriticArg>,
    /// Override apc.compose: one actor per step (select) or every actor's action weighted by
    /// the arbitrator's probabilities (blend).
    #[arg(long, value_enum)]
    pub compose: Option<crate::args::ComposeArg>,
    /// Folder for cached priors.
    #[arg(long, default_value = "priors")]
    pub priors: PathBuf,
}

pub fn civil_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Days since 1970-01-01 to a civil date (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

fn python() -> Result<PathBuf> {
    let p = PathBuf::from(".venv/bin/python");
    if !p.exists() {
        bail!(
            "{} is missing: run `make venv` (make demo does it)",
            p.display()
        );
    }
    Ok(p)
}

/// Pre-trains the prior for `bag` into `dir` unless a prior fitted on the same data is there.
fn ensure_prior(bag_dir: &Path, config: &Config, dir: &Path) -> Result<()> {
    let bag = Bag::open(bag_dir)?;
    let data = dataset::align(&bag, config, 50_000_000)?;
    let hash = super::bags::data_hash(&data.demos);
    if let Ok(info) = prior_info(dir)
        && info.data_hash == hash
        && info.flow.couplings == config.flow.couplings
        && info.flow.conditioner == config.flow.conditioner
        && info.flow.hidden == config.flow.hidden
        && dir.join("weights.bpk").exists()
    {
        println!(
            "prior {}: cached (fitted on the same {} pairs)",
            dir.display(),
            info.pairs
        );
        return Ok(());
    }
    println!("{}: {}", bag_dir.display(), data.report());
    super::bags::fit_one(
        &bag_dir
            .file_name()
            .map_or("prior".into(), |n| n.to_string_lossy().into_owned()),
        vec![bag_dir.display().to_string()],
        &data.demos,
        config,
        dir,
    )
}

/// One training run through the bridge and the node.
#[derive(Clone)]
pub struct RunSpec {
    /// pointmaze | car_racing | franka_kitchen.
    pub task: String,
    /// PointMaze goal / FrankaKitchen task.
    pub goal: Option<String>,
    /// Shipped bags for the priors, one actor each (the first is also the IL / QFilter
    /// demonstrations); empty: the task's default (`default_bags`).
    pub prior_bags: Vec<String>,
    /// Agent overrides.
    pub method: Option<apc_rl::apc::Method>,
    /// Learned selector instead of the arbitrator.
    pub learned_selector: bool,
    /// Reward sharing on (the default) or off.
    pub reward_sharing: bool,
    /// Budgets.
    pub minutes: f64,
    /// Step budget.
    pub steps: Option<u64>,
    /// Episode length override (the bridge's --max-steps).
    pub episode_steps: Option<usize>,
    /// Network widths, warm-up and flow-epoch overrides, prior cache.
    pub training: TrainingArgs,
    /// Seed.
    pub seed: u64,
    /// The run folder to create.
    pub run: PathBuf,
    /// Progress bar.
    pub progress: bool,
    /// Continue the run in `run` from its checkpoint (and replay memory) if it has one; `steps`
    /// then counts from the run's start, not from the resume.
    pub resume: bool,
}

/// What a run left behind.
pub struct RunResult {
    /// Its folder.
    pub run: PathBuf,
    /// The node's summary.
    pub summary: apc_rl::ros::RunSummary,
}

/// The priors a task composes when none are named: PointMaze the goal's own demonstrations
/// (aligned) and the opposite corner's (misaligned); FrankaKitchen the two scripted tasks' bags,
/// the task's own first; CarRacing the sub-optimal driver's.
pub fn default_bags(task: &str, goal: &str) -> Vec<String> {
    match task {
        "pointmaze" => {
            let opposite = match goal {
                "top_left" => "bottom_right",
                "top_right" => "bottom_left",
                "bottom_left" => "top_right",
                _ => "top_left",
            };
            vec![format!("pointmaze_{goal}"), format!("pointmaze_{opposite}")]
        }
        "franka_kitchen" => {
            let mut bags = vec![
                "franka_kitchen_slide_cabinet".to_string(),
                "franka_kitchen_light_switch".to_string(),
            ];
            bags.sort_by_key(|b| !b.ends_with(goal));
            bags
        }
        _ => vec!["car_racing".into()],
    }
}

/// Trains once: priors (cached), bridge, node, run folder with CSVs and plots.
pub fn run_once(o: &RunSpec) -> Result<RunResult> {
    let py = python()?;
    // ROS_DOMAIN_ID when set; otherwise a domain of its own, away from a robot on domain 0.
    // Read first: a malformed value is refused before minutes of prior fitting.
    let domain = apc_rl::ros::domain_from_env()?.unwrap_or(100 + (std::process::id() % 100) as u16);
    let goal = o.goal.clone().unwrap_or_else(|| match o.task.as_str() {
        "franka_kitchen" => "slide_cabinet".into(),
        _ => "top_left".into(),
    });
    let (config_name, bridge_args): (&str, Vec<String>) = match o.task.as_str() {
        "pointmaze" => (
            "config/pointmaze.yaml",
            vec![
                "--task".into(),
                "pointmaze".into(),
                "--goal".into(),
                goal.clone(),
            ],
        ),
        "car_racing" => (
            "config/car_racing.yaml",
            vec!["--task".into(), "car_racing".into()],
        ),
        "franka_kitchen" => (
            "config/franka_kitchen.yaml",
            vec![
                "--task".into(),
                "franka_kitchen".into(),
                "--kitchen-task".into(),
                goal.clone(),
            ],
        ),
        other => bail!("--task {other}: one of pointmaze, car_racing, franka_kitchen"),
    };
    let config_file = if o.training.paper {
        config_name.replace("config/", "config/paper/")
    } else {
        config_name.to_string()
    };
    let mut config = Config::load(&config_file)?;
    config.seed = o.seed;
    let hidden = match (&o.training.hidden, o.training.paper) {
        (Some(h), _) => Some(h.clone()),
        (None, false) => Some(vec![256, 256]),
        (None, true) => None,
    };
    if let Some(h) = hidden {
        config.sac.actor_hidden = h.clone();
        config.sac.critic_hidden = h;
    }
    if let Some(n) = o.training.learning_starts {
        config.apc.learning_starts = n;
    }
    if let Some(t) = o.training.update_timing {
        config.node.update_timing = t.into();
    }
    if let Some(p) = o.training.precision {
        config.sac.precision = p.into();
    }
    if let Some(p) = o.training.act_precision {
        config.sac.act_precision = p.into();
    }
    if let Some(e) = o.training.flow_epochs {
        // An epoch count asked for is run as asked: no step budget stretches it.
        config.flow.epochs = e;
        config.flow.min_steps = 0;
    }
    if let Some(eta) = o.training.eta {
        if !(eta.is_finite() && eta > 0.0) {
            bail!("--eta {eta}: the temperature must be a positive number");
        }
        config.apc.eta = eta;
    }
    if let Some(c) = o.training.critic {
        config.apc.critic = c.into();
    }
    if let Some(c) = o.training.compose {
        config.apc.compose = c.into();
    }
    if let Some(m) = o.method {
        config.apc.method = m;
    }
    if o.learned_selector {
        config.apc.selector = apc_rl::apc::SelectorKind::Learned;
    }
    config.apc.reward_sharing = o.reward_sharing;
    use apc_rl::apc::Method;
    let bags = if o.prior_bags.is_empty() {
        default_bags(&o.task, &goal)
    } else {
        o.prior_bags.clone()
    };
    let needs_prior = matches!(config.apc.method, Method::Apc | Method::Parrot);
    let needs_demos = matches!(config.apc.method, Method::Il | Method::Qfilter);
    config.apc.priors = Vec::new();
    if needs_prior {
        for bag_name in &bags {
            let prior_dir = o.training.priors.join(bag_name);
            ensure_prior(&PathBuf::from("bags").join(bag_name), &config, &prior_dir)?;
            config.apc.priors.push(PriorSpec {
                name: bag_name.clone(),
                path: prior_dir.display().to_string(),
            });
        }
    }
    let demos = match bags.first() {
        Some(bag_name) if needs_demos => {
            let bag = Bag::open(PathBuf::from("bags").join(bag_name))?;
            Some(dataset::align(&bag, &config, 50_000_000)?.demos)
        }
        _ => None,
    };
    config.validate("apc demo")?;

    let run = o.run.clone();
    let checkpoint = run.join("agent.ckpt");
    let resumed = if o.resume && checkpoint.exists() {
        let steps = apc_rl::checkpoint::saved_steps(&checkpoint)?;
        // Rows after the checkpoint describe steps the resumed agent never saw.
        let (episodes, decisions) = apc_rl::ros::run_logs::trim_to_step(&run, steps)
            .with_context(|| format!("cannot trim the logs in {}", run.display()))?;
        println!(
            "run {}: resuming at step {steps} (logs after it cut: {episodes} episode(s), {decisions} decision(s))",
            run.display()
        );
        Some(steps)
    } else {
        None
    };
    if let (Some(done), Some(target)) = (resumed, o.steps)
        && done >= target
    {
        println!(
            "run {}: finished ({done} of {target} steps), not run again",
            run.display()
        );
        // What it did, as it wrote it when it ended (older run folders have no summary.json).
        let summary = apc_rl::ros::RunSummary::read(&run.join("summary.json")).unwrap_or(
            apc_rl::ros::RunSummary {
                agent_steps: done,
                ..Default::default()
            },
        );
        return Ok(RunResult { run, summary });
    }
    std::fs::create_dir_all(&run).with_context(|| format!("cannot create {}", run.display()))?;
    std::fs::write(run.join("config.yaml"), config.to_yaml())?;
    println!(
        "run {}: {} ({:?}{}), {:.1} min budget, DDS domain {domain}",
        run.display(),
        bridge_args.join(" "),
        config.apc.method,
        if needs_prior || needs_demos {
            format!(" with {}", bags.join(", "))
        } else {
            String::new()
        },
        o.minutes
    );
    let mut bridge_args = bridge_args;
    let episode_steps = o.episode_steps.or_else(|| {
        // The bridge's own limits are the shipped configs'; a paper config may differ.
        o.training.paper.then_some(config.task.max_episode_steps)
    });
    if let Some(n) = episode_steps {
        bridge_args.extend(["--max-steps".to_string(), n.to_string()]);
    }
    let instances = config.node.environments.len();
    if instances > 1 {
        // The bridge names its instances /env0../env{N-1}; the config must resolve to the same.
        let expected: Vec<String> = (0..instances).map(|i| format!("/env{i}")).collect();
        let resolved: Vec<String> = (config.node.environments.iter())
            .map(|e| config.node.environment_namespace(e))
            .collect();
        if resolved != expected {
            bail!(
                "{config_file}: node.environments must be {expected:?} to run {instances} simulators"
            );
        }
        bridge_args.extend(["--instances".to_string(), instances.to_string()]);
    }
    let bridge = Command::new(&py)
        .args(["-m", "apc_bridge", "--transport", "cyclonedds", "sim"])
        .args(&bridge_args)
        .args([
            "--lockstep",
            "--command-timeout",
            "30",
            "--seed",
            &o.seed.to_string(),
        ])
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdout(Stdio::null())
        .stderr(
            std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(run.join("bridge.log"))?,
        )
        .spawn()
        .context("cannot start the simulator bridge")?;

    let mut options = apc_rl::ros::RunOptions::new(config.clone());
    options.domain_id = domain;
    options.checkpoint_dir = Some(run.clone());
    options.episodes_csv = Some(run.join("episodes.csv"));
    options.selection_csv = Some(run.join("selection.csv"));
    options.windows_csv = Some(run.join("windows.csv"));
    options.max_duration = Some(Duration::from_secs_f64(o.minutes * 60.0));
    if let Some(done) = resumed {
        options.resume = Some(run.clone());
        options.max_steps = o.steps.map(|t| t - done);
    } else {
        options.max_steps = o.steps;
    }
    options.progress = o.progress;
    options.demos = demos;
    // The simulator is the robot: if it exits while the node runs (it failed to start its DDS
    // participant, MuJoCo failed), the node would wait for observations until its time budget
    // ran out. The run ends at once instead, with an error naming the bridge and its log.
    let bridge = std::sync::Arc::new(std::sync::Mutex::new(bridge));
    let exited = std::sync::Arc::new(std::sync::OnceLock::new());
    let watch = {
        let (bridge, exited) = (bridge.clone(), exited.clone());
        async move {
            loop {
                tokio::time::sleep(Duration::from_millis(200)).await;
                if let Some(status) = bridge
                    .lock()
                    .ok()
                    .and_then(|mut b| b.try_wait().ok().flatten())
                {
                    let _ = exited.set(status);
                    return;
                }
            }
        }
    };
    let runtime = super::runtime()?;
    let result = runtime.block_on(apc_rl::ros::run(options, async move {
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            () = watch => {}
        }
    }));
    runtime.shutdown_timeout(Duration::from_secs(1));
    if let Ok(mut b) = bridge.lock() {
        apc_rl::launch::stop_child(&mut b, Duration::from_secs(5));
    }
    let summary = result?;
    if let Some(status) = exited.get() {
        let log = run.join("bridge.log");
        let last = std::fs::read_to_string(&log).unwrap_or_default();
        let last = last
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("");
        bail!(
            "the simulator bridge exited ({status}) after {} of the run's steps; its log, {}, ends: {}",
            summary.transitions,
            log.display(),
            last.trim()
        );
    }
    summary.write(&run.join("summary.json"))?;
    let mut actors = Vec::new();
    if config.apc.method != Method::Parrot {
        actors.push("prior_free".to_string());
    }
    if needs_prior {
        actors.extend(bags.iter().cloned());
    }
    let plot = Command::new(&py)
        .args(["-m", "apc_bridge", "plot"])
        .arg(&run)
        .args(["--actors", &actors.join(",")])
        .output()
        .context("cannot run the plotter")?;
    if !plot.status.success() {
        let err = String::from_utf8_lossy(&plot.stderr);
        eprintln!(
            "warning: no plots for {}: {}",
            run.display(),
            err.lines().last().unwrap_or("").trim()
        );
    }
    Ok(RunResult { run, summary })
}

/// Runs the demo; returns the run folder.
pub fn demo(o: &DemoOptions) -> Result<PathBuf> {
    let result = run_once(&RunSpec {
        task: o.task.name().to_string(),
        goal: o.goal.clone(),
        prior_bags: o.prior_bags.clone(),
        method: None,
        learned_selector: false,
        reward_sharing: true,
        minutes: o.minutes,
        steps: o.steps,
        episode_steps: None,
        training: o.training.clone(),
        seed: o.seed,
        run: o.runs.join(format!("{}-{}", civil_now(), o.task.name())),
        progress: true,
        resume: false,
    })?;
    let (run, summary) = (result.run, result.summary);
    println!(
        "trained {} steps ({} this run), {} episodes; rejected inputs {:?}, zero commands {}",
        summary.agent_steps,
        summary.transitions,
        summary.episodes,
        summary.rejected,
        summary.zero_commands
    );
    println!("run folder: {}", run.display());
    for f in [
        "config.yaml",
        "agent.ckpt",
        "episodes.csv",
        "selection.csv",
        "windows.csv",
        "success.png",
        "return.png",
        "selection.png",
        "values.png",
        "windows.png",
        "bridge.log",
    ] {
        if run.join(f).exists() {
            println!("  {}", run.join(f).display());
        }
    }
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::default_bags;

    #[test]
    fn the_default_priors_are_the_goals_own_bag_and_a_misaligned_one() {
        assert_eq!(
            default_bags("pointmaze", "top_left"),
            ["pointmaze_top_left", "pointmaze_bottom_right"]
        );
        assert_eq!(
            default_bags("pointmaze", "bottom_left"),
            ["pointmaze_bottom_left", "pointmaze_top_right"]
        );
        assert_eq!(
            default_bags("franka_kitchen", "light_switch"),
            [
                "franka_kitchen_light_switch",
                "franka_kitchen_slide_cabinet"
            ]
        );
        assert_eq!(default_bags("car_racing", "top_left"), ["car_racing"]);
        // every default is a shipped bag
        for (task, goal) in [
            ("pointmaze", "top_left"),
            ("pointmaze", "top_right"),
            ("pointmaze", "bottom_left"),
            ("pointmaze", "bottom_right"),
            ("franka_kitchen", "slide_cabinet"),
            ("car_racing", ""),
        ] {
            for bag in default_bags(task, goal) {
                let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("bags")
                    .join(&bag);
                assert!(dir.join("metadata.yaml").exists(), "{bag} is not shipped");
            }
        }
    }
}
