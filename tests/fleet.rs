//! The fleet across processes over real DDS on loopback: the PointMaze bridge (MuJoCo, Cyclone
//! DDS) as the robot's body, `apc run --learner remote` as the robot's node (RustDDS), and
//! `apc learn` as the learner, each its own process. Needs the bridge's virtual environment
//! (`make venv`, which `make test` runs first).

use apc_rl::ros::RunSummary;
use apc_rl::ros::fleet::learner::LearnSummary;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{Guard, bridge_sim, root, wait};

/// Each test its own domain (the test threads run side by side).
fn domain(offset: u16) -> u16 {
    190 + offset
}

/// The shipped PointMaze config with small networks, checkpoints every `every` steps, and
/// `extra` replacements.
fn config(dir: &Path, every: u64, extra: &[(&str, &str)]) -> PathBuf {
    let every = format!("every_steps: {every}");
    // The lock-step watchdog at 1 s: a Python bridge that stalls past 100 ms on a loaded
    // machine would get a zero command for the step it was already answered (counted late);
    // these tests are about the learner's link, tests/node.rs about the watchdog.
    let mut all = vec![
        ("every_steps: 10000", every.as_str()),
        ("watchdog_timeout_ms: 100 ", "watchdog_timeout_ms: 1000 "),
    ];
    all.extend_from_slice(extra);
    common::small_config("config/pointmaze.yaml", dir, &all)
}

/// `c` started, its output to `log` (stdout dropped).
fn spawn(mut c: Command, log: &Path) -> Guard {
    Guard(
        c.stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap(),
    )
}

fn learner(config: &Path, dir: &Path, domain: u16, resume: bool, log: &str) -> Guard {
    spawn(
        learner_command(config, dir, domain, resume, log),
        &dir.join(format!("{log}.log")),
    )
}

/// `apc learn` with its checkpoints in `dir`/ck and its summary in `dir`/`log`.json.
fn learner_command(config: &Path, dir: &Path, domain: u16, resume: bool, log: &str) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_apc"));
    c.current_dir(root())
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args(["learn", "--config", config.to_str().unwrap()])
        .args(["--checkpoint-dir", dir.join("ck").to_str().unwrap()])
        .args([
            "--summary",
            dir.join(format!("{log}.json")).to_str().unwrap(),
        ]);
    if resume {
        c.args(["--resume", dir.join("ck").to_str().unwrap()]);
    }
    c
}

fn robot(config: &Path, dir: &Path, domain: u16, steps: usize) -> Guard {
    robot_in(config, dir, domain, steps, "", "robot")
}

/// `apc run --learner remote` under namespace `ns` (`""`: the root), logging to `name`.log and
/// `name`.json.
fn robot_in(config: &Path, dir: &Path, domain: u16, steps: usize, ns: &str, name: &str) -> Guard {
    spawn(
        robot_command(config, dir, domain, steps, ns, name),
        &dir.join(format!("{name}.log")),
    )
}

/// `apc run --learner remote` for `steps` steps under `ns`, its summary in `dir`/`name`.json.
fn robot_command(
    config: &Path,
    dir: &Path,
    domain: u16,
    steps: usize,
    ns: &str,
    name: &str,
) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_apc"));
    c.current_dir(root())
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args(["run", "--config", config.to_str().unwrap()])
        .args(["--learner", "remote", "--steps", &steps.to_string()])
        .args([
            "--summary",
            dir.join(format!("{name}.json")).to_str().unwrap(),
        ]);
    if !ns.is_empty() {
        c.args(["--ros-args", "-r", &format!("__ns:=/{ns}")]);
    }
    c
}

fn body(dir: &Path, domain: u16, episodes: usize, steps: usize) -> Guard {
    body_in(dir, domain, episodes, steps, "", "bridge")
}

