use super::*;
use crate::apc::{Agent, ApcConfig, Method, evaluate, train};
use crate::backend::test_device;
use crate::env::{PointMass, PointMassConfig};
use crate::nn::from_rows;
use crate::rng::stream;

fn small() -> SacConfig {
    SacConfig {
        actor_hidden: vec![32, 32],
        critic_hidden: vec![32, 32],
        batch_size: 4,
        ..SacConfig::default()
    }
}

#[test]
fn td_target_stops_bootstrapping_on_termination_only() {
    let sac = Sac::new(small(), 2, 1, 1.0, &test_device(), &mut stream(0, "sac"));
    let batch = Batch {
        obs: vec![0.0; 8],
        action: vec![0.0; 4],
        reward: vec![1.0, 2.0, 3.0, -1.0],
        next_obs: vec![0.5, -0.5, 0.5, -0.5, 0.1, 0.2, 0.1, 0.2],
        terminated: vec![true, false, false, true],
        truncated: vec![false, true, false, true],
        len: 4,
    };
    let plain = test_device();
    let eps = vec![0.3f32, 0.3, -0.7, -0.7];
    let burn = sac.burn_state().unwrap();
    let y = to_vec(sac.td_target(
        &burn.actor,
        &burn.critic_target,
        &batch,
        from_rows(eps.clone(), 4, 1, &plain),
    ));

    // By hand: soft value of s' under the target critics, with the same noise.
    let actor = burn.actor.valid();
    let (a_next, logp) = actor.sample(
        from_rows(batch.next_obs.clone(), 4, 2, &plain),
        from_rows(eps, 4, 1, &plain),
    );
    let q = to_vec(
        burn.critic_target
            .min_q(from_rows(batch.next_obs.clone(), 4, 2, &plain), a_next),
    );
    let logp = to_vec(logp);
    let soft_v: Vec<f32> = q.iter().zip(&logp).map(|(q, l)| q - 0.1 * l).collect();
    let gamma = 0.99f32;
    let expected = [
        1.0,                     // terminated: no bootstrap
        2.0 + gamma * soft_v[1], // truncated: bootstraps
        3.0 + gamma * soft_v[2], // neither
        -1.0,                    // both: termination wins
    ];
    for (got, want) in y.iter().zip(expected) {
        assert!((got - want).abs() < 1e-5, "{y:?} vs {expected:?}");
    }
    assert!(
        soft_v[1].abs() > 1e-3,
        "the bootstrap term should not vanish in this check"
    );
}

#[test]
fn an_update_moves_the_critics_towards_the_target() {
    let mut sac = Sac::new(small(), 2, 1, 1.0, &test_device(), &mut stream(1, "sac"));
    let batch = Batch {
        obs: vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8],
        action: vec![0.5, -0.5, 0.0, 0.9],
        reward: vec![5.0; 4],
        next_obs: vec![0.0; 8],
        terminated: vec![true; 4],
        truncated: vec![false; 4],
        len: 4,
    };
    let mut rng = stream(1, "u");
    let first = sac.update(&batch, None, &mut rng).q_loss;
    let mut last = first;
    for _ in 0..200 {
        last = sac.update(&batch, None, &mut rng).q_loss;
    }
    assert!(last < 0.05 * first, "critic loss {first} -> {last}");
    assert_eq!(sac.updates(), 201);
    assert!((sac.q_value(&batch.obs[..2], &batch.action[..1]) - 5.0).abs() < 0.5);
}

#[test]
fn autotuned_alpha_rises_when_entropy_is_below_target() {
    let config = SacConfig {
        autotune_alpha: true,
        target_entropy: Some(10.0), // unreachably high: alpha must grow
        ..small()
    };
    let mut sac = Sac::new(config, 2, 1, 1.0, &test_device(), &mut stream(2, "sac"));
    let batch = Batch {
        obs: vec![0.0; 8],
        action: vec![0.0; 4],
        reward: vec![0.0; 4],
        next_obs: vec![0.0; 8],
        terminated: vec![false; 4],
        truncated: vec![false; 4],
        len: 4,
    };
    let a0 = sac.alpha();
    let mut rng = stream(2, "u");
    for _ in 0..20 {
        sac.update(&batch, None, &mut rng);
    }
    assert!(sac.alpha() > a0 * 1.002, "{a0} -> {}", sac.alpha());
}

