//! `apc bench peers`: apc_rl's learning core beside the strongest ways a PyTorch or JAX user runs
//! the same work, in one run on one machine: PyTorch eager as the APC authors write it
//! (bench/torch_apc.py), PyTorch with stacked actors, `torch.compile` and fused Adam
//! (bench/torch_stacked.py), and JAX + optax with the whole step under one `jit`
//! (bench/jax_apc.py). Each peer prints one JSON object with its env steps/s per actor count;
//! the table puts apc_rl's beside the fastest peer's for each count.

use super::Common;
use super::figures;
use anyhow::{Context as _, Result, bail};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Options of `apc bench peers`.
#[derive(clap::Args)]
pub struct PeersBench {
    #[command(flatten)]
    common: Common,
    /// A Python with torch and jax, jaxlib, optax installed (a peer whose package is missing is
    /// reported as such and left out).
    #[arg(long)]
    python: PathBuf,
    /// Actor counts (1: plain SAC; n: n - 1 priors and the prior-free actor).
    #[arg(long, value_delimiter = ',', default_value = "1,2,5")]
    actors: Vec<usize>,
    /// Timed env steps per actor count (every side).
    #[arg(long, default_value_t = 200)]
    steps: u64,
    /// Steps in the replay memory before the timed ones (every side).
    #[arg(long, default_value_t = 300)]
    warmup: u64,
    /// Which peers to run, of `eager`, `stacked`, `jax`.
    #[arg(long, value_delimiter = ',', default_value = "eager,stacked,jax")]
    peers: Vec<String>,
}

/// A peer's output: env steps/s per actor count (the key, as text).
#[derive(serde::Deserialize)]
pub struct PeerFigures {
    pub apc_steps_per_s: BTreeMap<String, f64>,
}

/// The peer scripts, by name: (script in bench/, what it is).
const PEERS: [(&str, &str, &str); 3] = [
    ("eager", "torch_apc.py", "PyTorch eager, the authors' loop"),
    (
        "stacked",
        "torch_stacked.py",
        "PyTorch, stacked actors, torch.compile, fused Adam",
    ),
    ("jax", "jax_apc.py", "JAX + optax, one jit"),
];

/// Runs `script` (in bench/) with `python` and `args`, and parses its last line of JSON.
pub fn run_peer<T: serde::de::DeserializeOwned>(
    python: &Path,
    script: &str,
    args: &[String],
) -> Result<T> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("bench")
        .join(script);
    eprintln!("running {}", script.display());
    // Each peer runs as its users run it: its library's default threads, whatever this process
    // was started with.
    let out = std::process::Command::new(python)
        .env_remove("OMP_NUM_THREADS")
        .env_remove("MKL_NUM_THREADS")
        .env("JAX_PLATFORMS", "cpu")
        .arg(&script)
        .args(args)
        .output()
        .with_context(|| format!("starting {}", python.display()))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().last().unwrap_or_default().trim().to_string();
        bail!("{} failed ({}): {last}", script.display(), out.status);
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().unwrap_or_default();
    serde_json::from_str(line)
        .with_context(|| format!("parsing the output of {}: {line:?}", script.display()))
}

pub fn run(args: PeersBench) -> Result<()> {
    let (config, device) = args.common.load()?;
    let mut peer_args = vec!["--actors".to_string()];
    peer_args.extend(args.actors.iter().map(usize::to_string));
    peer_args.extend([
        "--steps".into(),
        args.steps.to_string(),
        "--warmup".into(),
        args.warmup.to_string(),
        "--obs".into(),
        args.common.obs.to_string(),
        "--act".into(),
        args.common.act.to_string(),
        "--hidden".into(),
    ]);
    peer_args.extend(config.sac.actor_hidden.iter().map(usize::to_string));
    let mut figures_of: Vec<(&str, Option<PeerFigures>)> = Vec::new();
    for name in &args.peers {
        let Some(&(name, script, _)) = PEERS.iter().find(|p| p.0 == name) else {
            bail!("unknown peer `{name}` (eager, stacked, jax)");
        };
        let mut these = peer_args.clone();
        if name == "eager" {
            these.extend([
                "--flow-steps".into(),
                "0".into(),
                "--act-iters".into(),
                "0".into(),
            ]);
        }
        match run_peer::<PeerFigures>(&args.python, script, &these) {
            Ok(f) => figures_of.push((name, Some(f))),
            Err(err) => {
                eprintln!("{name}: left out: {err:#}");
                figures_of.push((name, None));
            }
        }
    }
    let mut ours = BTreeMap::new();
    for &k in &args.actors {
        eprintln!("apc_rl, {k} actor(s) ...");
        let rate = figures::apc_steps_per_s(
            &config,
            args.common.obs,
            args.common.act,
            k,
            args.warmup,
            args.steps,
            &device,
        )?
        .steps_per_s;
        ours.insert(k, rate);
    }
    println!(
        "env steps/s of the learning core, obs {}, act {}, SAC {:?}, batch {}, {} timed steps after {} (peers: {})",
        args.common.obs,
        args.common.act,
        config.sac.actor_hidden,
        config.sac.batch_size,
        args.steps,
        args.warmup,
        PEERS
            .iter()
            .filter(|p| args.peers.iter().any(|n| n == p.0))
            .map(|p| format!("{} = {}", p.0, p.2))
            .collect::<Vec<_>>()
            .join("; ")
    );
    println!();
    let names: Vec<&str> = figures_of.iter().map(|(n, _)| *n).collect();
    println!(
        "| actors | apc_rl | {} | apc_rl / fastest peer | target |",
        names.join(" | ")
    );
    println!("|---|---|{}---|---|", "---|".repeat(names.len()));
    for (&k, &rate) in &ours {
        let theirs: Vec<Option<f64>> = figures_of
            .iter()
            .map(|(_, f)| {
                f.as_ref()
                    .and_then(|f| f.apc_steps_per_s.get(&k.to_string()).copied())
            })
            .collect();
        let fastest = theirs.iter().flatten().copied().fold(f64::NAN, f64::max);
        println!(
            "| {k} | {rate:.1} | {} | {} | >= 1.3 |",
            theirs
                .iter()
                .map(|t| t.map_or("-".to_string(), |t| format!("{t:.1}")))
                .collect::<Vec<_>>()
                .join(" | "),
            if fastest.is_nan() {
                "-".to_string()
            } else {
                format!("**{:.2}**", rate / fastest)
            }
        );
    }
    Ok(())
}
