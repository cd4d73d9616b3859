//! `apc bench learner`: the steps per second one learner stores from 1, 2, 4, ... robots.
//! `apc learn` runs in a child process on `--config`; the robots are stand-ins here, each its
//! own DDS participant, sending random steps of the config's shape as fast as the learner
//! takes them (at most `--burst` every 2 ms) and the way a robot sends them (through the
//! robot's own [`Sender`]: numbered, held, at most `--window` ahead of what the learner's
//! heartbeat says it has, missing ones sent again). Per robot count: the learner's stored steps
//! per second over `--seconds` (from its heartbeat), in all and per robot, beside one robot's.

use anyhow::{Context as _, Result, bail};
use apc_rl::apc::Decision;
use apc_rl::config::Config;
use apc_rl::fleet::sender::Sender;
use apc_rl::msgs::{LearnerStatus, Transition as TransitionMsg};
use apc_rl::replay::Transition;
use apc_rl::rng::{normal_vec, stream};
use apc_rl::ros::io;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Options of `apc bench learner`.
#[derive(clap::Args)]
pub struct LearnerBench {
    /// The learner's config (its agent, update regime and topics); the robots' steps fit it.
    #[arg(long, default_value = "config/pointmaze.yaml")]
    config: PathBuf,
    /// Numbers of robots, in turn (a fresh learner for each).
    #[arg(long, value_delimiter = ',', default_value = "1,2,4")]
    robots: Vec<usize>,
    /// Timed seconds per robot count (after the learner's warm-up is over).
    #[arg(long, default_value_t = 20.0)]
    seconds: f64,
    /// Steps a robot keeps ahead of what the learner says it has.
    #[arg(long, default_value_t = 256)]
    window: usize,
    /// New steps a robot sends at most every 2 ms (a burst of best-effort samples larger than
    /// the sockets take is lost, and the learner waits for the robot to send it again).
    #[arg(long, default_value_t = 4)]
    burst: usize,
    /// The DDS domain (default: ROS_DOMAIN_ID or 0).
    #[arg(long)]
    domain: Option<u16>,
}

/// One stand-in robot: its steps go through the robot's own [`Sender`].
struct Robot {
    _context: ros2_client::Context,
    _node: ros2_client::Node,
    steps: ros2_client::Publisher<TransitionMsg>,
    sender: Sender,
}

