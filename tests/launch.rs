//! launch/apc_pointmaze.launch.py without ROS 2's launch (which PyPI lacks): the file is
//! evaluated with stand-ins of the launch classes (tests/launch/stub_launch.py), its two
//! processes are started with the command lines launch and launch_ros's Node() would build
//! (the bridge on rclpy, the node with `--ros-args -r __node:= -r __ns:= --params-file`), and
//! they train together in lock-step under the launch's namespace. Needs the venv (`make venv`).

use std::process::{Command, Stdio};
use std::time::Duration;

mod common;
use common::{Guard, python, root, wait};

#[test]
fn the_launch_file_s_processes_run_the_node_under_its_namespace_with_its_parameters() {
    let dir = tempfile::tempdir().unwrap();
    let domain = 12 + (std::process::id() % 8) as u16;
    let config = root().join("config/pointmaze.yaml");
    let out = Command::new(python())
        .arg(root().join("tests/launch/stub_launch.py"))
        .arg(root().join("launch/apc_pointmaze.launch.py"))
        .arg(root())
        .arg(dir.path())
        .arg("namespace:=/robot1")
        .arg(format!("config:={}", config.display()))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cmds: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let cmd = |key: &str| -> Vec<String> {
        cmds[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().to_string())
            .collect()
    };
    let (bridge_cmd, node_cmd) = (cmd("bridge"), cmd("node"));
    assert_eq!(node_cmd[0], "apc");
    assert!(
        node_cmd.contains(&"--params-file".to_string()),
        "{node_cmd:?}"
    );
    // The node as launch_ros starts it, in a folder of its own (its checkpoints are relative).
    let node_log = dir.path().join("node.log");
    let mut node = Guard(
        Command::new(env!("CARGO_BIN_EXE_apc"))
            .args(&node_cmd[1..])
            .current_dir(dir.path())
            .env("ROS_DOMAIN_ID", domain.to_string())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&node_log).unwrap())
            .spawn()
            .unwrap(),
    );
    assert_eq!(bridge_cmd[0], "python3");
    let bridge_log = dir.path().join("bridge.log");
    let mut bridge = Guard(
        Command::new(python())
            .args(&bridge_cmd[1..])
            .args([
                "--episodes",
                "2",
                "--max-steps",
                "30",
                // room for discovery between rclpy and the node on a loaded machine
                "--command-timeout",
                "15",
            ])
            .current_dir(root())
            .env("ROS_DOMAIN_ID", domain.to_string())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&bridge_log).unwrap())
            .spawn()
            .unwrap(),
    );
    let status = wait(&mut bridge, Duration::from_secs(120), "the bridge");
    // The launch file's OnProcessExit: the bridge ended, so the node is stopped.
    apc_rl::launch::stop_child(&mut node.0, Duration::from_secs(10));
    let blog = std::fs::read_to_string(&bridge_log).unwrap();
    let nlog = std::fs::read_to_string(&node_log).unwrap();
    assert!(status.success(), "bridge failed:\n{blog}\nnode:\n{nlog}");
    assert!(blog.contains("transport: rclpy"), "{blog}");
    // Every step answered in time under the launch's namespace.
    assert!(
        blog.contains("/robot1: 60 steps, 2 episodes, 0 timeouts, 0 late, 0 rejected commands"),
        "{blog}"
    );
    // The node took its name, namespace and parameters from launch_ros's arguments.
    assert!(nlog.contains("node /robot1/apc on domain"), "{nlog}");
    assert!(
        nlog.contains("--ros-args: parameter node.watchdog_timeout_ms = 100"),
        "{nlog}"
    );
    assert!(dir.path().join("runs/ros2/agent.ckpt").exists(), "{nlog}");
}
