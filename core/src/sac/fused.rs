//! SAC's two losses and their gradients by hand, over [`DenseNet`] copies of the networks: the
//! fast path of [`Sac::update_critics`](super::Sac::update_critics) and
//! [`Sac::update_actor`](super::Sac::update_actor) on the flex backend.
//!
//! This module owns the squashed Gaussian head's derivatives and the losses' chain rule; the
//! networks' own passes are `nn::dense`'s. It computes what burn's autodiff computes from
//! `Sac`'s tensor code, op for op (the same `tanh`s, the same `min_pair` tie rule, the same
//! epsilon in the squash correction); `Sac` steps its own networks with them (`nn::train`). The twin critics'
//! passes run side by side (`rayon::join`) when the learner has the cores to itself; when
//! several learners already share them (APC's parallel updates) they run one after the other,
//! since the join then only added hand-offs (2 actors: 45.8 against 51.9 env steps/s); side by side,
//! the callers start each pass on a worker of rayon's pool ([`on_pool`]). The tests in
//! `sac::tests` compare every gradient with autodiff's on the same batch and noise.

use super::networks::{LOG_SQRT_2PI, SQUASH_EPS};
use crate::nn::dense::{DenseNet, LayerGrad, Trace};
use crate::nn::fast_tanh::tanh_approx;
use crate::replay::Batch;

/// The actor's squashed Gaussian head: `a = bound * tanh(mu + sigma * eps)` with
/// `log sigma = min + (tanh(raw) + 1) * (max - min) / 2`, both `tanh`s the hidden layers'
/// [`tanh_approx`] (as `Actor`'s tensor code and the acting copy take them).
#[derive(Clone, Copy, Debug)]
pub(super) struct Head {
    pub act_dim: usize,
    pub bound: f32,
    pub log_std_min: f32,
    pub log_std_max: f32,
}

/// A head's sample for a minibatch, with what its derivative needs.
struct Sample {
    /// `[rows, act]`: the actions `bound * y`.
    action: Vec<f32>,
    /// `[rows]`: `log pi(a | s)`.
    log_pi: Vec<f32>,
    /// `[rows, act]`: `y = tanh(u)`.
    y: Vec<f32>,
    /// `[rows, act]`: `tanh(raw)`.
    t: Vec<f32>,
    /// `[rows, act]`: `sigma`.
    sigma: Vec<f32>,
}

impl Head {
    fn half_range(&self) -> f32 {
        0.5 * (self.log_std_max - self.log_std_min)
    }

    /// The reparameterised sample of the actor's output `out` (`[rows, 2 act]`: mean, raw
    /// log sigma) with the noise `eps` (`[rows, act]`).
    fn sample(&self, out: &[f32], eps: &[f32], rows: usize) -> Sample {
        let a = self.act_dim;
        let n = rows * a;
        let mut s = Sample {
            action: Vec::with_capacity(n),
            log_pi: Vec::with_capacity(rows),
            y: Vec::with_capacity(n),
            t: Vec::with_capacity(n),
            sigma: Vec::with_capacity(n),
        };
        let half = self.half_range();
        for (row, e) in out.chunks_exact(2 * a).zip(eps.chunks_exact(a)) {
            let (mean, raw) = row.split_at(a);
            let mut log_pi = 0.0f32;
            for j in 0..a {
                let t = tanh_approx(raw[j]);
                let log_std = (t + 1.0) * half + self.log_std_min;
                let sigma = log_std.exp();
                let y = tanh_approx(mean[j] + sigma * e[j]);
                let normal = -0.5 * e[j] * e[j] - log_std - LOG_SQRT_2PI as f32;
                let squash = (self.bound * (1.0 - y * y) + SQUASH_EPS as f32).ln();
                log_pi += normal - squash;
                s.action.push(y * self.bound);
                s.y.push(y);
                s.t.push(t);
                s.sigma.push(sigma);
            }
            s.log_pi.push(log_pi);
        }
        s
    }