#[test]
fn qfilter_keeps_only_demonstrations_the_critic_prefers() {
    let mut sac = Sac::new(small(), 1, 1, 1.0, &test_device(), &mut stream(3, "sac"));
    // Teach the critic Q(s, a) = 10 a on s = 0.
    let batch = Batch {
        obs: vec![0.0; 4],
        action: vec![-1.0, -0.5, 0.5, 1.0],
        reward: vec![-10.0, -5.0, 5.0, 10.0],
        next_obs: vec![0.0; 4],
        terminated: vec![true; 4],
        truncated: vec![false; 4],
        len: 4,
    };
    let mut rng = stream(3, "u");
    for _ in 0..300 {
        sac.update(&batch, None, &mut rng);
    }
    // The hand-written update trained its own networks: burn's form of them is written out.
    let burn = sac.burn_state().unwrap();
    let critic = burn.critic.no_grad();
    let demos = |a: f32| Imitation {
        mode: ImitationMode::QFilter,
        weight: 1.0,
        batch: DemoBatch {
            obs: vec![0.0; 8],
            actions: vec![a; 8],
            len: 8,
        },
    };
    let (_, good) = sac.imitation_loss(&burn.actor, &demos(0.99), &critic, &mut rng);
    let (_, bad) = sac.imitation_loss(&burn.actor, &demos(-0.99), &critic, &mut rng);
    assert!(
        good > 0.7,
        "a demo better than the policy passes the filter ({good})"
    );
    assert!(
        bad < 0.3,
        "a demo worse than the policy is filtered out ({bad})"
    );
}

pub(crate) fn point_mass_sac(seed: u64) -> (Agent, PointMass) {
    point_mass_sac_with(seed, Precision::F32, Precision::F32)
}

fn point_mass_sac_with(
    seed: u64,
    precision: Precision,
    act_precision: Precision,
) -> (Agent, PointMass) {
    let sac = SacConfig {
        actor_hidden: vec![64, 64],
        critic_hidden: vec![64, 64],
        batch_size: 64,
        gamma: 0.97,
        precision,
        act_precision,
        ..SacConfig::default()
    };
    let apc = ApcConfig {
        method: Method::Sac,
        learning_starts: 300,
        ..ApcConfig::default()
    };
    let agent = Agent::new(apc, sac, 4, 2, 1.0, vec![], None, &test_device(), seed).unwrap();
    let env = PointMass::new(PointMassConfig::default(), stream(seed, "env"));
    (agent, env)
}

#[test]
fn sac_learns_the_point_mass_task_better_than_random() {
    let (mut agent, mut env) = point_mass_sac(0);
    // The random policy's return, measured on the same task.
    let random_mean = random_return(&mut env, &mut stream(0, "random"));
    train(&mut agent, &mut env, 3000, |_| {}).unwrap();
    let eval = evaluate(&mut agent, &mut env, 10).unwrap();
    let learned_mean = eval.iter().map(|e| e.episode_return).sum::<f64>() / 10.0;
    eprintln!("learned {learned_mean} random {random_mean}");
    assert!(
        learned_mean > random_mean + 50.0,
        "learned {learned_mean:.1} vs random {random_mean:.1}"
    );
}

/// A learner of `activation` with one update behind it (so the target critics differ from the
/// online ones), and a batch of `n` rows.
fn learner_and_batch(activation: Activation, engine: UpdateEngine, n: usize) -> (Sac, Batch) {
    learner_with(activation, engine, n, [vec![24, 16], vec![20, 12]])
}

