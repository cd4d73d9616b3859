use super::*;
use apc_rl::apc::{ActMode, argmax, softmax};
use apc_rl::backend::test_device;
use apc_rl::flow::Prior;
use apc_rl::nn::{from_rows, to_vec};

fn small_config() -> Config {
    let mut config = Config::from_yaml(
        include_str!("../../../../../config/franka_kitchen.yaml"),
        "franka_kitchen.yaml",
    )
    .unwrap();
    config.sac.actor_hidden = vec![32, 16];
    config.sac.critic_hidden = vec![32, 16];
    config.sac.batch_size = 16;
    config.flow.couplings = 4;
    config.flow.hidden = vec![24];
    config
}

#[test]
fn nalgebra_reference_acts_like_the_burn_policy() {
    let config = small_config();
    let device = test_device();
    let (obs, act) = (7, 3);
    let mut agent = agent(&config, obs, act, 3, 0, &device).unwrap();
    // A few updates, so the weights are not their initial ones.
    let mut rng = stream(3, "test/env");
    for _ in 0..40 {
        let s = normal_vec(&mut rng, obs);
        let (a, d) = agent.act(&s, ActMode::Explore).unwrap();
        let t = Transition {
            obs: s,
            action: a,
            reward: normal_vec(&mut rng, 1)[0],
            next_obs: normal_vec(&mut rng, obs),
            terminated: false,
            truncated: false,
        };
        agent.observe(&t, &d).unwrap();
        agent.update();
    }
    let policy = agent.policy();
    let reference = nalgebra_act::NaPolicy::from_agent(&agent);
    let modules: Vec<_> = agent.actors.iter().map(|a| a.sac.modules()).collect();
    let mut chosen = [0usize; 3];
    for i in 0..50 {
        let s: Vec<f32> = normal_vec(&mut rng, obs)
            .into_iter()
            .map(|x| x * (1.0 + i as f32 / 10.0))
            .collect();
        // The deterministic act() evaluated with the burn networks themselves.
        let row = |v: &[f32], w| from_rows(v.to_vec(), 1, w, &device);
        let mut latents = Vec::new();
        let mut q_values = Vec::new();
        for (actor, critic) in &modules {
            let z = to_vec(actor.mean_action(row(&s, obs)));
            q_values.push(f64::from(
                to_vec(critic.min_q(row(&s, obs), row(&z, act)))[0],
            ));
            latents.push(z);
        }
        let burn_chosen = argmax(&softmax(&q_values, policy.eta));
        let burn_action: Vec<f32> = match &policy.actors[burn_chosen].prior {
            Prior::Flow(flow, _) => to_vec(
                flow.forward(row(&latents[burn_chosen], act), row(&s, obs))
                    .0,
            ),
            Prior::Identity { .. } => latents[burn_chosen].clone(),
        }
        .into_iter()
        .map(|x| x.clamp(-policy.action_bound, policy.action_bound))
        .collect();

        let na = reference.act(&s, ActMode::Deterministic, &mut stream(0, "b"));
        assert_eq!(na.chosen, burn_chosen, "observation {i}");
        chosen[na.chosen] += 1;
        for (q_na, q) in na.q_values.iter().zip(&q_values) {
            assert!((q_na - q).abs() < 1e-4, "Q {q_na} vs {q}");
        }
        for (x, y) in na.latent.iter().zip(&latents[burn_chosen]) {
            assert!((x - y).abs() < 1e-4, "latent {x} vs {y}");
        }
        for (x, y) in na.action.iter().zip(&burn_action) {
            assert!(
                (x - y).abs() < 1e-4,
                "action {x} vs {y} (actor {})",
                na.chosen
            );
        }
        // The agent's own act() (its acting copy of the networks) decides the same.
        let (action, decision) = policy
            .act(&s, ActMode::Deterministic, &mut stream(0, "a"))
            .unwrap();
        assert_eq!(decision.chosen, burn_chosen);
        for (x, y) in action.iter().zip(&burn_action) {
            assert!((x - y).abs() < 1e-4, "agent action {x} vs {y}");
        }
    }
    // The comparison must have gone through at least one flow, not only the identity actor.
    assert!(chosen[1] + chosen[2] > 0, "chosen {chosen:?}");
}
