use super::*;
use crate::backend::test_device;
use crate::env::{Env, PointMass, PointMassConfig};
use crate::flow::{FlowConfig, fit};
use crate::sac::SacConfig;

pub(super) fn small_sac() -> SacConfig {
    SacConfig {
        actor_hidden: vec![64, 64],
        critic_hidden: vec![64, 64],
        batch_size: 64,
        gamma: 0.97,
        ..SacConfig::default()
    }
}

pub(super) fn random_prior(seed: u64) -> RealNvp {
    let config = FlowConfig {
        couplings: 3,
        hidden: vec![16],
        ..FlowConfig::default()
    };
    RealNvp::new_random(&config, 4, 2, &test_device(), &mut stream(seed, "prior"))
}

pub(super) fn agent_with(config: ApcConfig, priors: Vec<(String, RealNvp)>) -> Agent {
    Agent::new(
        config,
        small_sac(),
        4,
        2,
        1.0,
        priors,
        None,
        &test_device(),
        0,
    )
    .unwrap()
}

#[test]
fn selector_probabilities_are_softmax_of_q_over_eta() {
    let q = [1.0, 2.0, 3.5];
    let eta = 0.5;
    let p = softmax(&q, eta);
    let z: f64 = q.iter().map(|x| (x / eta).exp()).sum();
    for (pi, qi) in p.iter().zip(q) {
        assert!((pi - (qi / eta).exp() / z).abs() < 1e-12);
    }
    // Extreme values: no overflow, no NaN.
    assert_eq!(softmax(&[1e300, -1e300, 0.0], 1.0), vec![1.0, 0.0, 0.0]);
    let p = softmax(&[1e6, 1e6], 1e-3);
    assert!((p[0] - 0.5).abs() < 1e-12 && (p[1] - 0.5).abs() < 1e-12);
    let p = softmax(&[-1e9, -1e9 + 1.0], 1.0);
    assert!((p[1] - 1.0 / (1.0 + (-1.0f64).exp())).abs() < 1e-12);
    // A non-finite estimate is never chosen; all non-finite gives uniform.
    assert_eq!(softmax(&[f64::NAN, 0.0], 1.0), vec![0.0, 1.0]);
    assert_eq!(softmax(&[f64::NAN, f64::INFINITY], 1.0), vec![0.5, 0.5]);
}

#[test]
fn act_reports_probabilities_matching_its_q_values() {
    let config = ApcConfig {
        learning_starts: 0,
        eta: 0.3,
        ..ApcConfig::default()
    };
    let mut agent = agent_with(
        config,
        vec![
            ("p1".into(), random_prior(1)),
            ("p2".into(), random_prior(2)),
        ],
    );
    let (action, d) = agent.act(&[0.1, 0.2, 0.0, 0.0], ActMode::Explore).unwrap();
    assert_eq!(action.len(), 2);
    assert_eq!(d.probabilities.len(), 3);
    assert_eq!(d.probabilities, softmax(&d.q_values, 0.3));
    assert!(action.iter().all(|a| a.abs() <= 1.0));
    // The action is the chosen actor's flow applied to its latent (clamped to the bounds).
    let (a, _) = agent.actors[d.chosen]
        .prior
        .forward(&d.latent, &[0.1, 0.2, 0.0, 0.0]);
    let a: Vec<f32> = a.iter().map(|x| x.clamp(-1.0, 1.0)).collect();
    assert_eq!(a, action);
}

#[test]
fn a_run_time_eta_change_applies_from_the_next_decision_and_a_bad_one_is_refused() {
    let config = ApcConfig {
        learning_starts: 0,
        eta: 1.0,
        ..ApcConfig::default()
    };
    let mut agent = agent_with(config, vec![("p1".into(), random_prior(1))]);
    let obs = [0.1, 0.2, 0.0, 0.0];
    let (_, before) = agent.act(&obs, ActMode::Explore).unwrap();
    assert_eq!(before.probabilities, softmax(&before.q_values, 1.0));
    agent.set_eta(0.05).unwrap();
    assert_eq!(agent.eta(), 0.05);
    let (_, after) = agent.act(&obs, ActMode::Explore).unwrap();
    assert_eq!(after.probabilities, softmax(&after.q_values, 0.05));
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let err = agent.set_eta(bad).unwrap_err().to_string();
        assert!(err.contains("apc.eta"), "{err}");
        assert_eq!(agent.eta(), 0.05);
    }
}