/// [`learner_and_batch`] with these actor and critic widths.
fn learner_with(
    activation: Activation,
    engine: UpdateEngine,
    n: usize,
    [actor_hidden, critic_hidden]: [Vec<usize>; 2],
) -> (Sac, Batch) {
    let (obs, act) = (7, 3);
    let config = SacConfig {
        actor_hidden,
        critic_hidden,
        activation,
        engine: UpdateEngine::Autodiff,
        batch_size: n,
        ..SacConfig::default()
    };
    let mut sac = Sac::new(
        config,
        obs,
        act,
        0.8,
        &test_device(),
        &mut stream(5, "fused"),
    );
    let mut rng = stream(6, "fused");
    let mut normal = |k: usize, scale: f32| -> Vec<f32> {
        crate::rng::normal_vec(&mut rng, k)
            .into_iter()
            .map(|x| x * scale)
            .collect()
    };
    let batch = Batch {
        obs: normal(n * obs, 1.5),
        action: normal(n * act, 0.3),
        reward: normal(n, 1.0),
        next_obs: normal(n * obs, 1.5),
        terminated: (0..n).map(|i| i % 5 == 0).collect(),
        truncated: vec![false; n],
        len: n,
    };
    sac.update(&batch, None, &mut stream(7, "fused"));
    sac.config.engine = engine;
    (sac, batch)
}

/// Every gradient of `mlps`' parameters in `grads`, flattened in one order.
fn flat_grads(grads: &GradientsParams, mlps: &[&crate::nn::Mlp]) -> Vec<f32> {
    let mut out = Vec::new();
    for mlp in mlps {
        for layer in &mlp.layers {
            out.extend(to_vec(
                grads.get::<2>(layer.weight.id).expect("weight gradient"),
            ));
            let bias = layer.bias.as_ref().expect("bias");
            let b = grads.get::<1>(bias.id).expect("bias gradient");
            out.extend(to_vec(b.unsqueeze_dim::<2>(0)));
        }
    }
    out
}

/// The hand-written passes' gradients in [`flat_grads`]' order.
fn flat_layer_grads(grads: &[&[crate::nn::dense::LayerGrad]]) -> Vec<f32> {
    grads
        .iter()
        .flat_map(|net| net.iter())
        .flat_map(|g| g.w.iter().chain(&g.b).copied())
        .collect()
}

/// `|a - b| / |b|` over whole vectors.
fn relative_error(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    let diff: f64 = a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum();
    let norm: f64 = b.iter().map(|y| f64::from(*y).powi(2)).sum();
    (diff / norm.max(1e-30)).sqrt()
}

#[test]
fn the_hand_written_critic_gradients_are_autodiff_s() {
    for activation in [Activation::Tanh, Activation::Relu] {
        let (sac, batch) = learner_and_batch(activation, UpdateEngine::Autodiff, 33);
        let eps = crate::rng::normal_vec(&mut stream(8, "eps"), 33 * 3);
        let burn = sac.burn_state().unwrap();
        let (loss, q_loss, mean_q) = sac.critic_loss(
            &burn.actor,
            &burn.critic,
            &burn.critic_target,
            &batch,
            eps.clone(),
        );
        let reference = GradientsParams::from_grads(loss.backward(), &burn.critic);
        let want = flat_grads(&reference, &[&burn.critic.q1, &burn.critic.q2]);
        for side_by_side in [true, false] {
            let (mut sac, _) = learner_and_batch(activation, UpdateEngine::Auto, 33);
            sac.set_side_by_side(side_by_side);
            let done = sac.critic_grads_fused(&batch, &eps);
            let (fq, fm) = (done.q_loss, done.mean_q);
            let got = flat_layer_grads(&[&done.q1, &done.q2]);
            let err = relative_error(&got, &want);
            assert!(
                err < 1e-5,
                "{activation:?}: critic gradients differ by {err:e}"
            );
            assert!(
                want.iter().any(|g| g.abs() > 1e-3),
                "a vanishing gradient checks nothing"
            );
            assert!(
                (fq - q_loss).abs() <= 1e-5 * q_loss.abs().max(1.0),
                "{fq} vs {q_loss}"
            );
            assert!(
                (fm - mean_q).abs() <= 1e-5 * mean_q.abs().max(1.0),
                "{fm} vs {mean_q}"
            );
        }
    }
}