fn body_in(dir: &Path, domain: u16, episodes: usize, steps: usize, ns: &str, name: &str) -> Guard {
    spawn(
        body_command(domain, episodes, steps, ns),
        &dir.join(format!("{name}.log")),
    )
}

/// Lock-step steps per second at most, for a test that does something while a robot runs: an
/// unpaced robot on a fast, idle machine can finish first.
const PACED_HZ: &str = "400";

/// [`body_in`] at no more than [`PACED_HZ`] steps per second.
fn paced_body_in(
    dir: &Path,
    domain: u16,
    episodes: usize,
    steps: usize,
    ns: &str,
    name: &str,
) -> Guard {
    let mut c = body_command(domain, episodes, steps, ns);
    c.args(["--rate", PACED_HZ]);
    spawn(c, &dir.join(format!("{name}.log")))
}

/// The PointMaze bridge in lock-step for `episodes` of `steps`, under `ns`.
fn body_command(domain: u16, episodes: usize, steps: usize, ns: &str) -> Command {
    let mut c = bridge_sim("pointmaze", domain);
    c.args(["--episodes", &episodes.to_string()]).args([
        "--max-steps",
        &steps.to_string(),
        "--command-timeout",
        "5",
    ]);
    if !ns.is_empty() {
        c.args(["--namespace", ns]);
    }
    c
}

/// Ctrl-C (the learner checkpoints and stops), then its exit.
fn interrupt(child: &mut Child, what: &str) {
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let status = wait(child, Duration::from_secs(30), what);
    assert!(status.success(), "{what}: {status}");
}

fn read(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap_or_default()
}

/// The bridge answered every step in time with an accepted command.
fn every_step_answered(dir: &Path, steps: usize, episodes: usize) {
    every_step_answered_in(dir, "bridge", steps, episodes);
}

fn every_step_answered_in(dir: &Path, name: &str, steps: usize, episodes: usize) {
    let log = read(dir, &format!("{name}.log"));
    let line = log
        .lines()
        .find(|l| l.contains(" episodes, ") && l.contains("timeouts"))
        .unwrap_or_else(|| panic!("no summary in:\n{log}"));
    assert!(
        line.contains(&format!(
            "{steps} steps, {episodes} episodes, 0 timeouts, 0 late, 0 rejected"
        )),
        "{line}"
    );
}

fn summaries(dir: &Path, learn: &str) -> (RunSummary, LearnSummary) {
    let robot: RunSummary = serde_json::from_str(&read(dir, "robot.json")).unwrap();
    let learner: LearnSummary = serde_json::from_str(&read(dir, &format!("{learn}.json")))
        .unwrap_or_else(|e| panic!("{e}: {}", read(dir, &format!("{learn}.log"))));
    (robot, learner)
}

/// One learner, one body and one robot of `episodes` episodes of `length` steps in `d` on
/// `domain`, `during` run while they work; then the robot's and the body's ends, and the
/// learner stopped by Ctrl-C (it writes its checkpoint and summary). `during`'s result.
fn one_robot<T>(
    d: &Path,
    domain: u16,
    episodes: usize,
    length: usize,
    during: impl FnOnce() -> T,
) -> T {
    one_robot_with(d, domain, episodes, length, &[], &[], during)
}

/// [`one_robot`] with `extra` replacements in the config and `learner_args` for `apc learn`.
fn one_robot_with<T>(
    d: &Path,
    domain: u16,
    episodes: usize,
    length: usize,
    extra: &[(&str, &str)],
    learner_args: &[&str],
    during: impl FnOnce() -> T,
) -> T {
    let config = config(d, 10_000, extra);
    let mut c = learner_command(&config, d, domain, false, "learner");
    c.args(learner_args);
    let mut learn = spawn(c, &d.join("learner.log"));
    let mut sim = body(d, domain, episodes, length);
    let mut node = robot(&config, d, domain, episodes * length);
    let out = during();
    assert!(
        wait(&mut node, Duration::from_secs(120), "apc run").success(),
        "{}",
        read(d, "robot.log")
    );
    assert!(wait(&mut sim, Duration::from_secs(30), "the bridge").success());
    interrupt(&mut learn, "apc learn");
    out
}

