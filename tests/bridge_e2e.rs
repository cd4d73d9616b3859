//! `apc run` against the real simulator bridge, each in its own process, over DDS on loopback:
//! PointMaze (odometry in, TwistStamped out) and CarRacing (odometry + the latched track in,
//! steering / throttle out), with the bridge on Cyclone DDS; and PointMaze with the bridge on
//! real rclpy (PyPI's ROS 2 Jazzy, rmw_fastrtps_cpp: Fast DDS against the node's RustDDS), its
//! StepFeedback from apc_rl's interfaces as rosidl generated them. Needs the bridge's virtual
//! environment with those interfaces (`make venv`, which `make test` runs first).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;
use common::{Guard, bridge_sim_on, root, wait};

fn small_config(shipped: &str, dir: &Path, transport: &str) -> PathBuf {
    // Both transports with the shipped 100-ms watchdog: a step answered late would be a zero
    // command the bridge counts late, and the test counts those.
    let _ = transport;
    common::small_config(
        shipped,
        dir,
        &[("learning_starts: 30", "learning_starts: 40")],
    )
}

fn run_pair(task: &str, shipped: &str, episodes: usize, episode_steps: usize, domain: u16) {
    run_pair_on(task, shipped, episodes, episode_steps, domain, "cyclonedds");
}

fn run_pair_on(
    task: &str,
    shipped: &str,
    episodes: usize,
    episode_steps: usize,
    domain: u16,
    transport: &str,
) {
    let dir = tempfile::tempdir().unwrap();
    let config = small_config(shipped, dir.path(), transport);
    let csv = dir.path().join("episodes.csv");
    let bridge_log = dir.path().join("bridge.log");
    let mut bridge = Guard(
        bridge_sim_on(task, domain, transport)
            .args(["--episodes", &episodes.to_string()])
            .args([
                "--max-steps",
                &episode_steps.to_string(),
                // room for discovery and a loaded machine: every step is still answered
                "--command-timeout",
                "15",
            ])
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&bridge_log).unwrap())
            .spawn()
            .unwrap(),
    );
    let steps = episodes * episode_steps;
    let mut node = Guard(
        Command::new(env!("CARGO_BIN_EXE_apc"))
            .current_dir(root())
            .env("ROS_DOMAIN_ID", domain.to_string())
            .args(["run", "--config", config.to_str().unwrap()])
            .args(["--steps", &steps.to_string()])
            .args(["--episodes-csv", csv.to_str().unwrap()])
            .args(["--checkpoint-dir", dir.path().to_str().unwrap()])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let bridge_status = wait(&mut bridge, Duration::from_secs(240), "the bridge");
    let node_status = wait(&mut node, Duration::from_secs(60), "apc run");
    let log = std::fs::read_to_string(&bridge_log).unwrap();
    assert!(bridge_status.success(), "bridge failed:\n{log}");
    assert!(
        log.contains(&format!("transport: {}", transport_label(transport))),
        "the bridge did not run on {transport}:\n{log}"
    );
    assert!(node_status.success(), "apc run failed");
    // Every step was answered in time, with a command the bridge accepted.
    let summary = log
        .lines()
        .find(|l| l.contains(" episodes, ") && l.contains("timeouts"))
        .unwrap_or_else(|| panic!("no summary in:\n{log}"));
    assert!(
        summary.contains(&format!(
            "{steps} steps, {episodes} episodes, 0 timeouts, 0 late, 0 rejected"
        )),
        "{summary}"
    );
    let rows = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<&str> = rows.lines().skip(1).collect();
    assert_eq!(rows.len(), episodes, "{rows:?}");
    for row in rows {
        let length: usize = row.split(',').nth(3).unwrap().parse().unwrap();
        assert_eq!(length, episode_steps, "{row}");
    }
    assert!(dir.path().join("agent.ckpt").exists());
}

fn domain(offset: u16) -> u16 {
    150 + (std::process::id() % 30) as u16 * 2 + offset
}

#[test]
fn pointmaze_bridge_and_node_train_in_lock_step_across_processes() {
    run_pair("pointmaze", "config/pointmaze.yaml", 3, 40, domain(0));
}

#[test]
fn car_racing_node_reads_the_latched_track_and_drives_in_lock_step() {
    run_pair("car_racing", "config/car_racing.yaml", 2, 30, domain(1));
}

fn transport_label(transport: &str) -> &'static str {
    match transport {
        "rclpy" => "rclpy, rmw_fastrtps_cpp",
        _ => "Cyclone DDS",
    }
}

#[test]
fn pointmaze_bridge_on_real_rclpy_and_fast_dds_trains_the_node_in_lock_step() {
    run_pair_on(
        "pointmaze",
        "config/pointmaze.yaml",
        2,
        40,
        domain(2),
        "rclpy",
    );
}