#[test]
fn the_hand_written_actor_gradients_are_autodiff_s() {
    for activation in [Activation::Tanh, Activation::Relu] {
        let (sac, batch) = learner_and_batch(activation, UpdateEngine::Autodiff, 29);
        let eps = crate::rng::normal_vec(&mut stream(9, "eps"), 29 * 3);
        let burn = sac.burn_state().unwrap();
        let (loss, value, mean_log_pi, fraction) = sac.actor_loss(
            &burn.actor,
            &burn.critic.clone().no_grad(),
            batch.obs.clone(),
            eps.clone(),
            29,
            None,
            &mut stream(1, "x"),
        );
        assert_eq!(fraction, 0.0);
        let reference = GradientsParams::from_grads(loss.backward(), &burn.actor);
        let want = flat_grads(&reference, &[&burn.actor.net]);
        for side_by_side in [true, false] {
            let (mut sac, _) = learner_and_batch(activation, UpdateEngine::Auto, 29);
            sac.set_side_by_side(side_by_side);
            let done = sac.actor_grads_fused(&batch.obs, &eps, 29);
            let (fv, fl) = (done.actor_loss, done.mean_log_pi);
            let got = flat_layer_grads(&[&done.grads]);
            let err = relative_error(&got, &want);
            assert!(
                err < 1e-5,
                "{activation:?}: actor gradients differ by {err:e}"
            );
            assert!(
                want.iter().any(|g| g.abs() > 1e-3),
                "a vanishing gradient checks nothing"
            );
            assert!(
                (fv - value).abs() <= 1e-5 * value.abs().max(1.0),
                "{fv} vs {value}"
            );
            assert!((fl - mean_log_pi).abs() <= 1e-5 * mean_log_pi.abs().max(1.0));
        }
    }
}

#[test]
fn both_engines_train_the_same_networks() {
    // Ten updates from the same weights, batches and noise: the policies stay within float
    // rounding of each other (Adam's first steps amplify rounding in near-zero gradients, so
    // this compares outputs, with a tolerance far below what one wrong gradient would move).
    let (mut auto, batch) = learner_and_batch(Activation::Tanh, UpdateEngine::Auto, 32);
    let (mut reference, _) = learner_and_batch(Activation::Tanh, UpdateEngine::Autodiff, 32);
    let (mut r1, mut r2) = (stream(3, "u"), stream(3, "u"));
    for _ in 0..10 {
        let a = auto.update(&batch, None, &mut r1);
        let b = reference.update(&batch, None, &mut r2);
        assert!(
            (a.q_loss - b.q_loss).abs() <= 1e-3 * b.q_loss.abs().max(1.0),
            "{a:?} vs {b:?}"
        );
        assert!((a.actor_loss - b.actor_loss).abs() <= 1e-3 * b.actor_loss.abs().max(1.0));
    }
    assert_same_networks(&auto, &reference, &batch.obs, "both engines");
}

/// Asserts that two learners act alike: mean actions and `min Q` on `obs`' rows within
/// float rounding (2e-3), and that their Q values are not all zero.
fn assert_same_networks(a: &Sac, b: &Sac, obs: &[f32], what: &str) {
    let mut rng = stream(0, "unused");
    let mut moved = 0.0f32;
    for row in obs.chunks_exact(a.obs_dim()) {
        let (x, y) = (a.act(row, true, &mut rng), b.act(row, true, &mut rng));
        for (p, q) in x.iter().zip(&y) {
            assert!((p - q).abs() < 2e-3, "{what}: mean actions {x:?} vs {y:?}");
        }
        let want = b.q_value(row, &y);
        let q = (a.q_value(row, &x) - want).abs();
        assert!(q < 2e-3 * want.abs().max(1.0), "{what}: Q differs by {q}");
        moved = moved.max(want.abs());
    }
    assert!(moved > 0.0, "{what}: the critics learned nothing");
    // The Polyak targets too (they move by tau a step, so compare them at a finer scale).
    let plain = test_device();
    let (ta, tb) = (
        a.burn_state().unwrap().critic_target,
        b.burn_state().unwrap().critic_target,
    );
    let rows = obs.len() / a.obs_dim();
    let s = from_rows(obs.to_vec(), rows, a.obs_dim(), &plain);
    let act = from_rows(vec![0.1; rows * a.act_dim()], rows, a.act_dim(), &plain);
    let (qa, qb) = (
        to_vec(ta.min_q(s.clone(), act.clone())),
        to_vec(tb.min_q(s.clone(), act.clone())),
    );
    let init = to_vec(b.burn_state().unwrap().critic.min_q(s, act));
    for ((x, y), z) in qa.iter().zip(&qb).zip(&init) {
        assert!(
            (x - y).abs() < 2e-2 * (y - z).abs().max(1e-4),
            "{what}: target Q {x} vs {y} (online {z})"
        );
    }
}