fn transition(obs: &[f32], action: &[f32]) -> Transition {
    Transition {
        obs: obs.to_vec(),
        action: action.to_vec(),
        reward: -0.5,
        next_obs: obs.iter().map(|x| x + 0.1).collect(),
        terminated: false,
        truncated: false,
    }
}

#[test]
fn with_reward_sharing_every_actor_stores_every_step_with_its_own_latent() {
    let config = ApcConfig {
        learning_starts: 0,
        latent_bound: 1e3, // no clipping in this check
        ..ApcConfig::default()
    };
    let mut agent = agent_with(
        config,
        vec![
            ("p1".into(), random_prior(1)),
            ("p2".into(), random_prior(2)),
        ],
    );
    let mut rng = stream(5, "obs");
    for step in 1..=12 {
        let obs: Vec<f32> = crate::rng::normal_vec(&mut rng, 4);
        let (action, d) = agent.act(&obs, ActMode::Explore).unwrap();
        agent.observe(&transition(&obs, &action), &d).unwrap();
        let id = step as u64 - 1;
        for (i, actor) in agent.actors.iter().enumerate() {
            assert_eq!(actor.store.len(), step, "actor {i} after step {step}");
            let stored = match actor.store.latent(id) {
                Some(z) => z,
                // The prior-free actor's latent is the executed action in the shared ring.
                None if actor.store.uses_actions() => agent.replay().get(id).unwrap().action,
                None => panic!("actor {i} lacks step {id}"),
            };
            if i == d.chosen {
                assert_eq!(stored, d.latent);
            } else {
                let (z, _) = actor.prior.inverse(&action, &obs);
                assert_eq!(stored, z, "actor {i} stores T~_i(a; s)");
            }
        }
    }
}

#[test]
fn without_reward_sharing_only_the_chosen_actor_stores_the_step() {
    let config = ApcConfig {
        learning_starts: 0,
        reward_sharing: false,
        ..ApcConfig::default()
    };
    let mut agent = agent_with(config, vec![("p1".into(), random_prior(1))]);
    let mut counts = [0usize; 2];
    let mut rng = stream(6, "obs");
    for _ in 0..20 {
        let obs: Vec<f32> = crate::rng::normal_vec(&mut rng, 4);
        let (action, d) = agent.act(&obs, ActMode::Explore).unwrap();
        agent.observe(&transition(&obs, &action), &d).unwrap();
        counts[d.chosen] += 1;
        assert_eq!(agent.actors[0].store.len(), counts[0]);
        assert_eq!(agent.actors[1].store.len(), counts[1]);
    }
    assert_eq!(agent.replay().len(), 20);
}

/// Ten steps of actor 0 at actions that map far outside a latent bound of 0.01 for actor 1.
fn out_of_bound_steps(clip: bool) -> Agent {
    let config = ApcConfig {
        learning_starts: 0,
        latent_bound: 0.01,
        clip_shared_latents: clip,
        ..ApcConfig::default()
    };
    let mut agent = agent_with(config, vec![("p1".into(), random_prior(3))]);
    let obs = [0.5, -0.5, 0.0, 0.0];
    for _ in 0..10 {
        let d = Decision {
            chosen: 0,
            probabilities: vec![0.5, 0.5],
            q_values: vec![0.0, 0.0],
            latent: vec![1.0, -1.0],
            warmup: false,
            action_clamped: false,
            blended: false,
        };
        agent.observe(&transition(&obs, &[1.0, -1.0]), &d).unwrap();
    }
    agent
}

#[test]
fn shared_latents_are_stored_as_the_inverse_gives_them_and_counted() {
    let agent = out_of_bound_steps(false);
    let prior_actor = &agent.actors[1];
    assert_eq!(
        (prior_actor.shared_latents, prior_actor.out_of_bound_latents),
        (10, 10)
    );
    assert_eq!(prior_actor.out_of_bound_fraction(), 1.0);
    assert_eq!(agent.actors[0].out_of_bound_fraction(), 0.0);
    let z = prior_actor.store.latent(9).unwrap();
    let (expected, _) = prior_actor
        .prior
        .inverse(&[1.0, -1.0], &[0.5, -0.5, 0.0, 0.0]);
    assert_eq!(
        z, expected,
        "stored unclipped: T(z; s) is the executed action"
    );
    assert!(z.iter().any(|x| x.abs() > 0.01), "{z:?}");
}

