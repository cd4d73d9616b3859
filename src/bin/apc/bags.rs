//! `apc bag info`, `apc pretrain`, `apc prior sample|encode`, `apc record`.

use anyhow::{Context, Result, bail};
use apc_rl::bag::Bag;
use apc_rl::bag::dataset::{self, Dataset};
use apc_rl::config::Config;
use apc_rl::flow::store::{describe, load_prior, save_prior};
use apc_rl::flow::{DemoSet, Prior, fit};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::Write;
use std::path::{Path, PathBuf};

/// `apc bag info DIR [--config F]`.
pub fn info(dir: &Path, config: Option<&Path>, tolerance_ms: f64) -> Result<()> {
    let bag = Bag::open(dir)?;
    let m = &bag.metadata;
    println!("bag:        {}", dir.display());
    println!(
        "storage:    {} (metadata version {}, ros_distro {})",
        m.storage,
        m.version,
        m.ros_distro.as_deref().unwrap_or("-")
    );
    println!(
        "duration:   {:.3} s, {} messages, files {:?}",
        m.duration_ns as f64 * 1e-9,
        m.message_count,
        m.files
    );
    println!("topics:");
    let width = m.topics.iter().map(|t| t.name.len()).max().unwrap_or(5);
    for t in &m.topics {
        println!("  {:width$}  {:8} msgs  {}", t.name, t.count, t.ros_type);
    }
    for (k, v) in &m.custom_data {
        println!("custom_data {k}: {v}");
    }
    if let Some(path) = config {
        let config = Config::load(path)?;
        let d = dataset::align(&bag, &config, (tolerance_ms * 1e6) as i64)?;
        println!("alignment for {}: {}", path.display(), d.report());
    }
    Ok(())
}

pub fn data_hash(d: &DemoSet) -> String {
    let mut h = crc32fast::Hasher::new();
    for i in 0..d.len() {
        let (o, a) = d.gather(&[i]);
        for v in o.iter().chain(&a) {
            h.update(&v.to_le_bytes());
        }
    }
    format!("crc32:{:08x}", h.finalize())
}

pub fn fit_one(
    name: &str,
    sources: Vec<String>,
    demos: &DemoSet,
    config: &Config,
    out: &Path,
) -> Result<()> {
    let device = config
        .backend
        .device()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let train_len = demos.len() - apc_rl::flow::heldout_len(&config.flow, demos.len());
    let pb = ProgressBar::new(apc_rl::flow::planned_epochs(&config.flow, train_len) as u64);
    pb.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} epochs {elapsed} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_prefix(name.to_string());
    let started = std::time::Instant::now();
    let mut log = Vec::new();
    let mut rng = apc_rl::rng::stream(config.seed, &format!("pretrain/{name}"));
    let (flow, report) = fit(&config.flow, demos, &device, &mut rng, |e| {
        pb.inc(1);
        let held = e
            .heldout_nll
            .map_or_else(|| "-".to_string(), |h| format!("{h:.4}"));
        pb.set_message(format!("loss {:.4} held-out NLL {held}", e.train_loss));
        let line = format!(
            "{name} epoch {:3}: loss {:.4}  train NLL {:.4}  held-out NLL {held}",
            e.epoch, e.train_loss, e.train_nll
        );
        if pb.is_hidden() {
            println!("{line}");
        } else {
            pb.println(line);
        }
        log.push(e.clone());
    })?;
    pb.finish_and_clear();
    let mut info = describe(&flow, &config.flow);
    info.sources = sources;
    info.data_hash = data_hash(demos);
    info.pairs = demos.len();
    info.heldout_nll = report.best_heldout_nll();
    info.epochs = report.epochs.len();
    info.steps = report.steps;
    info.converged = Some(report.converged());
    save_prior(out, &flow, &info)?;
    let mut csv = std::fs::File::create(out.join("fit.csv"))?;
    writeln!(csv, "epoch,train_loss,train_nll,heldout_nll")?;
    for e in &log {
        writeln!(
            csv,
            "{},{},{},{}",
            e.epoch,
            e.train_loss,
            e.train_nll,
            e.heldout_nll.map_or(String::new(), |h| h.to_string())
        )?;
    }
    std::fs::write(out.join("config.yaml"), config.to_yaml())?;
    super::samples::write(out, &flow, demos, config.seed)?;
    println!(
        "{name}: {} pairs, {} epochs{} in {:.1} s, best held-out NLL {} -> {}",
        demos.len(),
        report.epochs.len(),
        if report.stopped_early {
            " (early stop)"
        } else {
            ""
        },
        started.elapsed().as_secs_f64(),
        info.heldout_nll.map_or("-".into(), |h| format!("{h:.4}")),
        out.display()
    );
    if !report.converged() {
        eprintln!(
            "warning: prior {name} has not converged: its NLL still fell by {:.3} nats over the \
             last quarter of {} optimiser steps (more than {}); raise flow.min_steps or \
             flow.epochs, or set flow.patience to stop when it settles",
            report.late_improvement,
            report.steps,
            apc_rl::flow::CONVERGED_NATS
        );
    }
    Ok(())
}