#[test]
fn a_robot_acts_on_the_learner_s_snapshots_and_the_learner_stores_each_step_once() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (episodes, length) = (6, 50);
    let steps = episodes * length;
    one_robot(d, domain(0), episodes, length, || ());
    every_step_answered(d, steps, episodes);
    let (robot, learner) = summaries(d, "learner");
    let remote = robot.remote.expect("the robot's link in its summary");
    assert_eq!(remote.sent, steps as u64);
    assert!(remote.snapshots >= 1 && remote.version > 0, "{remote:?}");
    assert!(remote.lost_intervals_s.is_empty(), "{remote:?}");
    assert_eq!(remote.refused_snapshots, 0);
    assert_eq!(
        robot.update_rounds, remote.version,
        "the robot reports the version it acts with"
    );
    let counts = &learner.robots.robots["/apc"];
    assert_eq!(
        (
            counts.received,
            counts.stored,
            counts.duplicates,
            counts.missing
        ),
        (steps as u64, steps as u64, 0, 0),
        "{counts:?}"
    );
    assert_eq!(learner.steps, steps as u64);
    assert!(learner.update_rounds >= remote.version && learner.snapshots >= 1);
    // The robot's node wrote no checkpoint: the learner's is the run's.
    assert!(robot.checkpoint.is_none());
    assert!(d.join("ck/agent.ckpt").exists() && d.join("ck/robots.json").exists());
}

#[test]
fn a_learner_killed_and_resumed_loses_no_step_and_stores_none_twice() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let domain = domain(2);
    let config = config(d, 100, &[]);
    let mut first = learner(&config, d, domain, false, "first");
    let (episodes, length) = (60, 100);
    let steps = episodes * length;
    let mut sim = body(d, domain, episodes, length);
    let mut node = robot(&config, d, domain, steps);
    // Killed once its first checkpoint is on disk.
    let start = Instant::now();
    while !d.join("ck/robots.json").exists() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no checkpoint: {}",
            read(d, "first.log")
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    first.kill().unwrap();
    first.wait().unwrap();
    // The robot notices (its heartbeat timeout, 1 s) and goes on acting.
    std::thread::sleep(Duration::from_millis(1800));
    assert!(
        node.try_wait().unwrap().is_none(),
        "the robot finished before the learner came back: make the run longer"
    );
    let mut second = learner(&config, d, domain, true, "second");
    assert!(
        wait(&mut node, Duration::from_secs(180), "apc run").success(),
        "{}",
        read(d, "robot.log")
    );
    assert!(wait(&mut sim, Duration::from_secs(30), "the bridge").success());
    interrupt(&mut second, "the resumed apc learn");
    // Every step was commanded in time while the learner was gone.
    every_step_answered(d, steps, episodes);
    let log = read(d, "robot.log");
    assert_eq!(
        log.matches("learner `apc_learner` lost").count(),
        1,
        "{log}"
    );
    assert!(log.contains("learner `apc_learner` back after"), "{log}");
    let (robot, learner) = summaries(d, "second");
    let remote = robot.remote.unwrap();
    assert_eq!(remote.lost_intervals_s.len(), 1, "{remote:?}");
    assert!(remote.lost_intervals_s[0] >= 0.5, "{remote:?}");
    assert!(remote.resent > 0 && remote.dropped == 0, "{remote:?}");
    // Each of the robot's steps stored exactly once across the two learners: the resumed one
    // holds them all (its ledger counts on from the checkpoint's), none missing.
    let counts = &learner.robots.robots["/apc"];
    assert_eq!(counts.stored, steps as u64, "{counts:?}");
    assert_eq!(counts.missing, 0, "{counts:?}");
    assert_eq!(learner.steps, steps as u64, "{counts:?}");
    assert!(read(d, "second.log").contains("resumed"));
}