#[test]
fn a_blend_is_every_actor_s_action_weighted_by_the_arbitrator_and_shared_back_to_all() {
    let config = ApcConfig {
        learning_starts: 0,
        compose: Compose::Blend,
        ..ApcConfig::default()
    };
    let mut agent = agent_with(
        config,
        vec![
            ("p1".into(), random_prior(3)),
            ("p2".into(), random_prior(4)),
        ],
    );
    let obs = [0.3, -0.2, 0.1, 0.0];
    let policy = agent.policy();
    let (action, decision) = policy
        .act(&obs, ActMode::Explore, &mut stream(7, "blend"))
        .unwrap();
    // The plain computation, from the same draws in the same order.
    let mut rng = stream(7, "blend");
    let (mut latents, mut q) = (Vec::new(), Vec::new());
    for actor in &policy.actors {
        let z = actor.sac.act(&obs, false, &mut rng);
        q.push(f64::from(actor.sac.q_value(&obs, &z)));
        latents.push(z);
    }
    let p = softmax(&q, policy.eta);
    let mut expected = [0.0f64; 2];
    for ((actor, z), pl) in policy.actors.iter().zip(&latents).zip(&p) {
        let (a, _) = actor.prior.forward(z, &obs);
        for (e, x) in expected.iter_mut().zip(a) {
            *e += pl * f64::from(x);
        }
    }
    for (got, want) in action.iter().zip(expected) {
        assert!(
            (f64::from(*got) - want.clamp(-1.0, 1.0)).abs() < 1e-5,
            "{action:?} vs {expected:?}"
        );
    }
    assert!(decision.blended);
    assert_eq!(decision.probabilities, p);
    assert_eq!(decision.chosen, argmax(&p));
    // Reward sharing: every prior actor stores T~(a; s) of the blend, the one with the most
    // weight included (the prior-free actor stores the action itself).
    agent
        .observe(&transition(&obs, &action), &decision)
        .unwrap();
    for actor in &agent.actors[1..] {
        let (z, _) = actor.prior.inverse(&action, &obs);
        assert_eq!(actor.store.latent(0).unwrap(), z, "{}", actor.name);
        assert_eq!(actor.shared_latents, 1);
    }
}

#[test]
fn each_window_of_decisions_reports_what_observe_stored() {
    let config = ApcConfig {
        learning_starts: u64::MAX,
        latent_bound: 0.01,
        ..ApcConfig::default()
    };
    let mut agent = agent_with(config, vec![("p1".into(), random_prior(3))]);
    let obs = [0.5, -0.5, 0.0, 0.0];
    let (expected_z, _) = agent.actors[1].prior.inverse(&[1.0, -1.0], &obs);
    let norm = expected_z
        .iter()
        .map(|&x| f64::from(x) * f64::from(x))
        .sum::<f64>()
        .sqrt();
    // Actor 0 acts three steps in four (every fourth clamped), actor 1 the fourth.
    for i in 0..windows::WINDOW + 3 {
        let chosen = usize::from(i % 4 == 3);
        let d = Decision {
            chosen,
            probabilities: vec![0.5, 0.5],
            q_values: vec![-1.0, -1.5],
            latent: vec![1.0, -1.0],
            warmup: false,
            action_clamped: i % 4 == 0,
            blended: false,
        };
        agent.observe(&transition(&obs, &[1.0, -1.0]), &d).unwrap();
    }
    let w = agent.take_windows();
    assert_eq!(w.len(), 1, "one full window, the next in progress");
    let w = &w[0];
    assert_eq!(
        (w.end_step, w.decisions),
        (windows::WINDOW, windows::WINDOW)
    );
    assert_eq!(w.chosen_share, vec![0.75, 0.25]);
    assert_eq!(w.mean_q, vec![-1.0, -1.5]);
    assert_eq!(w.q_gap, 0.5);
    // Actor 1's shared latents are the steps actor 0 took, all outside the bound of 0.01.
    assert!(w.shared_out_of_bound[0].is_nan());
    assert_eq!(w.shared_out_of_bound[1], 1.0);
    assert!(
        (w.shared_abs_z[1] - norm).abs() < 1e-5,
        "{} vs {norm}",
        w.shared_abs_z[1]
    );
    assert!((w.clamped_share[0] - 1.0 / 3.0).abs() < 1e-12);
    assert_eq!(w.clamped_share[1], 0.0);
    assert!(w.mean_log_pi.iter().all(|x| x.is_nan()), "no update round");
}