    /// d loss / d (actor output) given d loss / d action (`g_action`, `[rows, act]`) and
    /// d loss / d log pi (`g_log_pi`, the same for every row), for the sample drawn with `eps`.
    fn backward(&self, s: &Sample, eps: &[f32], g_action: &[f32], g_log_pi: f32) -> Vec<f32> {
        let a = self.act_dim;
        let rows = s.log_pi.len();
        let half = self.half_range();
        let mut d_out = vec![0.0f32; rows * 2 * a];
        for r in 0..rows {
            for j in 0..a {
                let k = r * a + j;
                let (y, t, sigma, e) = (s.y[k], s.t[k], s.sigma[k], eps[k]);
                // log pi's - log(bound (1 - y^2) + eps) term and the action bound * y.
                let squash_in = self.bound * (1.0 - y * y) + SQUASH_EPS as f32;
                let g_y = self.bound * g_action[k] + g_log_pi * 2.0 * self.bound * y / squash_in;
                let g_u = g_y * (1.0 - y * y);
                // u = mean + sigma * eps; log pi's - log sigma term; sigma = exp(log sigma).
                let g_log_std = g_u * e * sigma - g_log_pi;
                d_out[r * 2 * a + j] = g_u;
                d_out[r * 2 * a + a + j] = g_log_std * half * (1.0 - t * t);
            }
        }
        d_out
    }
}

/// `f()` on a worker of rayon's pool when `side_by_side` (and not on one already), else here.
///
/// A `rayon::join` called from a thread outside the pool (the learner's, a bench's) hands both
/// halves to the pool and puts the caller to sleep until they are done: a wake-up on each side,
/// per join, and an update has four of them. Started on a worker, a join runs its first half
/// there and its second too unless the other worker has taken it meanwhile, so one hand-off
/// starts the whole pass instead.
pub(super) fn on_pool<R: Send>(side_by_side: bool, f: impl FnOnce() -> R + Send) -> R {
    if side_by_side && rayon::current_thread_index().is_none() {
        rayon::scope(|_| f())
    } else {
        f()
    }
}

/// `(a(), b())`, on two cores when `side_by_side` (rayon's pool), else one after the other.
pub(super) fn both<A: Send, B: Send>(
    side_by_side: bool,
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, B) {
    if side_by_side {
        rayon::join(a, b)
    } else {
        (a(), b())
    }
}

/// [`both`] started on a worker of rayon's pool ([`on_pool`]): two independent steps with
/// nothing else to run beside them, one hand-off in all.
pub(super) fn pair<A: Send, B: Send>(
    side_by_side: bool,
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, B) {
    on_pool(side_by_side, || both(side_by_side, a, b))
}

/// `[obs, action]` rows side by side, the critics' input.
fn concat(obs: &[f32], obs_dim: usize, action: &[f32], act_dim: usize) -> Vec<f32> {
    let mut x = Vec::with_capacity(obs.len() + action.len());
    for (o, a) in obs.chunks_exact(obs_dim).zip(action.chunks_exact(act_dim)) {
        x.extend_from_slice(o);
        x.extend_from_slice(a);
    }
    x
}

/// `min(q1, q2)` per row, and whether `q1` was the one taken (burn's `min_pair`: `q2` only where
/// it is strictly lower).
fn min_pair(q1: &[f32], q2: &[f32]) -> (Vec<f32>, Vec<bool>) {
    q1.iter()
        .zip(q2)
        .map(|(&a, &b)| if b < a { (b, false) } else { (a, true) })
        .unzip()
}

fn mean(v: &[f32]) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    (v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64) as f32
}

/// What [`critic_grads`] measured and the two critics' gradients.
pub(super) struct CriticGrads {
    pub q1: Vec<LayerGrad>,
    pub q2: Vec<LayerGrad>,
    pub q_loss: f32,
    pub mean_q: f32,
}

/// The networks one update reads, copied out of burn.
pub(super) struct Nets<'a> {
    pub actor: &'a DenseNet,
    pub q1: &'a DenseNet,
    pub q2: &'a DenseNet,
}

