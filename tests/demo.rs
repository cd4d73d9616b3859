//! The demo path and its fault cases, with real processes: the simulator bridge (Python,
//! Cyclone DDS) and `apc` talking over DDS on loopback. Small networks and budgets.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{Guard, apc, bridge_sim, succeeded, wait};

fn domain(offset: u16) -> u16 {
    40 + (std::process::id() % 40) as u16 * 3 + offset
}

fn bridge(domain: u16, episodes: usize, log: &Path) -> Guard {
    Guard(
        bridge_sim("pointmaze", domain)
            .args(["--max-steps", "50", "--command-timeout", "10"])
            .args(["--episodes", &episodes.to_string()])
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap(),
    )
}

fn small_config(dir: &Path) -> PathBuf {
    common::small_config(
        "config/pointmaze.yaml",
        dir,
        &[
            ("every_steps: 10000", "every_steps: 100"),
            ("watchdog_timeout_ms: 100", "watchdog_timeout_ms: 300"),
        ],
    )
}

fn numbers(field: &str) -> Vec<f64> {
    field.split(';').map(|x| x.parse().unwrap()).collect()
}

fn rows(csv: &Path) -> Vec<String> {
    std::fs::read_to_string(csv)
        .unwrap_or_default()
        .lines()
        .skip(1)
        .map(str::to_string)
        .collect()
}

#[test]
fn the_demo_writes_a_run_folder_with_every_plot() {
    let dir = tempfile::tempdir().unwrap();
    let runs = dir.path().join("runs");
    let out = apc()
        .args([
            "demo",
            "--steps",
            "220",
            "--minutes",
            "3",
            "--hidden",
            "16,16",
        ])
        .args(["--learning-starts", "50", "--flow-epochs", "1"])
        .args(["--prior-bag", "pointmaze_top_right"])
        .args(["--runs", runs.to_str().unwrap()])
        .args(["--priors", dir.path().join("priors").to_str().unwrap()])
        .output()
        .unwrap();
    let stdout = succeeded(&out);
    let run: PathBuf = std::fs::read_dir(&runs)
        .unwrap()
        .next()
        .expect("no run folder")
        .unwrap()
        .path();
    assert!(
        run.file_name()
            .unwrap()
            .to_string_lossy()
            .ends_with("-pointmaze")
    );
    for f in [
        "config.yaml",
        "summary.json",
        "agent.ckpt",
        "episodes.csv",
        "selection.csv",
        "success.png",
        "return.png",
        "selection.png",
        "values.png",
    ] {
        let p = run.join(f);
        assert!(
            p.exists() && p.metadata().unwrap().len() > 0,
            "{} missing",
            p.display()
        );
    }
    let episodes = apc_rl::ros::run_logs::read_episodes(&run.join("episodes.csv")).unwrap();
    assert!(!episodes.is_empty());
    // The run's summary, as JSON, agrees with its logs.
    let summary = apc_rl::ros::RunSummary::read(&run.join("summary.json")).unwrap();
    assert_eq!(summary.episodes, episodes.len() as u64, "{summary:?}");
    assert!(
        summary.transitions >= 200 && summary.commands >= 200,
        "{summary:?}"
    );
    assert_eq!(
        summary.agent_steps, summary.transitions,
        "a fresh run: {summary:?}"
    );
    // The first episode (200 steps) ended after learning began at 50: each actor's latest mean Q
    // and log-probability are in its row.
    for column in [&episodes[0].mean_q, &episodes[0].mean_log_pi] {
        let v = numbers(column);
        assert!(
            v.len() == 2 && v.iter().all(|x| x.is_finite()),
            "{:?}",
            episodes[0]
        );
    }
    let selection = apc_rl::ros::run_logs::read_selection(&run.join("selection.csv")).unwrap();
    assert!(selection.len() >= 200);
    // After the warm-up each decision's probabilities are the arbitrator's softmax(Q / eta) of
    // the Q values written beside them (eta = 1).
    let mut checked = 0;
    for row in &selection {
        if row.warmup != 0 {
            continue;
        }
        let (p, q) = (numbers(&row.probabilities), numbers(&row.q_values));
        assert_eq!((p.len(), q.len()), (2, 2), "{row:?}");
        let z: f64 = q.iter().map(|x| x.exp()).sum();
        for (pi, qi) in p.iter().zip(&q) {
            assert!((pi - qi.exp() / z).abs() < 1e-3, "{row:?}");
        }
        checked += 1;
    }
    assert!(checked >= 100, "{checked} decisions after the warm-up");
    assert!(stdout.contains("run folder:"), "{stdout}");
    // The config in the run folder is the resolved one and loads as it is.
    let config = apc_rl::config::Config::load(run.join("config.yaml")).unwrap();
    assert_eq!(config.apc.priors.len(), 1);
    assert_eq!(config.sac.actor_hidden, vec![16, 16]);
}

