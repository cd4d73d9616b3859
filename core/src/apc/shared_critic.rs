//! One update round with a shared central critic (`apc.critic: shared`, the paper's future
//! work): the prior-free actor's twin critics, over actions, are every actor's critic.
//!
//! A round draws one batch of executed actions from the shared replay and
//! 1. takes the TD target's next action from the actor `k` of the latest decision, through its
//!    flow: `y = r + gamma (1 - terminated) (min Q_target(s', T_k(z'; s')) - alpha_k log
//!    pi_k(z'|s'))`, `z' ~ pi_k(s')`;
//! 2. steps the shared critics towards `y` (and their targets by Polyak);
//! 3. steps actor `k`'s policy alone on `mean(alpha_k log pi_k(z|s) - min Q(s, T_k(z; s)))`, the
//!    gradient flowing through the frozen flow.
//!
//! The arbitrator scores actor `l` by `min Q(s, T_l(z_l; s))` ([`super::Policy`]). A round costs
//! one critic step and one policy step whatever the number of actors.

use super::Agent;
use crate::flow::{Prior, RealNvp};
use crate::rng::normal_vec;
use crate::sac::UpdateStats;
use burn::module::Module;
use burn::tensor::Tensor;

/// The flow behind `prior`, or `None` for the identity.
fn flow_of(prior: &Prior) -> Option<&RealNvp> {
    match prior {
        Prior::Identity { .. } => None,
        Prior::Flow(flow, _) => Some(flow),
    }
}