/// The critics' loss `mean((Q1 - y)^2) + mean((Q2 - y)^2)` with the TD target
/// `y = r + gamma (1 - terminated) (min Q_target(s', a') - alpha log pi(a' | s'))`,
/// `a' ~ pi(s')` drawn with `eps_next`, and its gradients.
#[allow(clippy::too_many_arguments)]
pub(super) fn critic_grads(
    online: &Nets,
    target_q1: &DenseNet,
    target_q2: &DenseNet,
    head: &Head,
    batch: &Batch,
    eps_next: &[f32],
    alpha: f32,
    gamma: f32,
    side_by_side: bool,
) -> CriticGrads {
    let n = batch.len;
    let obs_dim = online.actor.input_width();
    let a = head.act_dim;

    // The TD target (no gradient) and the online critics' forward passes are independent:
    // side by side, the actor's pass on s' runs beside the online critics' passes.
    let td_target = || {
        let next = online.actor.forward(batch.next_obs.clone(), n);
        let sample = head.sample(next.output(), eps_next, n);
        let x_next = concat(&batch.next_obs, obs_dim, &sample.action, a);
        let (t1, t2) = both(
            side_by_side,
            || target_q1.forward(x_next.clone(), n),
            || target_q2.forward(x_next.clone(), n),
        );
        let (min_target, _) = min_pair(t1.output(), t2.output());
        (0..n)
            .map(|i| {
                let not_done = if batch.terminated[i] { 0.0 } else { 1.0 };
                let soft = min_target[i] - sample.log_pi[i] * alpha;
                batch.reward[i] + not_done * (soft * gamma)
            })
            .collect::<Vec<f32>>()
    };
    let x = concat(&batch.obs, obs_dim, &batch.action, a);
    let forwards = || {
        both(
            side_by_side,
            || online.q1.forward(x.clone(), n),
            || online.q2.forward(x.clone(), n),
        )
    };
    let (y, (c1, c2)) = both(side_by_side, td_target, forwards);

    // Each critic's squared TD error and backward, the two side by side.
    let one_critic = |net: &DenseNet, trace: &Trace| {
        let scale = 2.0 / n as f32;
        let mut loss = 0.0f64;
        let d: Vec<f32> = trace
            .output()
            .iter()
            .zip(&y)
            .map(|(&q, &y)| {
                let e = q - y;
                loss += f64::from(e * e);
                scale * e
            })
            .collect();
        let (grads, _) = net.backward(trace, d, true, false);
        (grads, loss)
    };
    let ((g1, l1), (g2, l2)) = both(
        side_by_side,
        || one_critic(online.q1, &c1),
        || one_critic(online.q2, &c2),
    );
    CriticGrads {
        q1: g1,
        q2: g2,
        q_loss: ((l1 + l2) / n as f64) as f32,
        mean_q: mean(&min_pair(c1.output(), c2.output()).0),
    }
}

/// What [`actor_grads`] measured and the actor's gradients.
pub(super) struct ActorGrads {
    pub grads: Vec<LayerGrad>,
    pub actor_loss: f32,
    pub mean_log_pi: f32,
}

/// The actor's loss `mean(alpha log pi(a | s) - min(Q1, Q2)(s, a))`, `a ~ pi(s)` drawn with
/// `eps`, the critics held constant, and its gradient.
pub(super) fn actor_grads(
    nets: &Nets,
    head: &Head,
    obs: &[f32],
    eps: &[f32],
    n: usize,
    alpha: f32,
    side_by_side: bool,
) -> ActorGrads {
    let obs_dim = nets.actor.input_width();
    let a = head.act_dim;
    // The actor's own passes have nothing beside them: side by side, each of their products
    // runs on both cores.
    let forward: Trace = nets.actor.forward_on(obs.to_vec(), n, side_by_side);
    let sample = head.sample(forward.output(), eps, n);
    let x = concat(obs, obs_dim, &sample.action, a);
    let (c1, c2) = both(
        side_by_side,
        || nets.q1.forward(x.clone(), n),
        || nets.q2.forward(x.clone(), n),
    );
    let (min_q, took_q1) = min_pair(c1.output(), c2.output());
    let loss = mean(
        &sample
            .log_pi
            .iter()
            .zip(&min_q)
            .map(|(&lp, &q)| lp * alpha - q)
            .collect::<Vec<_>>(),
    );

    // d loss / d min Q = -1/n, routed to the critic min_pair took: each critic's backward
    // runs over the rows it was taken for alone (the others' gradient through it is zero).
    let g = -1.0 / n as f32;
    let (rows1, rows2): (Vec<usize>, Vec<usize>) = (0..n).partition(|&r| took_q1[r]);
    // d loss / d action: the critics' input gradients in the action's columns alone.
    let (dx1, dx2) = both(
        side_by_side,
        || {
            nets.q1
                .input_gradient_of_rows(&c1, &rows1, vec![g; rows1.len()], obs_dim)
        },
        || {
            nets.q2
                .input_gradient_of_rows(&c2, &rows2, vec![g; rows2.len()], obs_dim)
        },
    );
    let mut g_action = vec![0.0f32; n * a];
    for (rows, dx) in [(&rows1, &dx1), (&rows2, &dx2)] {
        for (&r, d) in rows.iter().zip(dx.chunks_exact(a)) {
            g_action[r * a..(r + 1) * a].copy_from_slice(d);
        }
    }
    let d_out = head.backward(&sample, eps, &g_action, alpha / n as f32);
    let (grads, _) = nets
        .actor
        .backward_on(&forward, d_out, true, false, side_by_side);
    ActorGrads {
        grads,
        actor_loss: loss,
        mean_log_pi: mean(&sample.log_pi),
    }
}
