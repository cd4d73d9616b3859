//! `apc run` as real rclpy (PyPI's ROS 2 Jazzy on Fast DDS, in the bridge's venv) sees it:
//! started with `--ros-args` the way launch_ros starts a node, it appears under its remapped
//! name and namespace with its topics resolved by ROS 2's rules, and its parameters are applied.
//! Needs the venv with rclpy (`make venv`, which `make test` runs first).

use std::process::{Command, Stdio};
use std::time::Duration;

mod common;
use common::{Guard, python, root, wait};

/// Every type hash apc_rl announces is the one rosidl wrote for the type (the venv's
/// `share/<pkg>/msg/<Type>.json`; apc_rl's own messages built into it by `make ros`).
#[test]
fn the_type_hash_table_is_rosidl_s() {
    for (ros_type, hash) in apc_rl::msgs::type_hashes::TYPE_HASHES {
        let (pkg, name) = ros_type.split_once("/msg/").unwrap();
        let file = root().join(format!(".venv/share/{pkg}/msg/{name}.json"));
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
        let rosidl = json["type_hashes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["type_name"] == *ros_type)
            .unwrap_or_else(|| panic!("{ros_type} not in {}", file.display()));
        assert_eq!(rosidl["hash_string"], *hash, "{ros_type}");
    }
}

/// A DDS domain per test (they run in parallel; `test` 0-8): 210-227, beside bridge_e2e's
/// 150-209 and below the long runs' 230-232 (security.rs's 224-229 run in another binary).
fn domain(test: u16) -> u16 {
    210 + (std::process::id() % 2) as u16 * 9 + test
}

#[test]
fn ros_args_rename_and_namespace_the_node_remap_its_topics_and_set_parameters() {
    let domain = domain(0);
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("apc.log");
    let mut node = Guard(
        Command::new(env!("CARGO_BIN_EXE_apc"))
            .current_dir(root())
            .env("ROS_DOMAIN_ID", domain.to_string())
            .args(["run", "--config", "config/pointmaze.yaml"])
            .args(["--ros-args", "-r", "__ns:=/robot1", "-r", "__node:=learner"])
            .args(["-r", "cmd_vel:=/base/cmd_vel", "-p", "apc.eta:=0.5"])
            .args(["--log-level", "info", "--"])
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap(),
    );
    let out = Command::new(python())
        .current_dir(root())
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args(["tests/rclpy/graph.py", "--node", "/robot1/learner"])
        .args(["--topic", "/base/cmd_vel", "--topic", "/robot1/apc/status"])
        .output()
        .unwrap();
    let _ = node.0.kill();
    let _ = wait(&mut node.0, Duration::from_secs(10), "apc run");
    let stderr = std::fs::read_to_string(&log).unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let graph: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let nodes: Vec<&str> = graph["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|n| n.as_str())
        .collect();
    assert!(nodes.contains(&"/robot1/learner"), "{graph}\n{stderr}");
    let topics = &graph["topics"];
    // relative names under the namespace, the remapped command where the remap sends it
    assert_eq!(
        topics["/robot1/odom"][0], "nav_msgs/msg/Odometry",
        "{graph}"
    );
    assert_eq!(
        topics["/robot1/apc/step"][0], "apc_rl/msg/StepFeedback",
        "{graph}"
    );
    assert_eq!(
        topics["/robot1/apc/status"][0], "apc_rl/msg/TrainingStatus",
        "{graph}"
    );
    assert_eq!(
        topics["/base/cmd_vel"][0], "geometry_msgs/msg/TwistStamped",
        "{graph}"
    );
    assert!(topics.get("/cmd_vel").is_none() && topics.get("/robot1/cmd_vel").is_none());
    // The node's own endpoints and services, with their ROS types, as `ros2 node info` shows.
    let own = &graph["node"];
    assert_eq!(
        own["publishers"]["/base/cmd_vel"][0], "geometry_msgs/msg/TwistStamped",
        "{graph}"
    );
    assert_eq!(
        own["subscriptions"]["/robot1/odom"][0], "nav_msgs/msg/Odometry",
        "{graph}"
    );
    for (service, ty) in [
        (
            "/robot1/learner/list_parameters",
            "rcl_interfaces/srv/ListParameters",
        ),
        ("/robot1/learner/save_checkpoint", "std_srvs/srv/Trigger"),
        ("/robot1/learner/set_explore", "std_srvs/srv/SetBool"),
    ] {
        assert_eq!(own["services"][service][0], ty, "{service}: {graph}");
    }
    // Every topic's endpoints carry their type's hash, the one rclpy gives its own publisher of
    // that type (`ros2 topic info -v`); /rosout's and /parameter_events' too (ros2-client's).
    let hashes = own["hashes"].as_object().unwrap();
    for topic in [
        "/base/cmd_vel",
        "/robot1/odom",
        "/robot1/apc/status",
        "/rosout",
    ] {
        assert!(hashes.contains_key(topic), "{topic}: {graph}");
    }
    for (topic, h) in hashes {
        let theirs = h["rclpy"].as_str().unwrap_or_default();
        assert!(theirs.starts_with("RIHS01_"), "{topic}: {h}");
        let ours = h["ours"].as_array().unwrap();
        assert!(!ours.is_empty(), "{topic}: {h}");
        for o in ours {
            assert_eq!(o.as_str(), Some(theirs), "{topic}: {h}");
        }
    }
    assert!(
        stderr.contains("--ros-args: parameter apc.eta = 0.5 (-p)"),
        "{stderr}"
    );
    assert!(
        stderr.contains("node /robot1/learner on domain"),
        "{stderr}"
    );
}

#[test]
fn a_bad_ros_argument_or_parameter_stops_apc_run_before_it_starts() {
    for (args, needle) in [
        (vec!["--frobnicate"], "unknown ROS argument `--frobnicate`"),
        (vec!["-p", "apc.etaa:=1"], "parameter `apc.etaa`"),
        (
            vec!["-p", "node.watchdog_timeout_ms:=0"],
            "node.watchdog_timeout_ms",
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_apc"))
            .current_dir(root())
            .env("ROS_DOMAIN_ID", domain(0).to_string())
            .args(["run", "--config", "config/pointmaze.yaml", "--ros-args"])
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} was accepted");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_apc"))
        .args([
            "check",
            "config/pointmaze.yaml",
            "--ros-args",
            "-p",
            "apc.eta:=1",
        ])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("only `apc run`"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn an_rclpy_parameter_client_reads_the_config_and_sets_what_is_settable() {
    let dir = tempfile::tempdir().unwrap();
    let (out, stderr) = against_rclpy(
        domain(1),
        "config/pointmaze.yaml",
        &[
            "--ros-args",
            "-r",
            "__ns:=/robot1",
            "-r",
            "__node:=learner",
            "-p",
            "apc.eta:=0.5",
        ],
        &dir.path().join("apc.log"),
        &["tests/rclpy/params.py", "--node", "/robot1/learner"],
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // The whole list arrives, twice from the same client: every config key, the same both times.
    let whole = r["whole"].as_array().unwrap();
    assert_eq!(whole.len(), 2);
    assert_eq!(whole[0], whole[1]);
    let names: Vec<&str> = whole[0]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|n| n.as_str())
        .collect();
    assert!(names.len() > 80, "{} names: {names:?}", names.len());
    for key in [
        "apc.eta",
        "node.watchdog_timeout_ms",
        "sac.actor_hidden",
        "node.name",
    ] {
        assert!(names.contains(&key), "{key} missing from {names:?}");
    }
    assert_eq!(
        r["names"],
        serde_json::json!([
            "node.checkpoint.dir",
            "node.checkpoint.every_steps",
            "node.checkpoint.replay"
        ])
    );
    // the config's values, with --ros-args applied
    assert_eq!(r["before"]["apc.eta"], 0.5);
    assert_eq!(r["before"]["node.watchdog_timeout_ms"], 100);
    assert_eq!(r["before"]["node.name"], "learner");
    assert!(r["before"]["sac.actor_hidden"].is_array(), "{r}");
    // eta 0.25: set; eta -1: refused by the config's rule; sac.gamma: read-only; watchdog: set
    let set = r["set"].as_array().unwrap();
    assert_eq!(set[0]["ok"], true, "{r}");
    assert_eq!(set[1]["ok"], false);
    assert!(
        set[1]["reason"].as_str().unwrap().contains("apc.eta"),
        "{r}"
    );
    assert_eq!(set[2]["ok"], false);
    assert!(
        set[2]["reason"].as_str().unwrap().contains("read-only"),
        "{r}"
    );
    assert_eq!(set[3]["ok"], true, "{r}");
    assert_eq!(r["after"]["apc.eta"], 0.25);
    assert_eq!(r["after"]["node.watchdog_timeout_ms"], 250);
    // and the node applied them, saying so
    assert!(
        stderr.contains("parameter apc.eta: 0.5 -> 0.25"),
        "{stderr}"
    );
    assert!(
        stderr.contains("parameter node.watchdog_timeout_ms: 100 -> 250"),
        "{stderr}"
    );
    assert!(!stderr.contains("no run-time effect"), "{stderr}");
    // `ros2 param describe`: each parameter's key's declaration (src/config/keys.rs)
    let d = r["described"].as_array().unwrap();
    assert_eq!(d.len(), 2, "{r}");
    assert_eq!(d[0]["name"], "apc.eta");
    assert_eq!(d[0]["type"], 3, "a double: {r}");
    assert!(
        d[0]["description"]
            .as_str()
            .unwrap()
            .contains("arbitrator temperature"),
        "{r}"
    );
    assert_eq!(d[0]["read_only"], false);
    assert!(
        d[0]["constraints"]
            .as_str()
            .unwrap()
            .contains("settable at run time"),
        "{r}"
    );
    assert_eq!(d[1]["read_only"], true);
    assert_eq!(d[1]["integer_range"], serde_json::json!([[1, 1024]]), "{r}");
    // The same whole list read by a Cyclone DDS peer (the request and reply topics, no ROS
    // client library), twice, from a fresh node on the same domain.
    let (out, _) = against_rclpy(
        domain(1),
        "config/pointmaze.yaml",
        &[],
        &dir.path().join("apc-cyclone.log"),
        &["tests/rclpy/cyclone_params.py", "--node", "/apc"],
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let replies = r["replies"].as_array().unwrap();
    assert_eq!(replies.len(), 2, "{r}");
    for reply in replies {
        let names = reply.as_array().unwrap_or_else(|| panic!("no reply: {r}"));
        assert!(names.len() > 80, "{r}");
        assert!(names.iter().any(|n| n == "apc.eta"), "{r}");
    }
}

/// Starts `apc run --config CONFIG` (lock-step, no simulator) on `domain`, with `extra` arguments,
/// its stderr into `log`, and runs the rclpy helper `script` (its path and arguments).
fn against_rclpy(
    domain: u16,
    config: &str,
    extra: &[&str],
    log: &std::path::Path,
    script: &[&str],
) -> (std::process::Output, String) {
    let (out, stderr, _) = node_and_script(domain, config, extra, log, script, false);
    (out, stderr)
}

/// [`against_rclpy`], the node then stopped (`by_itself`: waited for, as it ends on its own);
/// the script's output (it must succeed), the node's log and how the node ended.
fn node_and_script(
    domain: u16,
    config: &str,
    extra: &[&str],
    log: &std::path::Path,
    script: &[&str],
    by_itself: bool,
) -> (std::process::Output, String, std::process::ExitStatus) {
    let mut node = Guard(
        Command::new(env!("CARGO_BIN_EXE_apc"))
            .current_dir(root())
            .env("ROS_DOMAIN_ID", domain.to_string())
            .args(["run", "--config", config])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap(),
    );
    let out = Command::new(python())
        .current_dir(root())
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args(script)
        .output()
        .unwrap();
    let status = if by_itself {
        wait(
            &mut node.0,
            Duration::from_secs(20),
            "apc run after shutdown",
        )
    } else {
        std::thread::sleep(Duration::from_millis(300));
        let _ = node.0.kill();
        wait(&mut node.0, Duration::from_secs(10), "apc run")
    };
    let stderr = std::fs::read_to_string(log).unwrap();
    assert!(
        out.status.success(),
        "{}\n{stderr}",
        String::from_utf8_lossy(&out.stderr)
    );
    (out, stderr, status)
}

#[test]
fn an_rclpy_client_saves_a_checkpoint_pauses_learning_and_stops_exploring() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("ckpt");
    let (out, stderr) = against_rclpy(
        domain(2),
        "config/pointmaze.yaml",
        &["--checkpoint-dir", ckpt.to_str().unwrap()],
        &dir.path().join("apc.log"),
        &["tests/rclpy/services.py", "--node", "/apc"],
    );
    let answers: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let a = answers.as_array().unwrap();
    assert_eq!(a[0]["service"], "/apc/save_checkpoint");
    assert_eq!(a[0]["success"], true, "{answers}");
    assert!(
        a[0]["message"].as_str().unwrap().contains("at step 0"),
        "{answers}"
    );
    assert!(
        ckpt.join("agent.ckpt").exists(),
        "answered before the file was written"
    );
    assert_eq!(a[1]["success"], true);
    assert_eq!(a[1]["message"], "learning paused");
    assert_eq!(a[2]["success"], true);
    assert!(
        a[2]["message"]
            .as_str()
            .unwrap()
            .contains("deterministically")
    );
    assert_eq!(a[3]["message"], "learning resumed");
    // the learner itself says it changed
    assert!(stderr.contains("learning paused") && stderr.contains("acting deterministically"));
}

#[test]
fn save_checkpoint_without_a_checkpoint_directory_says_why_not() {
    let dir = tempfile::tempdir().unwrap();
    let (out, _) = against_rclpy(
        domain(3),
        "config/pointmaze.yaml",
        &[],
        &dir.path().join("apc.log"),
        &["tests/rclpy/services.py", "--node", "/apc"],
    );
    let answers: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(answers[0]["success"], false, "{answers}");
    assert!(
        answers[0]["message"]
            .as_str()
            .unwrap()
            .contains("no checkpoint directory"),
        "{answers}"
    );
}

#[test]
fn diagnostics_reach_rclpy_with_the_levels_of_the_node_s_state() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("hardware.yaml");
    let text = std::fs::read_to_string(root().join("config/pointmaze.yaml")).unwrap();
    // a robot that needs enabling: the software stop holds the zero command
    std::fs::write(
        &cfg,
        text.replace("    required: false", "    required: true"),
    )
    .unwrap();
    let (out, _) = against_rclpy(
        domain(4),
        cfg.to_str().unwrap(),
        &[],
        &dir.path().join("apc.log"),
        &["tests/rclpy/diagnostics.py", "--node", "/apc"],
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let statuses = &report["status"];
    let s = statuses.as_array().unwrap();
    assert_eq!(s[0]["name"], "apc: software stop");
    assert_eq!(s[0]["level"], 1, "WARN while stopped: {statuses}");
    assert_eq!(s[1]["name"], "apc: inputs");
    assert_eq!(s[1]["level"], 0, "{statuses}");
    assert_eq!(s[1]["values"]["rejected"], "0");
    assert_eq!(s[2]["name"], "apc: learner");
    assert_eq!(s[2]["message"], "warm-up");
}

#[test]
fn the_node_s_logs_reach_rosout_under_its_logger_name() {
    let dir = tempfile::tempdir().unwrap();
    let (out, stderr) = against_rclpy(
        domain(5),
        "config/pointmaze.yaml",
        &["--ros-args", "-r", "__ns:=/robot1", "-r", "__node:=learner"],
        &dir.path().join("apc.log"),
        &[
            "tests/rclpy/rosout.py",
            "--name",
            "robot1.learner",
            "--text",
            "node /robot1/learner on domain",
        ],
    );
    let log: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(log["level"], 20, "INFO: {log}");
    // the module that logged it (the configured node's start)
    assert_eq!(log["function"], "apc_rl::ros::node::configured", "{log}");
    // and stderr still has it
    assert!(
        stderr.contains("node /robot1/learner on domain"),
        "{stderr}"
    );
}

#[test]
fn with_use_sim_time_the_node_stamps_in_the_simulated_time_on_clock() {
    let dir = tempfile::tempdir().unwrap();
    let (out, stderr) = against_rclpy(
        domain(6),
        "config/pointmaze.yaml",
        &["--ros-args", "-p", "use_sim_time:=true"],
        &dir.path().join("apc.log"),
        &[
            "tests/rclpy/diagnostics.py",
            "--node",
            "/apc",
            "--clock",
            "1234.5",
        ],
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let stamp = report["stamp"].as_f64().unwrap();
    assert!(
        (stamp - 1234.5).abs() < 1e-6,
        "stamped {stamp}, not /clock's 1234.5"
    );
    assert!(stderr.contains("use_sim_time"), "{stderr}");
}

/// `apc run` with `node.lifecycle` set as launch_ros sets a parameter, its stderr in `log`, and
/// the rclpy lifecycle client with `script_args`; returns the client's JSON, the node's log and
/// how the node ended (it must end by itself, on the client's shutdown transition).
fn lifecycle_against_rclpy(
    domain: u16,
    extra: &[&str],
    log: &std::path::Path,
    script_args: &[&str],
) -> (serde_json::Value, String, std::process::ExitStatus) {
    let extra: Vec<&str> = extra
        .iter()
        .copied()
        .chain(["--ros-args", "-p", "node.lifecycle:=true"])
        .collect();
    let script: Vec<&str> = ["tests/rclpy/lifecycle.py", "--node", "/apc"]
        .into_iter()
        .chain(script_args.iter().copied())
        .collect();
    let (out, stderr, status) =
        node_and_script(domain, "config/pointmaze.yaml", &extra, log, &script, true);
    (serde_json::from_slice(&out.stdout).unwrap(), stderr, status)
}

#[test]
fn an_rclpy_client_takes_the_lifecycle_node_through_every_transition_as_rcl_lifecycle_defines_them()
{
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("ckpt");
    let file = ckpt.join("agent.ckpt");
    let (a, stderr, status) = lifecycle_against_rclpy(
        domain(7),
        &["--checkpoint-dir", ckpt.to_str().unwrap()],
        &dir.path().join("apc.log"),
        &["--checkpoint", file.to_str().unwrap()],
    );
    let pair = |v: &serde_json::Value| (v[0].as_u64().unwrap(), v[1].as_str().unwrap().to_string());
    assert_eq!(pair(&a["initial"]), (1, "unconfigured".into()), "{a}");
    // the same lists as rcl_lifecycle's own node gives, in every primary state
    assert_eq!(a["states_same"], true, "{a}");
    assert_eq!(a["states"].as_array().unwrap().len(), 11, "{a}");
    assert_eq!(a["graph_same"], true, "{a}");
    assert_eq!(a["graph_len"], 25, "{a}");
    for state in ["unconfigured", "inactive", "active"] {
        assert_eq!(a["available"][state]["same"], true, "{state}: {a}");
    }
    // a refused transition: false, and the reason in the log
    assert_eq!(a["activate_unconfigured"], false, "{a}");
    assert!(
        stderr.contains("transition 3 refused: the node is unconfigured"),
        "{stderr}"
    );
    for t in [
        "configure",
        "activate",
        "deactivate",
        "cleanup",
        "configure_again",
        "activate_again",
        "shutdown",
    ] {
        assert_eq!(a[t], true, "{t}: {a}");
    }
    // cleanup is not a transition out of active
    assert_eq!(a["cleanup_active"], false, "{a}");
    assert_eq!(pair(&a["inactive"]), (2, "inactive".into()));
    assert_eq!(pair(&a["active"]), (3, "active".into()));
    assert_eq!(pair(&a["after_deactivate"]), (2, "inactive".into()));
    assert_eq!(pair(&a["after_cleanup"]), (1, "unconfigured".into()));
    // inactive holds the zero command, active lets the node act (/diagnostics says which)
    let stop = |k: &str| a[k].as_str().unwrap_or_default().to_string();
    assert!(stop("enabled_inactive").starts_with("inactive"), "{a}");
    assert_eq!(stop("enabled_active"), "enabled", "{a}");
    assert!(stop("enabled_deactivated").starts_with("inactive"), "{a}");
    // deactivate answered once its checkpoint was on disk
    assert_eq!(a["checkpoint_at_deactivate"], true, "{a}");
    // every edge taken, into each transition state and out of it, in order
    let events: Vec<(u64, String, String)> = a["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e[0].as_u64().unwrap(),
                e[2].as_str().unwrap().to_string(),
                e[3].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let want: Vec<(u64, &str, &str)> = vec![
        (1, "unconfigured", "configuring"),
        (10, "configuring", "inactive"),
        (3, "inactive", "activating"),
        (30, "activating", "active"),
        (4, "active", "deactivating"),
        (40, "deactivating", "inactive"),
        (2, "inactive", "cleaningup"),
        (20, "cleaningup", "unconfigured"),
        (1, "unconfigured", "configuring"),
        (10, "configuring", "inactive"),
        (3, "inactive", "activating"),
        (30, "activating", "active"),
        (7, "active", "shuttingdown"),
        (50, "shuttingdown", "finalized"),
    ];
    let got: Vec<(u64, &str, &str)> = events
        .iter()
        .map(|(i, s, g)| (*i, s.as_str(), g.as_str()))
        .collect();
    assert_eq!(got, want, "{stderr}");
    // shutdown ends the process cleanly, after its last checkpoint
    assert!(status.success(), "{status}\n{stderr}");
    assert!(file.exists());
}

#[test]
fn a_configure_that_cannot_load_its_checkpoint_answers_false_and_leaves_the_node_unconfigured() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no_such_checkpoint");
    let (a, stderr, status) = lifecycle_against_rclpy(
        domain(8),
        &["--resume", missing.to_str().unwrap()],
        &dir.path().join("apc.log"),
        &["--configure-fails"],
    );
    assert_eq!(a["configure"], false, "{a}");
    assert_eq!(a["after_configure"][1], "unconfigured", "{a}");
    assert!(stderr.contains("configure failed:"), "{stderr}");
    assert!(stderr.contains("no_such_checkpoint"), "{stderr}");
    assert_eq!(a["shutdown"], true, "{a}");
    assert!(status.success(), "{status}\n{stderr}");
}