#[test]
fn a_learner_of_another_spec_is_refused_by_name_on_both_sides() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let domain = domain(4);
    let robot_config = config(d, 10_000, &[]);
    let other = d.join("other");
    std::fs::create_dir_all(&other).unwrap();
    let learner_config = config(&other, 10_000, &[("seed: 0", "seed: 7")]);
    let mut learn = learner(&learner_config, d, domain, false, "learner");
    let (episodes, length) = (2, 50);
    let mut sim = body(d, domain, episodes, length);
    let mut node = robot(&robot_config, d, domain, episodes * length);
    assert!(wait(&mut node, Duration::from_secs(120), "apc run").success());
    assert!(wait(&mut sim, Duration::from_secs(30), "the bridge").success());
    interrupt(&mut learn, "apc learn");
    let log = read(d, "robot.log");
    assert!(log.contains("its snapshots are refused"), "{log}");
    let learn_log = read(d, "learner.log");
    assert!(learn_log.contains("its steps are refused"), "{learn_log}");
    let (robot, learner) = summaries(d, "learner");
    let remote = robot.remote.unwrap();
    assert_eq!((remote.snapshots, remote.version), (0, 0), "{remote:?}");
    assert_eq!(learner.steps, 0);
    assert!(learner.refused > 0);
}

#[test]
fn two_robots_feed_one_learner_one_restarted_and_another_learner_ignored() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let domain = domain(6);
    let config = config(d, 10_000, &[]);
    // Another learner on the domain, under another id: the robots follow theirs.
    let other = d.join("other");
    std::fs::create_dir_all(&other).unwrap();
    let other_config = config_with_learner(&other, "other");
    let mut other_learn = learner(&other_config, d, domain, false, "other");
    let mut learn = learner(&config, d, domain, false, "learner");
    let (episodes, length) = (30, 100);
    let mut sim1 = paced_body_in(d, domain, episodes, length, "r1", "bridge1");
    let mut r1 = robot_in(&config, d, domain, episodes * length, "r1", "r1");
    // r2 runs a while, is killed with its body, and starts again.
    let mut sim2 = body_in(d, domain, 100, 100, "r2", "bridge2a");
    let mut r2 = robot_in(&config, d, domain, 10_000, "r2", "r2a");
    std::thread::sleep(Duration::from_secs(3));
    r2.kill().unwrap();
    r2.wait().unwrap();
    sim2.kill().unwrap();
    sim2.wait().unwrap();
    assert!(
        r1.try_wait().unwrap().is_none(),
        "r1 finished too soon: make it longer"
    );
    let mut sim2 = body_in(d, domain, 2, 50, "r2", "bridge2b");
    let mut r2 = robot_in(&config, d, domain, 100, "r2", "r2b");
    assert!(
        wait(&mut r2, Duration::from_secs(120), "r2 again").success(),
        "{}",
        read(d, "r2b.log")
    );
    assert!(wait(&mut sim2, Duration::from_secs(30), "r2's bridge").success());
    assert!(
        wait(&mut r1, Duration::from_secs(180), "r1").success(),
        "{}",
        read(d, "r1.log")
    );
    assert!(wait(&mut sim1, Duration::from_secs(30), "r1's bridge").success());
    interrupt(&mut learn, "apc learn");
    interrupt(&mut other_learn, "the other apc learn");
    // r1 was commanded in time all along, whatever happened to r2.
    every_step_answered_in(d, "bridge1", episodes * length, episodes);
    every_step_answered_in(d, "bridge2b", 100, 2);
    let log = read(d, "r1.log");
    assert_eq!(log.matches("another learner `other`").count(), 1, "{log}");
    let r1_summary: RunSummary = serde_json::from_str(&read(d, "r1.json")).unwrap();
    let remote = r1_summary.remote.unwrap();
    assert!(
        remote.snapshots >= 1 && remote.lost_intervals_s.is_empty(),
        "{remote:?}"
    );
    let learner: LearnSummary = serde_json::from_str(&read(d, "learner.json")).unwrap();
    let r1_counts = &learner.robots.robots["/r1/apc"];
    assert_eq!(
        r1_counts.stored,
        (episodes * length) as u64,
        "{r1_counts:?}"
    );
    // r2's two runs: the second's 100 steps stored after the first's, nothing counted
    // missing between them (the new run numbers on past the old one), none twice.
    let r2_counts = &learner.robots.robots["/r2/apc"];
    assert!(r2_counts.stored >= 100, "{r2_counts:?}");
    assert_eq!(
        (r2_counts.missing, r2_counts.duplicates),
        (0, 0),
        "{r2_counts:?}"
    );
    assert_eq!(learner.steps, r1_counts.stored + r2_counts.stored);
    // The other learner stored nothing: every step named the robots' learner.
    let other: LearnSummary = serde_json::from_str(&read(d, "other.json")).unwrap();
    assert_eq!(other.steps, 0, "{:?}", other.robots);
}

