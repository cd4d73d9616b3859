//! Single-observation inference for acting and for reward sharing: the networks' weights copied
//! out of burn once and evaluated with plain loops.
//!
//! Acting evaluates, for one observation, every actor's policy and critics and one flow, and
//! reward sharing evaluates every prior's inverse flow once per step. At batch size 1 a dense
//! layer is a matrix-vector product whose cost is reading the weights; burn runs it through its
//! general tensor path (shape checks, dispatch, a GEMM kernel tuned for larger matrices), which
//! measured about twice the time of a plain loop here (`apc bench act`, docs/PERFORMANCE.md). No
//! maintained crate offers small-MLP inference with burn's weight layout, so this module is
//! written by hand:
//!
//! - weights stay in burn's `[in, out]` row-major layout; `y = b + sum_i x_i W[i, :]` walks them
//!   once, row by row (contiguous, vectorised by the compiler), and skips rows whose input is 0
//!   (half of a ReLU layer's);
//! - `tanh` is [`tanh_approx`], the same approximation the flex backend trains with.
//!
//! The nets are built from burn modules and checked against them in the tests below; the frozen
//! priors build theirs once, a SAC learner after each update when it is next asked to act.

use crate::flow::RealNvp;
use crate::nn::fast_tanh::tanh_approx;
use crate::nn::{Activation, Mlp, to_vec};
use crate::sac::{Actor, TwinCritic};

/// One affine layer, weights `[fan_in, fan_out]` row-major.
#[derive(Clone, Debug)]
struct Layer {
    w: Vec<f32>,
    b: Vec<f32>,
}

impl Layer {
    /// `out = b + x W`.
    fn apply(&self, x: &[f32], out: &mut Vec<f32>) {
        out.clear();
        out.extend_from_slice(&self.b);
        for (&xi, row) in x.iter().zip(self.w.chunks_exact(self.b.len())) {
            if xi == 0.0 {
                continue;
            }
            for (o, &wv) in out.iter_mut().zip(row) {
                *o += xi * wv;
            }
        }
    }
}

/// A fully connected network (see [`Mlp`]).
#[derive(Clone, Debug)]
pub struct Net {
    layers: Vec<Layer>,
    activation: Activation,
}

impl Net {
    /// Copies `mlp`'s weights.
    pub fn from_mlp(mlp: &Mlp) -> Self {
        let layers = mlp
            .layers
            .iter()
            .map(|l| {
                let fan_out = l.weight.dims()[1];
                Layer {
                    w: to_vec(l.weight.val()),
                    b: l.bias.as_ref().map_or_else(
                        || vec![0.0; fan_out],
                        |b| to_vec(b.val().unsqueeze_dim::<2>(0)),
                    ),
                }
            })
            .collect();
        Self {
            layers,
            activation: mlp.activation,
        }
    }

    /// The network's output for one input row (callers check its width: the agent validates
    /// observations before acting).
    pub fn forward(&self, x: &[f32]) -> Vec<f32> {
        debug_assert_eq!(
            self.layers
                .first()
                .map_or(x.len(), |l| l.w.len() / l.b.len().max(1)),
            x.len(),
            "input width"
        );
        let mut h = x.to_vec();
        let mut next = Vec::new();
        let last = self.layers.len().saturating_sub(1);
        for (i, layer) in self.layers.iter().enumerate() {
            layer.apply(&h, &mut next);
            if i < last {
                match self.activation {
                    Activation::Tanh => next.iter_mut().for_each(|v| *v = tanh_approx(*v)),
                    Activation::Relu => next.iter_mut().for_each(|v| *v = v.max(0.0)),
                }
            }
            std::mem::swap(&mut h, &mut next);
        }
        h
    }
}

/// A SAC learner's acting networks: policy and twin critics.
#[derive(Clone, Debug)]
pub struct SacNets {
    actor: Net,
    q1: Net,
    q2: Net,
    act_dim: usize,
    bound: f32,
    log_std_min: f32,
    log_std_max: f32,
}

impl SacNets {
    /// Copies the weights of `actor` and `critic`.
    pub fn new(actor: &Actor, critic: &TwinCritic) -> Self {
        Self {
            actor: Net::from_mlp(&actor.net),
            q1: Net::from_mlp(&critic.q1),
            q2: Net::from_mlp(&critic.q2),
            act_dim: actor.act_dim,
            bound: actor.bound as f32,
            log_std_min: actor.log_std_min as f32,
            log_std_max: actor.log_std_max as f32,
        }
    }

