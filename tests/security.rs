//! DDS Security over real DDS traffic: a keystore made by scripts/make_keystore.sh (openssl, in
//! SROS2's layout), the node secured with one enclave, and three robots: one with an enclave of
//! the same keystore (it drives the node), one unsecured and one from a foreign CA (the node
//! takes nothing from them and they read none of its commands). The fleet secured: `apc learn`
//! and `apc run --learner remote` with enclaves of one keystore, and an unsecured stranger that
//! can neither hand the learner steps nor read its snapshots. And `apc run` under
//! `ROS_SECURITY_STRATEGY=Enforce` without a usable keystore refuses to start. And a secured
//! participant started and stopped 50 times in a row while another authenticates it, each start
//! matched, none hung.

mod common;

use apc_rl::config::Config;
use apc_rl::msgs::{
    Header, Odometry, PolicySnapshot, StepFeedback, Time, Transition as TransitionMsg, TwistStamped,
};
use apc_rl::ros::security::{Enclave, SecuritySettings, context_options};
use apc_rl::ros::{RunOptions, RunSummary, run};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile,
    Subscription,
};
use std::path::Path;
use std::time::Duration;
use tokio::time::timeout;

fn domain() -> u16 {
    // 224-229: apart from the other suites' domains and from the long runs' (230-232).
    224 + (std::process::id() % 6) as u16
}

fn keystore(dir: &Path, enclaves: &[&str]) {
    let out = std::process::Command::new("bash")
        .arg(common::root().join("scripts/make_keystore.sh"))
        .arg(dir)
        .args(enclaves)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "make_keystore.sh: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn enclave(keystore: &Path, name: &str) -> Enclave {
    let settings = SecuritySettings {
        enable: true,
        keystore: Some(keystore.to_path_buf()),
        enclave_override: None,
        enforce: true,
    };
    settings.resolve(Some(name)).unwrap().unwrap()
}

fn qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// A PointMaze robot: /odom and /apc/step out, /cmd_vel in; secured with `enclave` or not.
struct Robot {
    node: Node,
    odom: Publisher<Odometry>,
    step: Publisher<StepFeedback>,
    cmd: Subscription<TwistStamped>,
    _context: Context,
}

impl Robot {
    fn new(domain: u16, enclave: Option<&Enclave>, name: &str) -> Self {
        let context = Context::with_options(context_options(domain, enclave)).unwrap();
        let mut node = context
            .new_node(NodeName::new("/", name).unwrap(), NodeOptions::new())
            .unwrap();
        let spinner = node.spinner().unwrap();
        tokio::spawn(async move {
            let _ = spinner.spin().await;
        });
        let topic = |node: &mut Node, ns: &str, n: &str, pkg: &str, ty: &str| {
            node.create_topic(
                &Name::new(ns, n).unwrap(),
                MessageTypeName::new(pkg, ty),
                &qos(),
            )
            .unwrap()
        };
        let t = topic(&mut node, "/", "odom", "nav_msgs", "Odometry");
        let odom = node.create_publisher(&t, Some(qos())).unwrap();
        let t = topic(&mut node, "/apc", "step", "apc_rl", "StepFeedback");
        let step = node.create_publisher(&t, Some(qos())).unwrap();
        let t = topic(&mut node, "/", "cmd_vel", "geometry_msgs", "TwistStamped");
        let cmd = node.create_subscription(&t, Some(qos())).unwrap();
        Self {
            node,
            odom,
            step,
            cmd,
            _context: context,
        }
    }

    fn send(&self, stamp: i64, step: u32) {
        let header = Header {
            stamp: Time::from_nanos(stamp),
            frame_id: "odom".into(),
        };
        let mut odom = Odometry {
            header: header.clone(),
            ..Odometry::default()
        };
        odom.pose.pose.position.x = 0.01 * f64::from(step);
        self.odom.publish(odom).unwrap();
        self.step
            .publish(StepFeedback {
                header,
                reward: -0.5,
                terminated: false,
                truncated: false,
                success: false,
                episode: 0,
                step,
            })
            .unwrap();
    }

