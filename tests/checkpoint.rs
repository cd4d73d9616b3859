//! Whole-agent checkpoints as the node uses them: saved and loaded under a run config's agent
//! spec, resumed across configs, engines and precisions, with and without the replay memory.

use apc_rl::apc::{ActMode, Agent, SelectorConfig, SelectorKind};
use apc_rl::backend::test_device;
use apc_rl::checkpoint::*;
use apc_rl::config::Config;
use apc_rl::env::{PointMass, PointMassConfig};
use apc_rl::flow::{FlowConfig, RealNvp};
use apc_rl::rng::stream;
use std::path::Path;

/// The checkpoint calls as the node makes them: with a whole run config's agent spec.
fn save(a: &Agent, c: &Config, path: impl AsRef<Path>) -> Result<(), CheckpointError> {
    apc_rl::checkpoint::save(a, &c.agent_spec(), path)
}

fn load(a: &mut Agent, c: &Config, path: impl AsRef<Path>) -> Result<(), CheckpointError> {
    apc_rl::checkpoint::load(a, &c.agent_spec(), path)
}

fn config() -> Config {
    let mut c = Config::load(format!(
        "{}/config/pointmaze.yaml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    c.sac.actor_hidden = vec![16];
    c.sac.critic_hidden = vec![16];
    c.sac.batch_size = 8;
    c.apc.learning_starts = 20;
    c
}

fn prior() -> RealNvp {
    let f = FlowConfig {
        couplings: 2,
        hidden: vec![8],
        ..FlowConfig::default()
    };
    RealNvp::new_random(&f, 4, 2, &test_device(), &mut stream(3, "prior"))
}

fn agent(c: &Config, seed: u64) -> Agent {
    let c = Config { seed, ..c.clone() };
    Agent::from_spec(
        &c.agent_spec(),
        vec![("p".into(), prior())],
        None,
        &test_device(),
    )
    .unwrap()
}

fn trained(c: &Config) -> Agent {
    let mut a = agent(c, 0);
    let mut env = PointMass::new(PointMassConfig::default(), stream(0, "env"));
    apc_rl::apc::train(&mut a, &mut env, 60, |_| {}).unwrap();
    assert!(a.actors[0].sac.updates() > 0);
    a
}

const OBS: [f32; 4] = [0.3, -0.2, 0.1, 0.0];

#[test]
fn save_then_load_gives_the_same_actions() {
    let c = config();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.ckpt");
    let mut original = trained(&c);
    save(&original, &c, &path).unwrap();

    let mut restored = agent(&c, 99); // other initial weights and generators
    let before = restored.act(&OBS, ActMode::Deterministic).unwrap().0;
    load(&mut restored, &c, &path).unwrap();
    let (a1, d1) = original.act(&OBS, ActMode::Deterministic).unwrap();
    let (a2, d2) = restored.act(&OBS, ActMode::Deterministic).unwrap();
    assert_ne!(before, a1, "the check must be able to fail");
    assert_eq!(a1, a2);
    assert_eq!(d1.q_values, d2.q_values);
    assert_eq!(original.counters(), restored.counters());
    // The generators are restored too: exploration continues identically.
    assert_eq!(
        original.act(&OBS, ActMode::Explore).unwrap(),
        restored.act(&OBS, ActMode::Explore).unwrap()
    );
    for (x, y) in original.actors.iter().zip(&restored.actors) {
        assert_eq!(x.sac.updates(), y.sac.updates());
        assert_eq!(x.sac.alpha(), y.sac.alpha());
    }
}

#[test]
fn a_truncated_checkpoint_is_a_named_error_and_the_previous_one_still_loads() {
    let c = config();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.ckpt");
    let original = trained(&c);
    save(&original, &c, &path).unwrap();

    // An interrupted copy of it.
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.ckpt");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let mut fresh = agent(&c, 5);
    let untouched = fresh.act(&OBS, ActMode::Deterministic).unwrap().0;
    let err = load(&mut fresh, &c, &cut).unwrap_err();
    assert!(matches!(err, CheckpointError::Truncated { .. }), "{err}");
    assert!(err.to_string().contains("cut.ckpt") && err.to_string().contains("truncated"));
    assert_eq!(
        fresh.act(&OBS, ActMode::Deterministic).unwrap().0,
        untouched,
        "a failed load changes nothing"
    );

    // A crash in the middle of a later save leaves a partial temporary file, not a partial
    // checkpoint.
    std::fs::write(
        dir.path()
            .join(format!(".agent.ckpt.tmp-{}", std::process::id() + 1)),
        &bytes[..100],
    )
    .unwrap();
    load(&mut fresh, &c, &path).unwrap();

    // A flipped byte is caught by the checksum.
    let mut flipped = bytes.clone();
    let k = flipped.len() - 10;
    flipped[k] ^= 0xff;
    std::fs::write(&cut, &flipped).unwrap();
    let err = load(&mut fresh, &c, &cut).unwrap_err();
    assert!(matches!(err, CheckpointError::Corrupt { .. }), "{err}");
    std::fs::write(&cut, b"hello").unwrap();
    assert!(matches!(
        load(&mut fresh, &c, &cut).unwrap_err(),
        CheckpointError::NotACheckpoint { .. }
    ));
}

#[test]
fn saving_over_an_existing_checkpoint_replaces_it_whole() {
    let c = config();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.ckpt");
    let a = agent(&c, 1);
    save(&a, &c, &path).unwrap();
    let b = trained(&c);
    save(&b, &c, &path).unwrap();
    let mut r = agent(&c, 2);
    load(&mut r, &c, &path).unwrap();
    assert_eq!(r.counters(), b.counters());
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn loading_under_a_different_config_names_the_differing_key() {
    let c = config();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.ckpt");
    save(&agent(&c, 0), &c, &path).unwrap();
    let mut other = c.clone();
    other.sac.gamma = 0.95;
    let err = load(&mut agent(&other, 0), &other, &path).unwrap_err();
    match &err {
        CheckpointError::ConfigMismatch { key, .. } => assert_eq!(key, "sac.gamma"),
        e => panic!("{e}"),
    }
    assert!(err.to_string().contains("0.99") && err.to_string().contains("0.95"));
}

#[test]
fn a_run_resumes_under_the_other_update_engine_and_precisions() {
    let c = config();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.ckpt");
    let trained = trained(&c);
    save(&trained, &c, &path).unwrap();
    let mut other = c.clone();
    other.sac.engine = match c.sac.engine {
        apc_rl::sac::UpdateEngine::Auto => apc_rl::sac::UpdateEngine::Autodiff,
        apc_rl::sac::UpdateEngine::Autodiff => apc_rl::sac::UpdateEngine::Auto,
    };
    let flip = |p| match p {
        apc_rl::sac::Precision::F32 => apc_rl::sac::Precision::Bf16,
        apc_rl::sac::Precision::Bf16 => apc_rl::sac::Precision::F32,
    };
    other.sac.precision = flip(c.sac.precision);
    other.sac.act_precision = flip(c.sac.act_precision);
    let mut resumed = agent(&other, 0);
    load(&mut resumed, &other, &path).unwrap();
    assert_eq!(resumed.counters(), trained.counters());
}

#[test]
fn a_policy_trained_in_simulation_resumes_on_a_hardware_config() {
    let c = config();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.ckpt");
    let mut trained = trained(&c);
    save(&trained, &c, &path).unwrap();
    // The robot: free-running, its own topics and watchdog, another flow-fitting budget.
    let mut robot = c.clone();
    robot.node.mode = apc_rl::config::node::ControlMode::FreeRunning;
    robot.node.command.kind = apc_rl::features::command::CommandType::Twist;
    robot.node.watchdog_timeout_ms = 50;
    robot.node.command.topic.name = "/base/cmd_vel".into();
    robot.flow.epochs = 7;
    robot.validate("robot.yaml").unwrap();
    let mut resumed = agent(&robot, 3);
    load(&mut resumed, &robot, &path).unwrap();
    assert_eq!(
        trained.act(&OBS, ActMode::Deterministic).unwrap(),
        resumed.act(&OBS, ActMode::Deterministic).unwrap()
    );
}

#[test]
fn a_checkpoint_is_not_resumed_against_another_prior() {
    let c = config();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.ckpt");
    save(&agent(&c, 0), &c, &path).unwrap();
    let f = FlowConfig {
        couplings: 2,
        hidden: vec![8],
        ..FlowConfig::default()
    };
    let other_prior = RealNvp::new_random(&f, 4, 2, &test_device(), &mut stream(4, "prior"));
    let mut a = Agent::new(
        c.apc.clone(),
        c.sac.clone(),
        4,
        2,
        1.0,
        vec![("p".into(), other_prior)],
        None,
        &test_device(),
        0,
    )
    .unwrap();
    let err = load(&mut a, &c, &path).unwrap_err();
    assert!(
        matches!(err, CheckpointError::ActorMismatch { .. }),
        "{err}"
    );
}

#[test]
fn the_learned_selector_is_checkpointed_too() {
    let mut c = config();
    c.apc.selector = SelectorKind::Learned;
    c.apc.learned_selector = SelectorConfig {
        hidden: vec![8],
        ..SelectorConfig::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.ckpt");
    let mut a = trained(&c);
    save(&a, &c, &path).unwrap();
    let mut b = agent(&c, 7);
    load(&mut b, &c, &path).unwrap();
    let pa = a.act(&OBS, ActMode::Deterministic).unwrap().1.probabilities;
    let pb = b.act(&OBS, ActMode::Deterministic).unwrap().1.probabilities;
    assert_eq!(pa, pb);
}

#[test]
fn a_header_claiming_absurd_lengths_is_an_error_not_a_panic() {
    let c = config();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("evil.ckpt");
    // The file format's magic, then a header length no file could have.
    let mut bytes = b"APCCKPT1".to_vec();
    bytes.extend_from_slice(&u64::MAX.to_le_bytes());
    bytes.extend_from_slice(b"{}");
    std::fs::write(&path, &bytes).unwrap();
    let err = load(&mut agent(&c, 0), &c, &path).unwrap_err();
    assert!(matches!(err, CheckpointError::Truncated { .. }), "{err}");
}

/// Runs `agent` on `env` for `steps` transitions as the node does: act, step, observe, and an
/// update round when one is due.
fn drive(agent: &mut Agent, env: &mut PointMass, obs: &mut Vec<f32>, steps: usize) {
    use apc_rl::env::Env;
    for _ in 0..steps {
        let (action, decision) = agent.act(obs, ActMode::Explore).unwrap();
        let step = env.step(&action).unwrap();
        agent
            .observe(
                &apc_rl::replay::Transition {
                    obs: obs.clone(),
                    action,
                    reward: step.reward,
                    next_obs: step.obs.clone(),
                    terminated: step.terminated,
                    truncated: step.truncated,
                },
                &decision,
            )
            .unwrap();
        if agent.update_due() {
            agent.update();
        }
        *obs = if step.terminated || step.truncated {
            env.reset().unwrap()
        } else {
            step.obs
        };
    }
}

fn resumed_at(k: usize, total: usize, with_replay: bool) -> (Agent, Agent) {
    use apc_rl::env::Env;
    let mut c = config();
    c.apc.update_every = 2;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.ckpt");

    let mut straight = agent(&c, 0);
    let mut env = PointMass::new(PointMassConfig::default(), stream(0, "env"));
    let mut obs = env.reset().unwrap();
    drive(&mut straight, &mut env, &mut obs, total);

    let mut first = agent(&c, 0);
    let mut env = PointMass::new(PointMassConfig::default(), stream(0, "env"));
    let mut obs = env.reset().unwrap();
    drive(&mut first, &mut env, &mut obs, k);
    save_replay(&first, replay_file(&path)).unwrap();
    save(&first, &c, &path).unwrap();
    drop(first);
    let mut resumed = agent(&c, 7);
    load(&mut resumed, &c, &path).unwrap();
    if with_replay {
        load_replay(&mut resumed, replay_file(&path)).unwrap();
    }
    drive(&mut resumed, &mut env, &mut obs, total - k);
    (straight, resumed)
}

#[test]
fn a_run_resumed_with_its_replay_makes_the_same_updates_as_one_that_never_stopped() {
    let (mut straight, mut resumed) = resumed_at(50, 90, true);
    assert_eq!(straight.counters(), resumed.counters());
    assert_eq!(straight.replay(), resumed.replay());
    for (x, y) in straight.actors.iter().zip(&resumed.actors) {
        assert_eq!(x.store, y.store);
        assert_eq!(x.sac.updates(), y.sac.updates());
    }
    assert_eq!(
        straight.act(&OBS, ActMode::Deterministic).unwrap(),
        resumed.act(&OBS, ActMode::Deterministic).unwrap()
    );
    // Without the memory, the resumed run samples other batches: the check can fail.
    let (mut straight, mut forgetful) = resumed_at(50, 90, false);
    assert_ne!(
        straight.act(&OBS, ActMode::Deterministic).unwrap().0,
        forgetful.act(&OBS, ActMode::Deterministic).unwrap().0
    );
}

#[test]
fn a_replay_of_another_step_or_a_damaged_one_is_a_named_error_and_changes_nothing() {
    let c = config();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.ckpt");
    let mut a = trained(&c);
    save(&a, &c, &path).unwrap();
    let replay = replay_file(&path);
    assert_eq!(replay, dir.path().join("agent.replay"));
    let mut env = PointMass::new(PointMassConfig::default(), stream(1, "env"));
    apc_rl::apc::train(&mut a, &mut env, 5, |_| {}).unwrap();
    save_replay(&a, &replay).unwrap(); // five steps newer than the checkpoint

    let mut fresh = agent(&c, 3);
    load(&mut fresh, &c, &path).unwrap();
    let before = fresh.replay().clone();
    let err = load_replay(&mut fresh, &replay).unwrap_err();
    assert!(
        matches!(err, CheckpointError::ReplayMismatch { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("step 65"), "{err}");
    assert_eq!(fresh.replay(), &before);

    let mut bytes = std::fs::read(&replay).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0xff;
    std::fs::write(&replay, &bytes).unwrap();
    let err = load_replay(&mut fresh, &replay).unwrap_err();
    assert!(matches!(err, CheckpointError::Corrupt { .. }), "{err}");
    std::fs::write(&replay, &bytes[..4]).unwrap();
    assert!(matches!(
        load_replay(&mut fresh, &replay).unwrap_err(),
        CheckpointError::Truncated { .. }
    ));
    assert_eq!(fresh.replay(), &before);
}

#[test]
fn saved_steps_reads_the_header_only() {
    let c = config();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.ckpt");
    let a = trained(&c);
    save(&a, &c, &path).unwrap();
    assert_eq!(saved_steps(&path).unwrap(), 60);
    std::fs::write(&path, b"not a checkpoint at all").unwrap();
    assert!(matches!(
        saved_steps(&path).unwrap_err(),
        CheckpointError::NotACheckpoint { .. }
    ));
}