#[test]
fn with_clip_shared_latents_they_are_clipped_and_counted_never_nan() {
    let agent = out_of_bound_steps(true);
    let prior_actor = &agent.actors[1];
    assert_eq!(prior_actor.out_of_bound_latents, 10);
    let z = prior_actor.store.latent(9).unwrap();
    assert!(z.iter().all(|x| x.is_finite() && x.abs() <= 0.01), "{z:?}");
}

#[test]
fn update_every_n_runs_one_round_per_n_transitions_after_the_warm_up() {
    let config = ApcConfig {
        learning_starts: 20,
        update_every: 5,
        ..ApcConfig::default()
    };
    let mut agent = agent_with(config, vec![("p1".into(), random_prior(1))]);
    let mut env =
        crate::env::PointMass::new(crate::env::PointMassConfig::default(), stream(0, "env"));
    super::train(&mut agent, &mut env, 63, |_| {}).unwrap();
    // Steps 20, 25, ..., 60 are due: 9 rounds, one update of each actor per round.
    assert_eq!(agent.counters().update_rounds, 9);
    assert!(agent.actors.iter().all(|a| a.sac.updates() == 9));
}

#[test]
fn bad_inputs_are_named_errors() {
    let mut agent = agent_with(ApcConfig::default(), vec![]);
    let err = agent
        .act(&[0.0, 1.0], ActMode::Explore)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("obs") && err.contains('2') && err.contains('4'),
        "{err}"
    );
    let err = agent
        .act(&[0.0, f32::NAN, 0.0, 0.0], ActMode::Explore)
        .unwrap_err()
        .to_string();
    assert!(err.contains("obs") && err.contains("non-finite"), "{err}");
    let parrot = ApcConfig {
        method: Method::Parrot,
        ..ApcConfig::default()
    };
    let two = vec![("a".into(), random_prior(1)), ("b".into(), random_prior(2))];
    let err = Agent::new(parrot, small_sac(), 4, 2, 1.0, two, None, &test_device(), 0).unwrap_err();
    assert!(err.to_string().contains("exactly one prior"), "{err}");
    let il = ApcConfig {
        method: Method::Il,
        ..ApcConfig::default()
    };
    let err = Agent::new(il, small_sac(), 4, 2, 1.0, vec![], None, &test_device(), 0).unwrap_err();
    assert!(err.to_string().contains("demonstration"), "{err}");
    let wrong = RealNvp::new_random(
        &FlowConfig {
            couplings: 1,
            hidden: vec![4],
            ..FlowConfig::default()
        },
        3,
        2,
        &test_device(),
        &mut stream(0, "w"),
    );
    let err = Agent::new(
        ApcConfig::default(),
        small_sac(),
        4,
        2,
        1.0,
        vec![("w".into(), wrong)],
        None,
        &test_device(),
        0,
    )
    .unwrap_err();
    assert!(err.to_string().contains("prior `w`"), "{err}");
}

#[test]
fn baselines_have_the_paper_s_actor_sets() {
    let prior = || vec![("p".to_string(), random_prior(1))];
    let names = |method, priors| {
        let config = ApcConfig {
            method,
            ..ApcConfig::default()
        };
        let demos = {
            let mut d = DemoSet::new(4, 2);
            d.push(&[0.0; 4], &[0.0; 2]);
            Some(d)
        };
        Agent::new(
            config,
            small_sac(),
            4,
            2,
            1.0,
            priors,
            demos,
            &test_device(),
            0,
        )
        .unwrap()
        .actor_names()
    };
    assert_eq!(names(Method::Apc, prior()), vec!["prior_free", "p"]);
    assert_eq!(names(Method::Sac, prior()), vec!["prior_free"]);
    assert_eq!(names(Method::Parrot, prior()), vec!["p"]);
    assert_eq!(names(Method::Il, vec![]), vec!["prior_free"]);
    assert_eq!(names(Method::Qfilter, vec![]), vec!["prior_free"]);
}

