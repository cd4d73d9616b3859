//! The learning core alone, without ROS: fit a prior on demonstrations, compose it with the
//! prior-free actor, train (act, store, update), decide once by hand and checkpoint (the README's "from Rust" way to run
//! apc_rl). Built by `cargo test`; run with `cargo run --example core` (a few seconds).

use apc_rl::apc::{ActMode, Agent, train};
use apc_rl::config::Config;
use apc_rl::env::{Env, PointMass, PointMassConfig};
use apc_rl::flow::{DemoSet, fit};
use apc_rl::rng::stream;

fn main() -> anyhow::Result<()> {
    // The shipped PointMaze config, made small enough to run in seconds.
    let mut config = Config::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/pointmaze.yaml"
    ))?;
    config.sac.actor_hidden = vec![32, 32];
    config.sac.critic_hidden = vec![32, 32];
    config.sac.batch_size = 32;
    config.apc.learning_starts = 100;
    config.flow.hidden = vec![16];
    config.flow.epochs = 20;
    config.flow.min_steps = 0;
    let device = config.backend.device()?;

    // A prior from (state, action) demonstrations: here, a scripted push towards +x.
    let mut demos = DemoSet::new(4, 2);
    let mut rng = stream(config.seed, "demos");
    for _ in 0..512 {
        use rand::Rng;
        let s: Vec<f32> = (0..4).map(|_| rng.random_range(-1.0..1.0)).collect();
        demos.push(&s, &[0.8, 0.1 * s[1]]);
    }
    let (flow, report) = fit(
        &config.flow,
        &demos,
        &device,
        &mut stream(config.seed, "fit"),
        |_| {},
    )?;
    println!(
        "prior fitted: {} epochs, held-out NLL {:?} -> {:?}",
        report.epochs.len(),
        report.initial_heldout_nll,
        report.epochs.last().and_then(|e| e.heldout_nll)
    );

    // The agent: the prior-free actor and one actor behind the prior.
    let mut agent = Agent::from_spec(
        &config.agent_spec(),
        vec![("push_x".into(), flow)],
        None,
        &device,
    )?;
    let mut env = PointMass::new(PointMassConfig::default(), stream(config.seed, "env"));
    // The training loop (`apc::train`): act, step, observe (reward sharing), update.
    let episodes = train(&mut agent, &mut env, 300, |e| {
        println!("episode {}: return {:.1}", e.episode, e.episode_return)
    })?;
    println!("{} episodes", episodes.len());
    // One decision by hand: every actor's latent, the arbitrator's choice, the action.
    let (action, decision) = agent.act(&env.reset()?, ActMode::Deterministic)?;
    println!(
        "action {action:?} by actor {} (probabilities {:?})",
        decision.chosen, decision.probabilities
    );
    println!("{:?}", agent.counters());
    let dir = tempfile::tempdir()?;
    apc_rl::checkpoint::save(&agent, &config.agent_spec(), dir.path().join("agent.ckpt"))?; // atomic
    Ok(())
}
