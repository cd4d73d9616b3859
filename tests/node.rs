//! `apc run`'s node against a mock robot built on ros2-client, in one process, over real DDS
//! (each test on its own domain). Every wait is bounded.

use apc_rl::config::Config;
use apc_rl::features::kitchen::OBJECT_JOINTS;
use apc_rl::msgs::{
    ActorSelection, Header, JointState, Odometry, RosMessage, StepFeedback, Time, TrainingStatus,
    Twist, TwistStamped,
};
use apc_rl::robot::Robot;
use apc_rl::ros::{RunOptions, RunSummary, run};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher,
    QosProfile, Subscription,
};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::sync::atomic::{AtomicU16, Ordering};
use std::time::{Duration, Instant};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use tokio::time::timeout;

static NEXT_DOMAIN: AtomicU16 = AtomicU16::new(0);

/// A DDS domain of its own for each test (tests of one binary run in parallel): 30 a process,
/// every one a valid domain id (at most 232, the last whose ports fit in 16 bits).
fn domain() -> u16 {
    let base = 20 + (std::process::id() % 7) as u16 * 30;
    let n = NEXT_DOMAIN.fetch_add(1, Ordering::SeqCst);
    assert!(n < 30, "more than 30 tests ask for a domain");
    base + n
}

fn qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

const SAC: &str = "
sac:
  actor_hidden: [16, 16]
  critic_hidden: [16, 16]
  batch_size: 4
";

fn config(task: &str, apc: &str, node: &str) -> Config {
    // A watchdog well above any scheduling hiccup of a loaded machine, except where a test is
    // about the watchdog itself.
    let node = if node.contains("watchdog_timeout_ms") {
        node.to_string()
    } else {
        format!("{node}\n  watchdog_timeout_ms: 2000")
    };
    let yaml = format!("{task}\nseed: 3\n{SAC}\napc:\n{apc}\nnode:\n{node}\n");
    Config::from_yaml(&yaml, "test config").unwrap_or_else(|e| panic!("{e}\n{yaml}"))
}

const POINTMAZE: &str =
    "task: {name: pointmaze, obs_dim: 4, action_dim: 2, max_episode_steps: 200}";
const KITCHEN: &str =
    "task: {name: franka_kitchen, obs_dim: 59, action_dim: 9, max_episode_steps: 280}";

fn pointmaze(node: &str) -> Config {
    config(POINTMAZE, "  learning_starts: 3", node)
}

/// The mock robot: a node of its own with publishers and subscriptions.
struct Mock {
    node: Node,
    _context: Context,
}

impl Mock {
    fn new(domain: u16) -> Self {
        let context = Context::with_options(ContextOptions::new().domain_id(domain)).unwrap();
        let mut node = context
            .new_node(
                NodeName::new("/", "mock_robot").unwrap(),
                NodeOptions::new(),
            )
            .unwrap();
        let spinner = node.spinner().unwrap();
        tokio::spawn(async move {
            let _ = spinner.spin().await;
        });
        Self {
            node,
            _context: context,
        }
    }

    fn topic<M: RosMessage>(&mut self, ns: &str, name: &str) -> ros2_client::dds::rustdds::Topic {
        self.node
            .create_topic(
                &Name::new(ns, name).unwrap(),
                MessageTypeName::new(M::PACKAGE, M::NAME),
                &qos(),
            )
            .unwrap()
    }

    fn publisher<M: RosMessage + Serialize>(&mut self, ns: &str, name: &str) -> Publisher<M> {
        let t = self.topic::<M>(ns, name);
        self.node.create_publisher(&t, Some(qos())).unwrap()
    }

    fn subscription<M: RosMessage + DeserializeOwned + 'static>(
        &mut self,
        ns: &str,
        name: &str,
    ) -> Subscription<M> {
        let t = self.topic::<M>(ns, name);
        self.node.create_subscription(&t, Some(qos())).unwrap()
    }

    async fn matched<M: Serialize>(&self, p: &Publisher<M>) {
        timeout(Duration::from_secs(20), p.wait_for_subscription(&self.node))
            .await
            .expect("the node never subscribed");
    }

    async fn matched_sub<M: 'static>(&self, s: &Subscription<M>) {
        timeout(Duration::from_secs(20), s.wait_for_publisher(&self.node))
            .await
            .expect("the node never published");
        // Discovery is two-sided: our reader has seen the node's writer; give the node's writer
        // the same moment to see our reader, or its first reliable samples go nowhere.
        tokio::time::sleep(Duration::from_millis(300)).await;
    }
}

async fn recv<M: DeserializeOwned + 'static>(s: &Subscription<M>, within: Duration) -> Option<M> {
    match timeout(within, s.async_take()).await {
        Ok(Ok((m, _))) => Some(m),
        _ => None,
    }
}

fn header(stamp_ns: i64) -> Header {
    Header {
        stamp: Time::from_nanos(stamp_ns),
        frame_id: String::new(),
    }
}

fn odom(stamp_ns: i64, x: f64, y: f64) -> Odometry {
    let mut o = Odometry {
        header: header(stamp_ns),
        ..Default::default()
    };
    o.pose.pose.position.x = x;
    o.pose.pose.position.y = y;
    o.twist.twist.linear.x = 0.1;
    o
}

fn feedback(stamp_ns: i64, step: u32, reward: f64, truncated: bool) -> StepFeedback {
    StepFeedback {
        header: header(stamp_ns),
        reward,
        terminated: false,
        truncated,
        success: false,
        episode: 0,
        step,
    }
}

/// A node running in this process.
struct Running {
    stop: Option<oneshot::Sender<()>>,
    handle: JoinHandle<anyhow::Result<RunSummary>>,
}

impl Running {
    fn start(options: RunOptions) -> Self {
        let (stop, rx) = oneshot::channel::<()>();
        let handle = tokio::spawn(run(options, async move {
            let _ = rx.await;
        }));
        Self {
            stop: Some(stop),
            handle,
        }
    }

    async fn finish(mut self) -> RunSummary {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        timeout(Duration::from_secs(30), self.handle)
            .await
            .expect("the node did not stop")
            .unwrap()
            .unwrap()
    }
}

fn options(config: Config, domain: u16) -> RunOptions {
    let mut o = RunOptions::new(config);
    o.domain_id = domain;
    o
}

const WAIT: Duration = Duration::from_secs(10);

/// The PointMaze mock: /odom and /apc/step out, /cmd_vel in.
struct Maze {
    odom: Publisher<Odometry>,
    step: Publisher<StepFeedback>,
    cmd: Subscription<TwistStamped>,
}

impl Maze {
    async fn new(mock: &mut Mock, ns: &str) -> Self {
        let ns = if ns.is_empty() { "/" } else { ns };
        let m = Self {
            odom: mock.publisher(ns, "odom"),
            step: mock.publisher(&format!("{}/apc", ns.trim_end_matches('/')), "step"),
            cmd: mock.subscription(ns, "cmd_vel"),
        };
        mock.matched(&m.odom).await;
        mock.matched(&m.step).await;
        mock.matched_sub(&m.cmd).await;
        m
    }

    fn send(&self, stamp: i64, x: f64, step: u32, reward: f64, truncated: bool) {
        self.odom.publish(odom(stamp, x, -x)).unwrap();
        self.step
            .publish(feedback(stamp, step, reward, truncated))
            .unwrap();
    }

    /// `n` lock-step exchanges from step `*step` on (50 ms apart in stamps); how many commands
    /// were zero.
    async fn zeros(&self, step: &mut u32, n: u32) -> usize {
        let mut zero = 0;
        for _ in 0..n {
            let c = self
                .exchange(i64::from(*step + 1) * 50_000_000, *step)
                .await;
            zero += usize::from(is_zero(&c.twist));
            *step += 1;
        }
        zero
    }

    /// One lock-step exchange: observation out, the command for it back.
    async fn exchange(&self, stamp: i64, step: u32) -> TwistStamped {
        self.send(stamp, 0.01 * f64::from(step), step, -0.5, false);
        let c = recv(&self.cmd, WAIT)
            .await
            .unwrap_or_else(|| panic!("no command for step {step}"));
        assert_eq!(
            c.header.stamp.as_nanos(),
            stamp,
            "the command answers its step"
        );
        c
    }
}