pub fn run(o: LearnerBench) -> Result<()> {
    let config = Config::load(&o.config)?;
    let domain = match o.domain {
        Some(d) => d,
        None => apc_rl::ros::domain::domain_from_env()?.unwrap_or(0),
    };
    let hash = apc_rl::fleet::spec::spec_hash(&config)?;
    let r = config.node.remote.clone();
    let (obs_dim, act_dim) = (config.task.obs_dim, config.task.action_dim);
    use apc_rl::apc::Method;
    if !config.apc.priors.is_empty() || !matches!(config.apc.method, Method::Apc | Method::Sac) {
        bail!(
            "--config {}: the stand-in robots send the prior-free actor's steps: give a config with apc.method apc or sac and no priors",
            o.config.display()
        );
    }
    let rt = crate::runtime()?;
    let _guard = rt.enter();
    println!(
        "learner: {} ([{}] networks, a round every {} step(s), {} warm-up steps), robots send steps of {obs_dim} -> {act_dim} on {}",
        o.config.display(),
        config
            .sac
            .actor_hidden
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join(", "),
        config.apc.update_every,
        config.apc.learning_starts,
        r.topics.transitions.name
    );
    let mut one = None;
    for &n in &o.robots {
        let dir =
            std::env::temp_dir().join(format!("apc-bench-learner-{}-{n}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let mut learner = std::process::Command::new(std::env::current_exe()?)
            .args(["learn", "--config"])
            .arg(&o.config)
            .arg("--checkpoint-dir")
            .arg(&dir)
            .env("ROS_DOMAIN_ID", domain.to_string())
            .stdout(std::process::Stdio::null())
            .stderr(std::fs::File::create(dir.join("learn.log"))?)
            .spawn()
            .context("cannot start apc learn")?;
        let result = intake(&o, n, domain, &hash, &config, &mut learner);
        // SAFETY: kill sends a signal to the child's pid, which is ours and still running.
        unsafe {
            libc::kill(learner.id() as i32, libc::SIGINT);
        }
        let _ = learner.wait();
        let _ = std::fs::remove_dir_all(&dir);
        let (rate, per_robot) = result?;
        let ratio = one.get_or_insert(rate);
        println!(
            "{n} robot(s): the learner stored {rate:.1} steps/s ({}; {:.2}x one robot's)",
            per_robot
                .iter()
                .map(|r| format!("{r:.1}"))
                .collect::<Vec<_>>()
                .join(" + "),
            rate / *ratio
        );
    }
    Ok(())
}

/// `n` robots feeding the learner: its stored steps per second in all and per robot.
fn intake(
    o: &LearnerBench,
    n: usize,
    domain: u16,
    hash: &str,
    config: &Config,
    learner: &mut std::process::Child,
) -> Result<(f64, Vec<f64>)> {
    let r = &config.node.remote;
    let mut robots = Vec::with_capacity(n);
    for i in 0..n {
        let name = format!("bench_robot{i}");
        let (context, mut node) = io::start_node(domain, &name, None)?;
        let steps = io::publisher_never_waiting::<TransitionMsg>(&mut node, &r.topics.transitions)?;
        robots.push(Robot {
            _context: context,
            _node: node,
            steps,
            sender: Sender::new(
                &format!("/{name}"),
                &r.learner_id,
                hash,
                1,
                r.buffer,
                Duration::from_millis(r.resend_after_ms),
            ),
        });
    }
    let (_sc, mut status_node) = io::start_node(domain, "bench_robots_status", None)?;
    let status = io::subscription::<LearnerStatus>(&mut status_node, &r.topics.learner)?;
    let (obs_dim, act_dim) = (config.task.obs_dim, config.task.action_dim);
    let mut rng = stream(config.seed, "bench/learner");
    let decision = Decision {
        chosen: 0,
        probabilities: vec![1.0],
        q_values: vec![0.0],
        latent: Vec::new(),
        warmup: false,
        action_clamped: false,
        blended: false,
    };
    let started = Instant::now();
    // Timed from when the warm-up is over (the learner's rounds set its pace from then on).
    let mut timed: Option<(Instant, Vec<u64>)> = None;
    let mut heard = false;
    loop {
        if let Some(code) = learner.try_wait()? {
            bail!("apc learn ended early ({code})");
        }
        let now = Instant::now();
        while let Ok(Some((s, _))) = status.take() {
            if s.learner_id != r.learner_id || s.spec_hash != hash {
                continue;
            }
            heard = true;
            for robot in &mut robots {
                robot.sender.heard(&s);
            }
            let total: u64 = robots.iter().map(|r| r.sender.stored()).sum();
            if timed.is_none() && total >= config.apc.learning_starts + 100 {
                timed = Some((now, robots.iter().map(|r| r.sender.stored()).collect()));
            }
        }
        if !heard {
            if started.elapsed() > Duration::from_secs(60) {
                bail!("no heartbeat from apc learn within 60 s on domain {domain}");
            }
            std::thread::sleep(Duration::from_millis(20));
            continue;
        }
        if let Some((t0, stored0)) = &timed
            && now.duration_since(*t0).as_secs_f64() >= o.seconds
        {
            let secs = now.duration_since(*t0).as_secs_f64();
            let per: Vec<f64> = robots
                .iter()
                .zip(stored0)
                .map(|(r, s0)| (r.sender.stored() - s0) as f64 / secs)
                .collect();
            return Ok((per.iter().sum(), per));
        }
        for robot in &mut robots {
            // New steps while the robot is less than a window ahead of the learner.
            for _ in 0..o.burst {
                if robot
                    .sender
                    .last_seq()
                    .saturating_sub(robot.sender.received())
                    >= o.window as u64
                {
                    break;
                }
                let t = Transition {
                    obs: normal_vec(&mut rng, obs_dim),
                    action: normal_vec(&mut rng, act_dim)
                        .into_iter()
                        .map(|a| a.clamp(-1.0, 1.0))
                        .collect(),
                    reward: -1.0,
                    next_obs: normal_vec(&mut rng, obs_dim),
                    terminated: false,
                    truncated: false,
                };
                let d = Decision {
                    latent: t.action.clone(),
                    ..decision.clone()
                };
                let msg = robot.sender.step(io::wall_header(), &t, &d, now);
                if robot.steps.publish(msg).is_err() {
                    break;
                }
            }
            for msg in robot.sender.resends(now, o.window) {
                if robot.steps.publish(msg).is_err() {
                    break;
                }
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}