    /// `bound * tanh(mu(s) + sigma(s) * eps)`, or `bound * tanh(mu(s))` without `eps`
    /// ([`Actor::sample`] / [`Actor::mean_action`] for one row).
    pub fn action(&self, obs: &[f32], eps: Option<&[f32]>) -> Vec<f32> {
        let out = self.actor.forward(obs);
        let (mean, raw) = out.split_at(self.act_dim);
        let half_range = 0.5 * (self.log_std_max - self.log_std_min);
        (0..self.act_dim)
            .map(|j| {
                let u = match eps {
                    Some(eps) => {
                        let log_std = (raw[j].tanh() + 1.0) * half_range + self.log_std_min;
                        mean[j] + log_std.exp() * eps[j]
                    }
                    None => mean[j],
                };
                u.tanh() * self.bound
            })
            .collect()
    }

    /// `min(Q1, Q2)(s, a)`.
    pub fn min_q(&self, obs: &[f32], action: &[f32]) -> f32 {
        let mut x = Vec::with_capacity(obs.len() + action.len());
        x.extend_from_slice(obs);
        x.extend_from_slice(action);
        self.q1.forward(&x)[0].min(self.q2.forward(&x)[0])
    }
}

/// A coupling's conditioner (see `flow::Conditioner`).
#[derive(Clone, Debug)]
enum ConditionerNets {
    /// `v = c tanh(scale(h) / c)`, `q = shift(h)`.
    Separate { scale: Net, shift: Net, clamp: f32 },
    /// `(raw, q) = net(h)`, `v = rescale * tanh(raw)`.
    Joint { net: Net, rescale: Vec<f32> },
}

/// One affine coupling (see `flow::realnvp::Coupling`).
#[derive(Clone, Debug)]
struct CouplingNets {
    conditioner: ConditionerNets,
    split: usize,
}

impl CouplingNets {
    /// Bounded log-scale and shift given the pass-through part and the state.
    fn scale_shift(&self, x1: &[f32], s: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let mut h = Vec::with_capacity(x1.len() + s.len());
        h.extend_from_slice(x1);
        h.extend_from_slice(s);
        match &self.conditioner {
            ConditionerNets::Separate {
                scale,
                shift,
                clamp,
            } => {
                let v = scale
                    .forward(&h)
                    .into_iter()
                    .map(|r| (r / clamp).tanh() * clamp)
                    .collect();
                (v, shift.forward(&h))
            }
            ConditionerNets::Joint { net, rescale } => {
                let mut out = net.forward(&h);
                let q = out.split_off(rescale.len());
                let v = out.iter().zip(rescale).map(|(r, w)| w * r.tanh()).collect();
                (v, q)
            }
        }
    }
}

/// A frozen state-conditional RealNVP: `T(z; s)` and `T~(a; s)` for one state.
#[derive(Clone, Debug)]
pub struct FlowNets {
    couplings: Vec<CouplingNets>,
}

impl FlowNets {
    /// Copies `flow`'s weights.
    pub fn new(flow: &RealNvp) -> Self {
        let couplings = flow
            .couplings
            .iter()
            .map(|c| CouplingNets {
                conditioner: match (&c.net, &c.rescale, &c.scale, &c.shift) {
                    (Some(net), Some(w), _, _) => ConditionerNets::Joint {
                        net: Net::from_mlp(net),
                        rescale: to_vec(w.val().unsqueeze_dim::<2>(0)),
                    },
                    (_, _, Some(scale), Some(shift)) => ConditionerNets::Separate {
                        scale: Net::from_mlp(scale),
                        shift: Net::from_mlp(shift),
                        clamp: c.scale_clamp as f32,
                    },
                    _ => unreachable!("a coupling is built with one of the two conditioners"),
                },
                split: c.split,
            })
            .collect();
        Self { couplings }
    }

    /// `T(z; s)` and `log |det dT/dz|`: couplings in order, dimensions reversed after each.
    pub fn forward(&self, z: &[f32], s: &[f32]) -> (Vec<f32>, f32) {
        let mut x = z.to_vec();
        let mut logdet = 0.0;
        for c in &self.couplings {
            let (v, q) = c.scale_shift(&x[..c.split], s);
            for ((xj, vj), qj) in x[c.split..].iter_mut().zip(&v).zip(&q) {
                *xj = *xj * vj.exp() + qj;
            }
            logdet += v.iter().sum::<f32>();
            x.reverse();
        }
        (x, logdet)
    }