/// `apc pretrain --bag DIR... --config F --out DIR [--joint]`.
/// `apc pretrain`'s options.
#[derive(clap::Args)]
pub struct PretrainArgs {
    /// Demonstration bag directories.
    #[arg(long, required = true)]
    pub bag: Vec<PathBuf>,
    /// Task config (features, command topic, flow settings).
    #[arg(long)]
    pub config: PathBuf,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Fit one prior on all bags together.
    #[arg(long)]
    pub joint: bool,
    /// Override flow.epochs (exactly that many: flow.min_steps is then not applied).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Override flow.patience (early stop after N epochs without a better held-out NLL).
    #[arg(long)]
    pub patience: Option<usize>,
    /// Oldest observation (ms before a command) that still counts as current.
    #[arg(long, default_value_t = 50.0)]
    pub tolerance_ms: f64,
}

/// Fits flow priors on demonstration bags (`apc pretrain`).
pub fn pretrain(args: &PretrainArgs) -> Result<()> {
    let PretrainArgs {
        bag: bags,
        config: config_path,
        out,
        joint,
        epochs,
        patience,
        tolerance_ms,
    } = args;
    let (joint, epochs, patience, tolerance_ms) = (*joint, *epochs, *patience, *tolerance_ms);
    let mut config = Config::load(config_path)?;
    if let Some(e) = epochs {
        // An epoch count asked for is run as asked: no step budget stretches it.
        config.flow.epochs = e;
        config.flow.min_steps = 0;
    }
    if patience.is_some() {
        config.flow.patience = patience;
    }
    config.validate("command line")?;
    let tol = (tolerance_ms * 1e6) as i64;
    let mut sets: Vec<(String, PathBuf, Dataset)> = Vec::new();
    for dir in bags {
        let bag = Bag::open(dir)?;
        let d = dataset::align(&bag, &config, tol)?;
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "prior".into());
        println!("{}: {}", dir.display(), d.report());
        sets.push((name, dir.clone(), d));
    }
    if joint || sets.len() == 1 {
        let mut all = DemoSet::new(config.task.obs_dim, config.task.action_dim);
        for (_, _, d) in &sets {
            for i in 0..d.demos.len() {
                let (o, a) = d.demos.gather(&[i]);
                all.push(&o, &a);
            }
        }
        let sources = sets
            .iter()
            .map(|(_, p, _)| p.display().to_string())
            .collect();
        fit_one("prior", sources, &all, &config, out)
    } else {
        for (name, path, d) in &sets {
            fit_one(
                name,
                vec![path.display().to_string()],
                &d.demos,
                &config,
                &out.join(name),
            )?;
        }
        Ok(())
    }
}

fn parse_list(what: &str, text: &str, want: usize) -> Result<Vec<f32>> {
    let v: Vec<f32> = text
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<f32>()
                .with_context(|| format!("{what}: `{x}` is not a number"))
        })
        .collect::<Result<_>>()?;
    if v.len() != want {
        bail!("{what}: {} values given, the prior takes {want}", v.len());
    }
    if v.iter().any(|x| !x.is_finite()) {
        bail!("{what}: values must be finite");
    }
    Ok(v)
}

/// `apc prior sample --prior DIR --state ... -n N`.
pub fn sample(prior: &Path, state: &str, n: usize, seed: u64) -> Result<()> {
    let device = apc_rl::backend::BackendKind::default()
        .device()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let (flow, info) = load_prior(prior, &device)?;
    let s = parse_list("--state", state, info.obs_dim)?;
    let std = flow.base_variance().sqrt() as f32;
    let prior = Prior::from_flow(flow);
    let mut rng = apc_rl::rng::stream(seed, "prior/sample");
    let header: Vec<String> = (0..info.act_dim).map(|i| format!("a{i}")).collect();
    println!("{}", header.join(","));
    for _ in 0..n {
        let z: Vec<f32> = apc_rl::rng::normal_vec(&mut rng, info.act_dim)
            .into_iter()
            .map(|x| x * std)
            .collect();
        let (a, _) = prior.forward(&z, &s);
        let row: Vec<String> = a.iter().map(|x| format!("{x:.6}")).collect();
        println!("{}", row.join(","));
    }
    Ok(())
}

/// `apc prior encode --prior DIR --state ... --action ...`.
pub fn encode(prior: &Path, state: &str, action: &str) -> Result<()> {
    let device = apc_rl::backend::BackendKind::default()
        .device()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let (flow, info) = load_prior(prior, &device)?;
    let s = parse_list("--state", state, info.obs_dim)?;
    let a = parse_list("--action", action, info.act_dim)?;
    let var = flow.base_variance();
    let prior = Prior::from_flow(flow);
    let (z, logdet) = prior.inverse(&a, &s);
    let d = z.len() as f64;
    let base: f64 = -0.5 * z.iter().map(|&x| f64::from(x).powi(2)).sum::<f64>() / var
        - 0.5 * d * (2.0 * std::f64::consts::PI * var).ln();
    let row: Vec<String> = z.iter().map(|x| format!("{x:.6}")).collect();
    println!("z: {}", row.join(","));
    println!("log_likelihood: {:.6}", base + f64::from(logdet));
    Ok(())
}