#[test]
fn the_learned_selector_learns_from_its_own_choices() {
    let config = ApcConfig {
        learning_starts: 10,
        selector: SelectorKind::Learned,
        learned_selector: SelectorConfig {
            hidden: vec![16],
            ..SelectorConfig::default()
        },
        ..ApcConfig::default()
    };
    let mut agent = agent_with(config, vec![("p1".into(), random_prior(1))]);
    let mut env = PointMass::new(PointMassConfig::default(), stream(0, "env"));
    let mut obs = env.reset().unwrap();
    let before = agent.selector.as_ref().unwrap().probabilities(&obs);
    for _ in 0..40 {
        let (action, d) = agent.act(&obs, ActMode::Explore).unwrap();
        let step = env.step(&action).unwrap();
        let t = Transition {
            obs: obs.clone(),
            action,
            reward: step.reward,
            next_obs: step.obs.clone(),
            terminated: step.terminated,
            truncated: step.truncated,
        };
        agent.observe(&t, &d).unwrap();
        agent.update();
        if !d.warmup {
            let sum: f64 = d.probabilities.iter().sum();
            assert!((sum - 1.0).abs() < 1e-5);
        }
        obs = step.obs;
    }
    assert_eq!(agent.selector_store.len(), 40);
    let after = agent.selector.as_ref().unwrap().probabilities(&obs);
    assert_ne!(before, after, "selector updates change its probabilities");
}

#[test]
fn an_aligned_prior_makes_apc_succeed_sooner_than_sac() {
    let task = PointMassConfig::default();
    let flow_config = FlowConfig {
        couplings: 4,
        hidden: vec![64],
        lr: 1e-3,
        batch_size: 64,
        epochs: 30,
        min_steps: 0,
        ..FlowConfig::default()
    };
    let demos = PointMass::expert_demonstrations(&task, 30, 0);
    let (prior, _) = fit(
        &flow_config,
        &demos,
        &test_device(),
        &mut stream(0, "fit"),
        |_| {},
    )
    .unwrap();
    let budget = 1500;
    let mut successes = [0usize; 2]; // [SAC, APC]
    let seeds = 3;
    for seed in 0..seeds {
        for (k, method) in [Method::Sac, Method::Apc].into_iter().enumerate() {
            let config = ApcConfig {
                method,
                learning_starts: 300,
                ..ApcConfig::default()
            };
            let priors = vec![("aligned".to_string(), prior.clone())];
            let mut agent = Agent::new(
                config,
                small_sac(),
                4,
                2,
                1.0,
                priors,
                None,
                &test_device(),
                seed,
            )
            .unwrap();
            let mut env = PointMass::new(task.clone(), stream(seed, "env"));
            let episodes = crate::apc::train(&mut agent, &mut env, budget, |_| {}).unwrap();
            successes[k] += episodes.iter().filter(|e| e.success).count();
        }
    }
    eprintln!("successes SAC {} APC {}", successes[0], successes[1]);
    assert!(
        successes[1] > 2 * successes[0] + 10,
        "successful episodes in {budget} steps x {seeds} seeds: SAC {} vs APC {}",
        successes[0],
        successes[1]
    );
}

#[test]
fn the_same_seed_gives_the_same_run_and_another_seed_does_not() {
    let run = |seed: u64| {
        let (episodes, mut agent) = tiny_trained(
            ApcConfig {
                learning_starts: 50,
                ..ApcConfig::default()
            },
            vec![("p".into(), random_prior(1))],
            seed,
            150,
        );
        let (action, _) = agent
            .act(&[0.2, 0.1, 0.0, 0.0], ActMode::Deterministic)
            .unwrap();
        (episodes, action)
    };
    let (e1, a1) = run(3);
    let (e2, a2) = run(3);
    let (e3, a3) = run(4);
    assert_eq!(e1, e2);
    assert_eq!(a1, a2);
    assert_ne!(a1, a3);
    assert_ne!(e1, e3);
}

/// An agent with [16] networks trained for `steps` on the point mass; its episodes too.
fn tiny_trained(
    config: ApcConfig,
    priors: Vec<(String, RealNvp)>,
    seed: u64,
    steps: u64,
) -> (Vec<crate::apc::EpisodeRecord>, Agent) {
    let sac = SacConfig {
        actor_hidden: vec![16],
        critic_hidden: vec![16],
        batch_size: 16,
        ..SacConfig::default()
    };
    let mut agent = Agent::new(config, sac, 4, 2, 1.0, priors, None, &test_device(), seed).unwrap();
    let mut env = PointMass::new(PointMassConfig::default(), stream(seed, "env"));
    let episodes = crate::apc::train(&mut agent, &mut env, steps, |_| {}).unwrap();
    (episodes, agent)
}