/// The FrankaKitchen mock: joint, object and kettle states and /apc/step out, /joint_command in.
struct Kitchen {
    joints: Publisher<JointState>,
    objects: Publisher<JointState>,
    kettle: Publisher<Odometry>,
    step: Publisher<StepFeedback>,
    cmd: Subscription<JointState>,
}

impl Kitchen {
    async fn new(mock: &mut Mock) -> Self {
        let k = Self {
            joints: mock.publisher("/", "joint_states"),
            objects: mock.publisher("/", "object_states"),
            kettle: mock.publisher("/kettle", "odom"),
            step: mock.publisher("/apc", "step"),
            cmd: mock.subscription("/", "joint_command"),
        };
        mock.matched(&k.joints).await;
        mock.matched(&k.objects).await;
        mock.matched(&k.kettle).await;
        mock.matched(&k.step).await;
        mock.matched_sub(&k.cmd).await;
        k
    }
}

fn is_zero(t: &Twist) -> bool {
    [
        t.linear.x,
        t.linear.y,
        t.linear.z,
        t.angular.x,
        t.angular.y,
        t.angular.z,
    ]
    .iter()
    .all(|v| *v == 0.0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_answers_every_observation_once_and_stores_every_transition() {
    let d = domain();
    // Two actors: the prior-free one and a stored (random) prior, so selection is exercised.
    let dir = tempfile::tempdir().unwrap();
    let flow_cfg = apc_rl::flow::FlowConfig {
        couplings: 2,
        hidden: vec![8],
        ..Default::default()
    };
    let device = apc_rl::backend::test_device();
    let flow = apc_rl::flow::RealNvp::new_random(
        &flow_cfg,
        4,
        2,
        &device,
        &mut apc_rl::rng::stream(5, "test"),
    );
    let prior_dir = dir.path().join("prior");
    apc_rl::flow::store::save_prior(
        &prior_dir,
        &flow,
        &apc_rl::flow::store::describe(&flow, &flow_cfg),
    )
    .unwrap();
    let yaml_apc = format!(
        "  learning_starts: 3\n  priors: [{{name: other_goal, path: {}}}]",
        prior_dir.display()
    );
    let mut cfg = config(
        POINTMAZE,
        &yaml_apc,
        "  mode: lockstep\n  watchdog_timeout_ms: 5000",
    );
    cfg.flow = flow_cfg;
    let node = Running::start(options(cfg, d));
    let mut mock = Mock::new(d);
    let selection: Subscription<ActorSelection> = mock.subscription("/apc", "selection");
    let maze = Maze::new(&mut mock, "").await;
    mock.matched_sub(&selection).await;

    const N: u32 = 12;
    let t0 = 1_000_000_000;
    let mut commands = 0;
    for step in 0..N {
        let c = maze.exchange(t0 + i64::from(step) * 10_000_000, step).await;
        assert!(c.twist.linear.x.abs() <= 1.0 && c.twist.linear.y.abs() <= 1.0);
        commands += 1;
    }
    // The last observation ends the episode: it closes a transition and gets no command.
    maze.send(t0 + i64::from(N) * 10_000_000, 0.2, N, -0.5, true);
    assert!(recv(&maze.cmd, Duration::from_millis(500)).await.is_none());
    let mut selections = Vec::new();
    while let Some(s) = recv(&selection, Duration::from_millis(200)).await {
        selections.push(s);
    }
    let summary = node.finish().await;
    assert_eq!(commands, N);
    assert_eq!(summary.commands, u64::from(N));
    assert_eq!(summary.transitions, u64::from(N));
    assert_eq!(
        summary.agent_steps,
        u64::from(N),
        "the learner stored each one"
    );
    assert_eq!(summary.episodes, 1);
    assert_eq!(summary.zero_commands, 0);
    assert_eq!(
        selections.len(),
        N as usize,
        "one ActorSelection per decision"
    );
    for s in &selections {
        assert_eq!(s.actor_names, vec!["prior_free", "other_goal"]);
        assert_eq!(s.probabilities.len(), 2);
        assert!((s.probabilities.iter().sum::<f64>() - 1.0).abs() < 1e-6);
        assert!(s.chosen < 2);
    }
    assert!(selections[..3].iter().all(|s| s.warmup));
    assert!(selections[3..].iter().all(|s| !s.warmup));
    // The node timed every answer: whole latency and its four parts (the way to the act
    // request, its wait for the learner, the act, the reply's way back to the command).
    let lat = summary.latency;
    let (total, request, wait, act, reply) = (
        lat.total.expect("latency recorded"),
        lat.request.expect("request recorded"),
        lat.learner_wait.expect("wait recorded"),
        lat.act.expect("act recorded"),
        lat.reply.expect("reply recorded"),
    );
    let counts = [request.count, wait.count, act.count, reply.count];
    assert_eq!((total.count, counts), (12, [12; 4]));
    // Each answer's whole latency holds its act (3 significant digits of histogram precision).
    let at_least = |a: u64, b: u64| a as f64 >= b as f64 * 0.999;
    assert!(at_least(total.p50_us, act.p50_us), "{lat:?}");
    assert!(at_least(total.max_us, act.max_us), "{lat:?}");
    for part in [request, wait, reply] {
        assert!(at_least(total.max_us, part.max_us), "{lat:?}");
    }
    assert!(total.p50_us <= total.p99_us && total.p99_us <= total.max_us);
    // No control tick in lock-step.
    assert_eq!(lat.tick, None);
}

/// One 12-step lock-step episode against the PointMaze mock; the node's summary.
async fn lockstep_episode(node_yaml: &str) -> RunSummary {
    let d = domain();
    let node = Running::start(options(pointmaze(node_yaml), d));
    let mut mock = Mock::new(d);
    let maze = Maze::new(&mut mock, "").await;
    const N: u32 = 12;
    let t0 = 1_000_000_000;
    for step in 0..N {
        maze.exchange(t0 + i64::from(step) * 10_000_000, step).await;
    }
    maze.send(t0 + i64::from(N) * 10_000_000, 0.2, N, -0.5, true);
    assert!(recv(&maze.cmd, Duration::from_millis(300)).await.is_none());
    node.finish().await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn updates_after_the_command_do_as_many_rounds_as_updates_before_it() {
    let before = lockstep_episode("  mode: lockstep\n  update_timing: before_act").await;
    let after = lockstep_episode("  mode: lockstep\n  update_timing: after_act").await;
    assert_eq!(before.commands, 12);
    assert_eq!(after.commands, 12);
    assert_eq!(after.transitions, before.transitions);
    // One round per step stored after the warm-up of 3, in either order.
    assert_eq!(before.update_rounds, before.transitions - 2);
    assert_eq!(after.update_rounds, before.update_rounds);
    // Rounds at the node's own priority instead of in the background: the same rounds.
    let normal =
        lockstep_episode("  mode: lockstep\n  update_timing: after_act\n  update_priority: normal")
            .await;
    assert_eq!(normal.commands, 12);
    assert_eq!(normal.update_rounds, before.update_rounds);
    // Each run timed its learning: a throughput and a mean round, both positive.
    for s in [&before, &after, &normal] {
        let rate = s.learning_steps_per_s.expect("learning throughput");
        let round = s.update_round_ms.expect("mean update round");
        assert!(rate > 0.0 && rate.is_finite() && round > 0.0, "{s:?}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kitchen_joint_states_in_any_order_give_joint_commands_within_the_urdf_limits() {
    let d = domain();
    let node_yaml = "
  features: {kind: franka_kitchen}
  command: {type: joint_state, topic: {name: /joint_command}, urdf: robots/franka_kitchen.urdf, scale: 10.0}";
    let cfg = config(KITCHEN, "  learning_starts: 1000", node_yaml);
    let robot = Robot::from_urdf_file("robots/franka_kitchen.urdf").unwrap();
    let node = Running::start(options(cfg, d));
    let mut mock = Mock::new(d);
    let Kitchen {
        joints,
        objects,
        kettle,
        step,
        cmd,
    } = Kitchen::new(&mut mock).await;

    // The node's command writer is announced with the rosidl type name on `rt/joint_command`.
    let writers = mock._context.domain_participant().discovered_writers();
    let w = writers
        .iter()
        .find(|w| w.publication_topic_data.topic_name == "rt/joint_command")
        .expect("no writer on rt/joint_command");
    assert_eq!(
        w.publication_topic_data.type_name,
        "sensor_msgs::msg::dds_::JointState_"
    );

    let names = robot.joint_names();
    for (i, stamp) in [5_000_000_i64, 6_000_000, 7_000_000]
        .into_iter()
        .enumerate()
    {
        // Shuffle: reversed and rotated, a different order each step.
        let mut order: Vec<usize> = (0..names.len()).rev().collect();
        order.rotate_left(i * 2);
        joints
            .publish(JointState {
                header: header(stamp),
                name: order.iter().map(|&k| names[k].clone()).collect(),
                position: order.iter().map(|&k| 0.1 * k as f64).collect(),
                velocity: vec![0.0; names.len()],
                effort: vec![],
            })
            .unwrap();
        objects
            .publish(JointState {
                header: header(stamp),
                name: OBJECT_JOINTS.iter().rev().map(|s| s.to_string()).collect(),
                position: vec![0.0; OBJECT_JOINTS.len()],
                velocity: vec![0.0; OBJECT_JOINTS.len()],
                effort: vec![],
            })
            .unwrap();
        kettle.publish(odom(stamp, 0.2, 0.7)).unwrap();
        step.publish(feedback(stamp, i as u32, 0.0, false)).unwrap();
        let c = recv(&cmd, WAIT).await.expect("no joint command");
        assert_eq!(c.header.stamp.as_nanos(), stamp);
        assert_eq!(c.name, names, "commands follow the URDF's joint order");
        assert_eq!(c.velocity.len(), 9);
        for (v, j) in c.velocity.iter().zip(&robot.joints) {
            assert!(v.abs() <= j.velocity_limit + 1e-12, "{} at {v}", j.name);
        }
        // scale 10 on actions in [-1, 1]: some joint hits its limit exactly.
        assert!(
            c.velocity
                .iter()
                .zip(&robot.joints)
                .any(|(v, j)| (v.abs() - j.velocity_limit).abs() < 1e-12)
        );
    }
    let summary = node.finish().await;
    assert_eq!(summary.commands, 3);
    assert!(summary.rejected.is_empty(), "{:?}", summary.rejected);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_inputs_are_rejected_counted_and_answered_with_zero_and_the_node_recovers() {
    let d = domain();
    let node_yaml = "
  features: {kind: franka_kitchen}
  command: {type: joint_state, topic: {name: /joint_command}, urdf: robots/franka_kitchen.urdf}";
    let cfg = config(KITCHEN, "  learning_starts: 1000", node_yaml);
    let robot = Robot::from_urdf_file("robots/franka_kitchen.urdf").unwrap();
    let names = robot.joint_names();
    let node = Running::start(options(cfg, d));
    let mut mock = Mock::new(d);
    let Kitchen {
        joints,
        objects,
        kettle,
        step,
        cmd,
    } = Kitchen::new(&mut mock).await;

    let good = |stamp: i64| JointState {
        header: header(stamp),
        name: names.clone(),
        position: vec![0.1; 9],
        velocity: vec![0.0; 9],
        effort: vec![],
    };
    let mut nan = good(0);
    nan.position[3] = f64::NAN;
    let mut missing = good(0);
    missing.name.pop();
    missing.position.pop();
    missing.velocity.pop();
    let mut short = good(0);
    short.position.pop();
    let mut unknown = good(0);
    unknown.name[0] = "panda_joint99".into();
    let cases = [
        (good(0), None),
        (nan, Some("non_finite")),
        (good(0), None),
        (missing, Some("missing_joint")),
        (short, Some("wrong_length")),
        (unknown, Some("unknown_joint")),
        (good(0), None),
    ];
    let mut stored = 0;
    let mut previous_good = false;
    for (i, (mut js, bad)) in cases.into_iter().enumerate() {
        let stamp = 1_000 + i as i64 * 1_000;
        js.header = header(stamp);
        joints.publish(js).unwrap();
        objects
            .publish(JointState {
                header: header(stamp),
                name: OBJECT_JOINTS.iter().map(|s| s.to_string()).collect(),
                position: vec![0.0; 14],
                velocity: vec![0.0; 14],
                effort: vec![],
            })
            .unwrap();
        kettle.publish(odom(stamp, 0.0, 0.0)).unwrap();
        step.publish(feedback(stamp, i as u32, -1.0, false))
            .unwrap();
        let c = recv(&cmd, WAIT)
            .await
            .unwrap_or_else(|| panic!("no command for case {i}"));
        assert_eq!(c.header.stamp.as_nanos(), stamp);
        let zero = c.velocity.iter().all(|v| *v == 0.0);
        assert_eq!(zero, bad.is_some(), "case {i} ({bad:?}): {:?}", c.velocity);
        // A transition is stored only between two good observations.
        if bad.is_none() && previous_good {
            stored += 1;
        }
        previous_good = bad.is_none();
    }
    let summary = node.finish().await;
    for kind in [
        "non_finite",
        "missing_joint",
        "wrong_length",
        "unknown_joint",
    ] {
        assert_eq!(
            summary.rejected.get(kind),
            Some(&1),
            "{kind}: {:?}",
            summary.rejected
        );
    }
    assert_eq!(summary.zero_commands, 4);
    assert_eq!(summary.transitions, stored);
    assert_eq!(stored, 0, "every good step here borders a rejected one");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_watchdog_sends_zero_when_the_robot_falls_silent() {
    let d = domain();
    let cfg = pointmaze("  watchdog_timeout_ms: 300");
    let node = Running::start(options(cfg, d));
    let mut mock = Mock::new(d);
    let status: Subscription<TrainingStatus> = mock.subscription("/apc", "status");
    let maze = Maze::new(&mut mock, "").await;
    mock.matched_sub(&status).await;
    let c = maze.exchange(1_000_000, 0).await;
    assert!(!is_zero(&c.twist), "a warm-up action is random, not zero");
    let silent = Instant::now();
    let z = recv(&maze.cmd, Duration::from_secs(2))
        .await
        .expect("no zero command after the inputs stopped");
    let after = silent.elapsed();
    assert!(is_zero(&z.twist));
    assert!(
        after >= Duration::from_millis(290) && after < Duration::from_millis(300 + 900),
        "zero after {after:?}"
    );
    // TrainingStatus (once a second) counts the stale inputs and the zero command.
    let deadline = Instant::now() + Duration::from_secs(3);
    let mut counted = false;
    while Instant::now() < deadline && !counted {
        if let Some(st) = recv(&status, Duration::from_millis(1500)).await {
            assert_eq!(st.actor_names, vec!["prior_free"]);
            counted = st.stale_inputs == 1 && st.zero_commands >= 1;
        }
    }
    assert!(counted, "no TrainingStatus with the watchdog's counts");
    // Inputs return, from a simulator whose clock is behind the last one's: the node answers
    // normally again.
    let c = maze.exchange(500_000, 0).await;
    assert!(!is_zero(&c.twist));
    let summary = node.finish().await;
    assert_eq!(summary.stale, 1);
    assert!(summary.zero_commands >= 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_namespaced_environments_are_served_by_one_agent() {
    let d = domain();
    let cfg = pointmaze("  environments: [/env0, /env1]");
    let node = Running::start(options(cfg, d));
    let mut mock = Mock::new(d);
    let env0 = Maze::new(&mut mock, "/env0").await;
    let env1 = Maze::new(&mut mock, "/env1").await;
    for step in 0..5u32 {
        let t = 1_000_000 * i64::from(step + 1);
        // Both environments publish before either command is read: served side by side.
        env0.send(t, 0.1, step, -1.0, false);
        env1.send(t + 1, -0.1, step, -2.0, false);
        let a = recv(&env0.cmd, WAIT).await.expect("env0 got no command");
        let b = recv(&env1.cmd, WAIT).await.expect("env1 got no command");
        assert_eq!(a.header.stamp.as_nanos(), t);
        assert_eq!(b.header.stamp.as_nanos(), t + 1);
    }
    let summary = node.finish().await;
    assert_eq!(summary.commands, 10);
    assert_eq!(summary.transitions, 8, "4 per environment");
    assert_eq!(summary.agent_steps, 8);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_checkpoint_written_on_shutdown_resumes_with_the_same_step_count() {
    let d = domain();
    let dir = tempfile::tempdir().unwrap();
    let cfg = pointmaze("  checkpoint: {every_steps: 0}");
    let mut first = options(cfg.clone(), d);
    first.checkpoint_dir = Some(dir.path().to_path_buf());
    let node = Running::start(first);
    let mut mock = Mock::new(d);
    {
        let maze = Maze::new(&mut mock, "").await;
        for step in 0..7 {
            maze.exchange(1_000 + i64::from(step), step).await;
        }
    }
    let summary = node.finish().await;
    assert_eq!(summary.agent_steps, 6);
    let ckpt = dir.path().join("agent.ckpt");
    assert_eq!(summary.checkpoint.as_deref(), Some(ckpt.as_path()));

    let d2 = domain();
    let mut second = options(cfg, d2);
    second.resume = Some(dir.path().to_path_buf());
    let node = Running::start(second);
    let mut mock = Mock::new(d2);
    let maze = Maze::new(&mut mock, "").await;
    for step in 0..3 {
        maze.exchange(5_000 + i64::from(step), step).await;
    }
    let summary = node.finish().await;
    assert_eq!(summary.transitions, 2);
    assert_eq!(summary.agent_steps, 6 + 2, "counts on from the checkpoint");

    // A resume from a directory without a checkpoint is a named error, not a fresh start.
    let empty = tempfile::tempdir().unwrap();
    let mut third = options(pointmaze(""), domain());
    third.resume = Some(empty.path().to_path_buf());
    let err = run(third, async {}).await.unwrap_err().to_string();
    assert!(err.contains("no checkpoint"), "{err}");
}

/// A free-running robot standing still for `how_long`: an odometry and a step feedback every
/// 10 ms, numbered from 0, and `each()` after each.
async fn feed_at_100_hz(
    odom_pub: &Publisher<Odometry>,
    step_pub: &Publisher<StepFeedback>,
    how_long: Duration,
    mut each: impl FnMut(),
) {
    let start = Instant::now();
    let mut k = 0u32;
    while start.elapsed() < how_long {
        odom_pub.publish(odom(i64::from(k), 0.0, 0.0)).unwrap();
        step_pub
            .publish(feedback(i64::from(k), k, -1.0, false))
            .unwrap();
        k += 1;
        tokio::time::sleep(Duration::from_millis(10)).await;
        each();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn free_running_commands_at_its_rate_and_zeroes_stale_inputs() {
    let d = domain();
    let cfg = pointmaze(
        "  mode: free_running\n  rate_hz: 50\n  watchdog_timeout_ms: 200\n  command: {type: twist, topic: {name: /cmd_vel}, layout: holonomic}",
    );
    // --health-csv: a row every 0.3 s
    let dir = tempfile::tempdir().unwrap();
    let health = dir.path().join("health.csv");
    let mut o = options(cfg, d);
    o.health_csv = Some(health.clone());
    o.health_period = Duration::from_millis(300);
    let node = Running::start(o);
    let mut mock = Mock::new(d);
    let odom_pub: Publisher<Odometry> = mock.publisher("/", "odom");
    let step_pub: Publisher<StepFeedback> = mock.publisher("/apc", "step");
    let cmd: Subscription<Twist> = mock.subscription("/", "cmd_vel");
    mock.matched(&odom_pub).await;
    mock.matched(&step_pub).await;
    mock.matched_sub(&cmd).await;
    // 1 s of inputs at 100 Hz: the node commands at about 50 Hz.
    let mut got = 0;
    feed_at_100_hz(&odom_pub, &step_pub, Duration::from_secs(1), || {
        while let Ok(Some(_)) = cmd.take() {
            got += 1;
        }
    })
    .await;
    assert!((20..=70).contains(&got), "{got} commands in 1 s at 50 Hz");
    // Silence: zero commands only.
    tokio::time::sleep(Duration::from_millis(400)).await;
    while let Ok(Some(_)) = cmd.take() {}
    let z = recv(&cmd, Duration::from_secs(1))
        .await
        .expect("no command while stale");
    assert!(is_zero(&z));
    let summary = node.finish().await;
    assert!(summary.stale >= 1);
    assert!(summary.transitions >= 10, "{}", summary.transitions);
    // Every tick that acted is timed, up to its command; lock-step's figures stay empty.
    let tick = summary.latency.tick.expect("no control tick timed");
    assert!(tick.count >= 10, "{tick:?}");
    assert!(
        tick.p50_us <= tick.p99_us && tick.p99_us <= tick.max_us,
        "{tick:?}"
    );
    assert!(tick.max_us < 1_000_000, "{tick:?}");
    assert_eq!(summary.latency.total, None);
    assert_eq!(summary.latency.act, None);
    // The health log: a row per period, its counts growing to the summary's, the periods of
    // the feed with their control ticks timed, commands 20 ms apart (50 Hz) from the first
    // observation on with none beyond the 200 ms watchdog (stale inputs are answered with zero
    // on every tick), the process's resident memory.
    let text = std::fs::read_to_string(&health).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(apc_rl::ros::health_log::HEADER));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.len() >= 4, "{text}");
    let num = |r: &[&str], i: usize| -> f64 { r[i].parse().unwrap_or_else(|_| panic!("{text}")) };
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), 16, "{text}");
        if i > 0 {
            assert!(num(r, 1) >= num(&rows[i - 1], 1) && num(r, 3) >= num(&rows[i - 1], 3));
        }
        if num(r, 5) > 0.0 {
            assert!(num(r, 6) <= num(r, 7) && num(r, 7) <= num(r, 8), "{text}");
        }
        if num(r, 3) > 0.0 && i > 0 && num(&rows[i - 1], 3) > 0.0 {
            let gap = num(r, 9);
            assert!(
                (15.0..200.0).contains(&gap),
                "longest command gap {gap} ms: {text}"
            );
        }
        assert_eq!((num(r, 10), num(r, 11)), (0.0, 200.0), "{text}");
        assert!(num(r, 12) > 1000.0, "resident kB: {text}");
    }
    let fed = rows.iter().filter(|r| num(r, 5) >= 5.0).count();
    assert!(
        fed >= 2,
        "periods with 5 or more timed ticks (1 s fed at 50 Hz): {text}"
    );
    let last = rows.last().unwrap();
    assert!(
        num(last, 3) as u64 <= summary.commands
            && num(last, 4) as u64 <= summary.zero_commands
            && num(last, 15) as u64 <= summary.superseded
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn commands_no_subscriber_of_their_type_hears_are_counted_and_warned_about() {
    // The node sends TwistStamped on /cmd_vel; the robot reads Twist there. DDS does not match
    // the two, so the commands reach no one: the node says so once a status period.
    let d = domain();
    let cfg = pointmaze(
        "  mode: free_running\n  rate_hz: 50\n  watchdog_timeout_ms: 200\n  status_period_s: 0.5\n  command: {type: twist_stamped, topic: {name: /cmd_vel}, layout: holonomic}",
    );
    let node = Running::start(options(cfg, d));
    let mut mock = Mock::new(d);
    let odom_pub: Publisher<Odometry> = mock.publisher("/", "odom");
    let step_pub: Publisher<StepFeedback> = mock.publisher("/apc", "step");
    let cmd: Subscription<Twist> = mock.subscription("/", "cmd_vel");
    mock.matched(&odom_pub).await;
    mock.matched(&step_pub).await;
    feed_at_100_hz(&odom_pub, &step_pub, Duration::from_secs(3), || {}).await;
    assert!(
        matches!(cmd.take(), Ok(None)),
        "a Twist reader got a TwistStamped command"
    );
    let summary = node.finish().await;
    assert!(summary.commands > 50, "{}", summary.commands);
    assert!(
        summary.unheard >= 4,
        "{} unheard periods in 3 s",
        summary.unheard
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn apc_record_writes_a_bag_that_rosbags_reads_whole() {
    let d = domain();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("recorded");
    let cfg = pointmaze("");
    let (stop, rx) = oneshot::channel::<()>();
    let rec = {
        let (cfg, out) = (cfg.clone(), out.clone());
        tokio::spawn(async move {
            apc_rl::ros::record::record(&cfg, &out, None, d, None, async move {
                let _ = rx.await;
            })
            .await
        })
    };
    let mut mock = Mock::new(d);
    let odom_pub: Publisher<Odometry> = mock.publisher("/", "odom");
    let step_pub: Publisher<StepFeedback> = mock.publisher("/apc", "step");
    let cmd_pub: Publisher<TwistStamped> = mock.publisher("/", "cmd_vel");
    for p in [&odom_pub] {
        mock.matched(p).await;
    }
    mock.matched(&step_pub).await;
    mock.matched(&cmd_pub).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    for k in 0..25i64 {
        odom_pub.publish(odom(k, k as f64, 0.0)).unwrap();
        step_pub
            .publish(feedback(k, k as u32, -1.0, false))
            .unwrap();
        let mut c = TwistStamped {
            header: header(k),
            ..Default::default()
        };
        c.twist.linear.x = 0.5;
        cmd_pub.publish(c).unwrap();
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    let _ = stop.send(());
    let summary = timeout(Duration::from_secs(10), rec)
        .await
        .unwrap()
        .unwrap()
        .unwrap();
    assert_eq!(
        summary.counts.get("/odom"),
        Some(&25),
        "{:?}",
        summary.counts
    );

    let py = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    assert!(py.exists(), "run `make venv` first");
    let script = format!(
        r#"
import json
from pathlib import Path
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
with AnyReader([Path('{}')], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
    counts = {{}}
    for c, t, raw in r.messages():
        m = r.deserialize(raw, c.msgtype)
        counts[c.topic] = counts.get(c.topic, 0) + 1
        if c.topic == '/odom':
            last_x = m.pose.pose.position.x
    print(json.dumps({{'counts': counts, 'last_x': last_x}}))
"#,
        out.display()
    );
    let o = std::process::Command::new(py)
        .arg("-c")
        .arg(script)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["counts"]["/odom"], 25);
    assert_eq!(v["counts"]["/apc/step"], 25);
    assert_eq!(v["counts"]["/cmd_vel"], 25);
    assert_eq!(v["last_x"], 24.0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn car_racing_an_observation_before_its_track_waits_for_the_track() {
    let d = domain();
    let cfg = config(
        "task: {name: car_racing, obs_dim: 16, action_dim: 2, max_episode_steps: 1000}",
        "  learning_starts: 1000",
        "  features: {kind: car_racing}\n  command: {type: twist_stamped, topic: {name: /cmd_vel}, layout: steer_throttle}",
    );
    let node = Running::start(options(cfg, d));
    let mut mock = Mock::new(d);
    let odom_pub: Publisher<Odometry> = mock.publisher("/", "odom");
    let step_pub: Publisher<StepFeedback> = mock.publisher("/apc", "step");
    let cmd: Subscription<TwistStamped> = mock.subscription("/", "cmd_vel");
    let latched = QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 });
    let track_topic = mock
        .node
        .create_topic(
            &Name::new("/", "track").unwrap(),
            MessageTypeName::new("nav_msgs", "Path"),
            &latched,
        )
        .unwrap();
    let track_pub: Publisher<apc_rl::msgs::Path> = mock
        .node
        .create_publisher(&track_topic, Some(latched))
        .unwrap();
    mock.matched(&odom_pub).await;
    mock.matched(&step_pub).await;
    mock.matched(&track_pub).await;
    mock.matched_sub(&cmd).await;
    // The first observation comes before any track.
    odom_pub.publish(odom(7_000, 0.0, 0.0)).unwrap();
    step_pub.publish(feedback(7_000, 0, 0.0, false)).unwrap();
    assert!(
        recv(&cmd, Duration::from_millis(500)).await.is_none(),
        "no command without the map"
    );
    // A straight track along x: the waiting observation is answered now, with its stamp.
    let mut path = apc_rl::msgs::Path::default();
    for i in 0..40 {
        let mut p = apc_rl::msgs::PoseStamped::default();
        p.pose.position.x = -20.0 + 3.5 * f64::from(i);
        path.poses.push(p);
    }
    track_pub.publish(path).unwrap();
    let c = recv(&cmd, WAIT)
        .await
        .expect("no command after the track came");
    assert_eq!(c.header.stamp.as_nanos(), 7_000);
    let summary = node.finish().await;
    assert!(summary.rejected.is_empty(), "{:?}", summary.rejected);
    assert_eq!(summary.commands, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dead_learner_stops_the_node_loudly_with_a_zero_command_and_names_the_checkpoint() {
    let d = domain();
    let dir = tempfile::tempdir().unwrap();
    let mut o = options(
        pointmaze("  mode: lockstep\n  watchdog_timeout_ms: 5000"),
        d,
    );
    o.checkpoint_dir = Some(dir.path().to_path_buf());
    o.inject_learner_panic_at = Some(5);
    let node = Running::start(o);
    let mut mock = Mock::new(d);
    let maze = Maze::new(&mut mock, "").await;
    let t0 = 1_000_000_000;
    for step in 0..6 {
        let c = maze.exchange(t0 + i64::from(step) * 10_000_000, step).await;
        assert!(c.twist.linear.x.abs() <= 1.0);
    }
    // Step 6 closes the sixth transition: the learner dies storing it, and the act request
    // behind it is never answered. The robot gets the zero command instead of silence.
    let stamp = t0 + 60_000_000;
    maze.send(stamp, 0.06, 6, -0.5, false);
    let c = recv(&maze.cmd, WAIT)
        .await
        .expect("no command after the learner died");
    assert!(is_zero(&c.twist), "{c:?}");
    assert_eq!(c.header.stamp.as_nanos(), stamp);
    let ended = timeout(Duration::from_secs(10), node.handle)
        .await
        .expect("the node kept running without its learner")
        .unwrap();
    let err = ended.expect_err("a dead learner must end the run with an error");
    let text = format!("{err:#}");
    assert!(
        text.contains("learner thread panicked") && text.contains("fault injected at step 5"),
        "{text}"
    );
    assert!(
        text.contains("zero command") && text.contains("checkpoint"),
        "{text}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn free_running_sends_twist_stamped_in_the_configured_frame() {
    let d = domain();
    let cfg = pointmaze(
        "  mode: free_running\n  rate_hz: 50\n  watchdog_timeout_ms: 200\n  command: {type: twist_stamped, topic: {name: /cmd_vel}, layout: holonomic, frame_id: odom_base}",
    );
    let node = Running::start(options(cfg, d));
    let mut mock = Mock::new(d);
    let odom_pub: Publisher<Odometry> = mock.publisher("/", "odom");
    let step_pub: Publisher<StepFeedback> = mock.publisher("/apc", "step");
    let cmd: Subscription<TwistStamped> = mock.subscription("/", "cmd_vel");
    mock.matched(&odom_pub).await;
    mock.matched(&step_pub).await;
    mock.matched_sub(&cmd).await;
    let mut got = Vec::new();
    for k in 0..40u32 {
        odom_pub.publish(odom(i64::from(k), 0.0, 0.0)).unwrap();
        step_pub
            .publish(feedback(i64::from(k), k, -1.0, false))
            .unwrap();
        tokio::time::sleep(Duration::from_millis(10)).await;
        while let Ok(Some((c, _))) = cmd.take() {
            got.push(c);
        }
    }
    assert!(got.len() >= 5, "{} TwistStamped commands", got.len());
    for c in &got {
        assert_eq!(c.header.frame_id, "odom_base");
        assert!(
            c.header.stamp.as_nanos() > 0,
            "stamped with the time it was made"
        );
    }
    // Stale: the zero command carries the frame too.
    tokio::time::sleep(Duration::from_millis(400)).await;
    while let Ok(Some(_)) = cmd.take() {}
    let z = recv(&cmd, Duration::from_secs(1))
        .await
        .expect("no command while stale");
    assert!(
        is_zero(&z.twist) && z.header.frame_id == "odom_base",
        "{z:?}"
    );
    node.finish().await;
}

/// A latched (reliable, transient-local) std_msgs/Bool publisher, as the node's `~/enable`
/// wants it.
fn latched_bool(mock: &mut Mock, ns: &str, name: &str) -> Publisher<apc_rl::msgs::Bool> {
    let q = QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 });
    let t = mock
        .node
        .create_topic(
            &Name::new(ns, name).unwrap(),
            MessageTypeName::new("std_msgs", "Bool"),
            &q,
        )
        .unwrap();
    mock.node.create_publisher(&t, Some(q)).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_software_stop_holds_the_zero_command_until_enabled_and_when_stopped_or_lost() {
    let d = domain();
    let cfg = pointmaze("  mode: lockstep\n  enable: {required: true}");
    let node = Running::start(options(cfg, d));
    let mut mock = Mock::new(d);
    let maze = Maze::new(&mut mock, "").await;
    let mut step = 0u32;
    let mut exchange = async |n: u32| maze.zeros(&mut step, n).await;
    // required: nothing enables it yet
    assert_eq!(exchange(5).await, 5, "acted before it was enabled");
    let enable = latched_bool(&mut mock, "/apc", "enable");
    mock.matched(&enable).await;
    enable.publish(apc_rl::msgs::Bool { data: true }).unwrap();
    tokio::time::sleep(Duration::from_millis(400)).await;
    assert_eq!(exchange(8).await, 0, "enabled, yet zero commands");
    enable.publish(apc_rl::msgs::Bool { data: false }).unwrap();
    tokio::time::sleep(Duration::from_millis(400)).await;
    assert_eq!(exchange(5).await, 5, "stopped, yet it acted");
    enable.publish(apc_rl::msgs::Bool { data: true }).unwrap();
    tokio::time::sleep(Duration::from_millis(400)).await;
    assert_eq!(exchange(4).await, 0);
    // the enable publisher goes away: on hardware that is a stop
    drop(enable);
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert_eq!(
        exchange(4).await,
        4,
        "acted after its enable publisher was lost"
    );
    let summary = node.finish().await;
    assert_eq!(summary.disabled, 14);
    // only steps between two enabled observations become transitions (8 - 1 and 4 - 1)
    assert_eq!(summary.transitions, 10, "{summary:?}");
}

/// `~/change_state` of the node under test, called by `label`; its `success`.
async fn change_state(
    mock: &Mock,
    client: &ros2_client::Client<
        apc_rl::ros::lifecycle::ChangeStateRequest,
        apc_rl::ros::lifecycle::ChangeStateResponse,
    >,
    label: &str,
) -> bool {
    timeout(Duration::from_secs(20), client.wait_for_service(&mock.node))
        .await
        .expect("no ~/change_state");
    let request = apc_rl::ros::lifecycle::ChangeStateRequest {
        transition: apc_rl::msgs::lifecycle::Transition {
            id: 0,
            label: label.into(),
        },
    };
    timeout(Duration::from_secs(30), client.async_call_service(request))
        .await
        .unwrap_or_else(|_| panic!("{label}: no answer"))
        .unwrap_or_else(|e| panic!("{label}: {e:?}"))
        .success
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lifecycle_node_holds_zero_until_activated_and_again_once_deactivated_with_its_checkpoint()
 {
    let d = domain();
    let dir = tempfile::tempdir().unwrap();
    let mut o = options(pointmaze("  lifecycle: true"), d);
    o.checkpoint_dir = Some(dir.path().to_path_buf());
    let node = Running::start(o);
    let mut mock = Mock::new(d);
    let client = mock
        .node
        .create_client::<apc_rl::ros::lifecycle::ChangeStateRequest, apc_rl::ros::lifecycle::ChangeStateResponse>(
            ros2_client::ServiceMapping::Enhanced,
            &Name::new("/apc", "change_state").unwrap(),
            &ros2_client::ServiceTypeName::new("lifecycle_msgs", "ChangeState"),
            qos(),
            qos(),
        )
        .unwrap();
    // unconfigured: no topics yet, and no activation without a configuration
    assert!(!change_state(&mock, &client, "activate").await);
    assert!(change_state(&mock, &client, "configure").await);
    let maze = Maze::new(&mut mock, "").await;
    let mut step = 0u32;
    let mut exchange = async |n: u32| maze.zeros(&mut step, n).await;
    assert_eq!(exchange(5).await, 5, "inactive, yet it acted");
    assert!(change_state(&mock, &client, "activate").await);
    assert_eq!(exchange(8).await, 0, "active, yet zero commands");
    let ckpt = dir.path().join("agent.ckpt");
    assert!(!ckpt.exists());
    assert!(change_state(&mock, &client, "deactivate").await);
    assert!(ckpt.exists(), "deactivate answered before its checkpoint");
    assert_eq!(exchange(4).await, 4, "deactivated, yet it acted");
    assert!(change_state(&mock, &client, "activate").await);
    assert_eq!(exchange(3).await, 0);
    let summary = node.finish().await;
    assert_eq!(summary.disabled, 9, "{summary:?}");
    // only steps between two active observations become transitions (8 - 1 and 3 - 1)
    assert_eq!(summary.transitions, 9, "{summary:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn planar_commands_stay_within_the_speed_and_acceleration_limits() {
    let d = domain();
    // 0.3 m/s at most, 1 m/s^2 at 20 Hz: at most 0.05 m/s more per step; the warm-up's random
    // actions (uniform in [-1, 1]^2) would jump far beyond both
    let cfg = pointmaze(
        "  mode: lockstep\n  rate_hz: 20\n  command: {type: twist_stamped, topic: {name: cmd_vel}, layout: holonomic, limits: {linear: 0.3, linear_accel: 1.0}}",
    );
    let node = Running::start(options(cfg, d));
    let mut mock = Mock::new(d);
    let status: Subscription<TrainingStatus> = mock.subscription("/apc", "status");
    let maze = Maze::new(&mut mock, "").await;
    mock.matched_sub(&status).await;
    let mut last = (0.0f64, 0.0f64);
    for step in 0..30u32 {
        let c = maze.exchange(i64::from(step + 1) * 50_000_000, step).await;
        let (x, y) = (c.twist.linear.x, c.twist.linear.y);
        assert!(
            x.hypot(y) <= 0.3 + 1e-6,
            "step {step}: speed {}",
            x.hypot(y)
        );
        let change = (x - last.0).hypot(y - last.1);
        assert!(change <= 0.05 + 1e-6, "step {step}: change {change}");
        last = (x, y);
    }
    // TrainingStatus (once a second) counts the cut commands.
    let deadline = Instant::now() + Duration::from_secs(4);
    let mut counted = 0;
    while Instant::now() < deadline && counted < 20 {
        if let Some(st) = recv(&status, Duration::from_millis(1500)).await {
            counted = st.limited_commands;
        }
    }
    let summary = node.finish().await;
    assert!(summary.limited >= 20, "{summary:?}");
    assert!(
        counted >= 20,
        "TrainingStatus counted {counted} limited commands"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn evaluate_mode_acts_deterministically_and_runs_no_update() {
    let d = domain();
    let node = Running::start(options(
        pointmaze("  acting: {mode: deterministic, learn: false}"),
        d,
    ));
    let mut mock = Mock::new(d);
    let maze = Maze::new(&mut mock, "").await;
    // The same observation every step: the same command every step (exploring, the warm-up's
    // random actions and then sampled latents would differ).
    let mut commands = Vec::new();
    for step in 0..12u32 {
        let stamp = i64::from(step + 1) * 50_000_000;
        maze.send(stamp, 0.3, step, -0.5, false);
        let c = recv(&maze.cmd, WAIT)
            .await
            .unwrap_or_else(|| panic!("no command for step {step}"));
        commands.push((c.twist.linear.x, c.twist.linear.y));
    }
    let summary = node.finish().await;
    assert!(commands.windows(2).all(|w| w[0] == w[1]), "{commands:?}");
    assert_ne!(commands[0], (0.0, 0.0));
    assert_eq!(summary.update_rounds, 0, "{summary:?}");
    assert_eq!(summary.update_round_ms, None, "no round, no round time");
    assert_eq!(
        summary.learning_steps_per_s, None,
        "no learning, no throughput"
    );
    assert!(
        summary.transitions >= 10,
        "steps are still stored: {summary:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn on_a_robot_without_a_prior_the_warm_up_holds_still() {
    let d = domain();
    let cfg = config(
        POINTMAZE,
        "  learning_starts: 100000",
        "  mode: free_running\n  rate_hz: 50\n  command: {type: twist, topic: {name: /cmd_vel}, layout: holonomic}",
    );
    let node = Running::start(options(cfg, d));
    let mut mock = Mock::new(d);
    let odom_pub: Publisher<Odometry> = mock.publisher("/", "odom");
    let step_pub: Publisher<StepFeedback> = mock.publisher("/apc", "step");
    let cmd: Subscription<Twist> = mock.subscription("/", "cmd_vel");
    mock.matched(&odom_pub).await;
    mock.matched(&step_pub).await;
    mock.matched_sub(&cmd).await;
    let start = Instant::now();
    let (mut got, mut moving) = (0, 0);
    let mut k = 0u32;
    while start.elapsed() < Duration::from_secs(1) {
        odom_pub
            .publish(odom(i64::from(k), 0.1 * f64::from(k % 7), 0.0))
            .unwrap();
        step_pub
            .publish(feedback(i64::from(k), k, -1.0, false))
            .unwrap();
        k += 1;
        tokio::time::sleep(Duration::from_millis(10)).await;
        while let Ok(Some((c, _))) = cmd.take() {
            got += 1;
            moving += usize::from(!is_zero(&c));
        }
    }
    let summary = node.finish().await;
    assert!(got >= 20, "{got} commands");
    assert_eq!(
        moving, 0,
        "{moving} of {got} warm-up commands moved the robot"
    );
    assert!(
        summary.transitions >= 10,
        "the still steps are stored: {summary:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn joint_commands_stop_at_position_limits_and_ramp_within_the_acceleration_limit() {
    let d = domain();
    let dir = tempfile::tempdir().unwrap();
    let limits = dir.path().join("joint_limits.yaml");
    // joint1 may reach 0.012 rad (the URDF allows far more); joint2 may change its velocity by
    // 1 rad/s^2 (0.05 rad/s per 20-Hz tick); joint3 has the URDF's limits only.
    std::fs::write(
        &limits,
        "joint_limits:\n  robot:panda0_joint1: {has_position_limits: true, min_position: -0.5, max_position: 0.012}\n  robot:panda0_joint2: {has_acceleration_limits: true, max_acceleration: 1.0}\n",
    )
    .unwrap();
    let node_yaml = format!(
        "
  rate_hz: 20
  features: {{kind: franka_kitchen}}
  command: {{type: joint_state, topic: {{name: /joint_command}}, urdf: robots/franka_kitchen.urdf, scale: 10.0, limit_joints: true, joint_limits: {}}}",
        limits.display()
    );
    let cfg = config(KITCHEN, "  learning_starts: 1000", &node_yaml);
    let robot = Robot::from_urdf_file("robots/franka_kitchen.urdf").unwrap();
    let names = robot.joint_names();
    let node = Running::start(options(cfg, d));
    let mut mock = Mock::new(d);
    let k = Kitchen::new(&mut mock).await;
    let mut q1 = 0.0f64;
    let mut last2 = 0.0f64;
    let mut at_the_limit = 0;
    for step in 0..25u32 {
        let stamp = i64::from(step + 1) * 50_000_000;
        let mut position = vec![0.0; names.len()];
        position[0] = q1;
        k.joints
            .publish(JointState {
                header: header(stamp),
                name: names.clone(),
                position,
                velocity: vec![0.0; names.len()],
                effort: vec![],
            })
            .unwrap();
        k.objects
            .publish(JointState {
                header: header(stamp),
                name: OBJECT_JOINTS.iter().map(|s| s.to_string()).collect(),
                position: vec![0.0; OBJECT_JOINTS.len()],
                velocity: vec![0.0; OBJECT_JOINTS.len()],
                effort: vec![],
            })
            .unwrap();
        k.kettle.publish(odom(stamp, 0.2, 0.7)).unwrap();
        k.step.publish(feedback(stamp, step, 0.0, false)).unwrap();
        let c = recv(&k.cmd, WAIT).await.expect("no joint command");
        let v = &c.velocity;
        // joint1 never passes 0.012 within the tick (it is moved as commanded).
        let next = q1 + v[0] * 0.05;
        assert!(next <= 0.012 + 1e-6, "step {step}: joint1 to {next}");
        at_the_limit += usize::from((next - 0.012).abs() < 1e-6);
        q1 = next;
        assert!(
            (v[1] - last2).abs() <= 0.05 + 1e-6,
            "step {step}: joint2 {last2} -> {}",
            v[1]
        );
        last2 = v[1];
        for (x, j) in v.iter().zip(&robot.joints) {
            assert!(x.abs() <= j.velocity_limit + 1e-6, "{} at {x}", j.name);
        }
    }
    let summary = node.finish().await;
    assert!(
        at_the_limit >= 1,
        "joint1 never reached its limit in 25 random steps"
    );
    assert!(summary.limited >= 20, "{summary:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_checkpoint_that_cannot_be_written_stops_the_node_with_the_last_good_one_intact() {
    let d = domain();
    let dir = tempfile::tempdir().unwrap();
    let mut o = options(
        pointmaze("  checkpoint: {every_steps: 4, replay: false}\n  watchdog_timeout_ms: 5000"),
        d,
    );
    o.checkpoint_dir = Some(dir.path().to_path_buf());
    let node = Running::start(o);
    let mut mock = Mock::new(d);
    let maze = Maze::new(&mut mock, "").await;
    let ckpt = dir.path().join("agent.ckpt");
    let t0 = 1_000_000_000;
    let mut step = 0u32;
    while !ckpt.exists() {
        assert!(step < 20, "no checkpoint after {step} steps");
        maze.exchange(t0 + i64::from(step) * 10_000_000, step).await;
        step += 1;
    }
    let good = apc_rl::checkpoint::saved_steps(&ckpt).unwrap();
    // The disk "fills": the next write of the checkpoint cannot create its temporary file.
    std::fs::create_dir(
        dir.path()
            .join(format!(".agent.ckpt.tmp-{}", std::process::id())),
    )
    .unwrap();
    let mut zero = false;
    for k in 0..12u32 {
        let stamp = t0 + i64::from(step + k) * 10_000_000;
        maze.send(stamp, 0.0, step + k, -0.5, false);
        match recv(&maze.cmd, Duration::from_secs(3)).await {
            Some(c) if is_zero(&c.twist) => {
                zero = true;
                break;
            }
            Some(_) => {}
            None => break,
        }
    }
    let ended = timeout(Duration::from_secs(20), node.handle)
        .await
        .expect("the node learned on with no checkpoint")
        .unwrap();
    let text = format!(
        "{:#}",
        ended.expect_err("a failed checkpoint must end the run")
    );
    assert!(
        text.contains("agent.ckpt failed") && text.contains("zero command"),
        "{text}"
    );
    assert!(text.contains("last good checkpoint"), "{text}");
    assert!(zero, "no zero command after the failed checkpoint");
    assert_eq!(apc_rl::checkpoint::saved_steps(&ckpt).unwrap(), good);
}

/// A DDS writer whose samples carry source timestamps `skew` off this machine's clock, as a
/// robot's do when its clock is wrong (ros2-client's publishers stamp with the local clock).
struct SkewedWriter<M: Serialize> {
    writer: ros2_client::dds::rustdds::no_key::DataWriter<
        M,
        ros2_client::dds::rustdds::CDRSerializerAdapter<M>,
    >,
    skew: ros2_client::dds::rustdds::Duration,
}

impl<M: RosMessage + Serialize> SkewedWriter<M> {
    fn new(mock: &mut Mock, ns: &str, name: &str, skew_ms: i64) -> Self {
        let topic = mock.topic::<M>(ns, name);
        let q: ros2_client::dds::rustdds::QosPolicies = qos().into();
        let publisher = mock
            ._context
            .domain_participant()
            .create_publisher(&q)
            .unwrap();
        Self {
            writer: publisher
                .create_datawriter_no_key_cdr::<M>(&topic, Some(q))
                .unwrap(),
            skew: ros2_client::dds::rustdds::Duration::from_millis(skew_ms),
        }
    }

    fn write(&self, m: M) {
        let now = ros2_client::dds::rustdds::Timestamp::now();
        self.writer
            .write(m, Some(now + self.skew))
            .unwrap_or_else(|_| panic!("cannot write"));
    }
}

/// Lock-step against a robot whose clock is `skew_ms` off this one: the history its writers
/// hold from before the node started is ignored but for the newest step (the one it waits on),
/// and every live step is answered.
async fn lockstep_with_a_robot_clock_off_by(skew_ms: i64) {
    let d = domain();
    let mut mock = Mock::new(d);
    let odom_w = SkewedWriter::<Odometry>::new(&mut mock, "/", "odom", skew_ms);
    let step_w = SkewedWriter::<StepFeedback>::new(&mut mock, "/apc", "step", skew_ms);
    let robot_now = || apc_rl::ros::wall_clock_ns() + skew_ms * 1_000_000;
    // What a previous run left in the writers' history, in the robot's clock.
    let mut history = Vec::new();
    for k in 0..5u32 {
        let stamp = robot_now();
        odom_w.write(odom(stamp, 0.0, 0.0));
        step_w.write(feedback(stamp, k, -1.0, false));
        history.push(stamp);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let node = Running::start(options(pointmaze(""), d));
    let cmd: Subscription<TwistStamped> = mock.subscription("/", "cmd_vel");
    mock.matched_sub(&cmd).await;
    let start = Instant::now();
    while mock.node.subscription_count("/odom") == 0
        || mock.node.subscription_count("/apc/step") == 0
    {
        assert!(start.elapsed() < WAIT, "the node never subscribed");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // Whatever the node answers of the history is the newest step only.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    while let Ok(Some((c, _))) = cmd.take() {
        assert_eq!(
            c.header.stamp.as_nanos(),
            history[4],
            "answered a step of the history other than the newest (skew {skew_ms} ms)"
        );
    }
    for k in 0..12u32 {
        let stamp = robot_now();
        odom_w.write(odom(stamp, 0.01 * f64::from(k), 0.0));
        step_w.write(feedback(stamp, k + 5, -0.5, false));
        let c = recv(&cmd, WAIT)
            .await
            .unwrap_or_else(|| panic!("no command for live step {k} (skew {skew_ms} ms)"));
        assert_eq!(
            c.header.stamp.as_nanos(),
            stamp,
            "the command answers its step"
        );
    }
    let summary = node.finish().await;
    println!("skew {skew_ms} ms: {summary:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_clock_ten_seconds_behind_loses_no_input() {
    lockstep_with_a_robot_clock_off_by(-10_000).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_clock_ten_seconds_ahead_still_has_its_history_ignored() {
    lockstep_with_a_robot_clock_off_by(10_000).await;
}

/// The robot of config/arm3.yaml: none of the three tasks, described by that YAML and
/// robots/arm3.urdf only (docs/ROBOTS.md).
fn arm3() -> Config {
    let mut c = Config::load(concat!(env!("CARGO_MANIFEST_DIR"), "/config/arm3.yaml")).unwrap();
    c.sac.actor_hidden = vec![16, 16];
    c.sac.critic_hidden = vec![16, 16];
    c.sac.batch_size = 4;
    c.apc.learning_starts = 5;
    c.node.watchdog_timeout_ms = 500;
    c.node.command.urdf = Some(concat!(env!("CARGO_MANIFEST_DIR"), "/robots/arm3.urdf").into());
    // acting from the start, as an unmanaged node does (tests/rclpy.rs drives the lifecycle)
    c.node.lifecycle = false;
    c
}

fn arm_states(names: &[&str], k: u32) -> JointState {
    let t = f64::from(k) * 0.01;
    JointState {
        header: header(i64::from(k)),
        name: names.iter().map(|s| s.to_string()).collect(),
        position: names.iter().map(|_| 0.1 * t.sin()).collect(),
        velocity: names.iter().map(|_| 0.1 * t.cos()).collect(),
        effort: Vec::new(),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_three_joint_arm_from_a_yaml_and_a_urdf_learns_over_dds() {
    let d = domain();
    let node = Running::start(options(arm3(), d));
    let mut mock = Mock::new(d);
    let joints: Publisher<JointState> = mock.publisher("/", "joint_states");
    let target: Publisher<Odometry> = mock.publisher("/target", "odom");
    let step: Publisher<StepFeedback> = mock.publisher("/apc", "step");
    let cmd: Subscription<apc_rl::msgs::Float64MultiArray> =
        mock.subscription("/velocity_controller", "commands");
    mock.matched(&joints).await;
    mock.matched(&target).await;
    mock.matched(&step).await;
    mock.matched_sub(&cmd).await;
    // The robot reports its joints in its own order, not the URDF's.
    let order = ["wrist", "shoulder", "elbow"];
    let limits = [1.5, 2.0, 3.0]; // shoulder, elbow, wrist (robots/arm3.urdf)
    let mut commands = Vec::new();
    let start = Instant::now();
    let mut k = 0u32;
    while start.elapsed() < Duration::from_millis(1500) {
        joints.publish(arm_states(&order, k)).unwrap();
        target.publish(odom(i64::from(k), 0.4, 0.2)).unwrap();
        step.publish(feedback(i64::from(k), k, -0.1, false))
            .unwrap();
        k += 1;
        tokio::time::sleep(Duration::from_millis(10)).await;
        while let Ok(Some((c, _))) = cmd.take() {
            commands.push(c.data);
        }
    }
    assert!(
        commands.len() >= 20,
        "{} commands in 1.5 s at 50 Hz",
        commands.len()
    );
    for c in &commands {
        assert_eq!(c.len(), 3, "one velocity per joint: {c:?}");
        for (v, l) in c.iter().zip(limits) {
            assert!(
                v.is_finite() && v.abs() <= l + 1e-9,
                "{c:?} exceeds {limits:?}"
            );
        }
    }
    // Zero during the warm-up (`acting.warmup: zero`), the policy's actions after it.
    assert!(commands[0].iter().all(|v| *v == 0.0), "{:?}", commands[0]);
    assert!(
        commands.iter().any(|c| c.iter().any(|v| *v != 0.0)),
        "the arm never moved after the warm-up"
    );
    // A joint missing from the robot's message: named, rejected, answered with zero.
    for j in 0..10 {
        joints
            .publish(arm_states(&["wrist", "shoulder"], k + j))
            .unwrap();
        target.publish(odom(i64::from(k + j), 0.4, 0.2)).unwrap();
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    tokio::time::sleep(Duration::from_millis(100)).await;
    while let Ok(Some(_)) = cmd.take() {}
    let z = recv(&cmd, Duration::from_secs(2)).await.expect("a command");
    assert!(z.data.iter().all(|v| *v == 0.0), "{:?}", z.data);
    let summary = node.finish().await;
    assert!(summary.transitions >= 10, "{summary:?}");
    assert!(
        summary.rejected.get("missing_joint").copied().unwrap_or(0) >= 1,
        "{summary:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_cpu_wake_latency_request_is_held_while_the_node_runs_and_withdrawn_after() {
    use apc_rl::ros::wake_latency;
    // where this process may not read or write the PM QoS file, there is nothing to observe
    if let Err(e) = wake_latency::current().and_then(|_| wake_latency::request(2_000_000_000)) {
        eprintln!("skipped: {e}");
        return;
    }
    let d = domain();
    let node = Running::start(options(
        pointmaze("  mode: lockstep\n  cpu_dma_latency_us: 7"),
        d,
    ));
    let mut mock = Mock::new(d);
    let maze = Maze::new(&mut mock, "").await;
    maze.exchange(1_000_000_000, 0).await;
    // the smallest request held by any process is in force (another process may hold a smaller)
    let held = wake_latency::current().unwrap();
    assert!(held <= 7, "held while the node runs: {held} us in force");
    maze.exchange(1_010_000_000, 1).await;
    let summary = node.finish().await;
    assert_eq!(summary.commands, 2);
    assert_ne!(
        wake_latency::current().unwrap(),
        7,
        "withdrawn once the node has returned"
    );
}
