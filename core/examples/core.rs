//! The learning core alone, without ROS: fit a prior on demonstrations, compose it with the
//! prior-free actor, train (act, store, update), decide once by hand and checkpoint (the README's "from Rust" way to run
//! apc_rl). Built by `cargo test`; run with `cargo run -p apc_core --example core` (a few
//! seconds), which builds the core alone: none of ROS, DDS, tokio or the CLI.

use apc_core::apc::{ActMode, Agent, AgentSpec, ApcConfig, train};
use apc_core::backend::BackendKind;
use apc_core::env::{Env, PointMass, PointMassConfig};
use apc_core::flow::{DemoSet, FlowConfig, fit};
use apc_core::rng::stream;
use apc_core::sac::SacConfig;

fn main() -> anyhow::Result<()> {
    // The paper's settings (the defaults), made small enough to run in seconds.
    let task = PointMassConfig::default();
    let spec = AgentSpec {
        task: task.task(),
        seed: 0,
        sac: SacConfig {
            actor_hidden: vec![32, 32],
            critic_hidden: vec![32, 32],
            batch_size: 32,
            ..SacConfig::default()
        },
        apc: ApcConfig {
            learning_starts: 100,
            ..ApcConfig::default()
        },
    };
    let flow_config = FlowConfig {
        hidden: vec![16],
        epochs: 20,
        min_steps: 0,
        ..FlowConfig::default()
    };
    let device = BackendKind::default().device()?;

    // A prior from (state, action) demonstrations: here, a scripted push towards +x.
    let mut demos = DemoSet::new(4, 2);
    let mut rng = stream(spec.seed, "demos");
    for _ in 0..512 {
        use rand::Rng;
        let s: Vec<f32> = (0..4).map(|_| rng.random_range(-1.0..1.0)).collect();
        demos.push(&s, &[0.8, 0.1 * s[1]]);
    }
    let (flow, report) = fit(
        &flow_config,
        &demos,
        &device,
        &mut stream(spec.seed, "fit"),
        |_| {},
    )?;
    println!(
        "prior fitted: {} epochs, held-out NLL {:?} -> {:?}",
        report.epochs.len(),
        report.initial_heldout_nll,
        report.epochs.last().and_then(|e| e.heldout_nll)
    );

    // The agent: the prior-free actor and one actor behind the prior.
    let mut agent = Agent::from_spec(&spec, vec![("push_x".into(), flow)], None, &device)?;
    let mut env = PointMass::new(task, stream(spec.seed, "env"));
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
    apc_core::checkpoint::save(&agent, &spec, dir.path().join("agent.ckpt"))?; // atomic
    Ok(())
}
