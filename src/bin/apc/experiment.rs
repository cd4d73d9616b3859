//! `apc experiment --suite NAME --seeds N`: the paper's questions as suites of runs, each run
//! through the same bridge and node as the demo, then a table (results.csv, results.md) and a
//! bar chart of final success and return per method.

use super::demo::{RunSpec, civil_now, run_once};

use anyhow::{Result, bail};
use apc_rl::apc::Method;
use std::io::Write;
use std::path::{Path, PathBuf};

/// One run of a suite before seeds: a condition and a method.
struct Cell {
    condition: String,
    /// What `--goals` selects by: the PointMaze goal or the kitchen prior's task.
    goal: String,
    method: String,
    spec: RunSpec,
}

/// Options of the command (also its command-line arguments).
#[derive(clap::Args, Debug)]
pub struct ExperimentOptions {
    /// The experiment.
    #[arg(long, value_enum)]
    pub suite: crate::args::SuiteArg,
    /// Seeds per method and condition.
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// The first seed: the runs take seeds `first_seed .. first_seed + seeds` (to add seeds to
    /// a suite run before, in its own folder or the same one with `--dir`).
    #[arg(long, default_value_t = 0)]
    pub first_seed: u64,
    /// Environment steps per run.
    #[arg(long, default_value_t = 20_000)]
    pub steps: u64,
    /// Time cap per run in minutes.
    #[arg(long, default_value_t = 30.0)]
    pub minutes: f64,
    /// Only these methods (apc, sac, parrot, il, qfilter, and the ablation's variants), in the
    /// suite's order; all of the suite's by default.
    #[arg(long, value_delimiter = ',')]
    pub methods: Vec<String>,
    /// Only these goals (PointMaze suites: top_left, top_right, bottom_left; kitchen: the
    /// prior's task, slide_cabinet or light_switch, or none for SAC without a prior), in the
    /// suite's order; all by default.
    #[arg(long, value_delimiter = ',')]
    pub goals: Vec<String>,
    #[command(flatten)]
    pub training: super::demo::TrainingArgs,
    /// Output folder.
    #[arg(long, default_value = "runs/experiments")]
    pub out: PathBuf,
    /// The suite's folder itself (instead of a new dated one under --out). Runs already in it
    /// continue from their checkpoints (and replay memories); finished runs are not run again.
    /// For long runs: the same command resumes an interrupted suite.
    #[arg(long)]
    pub dir: Option<PathBuf>,
}

const METHODS: [(&str, Method); 5] = [
    ("apc", Method::Apc),
    ("sac", Method::Sac),
    ("parrot", Method::Parrot),
    ("il", Method::Il),
    ("qfilter", Method::Qfilter),
];

