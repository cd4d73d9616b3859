//! The prior's samples beside its demonstrations (the paper's Fig. 4a), written into a prior's
//! folder after `apc pretrain`: `samples.csv` (for a few demonstrated states, the demonstrated
//! actions of the nearest states and actions drawn from `T(z; s)`, `z ~ N(0, sigma^2 I)`) and
//! `samples.png` drawn from it by the bridge's plotter. Whether the prior captured every mode of
//! the demonstrations is then something to look at, not to guess from an NLL.

use anyhow::{Context, Result};
use apc_rl::flow::{DemoSet, Prior, RealNvp};
use std::io::Write;
use std::path::Path;

/// States shown.
const STATES: usize = 4;
/// Demonstrations shown per state (those of the nearest demonstrated states).
const NEAREST: usize = 200;
/// Prior samples per state.
const SAMPLES: usize = 500;

/// Indices of `STATES` demonstrated states spread over the set, and for each the `NEAREST`
/// demonstrations whose states are closest (per-dimension standardised distance).
fn neighbourhoods(demos: &DemoSet) -> Vec<(usize, Vec<usize>)> {
    let (n, d) = (demos.len(), demos.obs_dim);
    let row = |i: usize| &demos.obs[i * d..(i + 1) * d];
    let mut mean = vec![0.0f64; d];
    let mut var = vec![0.0f64; d];
    for i in 0..n {
        for (m, x) in mean.iter_mut().zip(row(i)) {
            *m += f64::from(*x) / n as f64;
        }
    }
    for i in 0..n {
        for ((v, m), x) in var.iter_mut().zip(&mean).zip(row(i)) {
            *v += (f64::from(*x) - m).powi(2) / n as f64;
        }
    }
    let scale: Vec<f64> = var.iter().map(|v| v.sqrt().max(1e-6)).collect();
    (0..STATES.min(n))
        .map(|k| {
            let centre = (2 * k + 1) * n / (2 * STATES);
            let c = row(centre);
            let mut by_distance: Vec<(f64, usize)> = (0..n)
                .map(|i| {
                    let dist = row(i)
                        .iter()
                        .zip(c)
                        .zip(&scale)
                        .map(|((x, y), s)| (f64::from(x - y) / s).powi(2))
                        .sum::<f64>();
                    (dist, i)
                })
                .collect();
            let keep = NEAREST.min(n);
            by_distance.select_nth_unstable_by(keep - 1, |a, b| a.0.total_cmp(&b.0));
            (
                centre,
                by_distance[..keep].iter().map(|&(_, i)| i).collect(),
            )
        })
        .collect()
}

/// Writes `dir/samples.csv` and, when the bridge's environment is there, `dir/samples.png`.
pub fn write(dir: &Path, flow: &RealNvp, demos: &DemoSet, seed: u64) -> Result<()> {
    let prior = Prior::from_flow(flow.clone());
    let mut rng = apc_rl::rng::stream(seed, "pretrain/samples");
    let path = dir.join("samples.csv");
    let mut csv = std::io::BufWriter::new(
        std::fs::File::create(&path).with_context(|| format!("cannot write {}", path.display()))?,
    );
    let actions: Vec<String> = (0..demos.act_dim).map(|j| format!("a{j}")).collect();
    writeln!(csv, "state,kind,{}", actions.join(","))?;
    let join = |a: &[f32]| {
        a.iter()
            .map(|x| format!("{x:.5}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    for (k, (centre, near)) in neighbourhoods(demos).into_iter().enumerate() {
        for i in near {
            let (_, a) = demos.gather(&[i]);
            writeln!(csv, "{k},demonstration,{}", join(&a))?;
        }
        let (s, _) = demos.gather(&[centre]);
        for _ in 0..SAMPLES {
            // The base distribution itself, unbounded (not the latent bound of acting).
            let z = prior.sample_base(f32::INFINITY, &mut rng);
            writeln!(csv, "{k},prior,{}", join(&prior.forward(&z, &s).0))?;
        }
    }
    csv.flush()?;
    let py = Path::new(".venv/bin/python");
    if !py.exists() {
        eprintln!(
            "{}: written; no samples.png (run `make venv` for the plotter)",
            path.display()
        );
        return Ok(());
    }
    let out = std::process::Command::new(py)
        .args(["-m", "apc_bridge", "plot-prior"])
        .arg(dir)
        .output()
        .context("cannot run the plotter")?;
    if !out.status.success() {
        eprintln!(
            "warning: no samples.png: {}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        );
    }
    Ok(())
}
