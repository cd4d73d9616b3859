//! The figures `apc bench` prints: the learning core's throughput, latency and memory, each
//! measured the way its reference (bench/torch_apc.py, the plain nalgebra act of `nalgebra_act`) measures it.
//!
//! Nothing here asserts a speed: on a loaded 2-core machine timings move by tens of percent, so
//! the figures are printed beside their references and read by a person (docs/PERFORMANCE.md).
//! The environment is synthetic (normal observations and rewards) so that only the learning
//! core is timed.

use super::nalgebra_act;
use apc_rl::apc::{ActMode, Agent, AgentError, ApcConfig, Method};
use apc_rl::config::Config;
use apc_rl::flow::{DemoSet, FitError, RealNvp, fit};
use apc_rl::replay::Transition;
use apc_rl::rng::{normal_vec, stream};
use burn::tensor::Device;
use std::time::{Duration, Instant};

/// Median and 99th percentile of a set of timings, in microseconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Latency {
    /// Median.
    pub median_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
}

impl Latency {
    /// From raw timings in microseconds.
    pub fn of(mut us: Vec<f64>) -> Self {
        if us.is_empty() {
            return Self {
                median_us: f64::NAN,
                p99_us: f64::NAN,
            };
        }
        us.sort_by(f64::total_cmp);
        let q = |p: f64| us[((us.len() - 1) as f64 * p) as usize];
        Self {
            median_us: q(0.5),
            p99_us: q(0.99),
        }
    }
}

/// `n` untrained priors with `config`'s flow, `prior1..priorN`: the priors of [`agent`] (and of
/// `apc bench node`'s node, which loads them from disk), the same for the same config.
pub fn random_priors(
    config: &Config,
    obs: usize,
    act: usize,
    n: usize,
    device: &Device,
) -> Vec<(String, RealNvp)> {
    (1..=n)
        .map(|i| {
            let flow = RealNvp::new_random(
                &config.flow,
                obs,
                act,
                device,
                &mut stream(i as u64, "bench/prior"),
            );
            (format!("prior{i}"), flow)
        })
        .collect()
}

/// An agent of `actors` actors (actor 0 and `actors - 1` random priors; plain SAC for one) with
/// `config`'s networks, learning from step `learning_starts`.
pub fn agent(
    config: &Config,
    obs: usize,
    act: usize,
    actors: usize,
    learning_starts: u64,
    device: &Device,
) -> Result<Agent, AgentError> {
    let priors = random_priors(config, obs, act, actors - 1, device);
    let apc = ApcConfig {
        method: if actors > 1 { Method::Apc } else { Method::Sac },
        learning_starts,
        priors: Vec::new(),
        ..config.apc.clone()
    };
    Agent::new(
        apc,
        config.sac.clone(),
        obs,
        act,
        1.0,
        priors,
        None,
        device,
        config.seed,
    )
}

/// APC training throughput and where a step's time goes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Throughput {
    /// Environment steps per second.
    pub steps_per_s: f64,
    /// Mean milliseconds per step in `act`.
    pub act_ms: f64,
    /// ... in `observe` (storing, every prior's `T~(a; s)`).
    pub observe_ms: f64,
    /// ... in `update` (one update of every actor).
    pub update_ms: f64,
}

/// APC training throughput: environment steps per second (act, store, one update of every
/// actor) after `warmup` untimed random steps, over `steps` timed ones.
pub fn apc_steps_per_s(
    config: &Config,
    obs: usize,
    act: usize,
    actors: usize,
    warmup: u64,
    steps: u64,
    device: &Device,
) -> Result<Throughput, AgentError> {
    let mut agent = agent(config, obs, act, actors, warmup, device)?;
    let mut env = stream(config.seed, "bench/env");
    let mut s = normal_vec(&mut env, obs);
    let mut start = Instant::now();
    let (mut act_s, mut observe_s, mut update_s) = (0.0, 0.0, 0.0);
    for i in 0..warmup + steps {
        if i == warmup {
            start = Instant::now();
            (act_s, observe_s, update_s) = (0.0, 0.0, 0.0);
        }
        let t = Instant::now();
        let (action, decision) = agent.act(&s, ActMode::Explore)?;
        act_s += t.elapsed().as_secs_f64();
        let next = normal_vec(&mut env, obs);
        let transition = Transition {
            obs: s,
            action,
            reward: normal_vec(&mut env, 1)[0],
            next_obs: next.clone(),
            terminated: false,
            truncated: false,
        };
        let t = Instant::now();
        agent.observe(&transition, &decision)?;
        observe_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        agent.update();
        update_s += t.elapsed().as_secs_f64();
        s = next;
    }
    let per_step = |x: f64| 1e3 * x / steps.max(1) as f64;
    Ok(Throughput {
        steps_per_s: steps as f64 / start.elapsed().as_secs_f64(),
        act_ms: per_step(act_s),
        observe_ms: per_step(observe_s),
        update_ms: per_step(update_s),
    })
}