/// `config` with `node.remote.learner_id: id`.
fn config_with_learner(dir: &Path, id: &str) -> PathBuf {
    config_with_remote(dir, &format!("{{learner_id: {id}}}"))
}

/// `config` with `node.remote: remote` (a YAML flow mapping).
fn config_with_remote(dir: &Path, remote: &str) -> PathBuf {
    let path = config(dir, 10_000, &[]);
    let section = "node:                    # apc run: the ROS 2 node\n";
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(section), "the node section moved");
    let text = text.replace(section, &format!("{section}  remote: {remote}\n"));
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn a_snapshot_older_than_its_limit_gives_the_zero_command_when_so_configured() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let domain = domain(10);
    // One snapshot only (the next would come in an hour), too old after half a second.
    let config = config_with_remote(
        d,
        "{max_snapshot_age_s: 0.5, on_learner_lost: zero, snapshot_period_ms: 3600000}",
    );
    let mut learn = learner(&config, d, domain, false, "learner");
    let (episodes, length) = (20, 100);
    let steps = episodes * length;
    let mut sim = body(d, domain, episodes, length);
    let mut node = robot(&config, d, domain, steps);
    assert!(
        wait(&mut sim, Duration::from_secs(120), "the bridge").success(),
        "{}",
        read(d, "bridge.log")
    );
    // Zero commands close no step: the node has fewer than `steps` and is stopped here.
    interrupt(&mut node, "apc run");
    interrupt(&mut learn, "apc learn");
    // Every step still got a command in time; those after the snapshot aged were zero.
    let log = read(d, "bridge.log");
    let line = log
        .lines()
        .find(|l| l.contains("timeouts"))
        .unwrap_or_default()
        .to_string();
    assert!(line.contains("0 timeouts, 0 late"), "{line}");
    let robot: RunSummary = serde_json::from_str(&read(d, "robot.json")).unwrap();
    let remote = robot.remote.unwrap();
    assert_eq!(remote.snapshots, 1, "{remote:?}");
    assert!(
        remote.lost_intervals_s.is_empty(),
        "the learner was there: {remote:?}"
    );
    assert!(
        robot.zero_commands > 100,
        "{} zero commands",
        robot.zero_commands
    );
    assert!(robot.commands > 0, "it acted before the snapshot aged");
    // The learner stored what was acted on, nothing for the zero commands.
    let learner: LearnSummary = serde_json::from_str(&read(d, "learner.json")).unwrap();
    assert_eq!(learner.steps, remote.sent, "{remote:?}");
}
#[test]
fn the_fleet_launch_file_starts_a_learner_and_two_robots_with_one_command() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let config = config(d, 10_000, &[]);
    // The shipped file, in a folder of the test's, on its own domain, the first robot stopping
    // after 4,000 steps (which ends the launch).
    let out = d.join("fleet");
    let text = std::fs::read_to_string(root().join("launch/fleet_pointmaze.yaml"))
        .unwrap()
        .replace(
            "ROS_DOMAIN_ID: \"0\"",
            &format!("ROS_DOMAIN_ID: \"{}\"", domain(8)),
        )
        .replace("config/pointmaze.yaml", config.to_str().unwrap())
        .replace("runs/fleet", out.to_str().unwrap())
        .replace("--episodes-csv, ", "--steps, \"4000\", --episodes-csv, ")
        // robot1's body paced: robot1 runs at least 10 s, long after robot2 has started on
        // a fast or a loaded machine alike
        .replace(
            "--namespace, r1]",
            &format!("--namespace, r1, --rate, \"{PACED_HZ}\"]"),
        )
        .replace(
            "r1-episodes.csv, --ros-args, -r, \"__ns:=/r1\"]\n    delay_s: 1",
            "r1-episodes.csv, --ros-args, -r, \"__ns:=/r1\"]\n    delay_s: 1\n    until_exit: true",
        );
    assert!(
        text.contains("until_exit: true") && text.contains("--rate"),
        "the launch file's robot1 moved:\n{text}"
    );
    let file = d.join("fleet.yaml");
    std::fs::write(&file, text).unwrap();
    let mut launch = Guard(
        Command::new(env!("CARGO_BIN_EXE_apc"))
            .current_dir(root())
            .args(["launch", file.to_str().unwrap()])
            .stdout(std::fs::File::create(d.join("launch.log")).unwrap())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let status = wait(&mut launch, Duration::from_secs(180), "apc launch");
    let log = read(d, "launch.log");
    assert!(status.success(), "{status}\n{log}");
    let learner: LearnSummary = serde_json::from_str(
        &std::fs::read_to_string(out.join("learn.json"))
            .unwrap_or_else(|e| panic!("no learn.json ({e}):\n{log}")),
    )
    .unwrap();
    // Both robots fed the one learner, each step once.
    for robot in ["/r1/apc", "/r2/apc"] {
        let c = learner
            .robots
            .robots
            .get(robot)
            .unwrap_or_else(|| panic!("{robot} sent nothing: {:?}\n{log}", learner.robots));
        assert!(
            c.stored > 0 && c.duplicates == 0 && c.missing == 0,
            "{robot}: {c:?}"
        );
    }
    assert_eq!(learner.robots.robots["/r1/apc"].stored, 4000);
    assert!(out.join("learner/agent.ckpt").exists());
}