#[test]
fn parallel_updates_give_exactly_the_sequential_result() {
    let run = |parallel: bool| {
        let (episodes, agent) = tiny_trained(
            ApcConfig {
                learning_starts: 40,
                parallel_updates: parallel,
                ..ApcConfig::default()
            },
            vec![("a".into(), random_prior(1)), ("b".into(), random_prior(2))],
            7,
            120,
        );
        let probe = [0.2, 0.1, 0.0, 0.0];
        let q: Vec<f32> = agent
            .actors
            .iter()
            .map(|a| a.sac.q_value(&probe, &[0.1, -0.1]))
            .collect();
        assert!(agent.actors.iter().all(|a| a.sac.updates() > 0));
        (episodes, q)
    };
    assert_eq!(run(true), run(false));
}

#[test]
fn favoured_actor_names_the_most_chosen_with_its_share() {
    let names = vec!["prior_free".to_string(), "top_left".to_string()];
    assert_eq!(super::favoured_actor(&names, &[30, 90]), "top_left 75%");
    assert_eq!(super::favoured_actor(&names, &[0, 0]), "top_left 0%");
    assert_eq!(super::favoured_actor(&[], &[]), "");
}

#[test]
fn the_kept_acting_snapshot_acts_as_a_fresh_one_across_updates() {
    let (_, mut agent) = tiny_trained(
        ApcConfig {
            learning_starts: 40,
            ..ApcConfig::default()
        },
        vec![("a".into(), random_prior(1))],
        3,
        60,
    );
    let obs = [0.3, -0.2, 0.1, 0.0];
    // The same act stream through a snapshot made now and through the kept one.
    let same_as_fresh = |agent: &mut Agent| {
        for mode in [ActMode::Explore, ActMode::Deterministic] {
            let mut rng = agent.act_rng.clone();
            let fresh = agent.policy().act(&obs, mode, &mut rng).unwrap();
            let kept = agent.act(&obs, mode).unwrap();
            assert_eq!(kept.0, fresh.0);
            assert_eq!(kept.1.q_values, fresh.1.q_values);
        }
        // The deterministic estimates, which change only with the networks.
        agent.act(&obs, ActMode::Deterministic).unwrap().1.q_values
    };
    let q0 = same_as_fresh(&mut agent);
    assert_eq!(
        same_as_fresh(&mut agent),
        q0,
        "nothing changed: same estimates"
    );
    agent.update();
    let q1 = same_as_fresh(&mut agent);
    assert_ne!(q1, q0, "an update changes the critics the snapshot reads");
    // A snapshot of the current networks is current; after an update it is not.
    let snapshot = agent.policy();
    assert!(agent.is_current(&snapshot));
    agent.update();
    assert!(!agent.is_current(&snapshot));
    // A restore replacing the networks after an act: checkpoint_tests::save_then_load_gives_the_same_actions.
}

#[test]
fn warming_the_acting_copy_makes_it_current_and_changes_no_action() {
    let trained = || {
        let config = ApcConfig {
            learning_starts: 40,
            ..ApcConfig::default()
        };
        tiny_trained(config, vec![("a".into(), random_prior(1))], 3, 60).1
    };
    let (mut warmed, mut plain) = (trained(), trained());
    let obs = [0.3, -0.2, 0.1, 0.0];
    for _ in 0..3 {
        warmed.update();
        plain.update();
        assert!(
            warmed.acting_is_current(),
            "an update round makes the next act's copy"
        );
        warmed.acting = None; // as after a restore
        warmed.warm_acting(&mut || false); // stopped at once: the copy is still made
        assert!(warmed.acting_is_current(), "warming makes a missing copy");
        warmed.warm_acting(&mut || true); // a whole pass only reads it
        for mode in [ActMode::Explore, ActMode::Deterministic] {
            assert_eq!(
                warmed.act(&obs, mode).unwrap(),
                plain.act(&obs, mode).unwrap(),
                "the same draws and networks with or without warming ({mode:?})"
            );
        }
        assert!(warmed.acting_is_current(), "the act kept the warmed copy");
    }
}

#[cfg(target_os = "linux")]
#[test]
fn background_priority_applies_to_the_thread_and_the_threads_it_starts() {
    // SAFETY: sched_getscheduler / getpriority read the calling thread's settings only.
    let policy_and_nice = || unsafe {
        let tid = libc::gettid();
        (
            libc::sched_getscheduler(tid),
            libc::getpriority(libc::PRIO_PROCESS, tid as libc::id_t),
        )
    };
    let before = policy_and_nice();
    let (own, child) = std::thread::spawn(move || {
        super::background_priority();
        let own = policy_and_nice();
        let child = std::thread::spawn(policy_and_nice).join().unwrap();
        (own, child)
    })
    .join()
    .unwrap();
    let lowered = |(policy, nice): (i32, i32)| policy == libc::SCHED_IDLE || nice == 19;
    assert!(lowered(own), "{own:?}");
    assert!(lowered(child), "inherited: {child:?}");
    assert_eq!(
        policy_and_nice(),
        before,
        "other threads keep their priority"
    );
}