/// `Agent::act` latency for one observation, after the warm-up (every actor proposes). With a
/// `gap`, each timed call follows a sleep of that long, as an act of the node's lock-step
/// follows the simulator's step: the core has been idle and the weights are no longer in its
/// caches. With `keep_warm` as well (not zero), the gap is spent as the node's learner spends
/// it with `node.keep_warm_us`: [`Agent::warm_acting`] every `keep_warm`.
pub fn act_latency(
    agent: &mut Agent,
    obs: usize,
    iters: usize,
    gap: Duration,
    keep_warm: Duration,
) -> Result<Latency, AgentError> {
    let o = normal_vec(&mut stream(0, "bench/obs"), obs);
    timed(iters, gap, keep_warm, |call| {
        match call {
            Call::Warm => agent.warm_acting(&mut || true),
            Call::Timed => {
                std::hint::black_box(agent.act(&o, ActMode::Explore)?);
            }
        }
        Ok(())
    })
}

/// The same forward pass in plain nalgebra ([`nalgebra_act`]), on the same weights.
pub fn nalgebra_act_latency(agent: &Agent, obs: usize, iters: usize, gap: Duration) -> Latency {
    let reference = nalgebra_act::NaPolicy::from_agent(agent);
    let o = normal_vec(&mut stream(0, "bench/obs"), obs);
    let mut rng = stream(0, "bench/nalgebra");
    let Ok(latency) = timed(iters, gap, Duration::ZERO, |_| {
        std::hint::black_box(reference.act(&o, ActMode::Explore, &mut rng));
        Ok::<(), std::convert::Infallible>(())
    });
    latency
}

/// What [`timed`] asks of its closure.
enum Call {
    /// A keep-warm pass during the gap (untimed).
    Warm,
    /// The call to time (or one of the untimed first ones).
    Timed,
}

/// `iters` timed calls of `f` after 20 untimed ones, each after a gap of `gap` (if not zero)
/// spent asleep, or with a [`Call::Warm`] every `keep_warm` (if not zero) and asleep between.
fn timed<E>(
    iters: usize,
    gap: Duration,
    keep_warm: Duration,
    mut f: impl FnMut(Call) -> Result<(), E>,
) -> Result<Latency, E> {
    let mut times = Vec::with_capacity(iters);
    for i in 0..iters + 20 {
        if !gap.is_zero() {
            let until = Instant::now() + gap;
            if !keep_warm.is_zero() {
                while Instant::now() + keep_warm < until {
                    f(Call::Warm)?;
                    std::thread::sleep(keep_warm);
                }
            }
            std::thread::sleep(until.saturating_duration_since(Instant::now()));
        }
        let t = Instant::now();
        f(Call::Timed)?;
        if i >= 20 {
            times.push(t.elapsed().as_secs_f64() * 1e6);
        }
    }
    Ok(Latency::of(times))
}

/// Flow pretraining throughput: optimiser steps per second of `apc pretrain`'s own fitting
/// loop (one epoch over `steps` batches of random pairs, held-out evaluation included).
pub fn flow_steps_per_s(
    config: &Config,
    obs: usize,
    act: usize,
    steps: usize,
    device: &Device,
) -> Result<f64, FitError> {
    let batch = config.flow.batch_size.max(1);
    let holdout = config.flow.holdout_fraction.clamp(0.0, 0.5);
    let len = ((steps * batch) as f64 / (1.0 - holdout)).ceil() as usize;
    let mut rng = stream(config.seed, "bench/flow-data");
    let demos = DemoSet {
        obs_dim: obs,
        act_dim: act,
        obs: normal_vec(&mut rng, len * obs),
        actions: normal_vec(&mut rng, len * act)
            .into_iter()
            .map(|x| (x * 0.4).clamp(-1.0, 1.0))
            .collect(),
    };
    let flow_config = apc_rl::flow::FlowConfig {
        epochs: 1,
        min_steps: 0,
        patience: None,
        ..config.flow.clone()
    };
    let start = Instant::now();
    fit(
        &flow_config,
        &demos,
        device,
        &mut stream(config.seed, "bench/flow"),
        |_| {},
    )?;
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

#[cfg(test)]
mod tests;