/// Two Linux network namespaces joined by a veth pair (10.231.0.1 and .2), deleted when
/// dropped; `None`, with the reason, where they cannot be made (not root, no `ip netns`).
struct Namespaces {
    learner: String,
    robot: String,
    learner_link: String,
}

impl Namespaces {
    fn new() -> Result<Self, String> {
        let id = std::process::id();
        let ns = Self {
            learner: format!("apcfl{id}"),
            robot: format!("apcfr{id}"),
            learner_link: format!("afl{id}"),
        };
        let robot_link = format!("afr{id}");
        let ip = |args: &[&str]| -> Result<(), String> {
            let out = Command::new("ip")
                .args(args)
                .output()
                .map_err(|e| format!("ip: {e}"))?;
            if out.status.success() {
                Ok(())
            } else {
                Err(format!(
                    "ip {}: {}",
                    args.join(" "),
                    String::from_utf8_lossy(&out.stderr).trim()
                ))
            }
        };
        ip(&["netns", "add", &ns.learner])?;
        ip(&["netns", "add", &ns.robot])?;
        let (l, r) = (ns.learner.as_str(), ns.robot.as_str());
        let (vl, vr) = (ns.learner_link.as_str(), robot_link.as_str());
        ip(&["link", "add", vl, "type", "veth", "peer", "name", vr])?;
        ip(&["link", "set", vl, "netns", l])?;
        ip(&["link", "set", vr, "netns", r])?;
        for (n, v, addr) in [(l, vl, "10.231.0.1/24"), (r, vr, "10.231.0.2/24")] {
            ip(&["-n", n, "addr", "add", addr, "dev", v])?;
            ip(&["-n", n, "link", "set", "lo", "up"])?;
            ip(&["-n", n, "link", "set", v, "up", "multicast", "on"])?;
            // DDS discovery is multicast
            ip(&["-n", n, "route", "add", "224.0.0.0/4", "dev", v])?;
        }
        Ok(ns)
    }