#[test]
fn an_engine_switch_mid_run_hands_over_the_weights_and_adam_state() {
    // Five hand-written updates, then five through autodiff (and back), against ten through
    // autodiff: the hand-over to burn carries the weights, the targets and Adam's moments. A
    // lost moment or target would move the networks far beyond the tolerance.
    let (mut switched, batch) = learner_and_batch(Activation::Tanh, UpdateEngine::Auto, 32);
    let (mut reference, _) = learner_and_batch(Activation::Tanh, UpdateEngine::Autodiff, 32);
    let (mut r1, mut r2) = (stream(4, "u"), stream(4, "u"));
    for k in 0..12 {
        switched.config.engine = if (5..10).contains(&k) {
            UpdateEngine::Autodiff
        } else {
            UpdateEngine::Auto
        };
        let a = switched.update(&batch, None, &mut r1);
        let b = reference.update(&batch, None, &mut r2);
        assert!(
            (a.q_loss - b.q_loss).abs() <= 1e-3 * b.q_loss.abs().max(1.0),
            "update {k}: {a:?} vs {b:?}"
        );
    }
    assert_same_networks(&switched, &reference, &batch.obs, "switched engines");
    // The same through a hand-over and a fresh start from burn's copy, as a checkpoint does.
    let burn = switched.burn_state().unwrap();
    Sac::check(&burn).unwrap();
    switched.restore(burn);
    switched.update(&batch, None, &mut r1);
    reference.update(&batch, None, &mut r2);
    assert_same_networks(&switched, &reference, &batch.obs, "restored");
}

#[test]
fn an_imitation_term_trains_the_same_networks_under_either_engine() {
    // With an imitation term the critics' half runs by hand and the actor's through autodiff,
    // reading the critics that the hand-written half keeps.
    let (mut auto, batch) = learner_and_batch(Activation::Tanh, UpdateEngine::Auto, 32);
    let (mut reference, _) = learner_and_batch(Activation::Tanh, UpdateEngine::Autodiff, 32);
    let im = Imitation {
        mode: ImitationMode::QFilter,
        weight: 0.5,
        batch: DemoBatch {
            obs: batch.obs[..8 * 7].to_vec(),
            actions: batch.action[..8 * 3].to_vec(),
            len: 8,
        },
    };
    let (mut r1, mut r2) = (stream(5, "u"), stream(5, "u"));
    for _ in 0..8 {
        let a = auto.update(&batch, Some(&im), &mut r1);
        let b = reference.update(&batch, Some(&im), &mut r2);
        assert!((a.actor_loss - b.actor_loss).abs() <= 1e-3 * b.actor_loss.abs().max(1.0));
        assert_eq!(a.imitation_fraction, b.imitation_fraction);
    }
    assert_same_networks(&auto, &reference, &batch.obs, "with imitation");
}

#[test]
fn bf16_products_give_the_f32_gradients_within_bf16_rounding() {
    if !crate::nn::amx::available() {
        eprintln!("skipped: this CPU or kernel offers no AMX bf16 tiles");
        return;
    }
    // Widths of at least a tile (16), so that the hidden products run on the tiles.
    let hidden = [vec![64, 32], vec![48, 32]];
    let n = 64;
    let eps = crate::rng::normal_vec(&mut stream(8, "eps"), n * 3);
    let grads = |precision: Precision| {
        let (mut sac, batch) =
            learner_with(Activation::Tanh, UpdateEngine::Auto, n, hidden.clone());
        sac.config.precision = precision;
        let critic = sac.critic_grads_fused(&batch, &eps);
        let actor = sac.actor_grads_fused(&batch.obs, &eps, n);
        (
            flat_layer_grads(&[&critic.q1, &critic.q2]),
            flat_layer_grads(&[&actor.grads]),
            critic.q_loss,
        )
    };
    let (c32, a32, l32) = grads(Precision::F32);
    let (c16, a16, l16) = grads(Precision::Bf16);
    for (what, got, want) in [("critic", &c16, &c32), ("actor", &a16, &a32)] {
        let err = relative_error(got, want);
        // bf16 operands carry 2^-9 relative rounding; through two hidden layers and the loss
        // the gradients move by a few tenths of a percent (2.7e-3 and 1.1e-3 measured), far
        // less than one wrong term would.
        assert!(err < 1e-2, "{what} gradients differ by {err:e} in bf16");
        assert!(
            err > 1e-6,
            "{what}: the bf16 products were not used ({err:e})"
        );
        eprintln!("{what} gradients: relative difference {err:e} in bf16");
    }
    assert!(
        (l16 - l32).abs() <= 1e-2 * l32.abs().max(1.0),
        "{l16} vs {l32}"
    );
}