fn cells(o: &ExperimentOptions) -> Result<Vec<Cell>> {
    let base = |task: &str, goal: Option<&str>, bag: Option<&str>, method: Method| RunSpec {
        task: task.into(),
        goal: goal.map(str::to_string),
        prior_bags: bag.map(str::to_string).into_iter().collect(),
        method: Some(method),
        learned_selector: false,
        reward_sharing: true,
        minutes: o.minutes,
        steps: Some(o.steps),
        episode_steps: None,
        training: o.training.clone(),
        seed: 0,
        run: PathBuf::new(),
        progress: false,
        resume: false,
    };
    let mut out = Vec::new();
    match o.suite.name() {
        // (i): the prior comes from bottom_right's demonstrations; trained on the other goals.
        "misaligned" | "aligned" => {
            for goal in ["top_left", "top_right", "bottom_left"] {
                let bag = if o.suite == crate::args::SuiteArg::Misaligned {
                    "pointmaze_bottom_right".to_string()
                } else {
                    format!("pointmaze_{goal}")
                };
                for (name, m) in METHODS {
                    out.push(Cell {
                        condition: format!("goal {goal} with prior {bag}"),
                        goal: goal.into(),
                        method: name.into(),
                        spec: base("pointmaze", Some(goal), Some(&bag), m),
                    });
                }
            }
        }
        // (iii): CarRacing with the sub-optimal driver's demonstrations.
        "suboptimal" => {
            for (name, m) in METHODS {
                out.push(Cell {
                    condition: "car_racing with prior car_racing".into(),
                    goal: String::new(),
                    method: name.into(),
                    spec: base("car_racing", None, Some("car_racing"), m),
                });
            }
        }
        // (iv): arbitrator vs learned selector, reward sharing on / off.
        "ablation" => {
            for (name, learned, sharing) in [
                ("apc", false, true),
                ("apc_learned_selector", true, true),
                ("apc_no_reward_sharing", false, false),
            ] {
                let mut spec = base("car_racing", None, Some("car_racing"), Method::Apc);
                spec.learned_selector = learned;
                spec.reward_sharing = sharing;
                out.push(Cell {
                    condition: "car_racing with prior car_racing".into(),
                    goal: String::new(),
                    method: name.into(),
                    spec,
                });
            }
        }
        // FrankaKitchen microwave with each available task's prior, and SAC without one as the
        // reference the paper measures the speed-up against.
        "kitchen" => {
            for task in ["slide_cabinet", "light_switch"] {
                let bag = format!("franka_kitchen_{task}");
                out.push(Cell {
                    condition: format!("microwave with prior {bag}"),
                    goal: task.into(),
                    method: "apc".into(),
                    spec: base("franka_kitchen", Some("microwave"), Some(&bag), Method::Apc),
                });
            }
            out.push(Cell {
                condition: "microwave without prior".into(),
                goal: "none".into(),
                method: "sac".into(),
                spec: base("franka_kitchen", Some("microwave"), None, Method::Sac),
            });
        }
        // A few seconds per run: the runner's own check.
        "tiny" => {
            for (name, m) in [("apc", Method::Apc), ("sac", Method::Sac)] {
                let mut spec = base(
                    "pointmaze",
                    Some("top_left"),
                    Some("pointmaze_bottom_right"),
                    m,
                );
                spec.episode_steps = Some(40);
                out.push(Cell {
                    condition: "goal top_left with prior pointmaze_bottom_right".into(),
                    goal: "top_left".into(),
                    method: name.into(),
                    spec,
                });
            }
        }
        other => bail!(
            "--suite {other}: one of misaligned, aligned, suboptimal, ablation, kitchen, tiny"
        ),
    }
    Ok(out)
}

/// `(condition, method, final success per seed, final return per seed, steps to 100% per seed)`.
type Row = (String, String, Vec<f64>, Vec<f64>, Vec<Option<u64>>);

struct Episode {
    end_step: u64,
    ret: f64,
    success: bool,
}

fn episodes(run: &Path) -> Vec<Episode> {
    // A run that wrote no episodes yet has no file; a damaged one is read as far as it goes.
    apc_rl::ros::run_logs::read_episodes(&run.join("episodes.csv"))
        .unwrap_or_default()
        .into_iter()
        .map(|r| Episode {
            end_step: r.end_step,
            ret: r.episode_return,
            success: r.success == 1,
        })
        .collect()
}

/// Steps at which the success rate over the last `window` episodes first reached 100%.
fn steps_to_full(eps: &[Episode], window: usize) -> Option<u64> {
    (window..=eps.len())
        .find(|&i| eps[i - window..i].iter().all(|e| e.success))
        .map(|i| eps[i - 1].end_step)
}

