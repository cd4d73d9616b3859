//! `apc sim`: the learning core on the built-in point-mass task, no ROS.

use crate::args::MethodArg;
use anyhow::{Context, Result, bail};
use apc_rl::apc::{Agent, EpisodeRecord, Method, evaluate, train};
use apc_rl::config::Config;
use apc_rl::env::{PointMass, PointMassConfig};
use apc_rl::flow::{RealNvp, fit};
use apc_rl::rng::stream;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::time::Instant;

/// `apc sim`'s options.
#[derive(clap::Args)]
pub struct SimArgs {
    /// Task config (its sac, flow and apc sections are used; obs 4 / action 2).
    #[arg(long, default_value = "config/pointmaze.yaml")]
    config: PathBuf,
    /// Environment steps to train for.
    #[arg(long, default_value_t = 5000)]
    steps: u64,
    /// Override the config's method.
    #[arg(long, value_enum)]
    method: Option<MethodArg>,
    /// Which expert the prior (and IL demonstrations) come from.
    #[arg(long, value_enum, default_value_t = PriorArg::Aligned)]
    prior: PriorArg,
    /// Override network widths for speed, e.g. 64,64 (the paper's are 512,256).
    #[arg(long, value_delimiter = ',')]
    hidden: Option<Vec<usize>>,
    /// Override the seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Folder for episodes.csv, config.yaml and agent.ckpt.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Whose demonstrations the prior is fitted on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PriorArg {
    /// The task's own goal.
    Aligned,
    /// The opposite corner.
    Misaligned,
}

/// Trains on the point-mass task (`apc sim`).
pub fn sim(args: SimArgs) -> Result<()> {
    let SimArgs {
        config: config_path,
        steps,
        method,
        prior,
        hidden,
        seed,
        out,
    } = args;
    let prior_kind = match prior {
        PriorArg::Aligned => "aligned",
        PriorArg::Misaligned => "misaligned",
    };
    let mut config = Config::load(&config_path)?;
    if let Some(m) = method {
        config.apc.method = m.into();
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