    /// `cmd` run inside namespace `ns`.
    fn exec(ns: &str, cmd: &Command) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns])
            .arg(cmd.get_program())
            .args(cmd.get_args());
        if let Some(dir) = cmd.get_current_dir() {
            c.current_dir(dir);
        }
        for (k, v) in cmd.get_envs() {
            if let Some(v) = v {
                c.env(k, v);
            }
        }
        c
    }

    /// The learner's end of the link down (`false`) or up.
    fn link(&self, up: bool) {
        let state = if up { "up" } else { "down" };
        let ok = Command::new("ip")
            .args([
                "-n",
                &self.learner,
                "link",
                "set",
                &self.learner_link,
                state,
            ])
            .status()
            .unwrap();
        assert!(ok.success(), "cannot set the link {state}");
    }
}

impl Drop for Namespaces {
    fn drop(&mut self) {
        for ns in [&self.learner, &self.robot] {
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

#[test]
fn across_two_network_namespaces_a_cut_link_loses_no_step() {
    let ns = match Namespaces::new() {
        Ok(ns) => ns,
        Err(why) => {
            eprintln!("skipped: no network namespaces on this machine ({why})");
            return;
        }
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let domain = domain(12);
    let config = config(d, 10_000, &[]);
    // The learner alone in one namespace; the robot and its body in the other: every sample
    // between them crosses the veth pair.
    let (episodes, length) = (40, 100);
    let steps = episodes * length;
    let mut learn = spawn(
        Namespaces::exec(
            &ns.learner,
            &learner_command(&config, d, domain, false, "learner"),
        ),
        &d.join("learner.log"),
    );
    let mut sim = spawn(
        Namespaces::exec(
            &ns.robot,
            body_command(domain, episodes, length, "").args(["--rate", PACED_HZ]),
        ),
        &d.join("bridge.log"),
    );
    let mut node = spawn(
        Namespaces::exec(
            &ns.robot,
            &robot_command(&config, d, domain, steps, "", "robot"),
        ),
        &d.join("robot.log"),
    );
    // Cut for 2.5 s once the robot has its first snapshot from across the link.
    let start = Instant::now();
    while !read(d, "robot.log").contains("first snapshot from") {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no snapshot crossed:\n{}",
            read(d, "robot.log")
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    ns.link(false);
    std::thread::sleep(Duration::from_millis(2500));
    assert!(
        node.try_wait().unwrap().is_none(),
        "the robot finished during the cut: make it longer"
    );
    ns.link(true);
    assert!(
        wait(&mut node, Duration::from_secs(120), "apc run").success(),
        "{}",
        read(d, "robot.log")
    );
    assert!(wait(&mut sim, Duration::from_secs(30), "the bridge").success());
    interrupt(&mut learn, "apc learn");
    every_step_answered(d, steps, episodes);
    let log = read(d, "robot.log");
    assert_eq!(
        log.matches("learner `apc_learner` lost").count(),
        1,
        "{log}"
    );
    assert!(log.contains("back after"), "{log}");
    let (robot, learner) = summaries(d, "learner");
    let remote = robot.remote.unwrap();
    assert_eq!(remote.lost_intervals_s.len(), 1, "{remote:?}");
    assert!(
        remote.snapshots >= 2,
        "snapshots before and after the cut: {remote:?}"
    );
    let counts = &learner.robots.robots["/apc"];
    assert_eq!(
        (counts.stored, counts.missing),
        (steps as u64, 0),
        "{counts:?}"
    );
}

#[test]
fn the_learner_reports_itself_and_each_robot_to_rclpy() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let domain = domain(14);
    // rclpy (Fast DDS) reads the learner's TrainingStatus and /diagnostics meanwhile.
    let out = one_robot(d, domain, 4, 50, || {
        Command::new(common::python())
            .current_dir(root())
            .env("ROS_DOMAIN_ID", domain.to_string())
            .args(["tests/rclpy/learner_status.py", "--robot", "/apc"])
            .output()
            .unwrap()
    });
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stderr),
        read(d, "learner.log")
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let status = &report["status"];
    assert!(status["steps"].as_u64().unwrap() > 0, "{report}");
    assert_eq!(status["actor_names"][0], "prior_free", "{report}");
    let statuses = report["diagnostics"].as_array().unwrap();
    let learner = statuses
        .iter()
        .find(|s| s["name"] == "apc_learner: learner")
        .unwrap_or_else(|| panic!("{report}"));
    assert_eq!(learner["hardware_id"], "/apc_learner");
    assert_eq!(learner["level"], 0, "{report}");
    let robot = statuses
        .iter()
        .find(|s| s["name"] == "apc_learner: robot /apc")
        .unwrap_or_else(|| panic!("{report}"));
    assert_eq!(robot["level"], 0, "{report}");
    assert!(
        robot["values"]["received"]
            .as_str()
            .unwrap()
            .parse::<u64>()
            .unwrap()
            > 0,
        "{report}"
    );
}

/// A learner slower than its robot (300 update rounds a step) holds at most its inbox (here 32
/// steps): what comes beyond it is counted in its summary and warned about, the robot sends
/// it again, and no step is stored twice.
#[test]
fn a_learner_behind_its_robot_keeps_a_bounded_inbox_and_stores_no_step_twice() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (episodes, length) = (8, 50);
    let steps = (episodes * length) as u64;
    let health = d.join("learner-health.csv");
    one_robot_with(
        d,
        domain(16),
        episodes,
        length,
        &[("updates_per_step: 1 ", "updates_per_step: 300 ")],
        &[
            "--inbox-limit",
            "32",
            "--health-csv",
            health.to_str().unwrap(),
            "--health-period",
            "0.5",
        ],
        || (),
    );
    let (robot, learner) = summaries(d, "learner");
    assert_eq!(robot.remote.expect("the robot's link").sent, steps);
    let log = read(d, "learner.log");
    assert!(learner.inbox_full > 0, "{learner:?}\n{log}");
    assert!(log.contains("the learner is behind its robots"), "{log}");
    let counts = &learner.robots.robots["/apc"];
    assert!(
        counts.stored > 0 && counts.stored <= steps && learner.steps == counts.stored,
        "{counts:?}"
    );
    // The learner's health rows: its counts growing, the full inbox counted, its memory.
    let text = std::fs::read_to_string(&health).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(apc_rl::ros::health_log::LEARNER_HEADER));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert!(!rows.is_empty(), "{text}");
    assert!(
        rows.iter()
            .all(|r| r.len() == 8 && r[5] > 0.0 && r[6] > 0.0),
        "{text}"
    );
    assert!(
        rows.windows(2)
            .all(|w| w[0][1] <= w[1][1] && w[0][4] <= w[1][4]),
        "{text}"
    );
    // The last row is written as the learner stops: its counts are the summary's.
    let last = rows.last().unwrap();
    assert_eq!(last[1], learner.steps as f64, "{text}");
    assert_eq!(last[2], learner.update_rounds as f64, "{text}");
    assert_eq!(
        last[4], learner.inbox_full as f64,
        "the full inbox counted: {text}"
    );
}