/// `apc run` in its own process; its stderr lines are collected on a thread.
fn node(
    config: &Path,
    dir: &Path,
    domain: u16,
    steps: u64,
    resume: bool,
) -> (Child, std::sync::mpsc::Receiver<String>) {
    let mut cmd = apc();
    cmd.env("ROS_DOMAIN_ID", domain.to_string())
        .args(["run", "--config", config.to_str().unwrap()])
        .args(["--steps", &steps.to_string()])
        .args(["--episodes-csv", dir.join("episodes.csv").to_str().unwrap()]);
    if resume {
        cmd.args(["--resume", dir.to_str().unwrap()]);
    } else {
        cmd.args(["--checkpoint-dir", dir.to_str().unwrap()]);
    }
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let err = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    (child, rx)
}

fn wait_for(rx: &std::sync::mpsc::Receiver<String>, needle: &str, limit: Duration) -> String {
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline {
        if let Ok(line) = rx.recv_timeout(Duration::from_millis(100))
            && line.contains(needle)
        {
            return line;
        }
    }
    panic!("no log line with {needle:?} within {limit:?}");
}

/// A simulator that cannot start (here Cyclone DDS refuses a configuration file that does not
/// exist) ends the demo at once with an error naming the bridge and its log's last line,
/// instead of a node waiting for observations until its time budget runs out.
#[test]
fn a_bridge_that_exits_ends_the_demo_at_once_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let started = Instant::now();
    let out = apc()
        .env("CYCLONEDDS_URI", "file:///nonexistent/cyclonedds.xml")
        .args([
            "demo",
            "--steps",
            "200",
            "--minutes",
            "5",
            "--hidden",
            "16,16",
        ])
        .args(["--flow-epochs", "1", "--prior-bag", "pointmaze_top_right"])
        .args(["--runs", dir.path().join("runs").to_str().unwrap()])
        .args(["--priors", dir.path().join("priors").to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("the simulator bridge exited")
            && err.contains("bridge.log")
            && err.contains("DDSException"),
        "{err}"
    );
    // the prior's fit and the bridge's start, not the 5 minutes' budget
    assert!(
        started.elapsed() < Duration::from_secs(120),
        "{:?}",
        started.elapsed()
    );
}

#[test]
fn a_killed_bridge_gets_zero_and_a_restarted_one_is_served() {
    let dir = tempfile::tempdir().unwrap();
    let config = small_config(dir.path());
    let d = domain(0);
    let (mut node, logs) = node(&config, dir.path(), d, 10_000, false);
    let mut first = bridge(d, 100, &dir.path().join("bridge1.log"));
    wait_for(&logs, "episode 1:", Duration::from_secs(60));
    first.kill().unwrap();
    let _ = first.wait();
    let zero = wait_for(&logs, "zero command", Duration::from_secs(10));
    assert!(zero.contains("no observation"), "{zero}");
    // A new simulator: the node serves it without a restart.
    let log2 = dir.path().join("bridge2.log");
    let mut second = bridge(d, 2, &log2);
    assert!(wait(&mut second, Duration::from_secs(120), "the second bridge").success());
    let log = std::fs::read_to_string(&log2).unwrap();
    assert!(log.contains("100 steps, 2 episodes, 0 timeouts"), "{log}");
    wait_for(&logs, "inputs resumed", Duration::from_secs(5));
    unsafe {
        libc::kill(node.id() as libc::pid_t, libc::SIGINT);
    }
    assert!(wait(&mut node, Duration::from_secs(30), "apc run").success());
}

