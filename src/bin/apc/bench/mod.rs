//! `apc bench`: the learning core's figures, each beside its reference and the ratio.
//!
//! They print, they assert nothing (timings on a loaded machine move); docs/PERFORMANCE.md keeps
//! the figures of one run with the machine and its load.

mod dds_sizes;
mod figures;
mod fleet;
mod learner;
mod nalgebra_act;
mod peak;
mod peers;
mod roofline;

use anyhow::{Context, Result};
use apc_rl::backend::BackendKind;
use apc_rl::config::Config;
use apc_rl::replay::Batch;
use apc_rl::rng::stream;
use apc_rl::sac::{Precision, Sac, SacConfig, UpdateEngine};
use burn::tensor::Device;
use clap::{Args, Subcommand};
use figures::Latency;
use std::fmt::Write as _;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// Options every figure shares.
#[derive(Args, Clone)]
pub struct Common {
    /// Config whose networks are measured (the paper's sizes: 512,256 SAC, 10-coupling flows).
    #[arg(long, default_value = "config/franka_kitchen.yaml")]
    config: PathBuf,
    /// Backend override (flex; tch needs a build with `--features tch`).
    #[arg(long, value_parser = parse_backend)]
    backend: Option<BackendKind>,
    /// Observation width (FrankaKitchen's 59).
    #[arg(long, default_value_t = 59)]
    obs: usize,
    /// Action width (FrankaKitchen's 9).
    #[arg(long, default_value_t = 9)]
    act: usize,
}

fn parse_backend(s: &str) -> Result<BackendKind, String> {
    serde_yaml::from_str(s).map_err(|_| format!("unknown backend `{s}` (flex, tch, cuda, wgpu)"))
}

impl Common {
    fn load(&self) -> Result<(Config, Device)> {
        let mut config = Config::load(&self.config)
            .with_context(|| format!("loading {}", self.config.display()))?;
        if let Some(b) = self.backend {
            config.backend = b;
        }
        let device = config.backend.device()?;
        Ok((config, device))
    }
}