/// `f` with `flow`'s `T(z; s)` as the map from latents to actions (the identity without one).
fn through<R>(flow: Option<&RealNvp>, f: impl FnOnce(crate::sac::ToAction<'_>) -> R) -> R {
    match flow {
        Some(flow) => f(Some(&|z: Tensor<2>, s: Tensor<2>| flow.forward(z, s).0)),
        None => f(None),
    }
}

/// The TD target of step 1 for the batch given (its noise `eps`, `[len, act_dim]`), the next
/// action from actor `k`: what [`round`] regresses the shared critics on.
pub(super) fn td_target(
    agent: &mut Agent,
    k: usize,
    batch: &crate::replay::Batch,
    eps: Vec<f32>,
) -> Vec<f32> {
    let target = agent.actors[0].sac.target_critic();
    let gamma = agent.sac_config.gamma;
    let actor = &agent.actors[k];
    through(flow_of(&actor.prior), |to_action| {
        actor
            .sac
            .td_target_through(&target, batch, eps, to_action, gamma)
    })
}

/// One round (see the module docs); one entry per actor, `Some` for actor `k` alone (`None`
/// for all while the replay cannot fill a batch).
pub(super) fn round(agent: &mut Agent) -> Vec<Option<UpdateStats>> {
    let mut out = vec![None; agent.actors.len()];
    let k = agent.last_chosen.min(agent.actors.len() - 1);
    let n = agent.sac_config.batch_size;
    let Some(batch) = agent
        .replay
        .sample(&agent.actors[0].store, n, &mut agent.update_rng)
    else {
        return out;
    };
    let width = agent.act_dim;
    let eps_next = normal_vec(&mut agent.update_rng, n * width);
    let eps_pi = normal_vec(&mut agent.update_rng, n * width);
    let y = td_target(agent, k, &batch, eps_next);
    let (q_loss, mean_q) = agent.actors[0].sac.critic_step_towards(&batch, y);
    let critic = agent.actors[0].sac.critic_constant();
    let actor = &mut agent.actors[k];
    // The flow as a constant on the training device, so that the gradient passes through it
    // (made per round: keeping one per actor measured no faster, `apc bench apc --critic shared`).
    let flow = flow_of(&actor.prior).map(|f| f.clone().fork(actor.sac.device()));
    let (actor_loss, mean_log_pi) = through(flow.as_ref(), |to_action| {
        actor
            .sac
            .actor_step_through(batch.obs, eps_pi, batch.len, &critic, to_action)
    });
    out[k] = Some(UpdateStats {
        q_loss,
        actor_loss,
        alpha: actor.sac.alpha() as f32,
        mean_q,
        mean_log_pi,
        imitation_fraction: 0.0,
    });
    out
}

#[cfg(test)]
mod tests {
    use super::super::tests::random_prior;
    use super::super::{ActMode, ApcConfig, CriticKind, Decision, Method};
    use super::*;
    use crate::backend::test_device;
    use crate::nn::{from_rows, to_vec};
    use crate::replay::Transition;
    use crate::rng::stream;

    /// An APC agent with a shared critic and `priors` random flows, `steps` random steps stored
    /// (one in three terminated), its warm-up over.
    fn shared_agent(priors: usize, steps: usize) -> Agent {
        shared_agent_with(priors, steps, super::super::tests::small_sac())
    }

    fn shared_agent_with(priors: usize, steps: usize, sac: crate::sac::SacConfig) -> Agent {
        let config = ApcConfig {
            critic: CriticKind::Shared,
            learning_starts: 0,
            ..ApcConfig::default()
        };
        let priors = (0..priors)
            .map(|i| (format!("p{i}"), random_prior(i as u64 + 1)))
            .collect();
        let mut agent =
            Agent::new(config, sac, 4, 2, 1.0, priors, None, &test_device(), 0).unwrap();
        let mut rng = stream(3, "obs");
        for i in 0..steps {
            let obs = normal_vec(&mut rng, 4);
            let (action, d) = agent.act(&obs, ActMode::Explore).unwrap();
            let t = Transition {
                obs: obs.clone(),
                action,
                reward: -(i as f32 % 7.0) / 7.0,
                next_obs: obs.iter().map(|x| 0.9 * x + 0.05).collect(),
                terminated: i % 3 == 0,
                truncated: false,
            };
            agent.observe(&t, &d).unwrap();
        }
        agent
    }

    /// Observes one more step as chosen by actor `k`, so that the next round updates it.
    fn chosen_by(agent: &mut Agent, k: usize) {
        let obs = vec![0.1, -0.2, 0.3, 0.0];
        let (action, mut d) = agent.act(&obs, ActMode::Explore).unwrap();
        d = Decision {
            chosen: k,
            latent: agent.actors[k].prior.inverse(&action, &obs).0,
            ..d
        };
        let t = Transition {
            obs: obs.clone(),
            action,
            reward: -1.0,
            next_obs: obs,
            terminated: false,
            truncated: false,
        };
        agent.observe(&t, &d).unwrap();
    }

    /// One row through a burn MLP.
    fn row(net: &crate::nn::Mlp, x: &[f32]) -> Vec<f32> {
        to_vec(net.forward(from_rows(x.to_vec(), 1, x.len(), &test_device())))
    }

    #[test]
    fn the_td_target_is_the_plain_computation_through_the_latest_actor_s_flow() {
        let mut agent = shared_agent(1, 120);
        // A few rounds first, so that the targets differ from the critics and from their start.
        for _ in 0..3 {
            chosen_by(&mut agent, 1);
            agent.update();
        }
        let mut rng = stream(4, "batch");
        let batch = agent
            .replay
            .sample(&agent.actors[0].store, 64, &mut rng)
            .unwrap();
        assert!(batch.terminated.iter().any(|&t| t) && batch.terminated.iter().any(|&t| !t));
        let eps = normal_vec(&mut rng, 64 * 2);
        let y = td_target(&mut agent, 1, &batch, eps.clone());

        // By hand, one row at a time: z' = bound tanh(mu + sigma eps), its log-probability,
        // a' = T(z'; s') through the flow's acting copy, min of the two targets.
        let target = agent.actors[0].sac.target_critic();
        let prior = &agent.actors[1];
        let (actor, _) = prior.sac.modules();
        let actor = actor.valid();
        let (alpha, gamma) = (prior.sac.alpha(), agent.sac_config.gamma);
        let bound = prior.sac.bound();
        let log_sqrt_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        for i in 0..64 {
            let s = &batch.next_obs[i * 4..(i + 1) * 4];
            let out = row(&actor.net, s);
            let (mut z, mut log_pi) = (Vec::new(), 0.0f64);
            for j in 0..2 {
                let log_std = (f64::from(out[2 + j]).tanh() + 1.0) * 0.5 * (2.0 + 5.0) - 5.0;
                let e = f64::from(eps[i * 2 + j]);
                let t = (f64::from(out[j]) + log_std.exp() * e).tanh();
                log_pi +=
                    -0.5 * e * e - log_std - log_sqrt_2pi - (bound * (1.0 - t * t) + 1e-6).ln();
                z.push((bound * t) as f32);
            }
            let (a, _) = prior.prior.forward(&z, s);
            let x: Vec<f32> = s.iter().chain(&a).copied().collect();
            let q = row(&target.q1, &x)[0].min(row(&target.q2, &x)[0]);
            let go_on = if batch.terminated[i] { 0.0 } else { 1.0 };
            let expected =
                f64::from(batch.reward[i]) + go_on * gamma * (f64::from(q) - alpha * log_pi);
            assert!(
                (f64::from(y[i]) - expected).abs() < 1e-3 * (1.0 + expected.abs()),
                "row {i}: {} against {expected}",
                y[i]
            );
        }
    }

    #[test]
    fn a_round_steps_the_shared_critics_and_the_latest_actor_s_policy_alone() {
        let mut agent = shared_agent(2, 150);
        chosen_by(&mut agent, 2);
        let obs = [0.2, 0.1, -0.3, 0.4];
        let acts = |agent: &Agent| -> Vec<Vec<f32>> {
            let mut rng = stream(0, "same");
            agent
                .actors
                .iter()
                .map(|a| a.sac.act(&obs, true, &mut rng))
                .collect()
        };
        let own_q = |agent: &Agent| -> Vec<f32> {
            agent
                .actors
                .iter()
                .map(|a| a.sac.q_value(&obs, &[0.3, -0.1]))
                .collect()
        };
        let (acts_before, q_before) = (acts(&agent), own_q(&agent));
        let stats = agent.update();
        assert!(stats[0].is_none() && stats[1].is_none() && stats[2].is_some());
        let (acts_after, q_after) = (acts(&agent), own_q(&agent));
        assert_eq!(
            acts_after[0], acts_before[0],
            "the prior-free actor's policy is not stepped"
        );
        assert_eq!(acts_after[1], acts_before[1]);
        assert_ne!(
            acts_after[2], acts_before[2],
            "the latest decision's actor is stepped"
        );
        assert_ne!(q_after[0], q_before[0], "the shared critics are stepped");
        assert_eq!(
            q_after[1..],
            q_before[1..],
            "the prior actors' own critics are unused"
        );
        assert_eq!(agent.counters().update_rounds, 1);

        // The arbitrator scores every actor with the shared critics at its action T_l(z_l; s).
        let (_, d) = agent.act(&obs, ActMode::Deterministic).unwrap();
        let mut rng = stream(9, "unused");
        for (l, actor) in agent.actors.iter().enumerate() {
            let z = actor.sac.act(&obs, true, &mut rng);
            let a = actor.prior.forward(&z, &obs).0;
            let q = agent.actors[0].sac.q_value(&obs, &a);
            assert!((d.q_values[l] - f64::from(q)).abs() < 1e-6, "actor {l}");
        }
    }

    #[test]
    fn the_policy_step_through_the_flow_lowers_its_loss_through_the_flow() {
        // Without the entropy term the loss is -Q(s, T(z; s)) alone: it moves only if the
        // gradient reaches the policy through the flow.
        let sac = crate::sac::SacConfig {
            alpha: 0.0,
            ..super::super::tests::small_sac()
        };
        let mut agent = shared_agent_with(1, 150, sac);
        let mut rng = stream(6, "fixed");
        let batch = agent
            .replay
            .sample(&agent.actors[0].store, 64, &mut rng)
            .unwrap();
        let eps = normal_vec(&mut rng, 64 * 2);
        let critic = agent.actors[0].sac.critic_constant();
        let actor = &mut agent.actors[1];
        let flow = flow_of(&actor.prior)
            .unwrap()
            .clone()
            .fork(actor.sac.device());
        let t = |z: Tensor<2>, s: Tensor<2>| flow.forward(z, s).0;
        let mut losses = Vec::new();
        for _ in 0..30 {
            let (loss, _) =
                actor
                    .sac
                    .actor_step_through(batch.obs.clone(), eps.clone(), 64, &critic, Some(&t));
            losses.push(loss);
        }
        assert!(losses.iter().all(|l| l.is_finite()));
        assert!(
            losses[29] < losses[0] - 0.01 * losses[0].abs().max(1.0),
            "{losses:?}"
        );
    }

    #[test]
    fn parrot_cannot_share_a_critic_it_does_not_have() {
        let config = ApcConfig {
            method: Method::Parrot,
            critic: CriticKind::Shared,
            ..ApcConfig::default()
        };
        let err = Agent::new(
            config,
            super::super::tests::small_sac(),
            4,
            2,
            1.0,
            vec![("p".into(), random_prior(1))],
            None,
            &test_device(),
            0,
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("apc.critic") && err.contains("PARROT"),
            "{err}"
        );
    }
}