#[test]
fn a_killed_node_resumes_from_its_last_checkpoint_with_the_episodes_it_wrote() {
    let dir = tempfile::tempdir().unwrap();
    let config = small_config(dir.path());
    let d = domain(1);
    let (mut node1, logs) = node(&config, dir.path(), d, 10_000, false);
    let mut sim = bridge(d, 1000, &dir.path().join("bridge.log"));
    wait_for(&logs, "checkpoint", Duration::from_secs(60));
    wait_for(&logs, "episode 4:", Duration::from_secs(60));
    node1.kill().unwrap(); // SIGKILL: no shutdown checkpoint
    let _ = node1.wait();
    let before = rows(&dir.path().join("episodes.csv"));
    assert!(before.len() >= 4, "{before:?}"); // the row of episode 4 may die with the node
    let (mut node2, logs2) = node(&config, dir.path(), d, 120, true);
    let resumed = wait_for(&logs2, "resumed at step", Duration::from_secs(30));
    let step: u64 = resumed.rsplit(' ').next().unwrap().trim().parse().unwrap();
    assert!(step >= 100 && step.is_multiple_of(100), "{resumed}");
    // Every episode the first run recorded up to that checkpoint is still in the CSV.
    let ended_by_checkpoint = before
        .iter()
        .filter(|r| r.split(',').nth(2).unwrap().parse::<u64>().unwrap() <= step)
        .count();
    assert!(ended_by_checkpoint >= 1);
    assert!(wait(&mut node2, Duration::from_secs(60), "the resumed apc run").success());
    let after = rows(&dir.path().join("episodes.csv"));
    assert_eq!(
        &after[..before.len()],
        &before[..],
        "rows are appended, never rewritten"
    );
    assert!(
        after.len() > before.len(),
        "the resumed run finished episodes too"
    );
    // The resumed run counts its steps on from the checkpoint.
    let first_resumed: u64 = after[before.len()]
        .split(',')
        .nth(2)
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        first_resumed > step,
        "{after:#?}\nbefore {}\n{}",
        before.len(),
        std::fs::read_to_string(dir.path().join("bridge.log")).unwrap()
    );
    let _ = sim.kill();
    let _ = sim.wait();
}

#[test]
fn the_experiment_runner_writes_its_table_and_charts_for_a_tiny_suite() {
    let dir = tempfile::tempdir().unwrap();
    let out = apc()
        .args([
            "experiment",
            "--suite",
            "tiny",
            "--seeds",
            "1",
            "--first-seed",
            "2",
            "--steps",
            "120",
        ])
        .args([
            "--hidden",
            "16,16",
            "--learning-starts",
            "40",
            "--flow-epochs",
            "1",
        ])
        .args(["--out", dir.path().join("exp").to_str().unwrap()])
        .args(["--priors", dir.path().join("priors").to_str().unwrap()])
        .output()
        .unwrap();
    succeeded(&out);
    let folder = std::fs::read_dir(dir.path().join("exp"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let results = rows(&folder.join("results.csv"));
    assert_eq!(results.len(), 2, "{results:?}");
    assert!(
        results[0].contains(",apc,2,") && results[1].contains(",sac,2,"),
        "{results:?}"
    );
    for r in &results {
        let steps: u64 = r.split(',').nth(3).unwrap().parse().unwrap();
        assert!(steps >= 120, "{r}");
    }
    let md = std::fs::read_to_string(folder.join("results.md")).unwrap();
    assert!(md.contains("| apc |") && md.contains("| sac |"), "{md}");
    for f in ["success_bars.png", "return_bars.png"] {
        assert!(folder.join(f).metadata().unwrap().len() > 1000, "{f}");
    }
}

#[test]
fn a_paper_suite_in_a_fixed_folder_resumes_its_runs_and_skips_finished_ones() {
    let dir = tempfile::tempdir().unwrap();
    let suite = dir.path().join("suite");
    let run = |steps: &str| {
        let out = apc()
            .args(["experiment", "--suite", "tiny", "--methods", "sac"])
            .args(["--seeds", "1", "--steps", steps, "--paper"])
            .args(["--hidden", "16,16", "--learning-starts", "40"])
            .args(["--dir", suite.to_str().unwrap()])
            .args(["--priors", dir.path().join("priors").to_str().unwrap()])
            .output()
            .unwrap();
        succeeded(&out)
    };
    let first = run("250");
    assert!(!first.contains("resuming"), "{first}");
    let second = run("500");
    assert!(second.contains("resuming at step 250"), "{second}");
    let folder = std::fs::read_dir(&suite)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.is_dir())
        .unwrap();
    // The paper's PointMaze settings: five simulators, one update round per vector step.
    let config = std::fs::read_to_string(folder.join("config.yaml")).unwrap();
    assert!(config.contains("update_every: 5"), "{config}");
    assert!(
        folder.join("agent.replay").exists(),
        "no replay memory beside the checkpoint"
    );
    let steps = apc_rl::checkpoint::saved_steps(folder.join("agent.ckpt")).unwrap();
    assert!(steps >= 500, "{steps}");
    let envs: std::collections::BTreeSet<String> = rows(&folder.join("episodes.csv"))
        .iter()
        .map(|r| r.split(',').next().unwrap().to_string())
        .collect();
    assert!(envs.len() > 1, "episodes from one simulator only: {envs:?}");
    let third = run("500");
    assert!(third.contains("not run again"), "{third}");
    assert_eq!(
        apc_rl::checkpoint::saved_steps(folder.join("agent.ckpt")).unwrap(),
        steps
    );
}