#[derive(Subcommand)]
pub enum Bench {
    /// SAC updates per second on random data: burn's autodiff beside the config's `sac.engine` (the hand-written passes on flex), and with bf16 products on AMX tiles where the CPU has them (`sac.precision`); the update against its matrix products' gemm floor, the tiles' floor, and the machine's FMA peak on each vector path (a register-only probe on 1 thread and on every thread).
    SacUpdate {
        #[command(flatten)]
        common: Common,
        /// Batch size.
        #[arg(long, default_value_t = 256)]
        batch: usize,
        /// Timed updates (after 3 warm-up updates).
        #[arg(long, default_value_t = 30)]
        iters: usize,
    },
    /// `act()` latency for the priors + the prior-free actor, with the acting copy's weights in
    /// f32 and in bf16 (`sac.act_precision`), beside the plain nalgebra implementation of the
    /// same forward pass (bench/nalgebra_act.rs) on the same weights.
    Act {
        #[command(flatten)]
        common: Common,
        /// Number of priors.
        #[arg(long, default_value_t = 1)]
        priors: usize,
        /// Timed calls.
        #[arg(long, default_value_t = 2000)]
        iters: usize,
        /// Sleep this long before each call, as an act of the node's lock-step waits for the
        /// simulator's step (80 at 12.5 Hz): the core has been idle and its caches are cold.
        /// 0: back to back, caches warm.
        #[arg(long, default_value_t = 0)]
        gap_ms: u64,
        /// With --gap-ms: spend each gap as the node's learner does with `node.keep_warm_us`, a
        /// pass over the acting weights every this many us (the nalgebra reference still
        /// sleeps). 0: asleep throughout.
        #[arg(long, default_value_t = 0)]
        keep_warm_us: u64,
    },
    /// APC training throughput: environment steps per second (act, store, update every actor)
    /// for each number of actors, on a synthetic environment.
    Apc {
        #[command(flatten)]
        common: Common,
        /// Numbers of actors (1 = plain SAC).
        #[arg(long, value_delimiter = ',', default_value = "1,2,5")]
        actors: Vec<usize>,
        /// Each of these critic layouts at every actor count, side by side (`apc.critic`:
        /// per_actor, shared).
        #[arg(long, value_enum, value_delimiter = ',', default_value = "per_actor")]
        critic: Vec<crate::args::CriticArg>,
        /// Timed steps per actor count.
        #[arg(long, default_value_t = 200)]
        steps: u64,
        /// Untimed random steps first (the replay's content).
        #[arg(long, default_value_t = 300)]
        warmup: u64,
    },
    /// Flow pretraining throughput: optimiser steps per second of `apc pretrain`'s loop.
    Flow {
        #[command(flatten)]
        common: Common,
        /// Timed optimiser steps.
        #[arg(long, default_value_t = 100)]
        steps: usize,
    },
    /// Replay memory of n priors + the prior-free actor against one SAC buffer.
    Replay {
        #[command(flatten)]
        common: Common,
        /// Numbers of priors.
        #[arg(long, value_delimiter = ',', default_value = "1,2,4")]
        priors: Vec<usize>,
        /// Steps held.
        #[arg(long, default_value_t = 100_000)]
        capacity: usize,
    },
    /// Observation in -> command out over DDS on loopback, lock-step, learning running: `apc
    /// run` in a child process serves a robot stand-in played here (the config's observation
    /// topics with random states, paced at a robot's rate; no simulator, no Python), which
    /// times each feedback's publication to its command's arrival. Prints this figure and the
    /// node's own (its wait for the learner and its act) for each update timing.
    Dds {
        /// The node's config (FrankaKitchen: obs 59, act 9, the paper's network sizes).
        #[arg(long, default_value = "config/franka_kitchen.yaml")]
        config: PathBuf,
        /// A prior to load, `NAME=DIR` (repeatable); without one the prior-free actor alone.
        #[arg(long = "prior", value_name = "NAME=DIR")]
        priors: Vec<String>,
        /// Observations answered per update timing.
        #[arg(long, default_value_t = 600)]
        steps: u64,
        /// Observations per second (FrankaKitchen's real-time rate: 12.5).
        #[arg(long, default_value_t = 12.5)]
        rate: f64,
        /// Steps per episode.
        #[arg(long, default_value_t = 280)]
        episode_len: u32,
        /// Learning starts after this many steps.
        #[arg(long, default_value_t = 50)]
        learning_starts: u64,
        /// Update timings to measure, in turn: `before_act`, `after_act`, or `none` (the warm-up
        /// never ends: the same round trip with nothing to compute, the floor the others are
        /// compared with).
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "none,before_act,after_act"
        )]
        update_timing: Vec<String>,
        /// Runs the update timings in turn this many times, and ends with each timing's p99
        /// ratio to nothing to compute's of the same repetition, and the median over them (the
        /// p99 of one run moves by a millisecond on a shared machine).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
        repeat: u32,
    },
    /// Large samples over DDS: which sizes RustDDS delivers to a reader in another process,
    /// every sample and in order, and at what rate. This process writes `--samples`
    /// `std_msgs/UInt8MultiArray` samples of each size in turn; the reader is `--peer`: `rustdds`
    /// (another `apc`), `cyclonedds` or `rclpy` (Fast DDS), both from the bridge's venv
    /// (`python -m apc_bridge sizes`). Prints one row per size: delivered, in order, MB/s.
    DdsSizes {
        #[command(flatten)]
        args: dds_sizes::DdsSizes,
    },
    /// A policy snapshot from a learner to a robot over DDS, as `apc learn` sends it and `apc
    /// run --learner remote` puts it together (two participants in this process, loopback):
    /// its bytes and chunks per encoding, and the time from its stamp to the robot holding the
    /// policy (median, p99, max) beside the 100 ms reference.
    Fleet {
        #[command(flatten)]
        args: fleet::Fleet,
    },
    /// The steps per second one learner (`apc learn`, a child process) stores from 1, 2, 4, ...
    /// stand-in robots here, each its own DDS participant sending steps the way a robot does,
    /// as fast as the learner takes them: in all and per robot, beside one robot's.
    Learner {
        #[command(flatten)]
        args: learner::LearnerBench,
    },
    /// The learning core's env steps/s beside the strongest peers in one run: PyTorch eager
    /// (the authors' loop), PyTorch with stacked actors, torch.compile and fused Adam, and JAX
    /// with optax under one jit (bench/torch_apc.py, torch_stacked.py, jax_apc.py), for 1, 2
    /// and 5 actors, with apc_rl's ratio to the fastest.
    Peers {
        #[command(flatten)]
        args: peers::PeersBench,
    },
    /// The node's learning throughput against the learning core's: `apc run` in lock-step over
    /// DDS (a child process) serving a robot stand-in played here that publishes each next
    /// observation as soon as the last command arrives (the bridge's way, with no simulator),
    /// beside `apc bench apc` in this process at the same sizes and actors (random priors).
    /// Prints both, their update round times and the ratio (target: the node >= 0.9x).
    Node {
        /// The node's config (FrankaKitchen: obs 59, act 9, the paper's network sizes).
        #[arg(long, default_value = "config/franka_kitchen.yaml")]
        config: PathBuf,
        /// Numbers of actors (1 = plain SAC).
        #[arg(long, value_delimiter = ',', default_value = "1,2")]
        actors: Vec<usize>,
        /// Timed steps (both sides).
        #[arg(long, default_value_t = 200)]
        steps: u64,
        /// Untimed random steps first (both sides; the node learns from the step after them).
        #[arg(long, default_value_t = 300)]
        warmup: u64,
        /// The node's `update_priority` values to measure, in turn.
        #[arg(long, value_delimiter = ',', default_value = "background,normal")]
        update_priority: Vec<String>,
        /// The node's `update_timing` values to measure, in turn: `before_act` (the paper's
        /// order, the core's) or `after_act` (the round overlaps the command's way out and the
        /// robot's step).
        #[arg(long, value_delimiter = ',', default_value = "before_act")]
        update_timing: Vec<String>,
        /// Runs the whole set (the core, then the node, per actor count) this many times in
        /// turn, and ends with each ratio's median over them: one pair of runs moves by a tenth
        /// from one minute to the next on a shared machine, and alternating the two sides keeps
        /// that drift out of the ratio.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
        repeat: u32,
    },
    /// Every figure above beside its reference, with the ratios and the targets, including the
    /// PyTorch reference bench/torch_apc.py run by `--torch-python`.
    Compare {
        #[command(flatten)]
        common: Common,
        /// A Python with torch installed; without it the PyTorch columns stay empty.
        #[arg(long)]
        torch_python: Option<PathBuf>,
        /// Timed APC steps per actor count (both sides).
        #[arg(long, default_value_t = 200)]
        steps: u64,
        /// Untimed random steps first (both sides).
        #[arg(long, default_value_t = 300)]
        warmup: u64,
        /// Timed flow optimiser steps (both sides).
        #[arg(long, default_value_t = 100)]
        flow_steps: usize,
        /// Also write the table to this Markdown file.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

pub fn run(what: Bench) -> Result<()> {
    match what {
        Bench::SacUpdate {
            common,
            batch,
            iters,
        } => sac_update(&common, batch, iters),
        Bench::Act {
            common,
            priors,
            iters,
            gap_ms,
            keep_warm_us,
        } => {
            let (mut config, device) = common.load()?;
            let gap = std::time::Duration::from_millis(gap_ms);
            let warm = std::time::Duration::from_micros(keep_warm_us);
            config.sac.act_precision = Precision::F32;
            let (f32_weights, na) = act_pair(&config, &common, priors, iters, gap, warm, &device)?;
            config.sac.act_precision = Precision::Bf16;
            let mut agent =
                figures::agent(&config, common.obs, common.act, priors + 1, 0, &device)?;
            let bf16_weights = figures::act_latency(&mut agent, common.obs, iters, gap, warm)?;
            let when = match (gap.is_zero(), warm.is_zero()) {
                (true, _) => "back to back".to_string(),
                (false, true) => format!("each after {gap_ms} ms asleep"),
                (false, false) => format!(
                    "each after {gap_ms} ms kept warm every {keep_warm_us} us (nalgebra asleep)"
                ),
            };
            let path = apc_rl::nn::simd::Path::best();
            println!(
                "own loops on the {} path (of {}; APC_SIMD caps it)",
                path.name(),
                apc_rl::nn::simd::Path::available()
                    .iter()
                    .map(|p| p.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            println!(
                "act() with {} actors, {when}: f32 weights median {:.0} us, p99 {:.0} us | bf16 weights median {:.0} us, p99 {:.0} us | nalgebra reference (f32) median {:.0} us, p99 {:.0} us | p99 ratio to nalgebra: f32 {:.2}, bf16 {:.2}",
                priors + 1,
                f32_weights.median_us,
                f32_weights.p99_us,
                bf16_weights.median_us,
                bf16_weights.p99_us,
                na.median_us,
                na.p99_us,
                f32_weights.p99_us / na.p99_us,
                bf16_weights.p99_us / na.p99_us,
            );
            Ok(())
        }
        Bench::Apc {
            common,
            actors,
            critic,
            steps,
            warmup,
        } => {
            let (mut config, device) = common.load()?;
            for c in critic {
                config.apc.critic = c.into();
                let name = match c {
                    crate::args::CriticArg::PerActor => "per-actor critics",
                    crate::args::CriticArg::Shared => "a shared critic",
                };
                let mut one = None;
                for &k in &actors {
                    let t = figures::apc_steps_per_s(
                        &config, common.obs, common.act, k, warmup, steps, &device,
                    )?;
                    let rate = t.steps_per_s;
                    if k == 1 {
                        one = Some(rate);
                    }
                    let cost = one
                        .filter(|_| k > 1)
                        .map(|r1| {
                            format!(
                                ", cost {:.2} x {k} single-actor steps",
                                r1 / rate / k as f64
                            )
                        })
                        .unwrap_or_default();
                    println!(
                        "APC with {k} actors, {name}: {rate:.1} env steps/s{cost} (per step: act {:.2} ms, store {:.2} ms, update {:.2} ms)",
                        t.act_ms, t.observe_ms, t.update_ms
                    );
                    std::io::stdout().flush().ok();
                }
            }
            Ok(())
        }
        Bench::Flow { common, steps } => {
            let (config, device) = common.load()?;
            let rate = figures::flow_steps_per_s(&config, common.obs, common.act, steps, &device)?;
            println!(
                "flow pretraining (batch {}, {} couplings, hidden {:?}): {rate:.1} optimiser steps/s",
                config.flow.batch_size, config.flow.couplings, config.flow.hidden
            );
            Ok(())
        }
        Bench::Replay {
            common,
            priors,
            capacity,
        } => {
            for n in priors {
                let m = apc_rl::replay::replay_memory(common.obs, common.act, n + 1, capacity);
                println!(
                    "replay, {n} priors + prior-free actor, {capacity} steps: {:.1} MB vs {:.1} MB for one SAC buffer = {:.3}x (target <= {:.1}x)",
                    m.shared as f64 / 1e6,
                    m.one_buffer as f64 / 1e6,
                    m.ratio(),
                    1.0 + 0.1 * n as f64
                );
            }
            Ok(())
        }
        Bench::Node {
            config,
            actors,
            steps,
            warmup,
            update_priority,
            update_timing,
            repeat,
        } => node(
            &config,
            &actors,
            steps,
            warmup,
            &update_priority,
            &update_timing,
            repeat,
        ),
        Bench::Compare {
            common,
            torch_python,
            steps,
            warmup,
            flow_steps,
            out,
        } => compare(&common, torch_python, steps, warmup, flow_steps, out),
        Bench::DdsSizes { args } => dds_sizes::run(args),
        Bench::Fleet { args } => fleet::run(args),
        Bench::Learner { args } => learner::run(args),
        Bench::Peers { args } => peers::run(args),
        Bench::Dds {
            config,
            priors,
            steps,
            rate,
            episode_len,
            learning_starts,
            update_timing,
            repeat,
        } => dds(
            &config,
            &priors,
            ProbeRun {
                steps,
                rate_hz: rate,
                episode_len,
                domain: 0,
            },
            learning_starts,
            &update_timing,
            repeat,
        ),
    }
}

fn act_pair(
    config: &Config,
    common: &Common,
    priors: usize,
    iters: usize,
    gap: std::time::Duration,
    keep_warm: std::time::Duration,
    device: &Device,
) -> Result<(Latency, Latency)> {
    let mut agent = figures::agent(config, common.obs, common.act, priors + 1, 0, device)?;
    let burn = figures::act_latency(&mut agent, common.obs, iters, gap, keep_warm)?;
    let na = figures::nalgebra_act_latency(&agent, common.obs, iters, gap);
    Ok((burn, na))
}

/// The PyTorch reference's figures, parsed from its one JSON line.
#[derive(serde::Deserialize)]
struct TorchFigures {
    torch: String,
    threads: usize,
    apc_steps_per_s: std::collections::BTreeMap<String, f64>,
    flow_steps_per_s: f64,
    act_us: TorchLatency,
}

#[derive(serde::Deserialize)]
struct TorchLatency {
    median: f64,
    p99: f64,
}

fn run_torch(
    python: &std::path::Path,
    steps: u64,
    warmup: u64,
    flow_steps: usize,
) -> Result<TorchFigures> {
    let args = [
        "--actors",
        "1",
        "2",
        "5",
        "--steps",
        &steps.to_string(),
        "--warmup",
        &warmup.to_string(),
        "--flow-steps",
        &flow_steps.to_string(),
    ];
    peers::run_peer(python, "torch_apc.py", &args.map(String::from))
}

fn compare(
    common: &Common,
    torch_python: Option<PathBuf>,
    steps: u64,
    warmup: u64,
    flow_steps: usize,
    out: Option<PathBuf>,
) -> Result<()> {
    let (config, device) = common.load()?;
    let torch = torch_python
        .as_ref()
        .map(|py| run_torch(py, steps, warmup, flow_steps))
        .transpose()?;
    let mut rows: Vec<[String; 5]> = Vec::new();
    let ratio = |ours: f64, theirs: Option<f64>| {
        theirs.map_or("-".to_string(), |t| format!("{:.2}", ours / t))
    };
    let mut rates = std::collections::BTreeMap::new();
    for k in [1usize, 2, 5] {
        eprintln!("APC with {k} actors ...");
        let rate =
            figures::apc_steps_per_s(&config, common.obs, common.act, k, warmup, steps, &device)?
                .steps_per_s;
        rates.insert(k, rate);
        let theirs = torch
            .as_ref()
            .and_then(|t| t.apc_steps_per_s.get(&k.to_string()).copied());
        rows.push([
            format!("APC env steps/s, {k} actor{}", if k > 1 { "s" } else { "" }),
            format!("{rate:.1}"),
            theirs.map_or("-".into(), |t| format!("{t:.1} (PyTorch)")),
            ratio(rate, theirs),
            if k == 1 {
                ">= 1.0".into()
            } else {
                ">= 1.5".into()
            },
        ]);
    }
    let cost5 = rates[&1] / rates[&5] / 5.0;
    rows.push([
        "5-actor step cost / (5 x 1-actor step cost)".into(),
        format!("{cost5:.2}"),
        torch.as_ref().map_or("-".into(), |t| {
            let r = &t.apc_steps_per_s;
            format!("{:.2} (PyTorch)", r["1"] / r["5"] / 5.0)
        }),
        "-".into(),
        "< 0.6".into(),
    ]);
    eprintln!("act() ...");
    let (ours, na) = act_pair(
        &config,
        common,
        1,
        2000,
        std::time::Duration::ZERO,
        std::time::Duration::ZERO,
        &device,
    )?;
    rows.push([
        "act() p99, 2 actors (us)".into(),
        format!("{:.0} (median {:.0})", ours.p99_us, ours.median_us),
        format!("{:.0} (nalgebra, median {:.0})", na.p99_us, na.median_us),
        format!("{:.2}", ours.p99_us / na.p99_us),
        "<= 2".into(),
    ]);
    if let Some(t) = &torch {
        rows.push([
            "act() p99, 2 actors, PyTorch (us)".into(),
            format!("{:.0}", ours.p99_us),
            format!(
                "{:.0} (PyTorch, median {:.0})",
                t.act_us.p99, t.act_us.median
            ),
            format!("{:.2}", ours.p99_us / t.act_us.p99),
            "-".into(),
        ]);
    }
    eprintln!("flow pretraining ...");
    let flow = figures::flow_steps_per_s(&config, common.obs, common.act, flow_steps, &device)?;
    let theirs = torch.as_ref().map(|t| t.flow_steps_per_s);
    rows.push([
        "flow pretraining optimiser steps/s".into(),
        format!("{flow:.1}"),
        theirs.map_or("-".into(), |t| format!("{t:.1} (PyTorch)")),
        ratio(flow, theirs),
        ">= 1".into(),
    ]);
    for n in [1usize, 4] {
        let m = apc_rl::replay::replay_memory(common.obs, common.act, n + 1, 100_000);
        rows.push([
            format!("replay memory, {} actors, 100k steps (MB)", n + 1),
            format!("{:.1}", m.shared as f64 / 1e6),
            format!("{:.1} (one SAC buffer)", m.one_buffer as f64 / 1e6),
            format!("{:.3}", m.ratio()),
            format!("<= {:.1}", 1.0 + 0.1 * n as f64),
        ]);
    }
    let mut table = String::new();
    let _ = writeln!(
        table,
        "backend {:?}, obs {}, act {}, SAC {:?}, batch {}, engine {:?}, precision {:?}{}, acting weights {:?}, flow {} couplings {:?}, parallel updates {}{}",
        config.backend,
        common.obs,
        common.act,
        config.sac.actor_hidden,
        config.sac.batch_size,
        config.sac.engine,
        config.sac.precision,
        if config.sac.precision == Precision::Bf16 && !apc_rl::nn::amx::available() {
            " (no AMX here: f32)"
        } else {
            ""
        },
        config.sac.act_precision,
        config.flow.couplings,
        config.flow.hidden,
        config.apc.parallel_updates,
        torch
            .as_ref()
            .map(|t| format!(", reference torch {} with {} threads", t.torch, t.threads))
            .unwrap_or_default()
    );
    let _ = writeln!(table);
    let _ = writeln!(table, "| figure | apc_rl | reference | ratio | target |");
    let _ = writeln!(table, "|---|---|---|---|---|");
    for r in &rows {
        let _ = writeln!(
            table,
            "| {} | {} | {} | {} | {} |",
            r[0], r[1], r[2], r[3], r[4]
        );
    }
    print!("{table}");
    if let Some(path) = out {
        std::fs::write(&path, &table).with_context(|| format!("writing {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

fn random_batch(obs: usize, act: usize, n: usize, seed: u64) -> Batch {
    let mut rng = stream(seed, "bench-batch");
    let normal = |rng: &mut _, k| apc_rl::rng::normal_vec(rng, k);
    Batch {
        obs: normal(&mut rng, n * obs),
        action: normal(&mut rng, n * act)
            .into_iter()
            .map(|x| x.clamp(-0.99, 0.99))
            .collect(),
        reward: normal(&mut rng, n),
        next_obs: normal(&mut rng, n * obs),
        terminated: (0..n).map(|i| i % 50 == 0).collect(),
        truncated: vec![false; n],
        len: n,
    }
}

fn sac_update(common: &Common, batch: usize, iters: usize) -> Result<()> {
    let (config, device) = common.load()?;
    let (obs, act) = (common.obs, common.act);
    let hidden = config.sac.actor_hidden.clone();
    let b = random_batch(obs, act, batch, 0);
    // Both engines (and, where the CPU has AMX, the hand-written one with bf16 products) from the
    // same weights and batch, timed in alternating rounds so that a change in the machine's
    // load shows in all of them.
    let mut variants = vec![
        (UpdateEngine::Autodiff, Precision::F32),
        (config.sac.engine, Precision::F32),
    ];
    if apc_rl::nn::amx::available() {
        variants.push((config.sac.engine, Precision::Bf16));
    }
    let mut learners: Vec<(Sac, _)> = variants
        .iter()
        .map(|&(engine, precision)| {
            let sac_config = SacConfig {
                batch_size: batch,
                engine,
                precision,
                ..config.sac.clone()
            };
            let mut sac = Sac::new(sac_config, obs, act, 1.0, &device, &mut stream(0, "bench"));
            let mut rng = stream(0, "bench-update");
            for _ in 0..3 {
                sac.update(&b, None, &mut rng);
            }
            (sac, rng)
        })
        .collect();
    let mut seconds = vec![0.0f64; variants.len()];
    let rounds = 2;
    for _ in 0..rounds {
        for (k, (sac, rng)) in learners.iter_mut().enumerate() {
            let start = Instant::now();
            for _ in 0..iters.div_ceil(rounds) {
                sac.update(&b, None, rng);
            }
            seconds[k] += start.elapsed().as_secs_f64();
        }
    }
    let timed = iters.div_ceil(rounds) * rounds;
    let per: Vec<f64> = seconds.iter().map(|s| s / timed as f64).collect();
    let per_update = per[1];
    for ((engine, precision), p) in variants.iter().zip(&per) {
        println!(
            "sac update ({:?}, engine {engine:?}, precision {precision:?}, obs {obs}, act {act}, batch {batch}, hidden {hidden:?}): {:.2} updates/s ({:.2} ms each, {timed} timed)",
            config.backend,
            1.0 / p,
            1e3 * p
        );
    }
    println!(
        "  engine {:?} against autodiff: {:.2}x the updates/s (on flex `auto` is the hand-written passes, elsewhere autodiff)",
        variants[1].0,
        per[0] / per[1]
    );
    match per.get(2) {
        Some(bf16) => println!(
            "  precision bf16 (AMX tiles) against f32: {:.2}x the updates/s",
            per[1] / bf16
        ),
        None => println!("  precision bf16: not timed, this CPU or kernel offers no AMX tiles"),
    }
    // The roofline: the update's own matrix products, timed alone with gemm.
    let matmuls = apc_rl::sac::products::update_matmuls(
        obs,
        act,
        &config.sac.actor_hidden,
        &config.sac.critic_hidden,
        batch,
    );
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    for threads in [1, cores] {
        let f = roofline::floor(&matmuls, threads, 20);
        println!(
            "  roofline, gemm on {threads} thread(s){}: its {:.2} GFLOP of matrix products take {:.2} ms ({:.1} GFLOP/s); the update runs at {:.0}% of that ({:.1} GFLOP/s)",
            if cfg!(feature = "avx512") {
                ", AVX-512 kernels allowed"
            } else {
                ""
            },
            f.flops / 1e9,
            1e3 * f.seconds,
            f.gflops(),
            100.0 * f.seconds / per_update,
            f.flops / per_update / 1e9
        );
    }
    // Each product in its own layout: gemm beside the project's products (`nn::panel`).
    let path = apc_rl::nn::simd::Path::best().name();
    for l in roofline::layouts(&matmuls, 10) {
        let mm = l.mm;
        let gflops = |s: f64| mm.flops() / s / 1e9;
        println!(
            "  product [{}, {}] x [{}, {}]{}{} x{}: gemm {:.1} GFLOP/s, apc_rl's ({path} path) {:.1} ({:.2}x)",
            mm.m,
            mm.k,
            mm.k,
            mm.n,
            if mm.a_t { ", a stored transposed" } else { "" },
            if mm.b_t { ", b stored transposed" } else { "" },
            mm.count,
            gflops(l.gemm),
            gflops(l.own),
            l.gemm / l.own
        );
    }
    // The machine's limit: the FMA peak of each vector path, one thread and every thread.
    let flops = apc_rl::sac::products::total_flops(&matmuls);
    println!(
        "  the update's products: {:.3} GFLOP ({} shapes); the f32 update does {:.1} GFLOP/s",
        flops / 1e9,
        matmuls.len(),
        flops / per_update / 1e9
    );
    for width in peak::Width::available() {
        let one = peak::gflops(width, 1, 0.3).unwrap_or(f64::NAN);
        let all = peak::gflops(width, cores, 0.3).unwrap_or(f64::NAN);
        println!(
            "  FMA peak, {} registers only: {one:.1} GFLOP/s on 1 thread, {all:.1} on {cores}; the f32 update runs at {:.0}% of the {cores}-thread peak ({:.0}% of 1 thread's)",
            width.name(),
            100.0 * flops / per_update / 1e9 / all,
            100.0 * flops / per_update / 1e9 / one,
        );
    }
    if let (Some(f), Some(bf16)) = (roofline::floor_bf16(&matmuls, 20), per.get(2)) {
        println!(
            "  roofline, bf16 on AMX tiles, 1 thread (products under 16 a side in f32): {:.2} ms ({:.1} GFLOP/s); the bf16 update runs at {:.0}% of that ({:.1} GFLOP/s)",
            1e3 * f.seconds,
            f.gflops(),
            100.0 * f.seconds / bf16,
            f.flops / bf16 / 1e9
        );
    }
    Ok(())
}

/// `apc bench dds`: see [`Bench::Dds`].
fn dds(
    config_path: &std::path::Path,
    priors: &[String],
    run: ProbeRun,
    learning_starts: u64,
    timings: &[String],
    repeat: u32,
) -> Result<()> {
    let rate = run.rate_hz;
    let mut config =
        Config::load(config_path).with_context(|| format!("loading {}", config_path.display()))?;
    for p in priors {
        let (name, dir) = p
            .split_once('=')
            .with_context(|| format!("--prior {p}: expected NAME=DIR"))?;
        config.apc.priors.push(apc_rl::apc::PriorSpec {
            name: name.into(),
            path: dir.into(),
        });
    }
    config.node.mode = apc_rl::config::node::ControlMode::Lockstep;
    // The probe never fails to answer: a long watchdog keeps zero commands out of the figure.
    config.node.watchdog_timeout_ms = config.node.watchdog_timeout_ms.max(5_000);
    let domain = apc_rl::ros::domain_from_env()?.unwrap_or(100 + (std::process::id() % 100) as u16);
    let work = tempfile_dir()?;
    println!(
        "observation -> command over DDS, lock-step at {rate} Hz, {} actor(s), learning from step {learning_starts}, domain {domain}",
        config.apc.priors.len() + 1
    );
    // Per timing: each repetition's p99 ratio to the floor's, and the node's own p99 (ms).
    let mut ratios: Vec<(String, Vec<f64>, Vec<f64>)> = timings
        .iter()
        .map(|t| (t.clone(), Vec::new(), Vec::new()))
        .collect();
    for r in 1..=repeat {
        if repeat > 1 {
            println!("== repetition {r} of {repeat}");
        }
        let mut floor_p99_us = None;
        for (timing, ratio, own) in &mut ratios {
            let p99 = dds_once(
                &mut config,
                &work,
                ProbeRun { domain, ..run },
                timing,
                learning_starts,
                &mut floor_p99_us,
                own,
            )?;
            if let (Some(f), true) = (floor_p99_us, timing != "none") {
                ratio.push(p99 / f);
            }
        }
    }
    if repeat > 1 {
        let list = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.2}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        for (timing, ratio, own) in &ratios {
            let own_line = format!(
                "the node's own p99 {} ms, median {:.2}",
                list(own),
                median(own)
            );
            if ratio.is_empty() {
                println!("update_timing {timing} over {repeat} repetitions: {own_line}");
            } else {
                println!(
                    "update_timing {timing} over {repeat} repetitions: p99 / nothing to compute's {}, median {:.2}x (target <= 1.25); {own_line} (target < 1 ms)",
                    list(ratio),
                    median(ratio)
                );
            }
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    Ok(())
}

/// The median of `v` (NaN when empty).
fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// One `apc bench dds` run of `timing` (`none` sets `floor_p99_us`); prints its figures and
/// returns the probe's p99 (us), pushing the node's own p99 (ms) onto `own_p99_ms`.
fn dds_once(
    config: &mut Config,
    work: &std::path::Path,
    run: ProbeRun,
    timing: &str,
    learning_starts: u64,
    floor_p99_us: &mut Option<f64>,
    own_p99_ms: &mut Vec<f64>,
) -> Result<f64> {
    let steps = run.steps;
    if timing == "none" {
        config.apc.learning_starts = steps + 1_000_000;
    } else {
        config.apc.learning_starts = learning_starts;
        config.node.update_timing = serde_yaml::from_str(timing).map_err(|_| {
            anyhow::anyhow!("--update-timing {timing}: none, before_act or after_act")
        })?;
    }
    let path = work.join(format!("{timing}.yaml"));
    let (report, out) = node_against_probe(config, &path, &[], run)?;
    let report = report?;
    let p99 = report.latency.p99_us as f64;
    let vs_floor = match *floor_p99_us {
        Some(f) if timing != "none" && f > 0.0 => {
            format!(
                " | p99 {:.2}x nothing to compute's (target <= 1.25)",
                p99 / f
            )
        }
        _ => String::new(),
    };
    if timing == "none" {
        *floor_p99_us = Some(p99);
    }
    println!(
        "update_timing {timing}: feedback published -> its command received: {} | timeouts {}, stray {}{vs_floor}",
        report.latency, report.timeouts, report.stray
    );
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        if line.starts_with("observation -> command") || line.starts_with("  ") {
            println!("  {}", line.trim_start());
        }
        if line.starts_with("observation -> command")
            && let Some(ms) = line
                .split("p99 ")
                .nth(1)
                .and_then(|r| r.split(' ').next())
                .and_then(|v| v.parse::<f64>().ok())
        {
            own_p99_ms.push(ms);
        }
    }
    Ok(p99)
}

/// `apc bench node`: see [`Bench::Node`].
fn node(
    config_path: &std::path::Path,
    actors: &[usize],
    steps: u64,
    warmup: u64,
    priorities: &[String],
    timings: &[String],
    repeat: u32,
) -> Result<()> {
    let base =
        Config::load(config_path).with_context(|| format!("loading {}", config_path.display()))?;
    let (obs, act) = (base.task.obs_dim, base.task.action_dim);
    let domain = apc_rl::ros::domain_from_env()?.unwrap_or(100 + (std::process::id() % 100) as u16);
    let work = tempfile_dir()?;
    println!(
        "learning throughput, obs {obs} / act {act}, SAC {:?}, batch {}: the node in lock-step over DDS (domain {domain}) against the core alone; {warmup} random steps, then {steps} timed",
        base.sac.actor_hidden, base.sac.batch_size
    );
    // Per actor count, update timing and priority: each repetition's ratio, node to core.
    let mut ratios: Vec<(String, Vec<f64>)> = Vec::new();
    for r in 1..=repeat {
        if repeat > 1 {
            println!("== repetition {r} of {repeat}");
        }
        for &k in actors {
            let set = NodeSet {
                base: &base,
                work: &work,
                steps,
                warmup,
                priorities,
                timings,
                domain,
            };
            for (label, ratio) in node_once(&set, k)? {
                match ratios.iter_mut().find(|(l, _)| *l == label) {
                    Some((_, v)) => v.push(ratio),
                    None => ratios.push((label, vec![ratio])),
                }
            }
        }
    }
    if repeat > 1 {
        for (label, v) in &ratios {
            let list = v
                .iter()
                .map(|x| format!("{x:.2}"))
                .collect::<Vec<_>>()
                .join(", ");
            println!(
                "{label} over {repeat} repetitions: {list} the core's, median {:.2}x (target >= 0.9)",
                median(v)
            );
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    Ok(())
}

/// What every set of [`node`] shares: the config, the work folder and the bench's options.
struct NodeSet<'a> {
    base: &'a Config,
    work: &'a std::path::Path,
    steps: u64,
    warmup: u64,
    priorities: &'a [String],
    timings: &'a [String],
    domain: u16,
}

/// One set of [`node`] with `k` actors: the core, then the node for each update timing and
/// priority; prints each and returns each node run's label and ratio to the core.
fn node_once(set: &NodeSet, k: usize) -> Result<Vec<(String, f64)>> {
    let NodeSet {
        base,
        work,
        steps,
        warmup,
        priorities,
        timings,
        domain,
    } = *set;
    let (obs, act) = (base.task.obs_dim, base.task.action_dim);
    let device = base.backend.device()?;
    let core = figures::apc_steps_per_s(base, obs, act, k, warmup, steps, &device)?;
    println!(
        "{k} actor(s), core (apc bench apc): {:.1} env steps/s, update {:.2} ms a step",
        core.steps_per_s, core.update_ms
    );
    std::io::stdout().flush().ok();
    let mut config = base.clone();
    config.apc.priors.clear();
    config.apc.method = if k > 1 {
        apc_rl::apc::Method::Apc
    } else {
        apc_rl::apc::Method::Sac
    };
    // The core's own priors (bench::agent's), written where the node loads them from.
    for (name, flow) in figures::random_priors(&config, obs, act, k - 1, &device) {
        let dir = work.join(&name);
        apc_rl::flow::store::save_prior(
            &dir,
            &flow,
            &apc_rl::flow::store::describe(&flow, &config.flow),
        )?;
        config.apc.priors.push(apc_rl::apc::PriorSpec {
            name,
            path: dir.display().to_string(),
        });
    }
    config.apc.learning_starts = warmup;
    config.apc.update_every = 1;
    config.node.mode = apc_rl::config::node::ControlMode::Lockstep;
    config.node.updates_per_step = 1;
    config.node.checkpoint.dir = None;
    config.node.checkpoint.every_steps = 0;
    config.node.watchdog_timeout_ms = config.node.watchdog_timeout_ms.max(5_000);
    let mut out = Vec::new();
    for (timing, priority) in timings
        .iter()
        .flat_map(|t| priorities.iter().map(move |p| (t, p)))
    {
        config.node.update_timing = serde_yaml::from_str(timing)
            .map_err(|_| anyhow::anyhow!("--update-timing {timing}: before_act or after_act"))?;
        config.node.update_priority = serde_yaml::from_str(priority).map_err(|_| {
            anyhow::anyhow!("--update-priority {priority}: auto, background or normal")
        })?;
        let path = work.join(format!("node-{k}-{timing}-{priority}.yaml"));
        let summary_path = work.join(format!("summary-{k}-{timing}-{priority}.json"));
        let (report, _) = node_against_probe(
            &config,
            &path,
            &["--summary".as_ref(), summary_path.as_os_str()],
            ProbeRun {
                steps: warmup + steps,
                rate_hz: 0.0,
                episode_len: config.task.max_episode_steps as u32,
                domain,
            },
        )?;
        let report = report?;
        let summary = apc_rl::ros::RunSummary::read(&summary_path)?;
        let rate = summary.learning_steps_per_s.unwrap_or(f64::NAN);
        let label =
            format!("{k} actor(s), node (update_timing {timing}, update_priority {priority})");
        println!(
            "{label}: {rate:.1} env steps/s, update rounds {:.2} ms | {:.2}x the core (target >= 0.9) | timeouts {}",
            summary.update_round_ms.unwrap_or(f64::NAN),
            rate / core.steps_per_s,
            report.timeouts
        );
        std::io::stdout().flush().ok();
        out.push((label, rate / core.steps_per_s));
    }
    Ok(out)
}

/// How [`node_against_probe`]'s robot stand-in runs.
struct ProbeRun {
    steps: u64,
    rate_hz: f64,
    episode_len: u32,
    domain: u16,
}

/// Writes `config` to `path`, runs `apc run --config PATH ARGS` in a child process and the
/// robot stand-in ([`apc_rl::ros::probe`]) against it here, then stops the child; the probe's
/// report (or why it failed) and the child's output.
fn node_against_probe(
    config: &Config,
    path: &std::path::Path,
    args: &[&std::ffi::OsStr],
    run: ProbeRun,
) -> Result<(
    Result<apc_rl::ros::probe::ProbeReport>,
    std::process::Output,
)> {
    std::fs::write(path, serde_yaml::to_string(config)?)?;
    let exe = std::env::current_exe().context("cannot find the apc binary")?;
    let child = std::process::Command::new(&exe)
        .args(["run", "--config"])
        .arg(path)
        .args(args)
        .env("ROS_DOMAIN_ID", run.domain.to_string())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .context("cannot start `apc run`")?;
    let probe = apc_rl::ros::probe::ProbeOptions {
        config: config.clone(),
        steps: run.steps,
        rate_hz: run.rate_hz,
        episode_len: run.episode_len,
        domain_id: run.domain,
        command_timeout: std::time::Duration::from_secs(5),
        discovery_timeout: std::time::Duration::from_secs(60),
    };
    let report = crate::runtime()?.block_on(apc_rl::ros::probe::run(probe));
    apc_rl::launch::interrupt_pid(child.id());
    let out = child.wait_with_output().context("waiting for `apc run`")?;
    Ok((report, out))
}

fn tempfile_dir() -> Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("apc-bench-dds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    Ok(dir)
}