/// The warm-up's acting over 200 states: the chosen actors and the actions.
fn warmup_acts(warmup: Warmup, priors: Vec<(String, RealNvp)>) -> Vec<(usize, Vec<f32>, bool)> {
    let mut agent = agent_with(ApcConfig::default(), priors);
    agent.set_warmup(warmup).unwrap();
    let mut rng = stream(9, "states");
    (0..200)
        .map(|_| {
            let obs: Vec<f32> = (0..4).map(|_| rng.random_range(-1.0f32..1.0)).collect();
            let (a, d) = agent.act(&obs, ActMode::Explore).unwrap();
            assert!(d.warmup, "the default learning_starts is a warm-up");
            // What the agent will store is what acting did: T(latent; s), clamped to the action
            // bound, is the action.
            let (t, _) = agent.actors[d.chosen].prior.forward(&d.latent, &obs);
            let max = t
                .iter()
                .zip(&a)
                .map(|(x, y)| (x.clamp(-1.0, 1.0) - y).abs())
                .fold(0.0, f32::max);
            (d.chosen, a, max < 1e-4 || warmup == Warmup::Zero)
        })
        .collect()
}

#[test]
fn the_warm_up_acts_as_configured_random_priors_zero_or_policy() {
    let priors = || {
        vec![
            ("p1".to_string(), random_prior(1)),
            ("p2".to_string(), random_prior(2)),
        ]
    };
    // random: every actor, the prior-free one uniform over the action box.
    let random = warmup_acts(Warmup::Random, priors());
    let free: Vec<&Vec<f32>> = random.iter().filter(|r| r.0 == 0).map(|r| &r.1).collect();
    assert!(free.len() > 30, "{} prior-free picks of 200", free.len());
    assert!(free.iter().any(|a| a[0] > 0.8) && free.iter().any(|a| a[0] < -0.8));
    assert!(random.iter().all(|r| r.2));
    // priors: never the prior-free actor, both priors, each action its flow's.
    let from_priors = warmup_acts(Warmup::Priors, priors());
    assert!(from_priors.iter().all(|r| r.0 != 0 && r.2));
    assert!(from_priors.iter().any(|r| r.0 == 1) && from_priors.iter().any(|r| r.0 == 2));
    // zero: the zero action, by the prior-free actor with the zero latent.
    let zero = warmup_acts(Warmup::Zero, priors());
    assert!(zero.iter().all(|r| r.0 == 0 && r.1 == vec![0.0, 0.0]));
    // policy: the arbitrator's choice, as after the warm-up.
    let mut agent = agent_with(ApcConfig::default(), priors());
    agent.set_warmup(Warmup::Policy).unwrap();
    let (_, d) = agent.act(&[0.1, 0.2, 0.3, 0.4], ActMode::Explore).unwrap();
    assert_eq!(d.probabilities, softmax(&d.q_values, 1.0));
    assert!(d.q_values.iter().any(|q| *q != 0.0));
}

#[test]
fn the_priors_warm_up_needs_a_prior_and_zero_works_without_a_prior_free_actor() {
    let mut sac = agent_with(ApcConfig::default(), vec![]);
    let err = sac.set_warmup(Warmup::Priors).unwrap_err().to_string();
    assert!(err.contains("needs a prior"), "{err}");
    assert_eq!(sac.warmup(), Warmup::Random);
    let parrot = ApcConfig {
        method: Method::Parrot,
        ..ApcConfig::default()
    };
    let mut agent = agent_with(parrot, vec![("p".into(), random_prior(4))]);
    agent.set_warmup(Warmup::Zero).unwrap();
    for x in [-0.5f32, 0.0, 0.7] {
        let (a, d) = agent.act(&[x, 0.1, 0.2, 0.3], ActMode::Explore).unwrap();
        assert_eq!((a, d.chosen), (vec![0.0, 0.0], 0));
    }
}