fn mean_std(xs: &[f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = xs.iter().sum::<f64>() / xs.len() as f64;
    let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xs.len() as f64;
    (m, v.sqrt())
}

/// Keeps the cells whose `key` is in `wanted` (all when it is empty); a wanted value no cell has
/// is refused by name, with the ones the suite has.
fn keep(
    cells: &mut Vec<Cell>,
    wanted: &[String],
    key: fn(&Cell) -> &str,
    (suite, flag, what): (&str, &str, &str),
) -> Result<()> {
    if wanted.is_empty() {
        return Ok(());
    }
    let mut known: Vec<&str> = Vec::new();
    for c in cells.iter() {
        let k = key(c);
        if !k.is_empty() && !known.contains(&k) {
            known.push(k);
        }
    }
    if let Some(w) = wanted.iter().find(|w| !known.contains(&w.as_str())) {
        if known.is_empty() {
            bail!("{flag}: suite {suite} has one condition only (no `{w}`)");
        }
        bail!(
            "{flag}: suite {suite} has no {what} `{w}` (it has {})",
            known.join(", ")
        );
    }
    cells.retain(|c| wanted.iter().any(|w| w == key(c)));
    Ok(())
}

/// Runs a suite; returns its folder.
pub fn experiment(o: &ExperimentOptions) -> Result<PathBuf> {
    let mut cells = cells(o)?;
    let suite = o.suite.name();
    keep(
        &mut cells,
        &o.methods,
        |c| &c.method,
        (suite, "--methods", "method"),
    )?;
    keep(
        &mut cells,
        &o.goals,
        |c| &c.goal,
        (suite, "--goals", "goal"),
    )?;
    let resume = o.dir.is_some();
    let dir = o
        .dir
        .clone()
        .unwrap_or_else(|| o.out.join(format!("{}-{}", civil_now(), o.suite)));
    std::fs::create_dir_all(&dir)?;
    let total = cells.len() as u64 * o.seeds;
    println!(
        "suite {}: {} run(s) of {} steps (at most {:.1} min each) -> {}",
        o.suite,
        total,
        o.steps,
        o.minutes,
        dir.display()
    );
    let mut csv = std::fs::File::create(dir.join("results.csv"))?;
    writeln!(
        csv,
        "condition,method,seed,steps,episodes,final_success_rate,final_return,steps_to_100pct,run"
    )?;
    let mut table: Vec<Row> = Vec::new();
    let mut k = 0;
    for cell in cells {
        let mut succ = Vec::new();
        let mut rets = Vec::new();
        let mut full = Vec::new();
        for seed in o.first_seed..o.first_seed + o.seeds {
            k += 1;
            let mut spec = cell.spec.clone();
            spec.seed = seed;
            spec.resume = resume;
            spec.run = dir.join(format!(
                "{}-{}-seed{seed}",
                cell.condition.replace([' ', ','], "_").replace("__", "_"),
                cell.method
            ));
            println!(
                "[{k}/{total}] {} / {} / seed {seed}",
                cell.condition, cell.method
            );
            let r = run_once(&spec)?;
            let eps = episodes(&r.run);
            let last: Vec<&Episode> = eps.iter().rev().take(20).collect();
            let sr = if last.is_empty() {
                0.0
            } else {
                last.iter().filter(|e| e.success).count() as f64 / last.len() as f64
            };
            let fr = if last.is_empty() {
                f64::NAN
            } else {
                last.iter().map(|e| e.ret).sum::<f64>() / last.len() as f64
            };
            let tf = steps_to_full(&eps, 10);
            writeln!(
                csv,
                "{},{},{seed},{},{},{sr:.3},{fr:.3},{},{}",
                cell.condition,
                cell.method,
                r.summary.agent_steps,
                eps.len(),
                tf.map_or(String::new(), |s| s.to_string()),
                r.run.display()
            )?;
            csv.flush()?;
            succ.push(sr);
            rets.push(fr);
            full.push(tf);
        }
        table.push((cell.condition, cell.method, succ, rets, full));
    }
    let mut md = String::new();
    md.push_str(&format!(
        "# suite {}\n\n{} seed(s), {} steps per run; final = mean over the last 20 episodes; steps to 100% = first time 10 consecutive episodes succeeded\n\n| condition | method | final success (mean ± std) | final return (mean ± std) | runs reaching 100% | steps to 100% (mean of those) |\n|---|---|---|---|---|---|\n",
        o.suite, o.seeds, o.steps
    ));
    for (cond, method, succ, rets, full) in &table {
        let (sm, ss) = mean_std(succ);
        let (rm, rs) = mean_std(rets);
        let reached: Vec<f64> = full.iter().flatten().map(|&s| s as f64).collect();
        md.push_str(&format!(
            "| {cond} | {method} | {:.0}% ± {:.0}% | {rm:.1} ± {rs:.1} | {}/{} | {} |\n",
            100.0 * sm,
            100.0 * ss,
            reached.len(),
            full.len(),
            if reached.is_empty() {
                "-".to_string()
            } else {
                format!("{:.0}", mean_std(&reached).0)
            }
        ));
    }
    std::fs::write(dir.join("results.md"), &md)?;
    print!("{md}");
    let plot = std::process::Command::new(".venv/bin/python")
        .args(["-m", "apc_bridge", "plot-suite"])
        .arg(&dir)
        .output()?;
    if !plot.status.success() {
        bail!("plotting failed: {}", String::from_utf8_lossy(&plot.stderr));
    }
    println!("results: {}", dir.display());
    Ok(dir)
}