    /// Step `step`'s observation stamped `stamp`, and its command: sent again until one comes
    /// (a reliable sample sent before the node's reader matched our writer may be missed), at
    /// most 10 times.
    async fn step(&self, stamp: i64, step: u32) -> Option<TwistStamped> {
        for _ in 0..10 {
            self.send(stamp, step);
            if let Some(c) = self.command(Duration::from_secs(2)).await {
                return Some(c);
            }
        }
        None
    }

    async fn command(&self, within: Duration) -> Option<TwistStamped> {
        match timeout(within, self.cmd.async_take()).await {
            Ok(Ok((m, _))) => Some(m),
            _ => None,
        }
    }
}

const NODE_CONFIG: &str =
    "task: {name: pointmaze, obs_dim: 4, action_dim: 2, max_episode_steps: 200}
seed: 1
sac: {actor_hidden: [16, 16], critic_hidden: [16, 16], batch_size: 4}
apc: {learning_starts: 3}
node: {watchdog_timeout_ms: 5000}
";

fn node_config() -> Config {
    Config::from_yaml(NODE_CONFIG, "security test").unwrap()
}

/// Ends the test process with a message if the test is still running after `limit`: a lock-order
/// deadlock at a secured participant's start (published RustDDS 0.15.1 had one: a reader's
/// creation took the security plugins' lock before the participant's, a topic's the other way
/// round; vendor/README.md) stops the runtime's timers too, so the test's own timeouts would
/// never fire and the suite would hang instead of failing.
fn fail_if_stuck(limit: Duration) {
    std::thread::spawn(move || {
        std::thread::sleep(limit);
        eprintln!(
            "tests/security.rs: still running after {limit:?} (a DDS Security deadlock at \
             participant start?); failing"
        );
        std::process::exit(101);
    });
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_secured_node_serves_its_keystore_s_robot_and_shuts_strangers_out() {
    // Bounded by its timeouts at about 3 minutes; it takes about 10 s.
    fail_if_stuck(Duration::from_secs(300));
    let d = domain();
    let dir = tempfile::tempdir().unwrap();
    let (ours, foreign) = (dir.path().join("keystore"), dir.path().join("foreign"));
    keystore(&ours, &["/apc", "/robot"]);
    keystore(&foreign, &["/robot"]);

    let mut options = RunOptions::new(node_config());
    options.domain_id = d;
    options.enclave = Some(enclave(&ours, "/apc"));
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let node = tokio::spawn(run(options, async move {
        let _ = stopped.await;
    }));

    // Our robot: authenticated, it drives the node in lock-step.
    let robot = Robot::new(d, Some(&enclave(&ours, "/robot")), "robot");
    timeout(
        Duration::from_secs(30),
        robot.odom.wait_for_subscription(&robot.node),
    )
    .await
    .expect("the secured node never matched its keystore's robot");
    tokio::time::sleep(Duration::from_secs(1)).await;
    let t0 = 1_000_000_000i64;
    let mut answered = 0;
    for k in 0..5u32 {
        let stamp = t0 + i64::from(k) * 10_000_000;
        let c = robot
            .step(stamp, k)
            .await
            .unwrap_or_else(|| panic!("no command for step {k}"));
        assert_eq!(c.header.stamp.as_nanos(), stamp);
        answered += 1;
    }

    // Strangers: unsecured, and a foreign CA's enclave named like ours. They publish the
    // observations of new steps; the node must neither take them nor let them read commands.
    let unsecured = Robot::new(d, None, "intruder");
    let impostor = Robot::new(d, Some(&enclave(&foreign, "/robot")), "impostor");
    for (k, stranger) in [(100u32, &unsecured), (200, &impostor)] {
        for j in 0..20 {
            stranger.send(t0 + i64::from(k + j) * 10_000_000, k + j);
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        assert!(
            stranger.command(Duration::from_millis(500)).await.is_none(),
            "a stranger read a command"
        );
    }
    // Only the watchdog's zero command may have come meanwhile (the robot fell silent for
    // longer than its 5 s), stamped with the newest observation the node took: ours.
    while let Some(c) = robot.command(Duration::from_millis(500)).await {
        assert!(
            c.header.stamp.as_nanos() <= t0 + 40_000_000,
            "the node answered a stranger's observation stamped {}",
            c.header.stamp.as_nanos()
        );
    }
    let _ = stop.send(());
    let summary: RunSummary = timeout(Duration::from_secs(30), node)
        .await
        .expect("the node did not stop")
        .unwrap()
        .unwrap();
    assert_eq!(summary.commands, answered, "{summary:?}");
    assert!(summary.rejected.is_empty(), "{summary:?}");
}

/// `apc ARGS` secured with `keystore` (Enforce), on `domain`, its stderr to `log`.
fn secured(keystore: &Path, domain: u16, args: &[&str], log: &Path) -> common::Guard {
    common::Guard(
        common::apc()
            .args(args)
            .env("ROS_DOMAIN_ID", domain.to_string())
            .env("ROS_SECURITY_ENABLE", "true")
            .env("ROS_SECURITY_STRATEGY", "Enforce")
            .env("ROS_SECURITY_KEYSTORE", keystore)
            .stdout(std::process::Stdio::null())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap(),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_secured_fleet_learns_from_its_keystore_s_robot_and_shuts_strangers_out() {
    fail_if_stuck(Duration::from_secs(300));
    // Another domain than the test above's, which runs beside this one.
    let d = 224 + ((std::process::id() + 3) % 6) as u16;
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path();
    let ours = p.join("keystore");
    keystore(&ours, &["/apc_learner", "/robot", "/body"]);
    let config = p.join("config.yaml");
    std::fs::write(&config, NODE_CONFIG).unwrap();
    let (config_s, path) = (config.to_str().unwrap(), |n: &str| p.join(n));
    let text = |n: &str| std::fs::read_to_string(p.join(n)).unwrap_or_default();

    let mut learner = secured(
        &ours,
        d,
        &[
            "learn",
            "--config",
            config_s,
            "--checkpoint-dir",
            path("ck").to_str().unwrap(),
            "--summary",
            path("learner.json").to_str().unwrap(),
            "--enclave",
            "/apc_learner",
        ],
        &path("learner.log"),
    );
    let steps = 40u32;
    let mut node = secured(
        &ours,
        d,
        &[
            "run",
            "--config",
            config_s,
            "--learner",
            "remote",
            "--steps",
            &steps.to_string(),
            "--summary",
            path("robot.json").to_str().unwrap(),
            "--ros-args",
            "--enclave",
            "/robot",
        ],
        &path("robot.log"),
    );
    // The stranger: no certificate, the learner's own topics, a step that would fit its spec.
    let config_v = node_config();
    let remote = &config_v.node.remote;
    let context = Context::with_options(context_options(d, None)).unwrap();
    let mut stranger = context
        .new_node(NodeName::new("/", "intruder").unwrap(), NodeOptions::new())
        .unwrap();
    let spinner = stranger.spinner().unwrap();
    tokio::spawn(async move {
        let _ = spinner.spin().await;
    });
    let steps_out =
        apc_rl::ros::io::publisher::<TransitionMsg>(&mut stranger, &remote.topics.transitions)
            .unwrap();
    let snapshots_in =
        apc_rl::ros::io::subscription::<PolicySnapshot>(&mut stranger, &remote.topics.snapshot)
            .unwrap();
    let spec_hash = apc_rl::fleet::spec::spec_hash(&config_v).unwrap();

    // The robot's body, with the keystore's third enclave, drives it in lock-step.
    let body = Robot::new(d, Some(&enclave(&ours, "/body")), "body");
    timeout(
        Duration::from_secs(60),
        body.odom.wait_for_subscription(&body.node),
    )
    .await
    .expect("the secured robot never matched its body");
    tokio::time::sleep(Duration::from_secs(1)).await;
    let t0 = 1_000_000_000i64;
    // One observation more than the steps: the last one ends the last step.
    for k in 0..=steps {
        let stamp = t0 + i64::from(k) * 10_000_000;
        assert!(
            body.step(stamp, k).await.is_some(),
            "no command for step {k}: {}",
            text("robot.log")
        );
        // Meanwhile the stranger offers the learner a step of its own.
        let t = apc_rl::replay::Transition {
            obs: vec![0.1; 4],
            action: vec![0.0; 2],
            reward: 1.0,
            next_obs: vec![0.1; 4],
            terminated: false,
            truncated: false,
        };
        let decision = apc_rl::apc::Decision {
            chosen: 0,
            probabilities: vec![1.0],
            q_values: vec![0.0],
            latent: vec![0.0; 2],
            warmup: false,
            action_clamped: false,
            blended: false,
        };
        let seq = u64::from(k) + 1;
        let mut m = apc_rl::fleet::transition::to_msg(
            Header::default(),
            "/intruder",
            seq,
            1,
            1,
            &spec_hash,
            &t,
            &decision,
        );
        m.learner_id = remote.learner_id.clone();
        let _ = steps_out.publish(m);
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // It stops once the learner's checkpoint holds its last steps.
    let start = std::time::Instant::now();
    let status = loop {
        if let Some(status) = node.try_wait().unwrap() {
            break status;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "apc run did not stop within 60 s:\n{}\nthe learner:\n{}",
            text("robot.log"),
            text("learner.log")
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(status.success(), "{}", text("robot.log"));
    unsafe {
        libc::kill(learner.id() as i32, libc::SIGINT);
    }
    assert!(
        common::wait(&mut learner, Duration::from_secs(30), "apc learn").success(),
        "{}",
        text("learner.log")
    );
    let robot: RunSummary = serde_json::from_str(&text("robot.json")).unwrap();
    let learned: apc_rl::ros::fleet::learner::LearnSummary =
        serde_json::from_str(&text("learner.json")).unwrap();
    let link = robot.remote.expect("the robot's link in its summary");
    // Our robot: its steps stored, the learner's snapshots taken.
    assert_eq!(link.sent, u64::from(steps), "{link:?}");
    assert!(
        link.snapshots >= 1 && link.version > 0,
        "{link:?}\n{}\n{learned:?}\nthe robot:\n{}",
        text("learner.log")
            .lines()
            .filter(|l| !l.contains("rustdds"))
            .collect::<Vec<_>>()
            .join("\n"),
        text("robot.log")
            .lines()
            .filter(|l| !l.contains("incompatible security") && !l.contains("unprotected"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    let ours = &learned.robots.robots["/apc"];
    assert_eq!(ours.stored, u64::from(steps), "{:?}", learned.robots);
    // The stranger: nothing stored, nothing read.
    assert!(
        !learned.robots.robots.contains_key("/intruder"),
        "the learner took a stranger's steps: {:?}",
        learned.robots
    );
    assert!(
        matches!(snapshots_in.take(), Ok(None)),
        "a stranger read a snapshot"
    );
}

#[test]
fn enforce_without_a_usable_keystore_refuses_to_start_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no_such_keystore");
    let out = common::apc()
        .args(["run", "--config", "config/pointmaze.yaml", "--steps", "1"])
        .args(["--ros-args", "--enclave", "/apc"])
        .env("ROS_DOMAIN_ID", domain().to_string())
        .env("ROS_SECURITY_ENABLE", "true")
        .env("ROS_SECURITY_STRATEGY", "Enforce")
        .env("ROS_SECURITY_KEYSTORE", &missing)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "started without its keystore");
    assert!(
        stderr.contains("enclave /apc")
            && stderr.contains("no_such_keystore")
            && stderr.contains("Enforce"),
        "{stderr}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_secured_participant_starts_and_stops_50_times_in_a_row_while_another_authenticates_it() {
    // Each start creates its topics while the long-lived participant discovers and
    // authenticates it: where a lock-order deadlock of the security plugins would show.
    fail_if_stuck(Duration::from_secs(400));
    let d = domain();
    let dir = tempfile::tempdir().unwrap();
    let ours = dir.path().join("keystore");
    keystore(&ours, &["/apc", "/robot"]);
    let mut host = Robot::new(d, Some(&enclave(&ours, "/robot")), "host");
    let t = host
        .node
        .create_topic(
            &Name::new("/", "odom").unwrap(),
            MessageTypeName::new("nav_msgs", "Odometry"),
            &qos(),
        )
        .unwrap();
    let _odom_reader = host
        .node
        .create_subscription::<Odometry>(&t, Some(qos()))
        .unwrap();
    for i in 0..50 {
        let guest = Robot::new(d, Some(&enclave(&ours, "/apc")), "guest");
        // matched: the two authenticated each other and exchanged the topic's keys
        timeout(
            Duration::from_secs(30),
            guest.odom.wait_for_subscription(&guest.node),
        )
        .await
        .unwrap_or_else(|_| panic!("start {i}: the secured guest never matched the host"));
        drop(guest);
    }
}