#[test]
fn a_non_finite_action_is_refused_by_name_and_never_returned() {
    // PARROT acts through its prior alone; an observation near f32's limit (finite, so it
    // passes the input check) overflows the flow's shift network: T(z; s) is not finite.
    let parrot = ApcConfig {
        method: Method::Parrot,
        learning_starts: 0,
        ..ApcConfig::default()
    };
    let mut agent = agent_with(parrot, vec![("p".into(), random_prior(7))]);
    let huge = [3.0e38f32, -3.0e38, 3.0e38, -3.0e38];
    let mut refused = 0;
    for mode in [ActMode::Explore, ActMode::Deterministic] {
        match agent.act(&huge, mode) {
            Err(AgentError::NonFiniteAction { actor }) => {
                assert_eq!(actor, "p");
                refused += 1;
            }
            Err(other) => panic!("another error: {other}"),
            Ok((a, _)) => assert!(a.iter().all(|x| x.is_finite()), "returned {a:?}"),
        }
    }
    assert!(
        refused >= 1,
        "the overflowing flow gave finite actions both times"
    );
    // The agent goes on acting on ordinary observations.
    let (a, _) = agent.act(&[0.1, 0.2, 0.3, 0.4], ActMode::Explore).unwrap();
    assert!(a.iter().all(|x| x.is_finite()));
}

#[test]
fn only_a_lone_learner_at_normal_priority_runs_its_passes_side_by_side() {
    let config = ApcConfig {
        learning_starts: 40,
        ..ApcConfig::default()
    };
    // Plain SAC: one learner, alone on the cores.
    let (_, mut sac) = tiny_trained(
        ApcConfig {
            method: Method::Sac,
            ..config.clone()
        },
        vec![],
        3,
        60,
    );
    sac.update();
    assert!(sac.actors[0].sac.side_by_side());
    // At background priority its work stays on its own thread.
    sac.set_side_by_side(false);
    sac.update();
    assert!(!sac.actors[0].sac.side_by_side());
    // Two learners spread over the cores: each update runs on one.
    let (_, mut apc) = tiny_trained(config, vec![("a".into(), random_prior(1))], 3, 60);
    apc.update();
    assert!(apc.actors.iter().all(|a| !a.sac.side_by_side()));
}

#[test]
fn a_fresh_agent_given_a_trained_one_s_networks_acts_as_the_trained_one() {
    let priors = || vec![("a".into(), random_prior(1)), ("b".into(), random_prior(2))];
    let config = ApcConfig {
        learning_starts: 40,
        ..ApcConfig::default()
    };
    let (_, trained) = tiny_trained(config.clone(), priors(), 5, 120);
    // The robot's agent: same spec and flows, never trained, another seed.
    let (_, fresh) = tiny_trained(config, priors(), 9, 0);
    let snapshot = trained.policy();
    let values = snapshot.learner_params();
    assert_eq!(values.len(), fresh.policy().learner_param_count());
    let robot = fresh
        .policy()
        .with_learner_params(&values, true, snapshot.update_rounds)
        .unwrap();
    assert!(robot.learning && robot.update_rounds == snapshot.update_rounds);
    for obs in [[0.3, -0.2, 0.1, 0.0], [-0.5, 0.4, 0.0, 0.2]] {
        let a = snapshot
            .act(&obs, ActMode::Deterministic, &mut stream(0, "t"))
            .unwrap();
        let b = robot
            .act(&obs, ActMode::Deterministic, &mut stream(0, "t"))
            .unwrap();
        assert_eq!(a, b, "same networks, same decision");
        // Sampled acting draws the same noise from the same stream.
        let a = snapshot
            .act(&obs, ActMode::Explore, &mut stream(1, "t"))
            .unwrap();
        let b = robot
            .act(&obs, ActMode::Explore, &mut stream(1, "t"))
            .unwrap();
        assert_eq!(a, b);
    }
    // The untrained robot acted otherwise.
    let obs = [0.3, -0.2, 0.1, 0.0];
    assert_ne!(
        fresh
            .policy()
            .act(&obs, ActMode::Deterministic, &mut stream(0, "t"))
            .unwrap()
            .1
            .q_values,
        robot
            .act(&obs, ActMode::Deterministic, &mut stream(0, "t"))
            .unwrap()
            .1
            .q_values
    );
    // A snapshot of another shape, or with a non-finite weight, is a named error.
    let short = fresh
        .policy()
        .with_learner_params(&values[1..], true, 1)
        .unwrap_err();
    assert!(short.to_string().contains("values"), "{short}");
    let mut bad = values.clone();
    bad[3] = f32::NAN;
    let nan = fresh
        .policy()
        .with_learner_params(&bad, true, 1)
        .unwrap_err();
    assert!(nan.to_string().contains("non-finite"), "{nan}");
}