    /// `T~(a; s)` and `log |det dT~/da|`: couplings in reverse order, each undone.
    pub fn inverse(&self, a: &[f32], s: &[f32]) -> (Vec<f32>, f32) {
        let mut y = a.to_vec();
        let mut logdet = 0.0;
        for c in self.couplings.iter().rev() {
            y.reverse();
            let (v, q) = c.scale_shift(&y[..c.split], s);
            for ((yj, vj), qj) in y[c.split..].iter_mut().zip(&v).zip(&q) {
                *yj = (*yj - qj) * (-vj).exp();
            }
            logdet -= v.iter().sum::<f32>();
        }
        (y, logdet)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::test_device;
    use crate::flow::{Conditioner, FlowConfig};
    use crate::nn::from_rows;
    use crate::rng::{normal_vec, stream};
    use crate::sac::{Sac, SacConfig};

    fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() <= tol * (1.0 + y.abs()), "{what}: {x} vs {y}");
        }
    }

    #[test]
    fn sac_nets_give_the_burn_networks_outputs() {
        let device = test_device();
        let config = SacConfig {
            actor_hidden: vec![64, 32],
            critic_hidden: vec![64, 32],
            ..SacConfig::default()
        };
        let (obs, act) = (11, 4);
        let sac = Sac::new(config, obs, act, 0.8, &device, &mut stream(1, "t"));
        let policy = sac.policy();
        let nets = SacNets::new(policy.actor(), policy.critic());
        let mut rng = stream(2, "t");
        for _ in 0..20 {
            let s: Vec<f32> = normal_vec(&mut rng, obs).iter().map(|x| 3.0 * x).collect();
            let eps = normal_vec(&mut rng, act);
            let burn_s = from_rows(s.clone(), 1, obs, &device);
            let burn_mean = to_vec(policy.actor().mean_action(burn_s.clone()));
            let burn_sample = to_vec(
                policy
                    .actor()
                    .sample(burn_s.clone(), from_rows(eps.clone(), 1, act, &device))
                    .0,
            );
            close(&nets.action(&s, None), &burn_mean, 1e-5, "mean action");
            close(&nets.action(&s, Some(&eps)), &burn_sample, 1e-5, "sample");
            let a = nets.action(&s, Some(&eps));
            let burn_q = to_vec(
                policy
                    .critic()
                    .min_q(burn_s, from_rows(a.clone(), 1, act, &device)),
            );
            close(&[nets.min_q(&s, &a)], &burn_q, 1e-5, "min Q");
        }
    }

    #[test]
    fn flow_nets_give_the_burn_flow_both_ways() {
        for conditioner in [Conditioner::Separate, Conditioner::Joint] {
            flow_nets_match(conditioner);
        }
    }

    fn flow_nets_match(conditioner: Conditioner) {
        let device = test_device();
        let config = FlowConfig {
            couplings: 6,
            hidden: vec![32, 16],
            conditioner,
            ..FlowConfig::default()
        };
        let (obs, act) = (5, 9);
        let flow = RealNvp::new_random(&config, obs, act, &device, &mut stream(3, "t"));
        let nets = FlowNets::new(&flow);
        let mut rng = stream(4, "t");
        for _ in 0..20 {
            let s = normal_vec(&mut rng, obs);
            let z: Vec<f32> = normal_vec(&mut rng, act).iter().map(|x| 0.5 * x).collect();
            let (a, ld) = nets.forward(&z, &s);
            let (burn_a, burn_ld) = flow.forward(
                from_rows(z.clone(), 1, act, &device),
                from_rows(s.clone(), 1, obs, &device),
            );
            close(&a, &to_vec(burn_a), 1e-4, "T(z; s)");
            close(&[ld], &to_vec(burn_ld), 1e-4, "log det T");
            let (z_back, ld_inv) = nets.inverse(&a, &s);
            let (burn_z, burn_ld_inv) = flow.inverse(
                from_rows(a.clone(), 1, act, &device),
                from_rows(s.clone(), 1, obs, &device),
            );
            close(&z_back, &to_vec(burn_z), 1e-4, "T~(a; s)");
            close(&[ld_inv], &to_vec(burn_ld_inv), 1e-4, "log det T~");
            close(&z_back, &z, 1e-4, "T~(T(z)) = z");
        }
    }
}