#[test]
fn sac_with_bf16_products_or_acting_weights_learns_the_point_mass_task_as_f32_does() {
    // The same seeds in each precision: every bf16 run beats the random policy by the margin
    // the f32 test asks for, and each bf16 variant's mean return is within a tenth of what f32
    // learned over random of f32's. bf16 acting weights need no special CPU; bf16 products
    // need AMX tiles.
    let (mut random_env, mut rng) = (
        PointMass::new(PointMassConfig::default(), stream(0, "env")),
        stream(0, "random"),
    );
    let random = random_return(&mut random_env, &mut rng);
    let mut variants = vec![
        ("f32", Precision::F32, Precision::F32),
        ("bf16 acting weights", Precision::F32, Precision::Bf16),
    ];
    if crate::nn::amx::available() {
        variants.push(("bf16 products", Precision::Bf16, Precision::F32));
    } else {
        eprintln!("bf16 products skipped: this CPU or kernel offers no AMX bf16 tiles");
    }
    let mean = |r: &[f64]| r.iter().sum::<f64>() / r.len() as f64;
    let mut f32_returns = Vec::new();
    for (what, precision, act_precision) in variants {
        let mut returns = Vec::new();
        for seed in [0, 1] {
            let (mut agent, mut env) = point_mass_sac_with(seed, precision, act_precision);
            train(&mut agent, &mut env, 3000, |_| {}).unwrap();
            let eval = evaluate(&mut agent, &mut env, 10).unwrap();
            returns.push(eval.iter().map(|e| e.episode_return).sum::<f64>() / 10.0);
        }
        eprintln!("{what}: returns {returns:?} (random {random:.1})");
        if f32_returns.is_empty() {
            f32_returns = returns;
            continue;
        }
        for r in &returns {
            assert!(
                *r > random + 50.0,
                "{what}: run {r:.1} vs random {random:.1}"
            );
        }
        let f32_mean = mean(&f32_returns);
        assert!(
            (mean(&returns) - f32_mean).abs() <= 0.1 * (f32_mean - random),
            "{what}: {returns:?} against f32 {f32_returns:?} (random {random:.1})"
        );
    }
}

/// The random policy's mean return over ten episodes.
fn random_return(env: &mut PointMass, rng: &mut impl rand::Rng) -> f64 {
    use crate::env::Env;
    let mut total = 0.0;
    for _ in 0..10 {
        env.reset().unwrap();
        loop {
            let r = env
                .step(&[rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
                .unwrap();
            total += f64::from(r.reward);
            if r.terminated || r.truncated {
                break;
            }
        }
    }
    total / 10.0
}

#[test]
fn the_list_of_an_update_s_products_is_what_an_update_runs() {
    // One hand-written update on this thread: the FLOPs its products ran are the list's.
    let (widths_a, widths_c) = (vec![24, 16], vec![20, 12]);
    let (mut sac, batch) = learner_with(
        Activation::Tanh,
        UpdateEngine::Auto,
        32,
        [widths_a.clone(), widths_c.clone()],
    );
    sac.set_side_by_side(false);
    let before = crate::nn::matmul::flops_on_this_thread();
    sac.update(&batch, None, &mut stream(8, "fused"));
    let ran = crate::nn::matmul::flops_on_this_thread() - before;
    let list = super::products::update_matmuls(7, 3, &widths_a, &widths_c, 32);
    assert_eq!(ran as f64, super::products::total_flops(&list));
}
