//! A plain nalgebra implementation of APC's `act()` forward pass, the reference that
//! `apc bench act` and `apc bench compare` time burn's `act()` against.
//!
//! It copies the weights out of an [`Agent`]'s networks and evaluates, for one observation, what
//! [`Policy::act`] evaluates: every actor's latent (its tanh-squashed Gaussian policy), every
//! actor's `min(Q1, Q2)` of that latent, the arbitrator's `softmax(Q / eta)`, and the chosen
//! actor's flow `T(z; s)`. Matrix-vector products are nalgebra's `gemv` into buffers allocated
//! once, `tanh` is `f32::tanh`: no framework, no graph, no allocation per call. The crate's test
//! `nalgebra_reference_acts_like_the_burn_policy` checks that both give the same outputs.

use apc_rl::apc::{ActMode, Agent, argmax, sample_categorical, softmax};
use apc_rl::flow::Prior;
use apc_rl::nn::{Activation, Mlp, to_vec};
use apc_rl::sac::{Actor, TwinCritic};
use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::StandardNormal;
use std::cell::RefCell;

/// One affine layer: `y = W x + b` with `W` stored `[out, in]`.
struct Dense {
    w: DMatrix<f32>,
    b: DVector<f32>,
}

/// A fully connected network with one output buffer per layer.
struct NaMlp {
    layers: Vec<Dense>,
    activation: Activation,
    buffers: RefCell<Vec<DVector<f32>>>,
}

impl NaMlp {
    fn from_burn(mlp: &Mlp) -> Self {
        let layers: Vec<Dense> = mlp
            .layers
            .iter()
            .map(|l| {
                let [fan_in, fan_out] = l.weight.dims();
                // burn stores [in, out] row-major, which is [out, in] column-major.
                let w = DMatrix::from_column_slice(fan_out, fan_in, &to_vec(l.weight.val()));
                let b = l
                    .bias
                    .as_ref()
                    .map(|b| to_vec(b.val().unsqueeze_dim::<2>(0)))
                    .unwrap_or_else(|| vec![0.0; fan_out]);
                Dense {
                    w,
                    b: DVector::from_vec(b),
                }
            })
            .collect();
        let buffers = layers.iter().map(|l| DVector::zeros(l.b.len())).collect();
        Self {
            layers,
            activation: mlp.activation,
            buffers: RefCell::new(buffers),
        }
    }

    /// The network's output for `x`, written into (and returned as a copy of) the last buffer.
    fn forward(&self, x: &DVector<f32>) -> DVector<f32> {
        let mut buffers = self.buffers.borrow_mut();
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            let (done, rest) = buffers.split_at_mut(i);
            let input = if i == 0 { x } else { &done[i - 1] };
            let y = &mut rest[0];
            y.copy_from(&layer.b);
            y.gemv(1.0, &layer.w, input, 1.0);
            if i < last {
                match self.activation {
                    Activation::Tanh => y.apply(|v| *v = v.tanh()),
                    Activation::Relu => y.apply(|v| *v = v.max(0.0)),
                }
            }
        }
        buffers[last].clone()
    }
}

struct NaActor {
    net: NaMlp,
    act_dim: usize,
    bound: f32,
    log_std_min: f32,
    log_std_max: f32,
}

impl NaActor {
    fn from_burn(a: &Actor) -> Self {
        Self {
            net: NaMlp::from_burn(&a.net),
            act_dim: a.act_dim,
            bound: a.bound as f32,
            log_std_min: a.log_std_min as f32,
            log_std_max: a.log_std_max as f32,
        }
    }

    /// `bound * tanh(mu + sigma * eps)`, or `bound * tanh(mu)` without noise.
    fn latent(&self, obs: &DVector<f32>, eps: Option<&[f32]>) -> Vec<f32> {
        let out = self.net.forward(obs);
        (0..self.act_dim)
            .map(|j| {
                let mu = out[j];
                let u = match eps {
                    Some(eps) => {
                        let raw = out[self.act_dim + j];
                        let log_std = self.log_std_min
                            + 0.5 * (self.log_std_max - self.log_std_min) * (raw.tanh() + 1.0);
                        mu + log_std.exp() * eps[j]
                    }
                    None => mu,
                };
                self.bound * u.tanh()
            })
            .collect()
    }
}

struct NaCritic {
    q1: NaMlp,
    q2: NaMlp,
    input: RefCell<DVector<f32>>,
}

impl NaCritic {
    fn from_burn(c: &TwinCritic) -> Self {
        let q1 = NaMlp::from_burn(&c.q1);
        let width = q1.layers[0].w.ncols();
        Self {
            q1,
            q2: NaMlp::from_burn(&c.q2),
            input: RefCell::new(DVector::zeros(width)),
        }
    }

    fn min_q(&self, obs: &[f32], action: &[f32]) -> f32 {
        let mut x = self.input.borrow_mut();
        x.as_mut_slice()[..obs.len()].copy_from_slice(obs);
        x.as_mut_slice()[obs.len()..].copy_from_slice(action);
        self.q1.forward(&x)[0].min(self.q2.forward(&x)[0])
    }
}

struct NaCoupling {
    scale: NaMlp,
    shift: NaMlp,
    split: usize,
    clamp: f32,
    input: RefCell<DVector<f32>>,
}

/// `T(z; s)`: the couplings in order, dimensions reversed after each.
struct NaFlow {
    couplings: Vec<NaCoupling>,
}

impl NaFlow {
    fn from_prior(prior: &Prior) -> Option<Self> {
        let Prior::Flow(flow, _) = prior else {
            return None;
        };
        let couplings = flow
            .couplings
            .iter()
            // The separate conditioner only (the shipped configs'); a joint one has no copy here.
            .map(|c| {
                let scale = NaMlp::from_burn(c.scale.as_ref()?);
                let width = scale.layers[0].w.ncols();
                Some(NaCoupling {
                    scale,
                    shift: NaMlp::from_burn(c.shift.as_ref()?),
                    split: c.split,
                    clamp: c.scale_clamp as f32,
                    input: RefCell::new(DVector::zeros(width)),
                })
            })
            .collect::<Option<Vec<_>>>()?;
        Some(Self { couplings })
    }

    fn forward(&self, z: &[f32], s: &[f32]) -> Vec<f32> {
        let mut x = z.to_vec();
        for c in &self.couplings {
            let d = c.split;
            let (v, q) = {
                let mut h = c.input.borrow_mut();
                h.as_mut_slice()[..d].copy_from_slice(&x[..d]);
                h.as_mut_slice()[d..].copy_from_slice(s);
                (c.scale.forward(&h), c.shift.forward(&h))
            };
            for j in d..x.len() {
                let v = c.clamp * (v[j - d] / c.clamp).tanh();
                x[j] = x[j] * v.exp() + q[j - d];
            }
            x.reverse();
        }
        x
    }
}

/// The whole `act()` forward pass; see the module docs.
pub struct NaPolicy {
    actors: Vec<(NaActor, NaCritic, Option<NaFlow>)>,
    eta: f64,
    action_bound: f32,
    obs: RefCell<DVector<f32>>,
}

/// What [`NaPolicy::act`] decided.
#[derive(Clone, Debug, PartialEq)]
pub struct NaDecision {
    /// The action to execute.
    pub action: Vec<f32>,
    /// The chosen actor.
    pub chosen: usize,
    /// Every actor's `min(Q1, Q2)` of its latent.
    pub q_values: Vec<f64>,
    /// The chosen actor's latent.
    pub latent: Vec<f32>,
}

impl NaPolicy {
    /// Copies the weights of `agent`'s networks, as burn holds them (a learned selector is not
    /// supported: the arbitrator only).
    pub fn from_agent(agent: &Agent) -> Self {
        let policy = agent.policy();
        let actors = agent
            .actors
            .iter()
            .map(|a| {
                let (actor, critic) = a.sac.modules();
                (
                    NaActor::from_burn(&actor),
                    NaCritic::from_burn(&critic),
                    NaFlow::from_prior(&a.prior),
                )
            })
            .collect();
        Self {
            actors,
            eta: policy.eta,
            action_bound: policy.action_bound,
            obs: RefCell::new(DVector::zeros(policy.obs_dim)),
        }
    }

    /// Acts on one observation: sampled latents and actor in `Explore`, means and argmax
    /// otherwise (as [`Policy::act`] after the warm-up).
    pub fn act<R: Rng + ?Sized>(&self, obs: &[f32], mode: ActMode, rng: &mut R) -> NaDecision {
        self.obs.borrow_mut().copy_from_slice(obs);
        let s = self.obs.borrow();
        let deterministic = mode == ActMode::Deterministic;
        let mut latents = Vec::with_capacity(self.actors.len());
        let mut q_values = Vec::with_capacity(self.actors.len());
        for (actor, critic, _) in &self.actors {
            let eps: Option<Vec<f32>> = (!deterministic).then(|| {
                (0..actor.act_dim)
                    .map(|_| rng.sample::<f32, _>(StandardNormal))
                    .collect()
            });
            let z = actor.latent(&s, eps.as_deref());
            q_values.push(f64::from(critic.min_q(obs, &z)));
            latents.push(z);
        }
        let p = softmax(&q_values, self.eta);
        let chosen = if deterministic {
            argmax(&p)
        } else {
            sample_categorical(&p, rng)
        };
        let latent = latents.swap_remove(chosen);
        let mut action = match &self.actors[chosen].2 {
            Some(flow) => flow.forward(&latent, obs),
            None => latent.clone(),
        };
        let b = self.action_bound;
        action.iter_mut().for_each(|x| *x = x.clamp(-b, b));
        NaDecision {
            action,
            chosen,
            q_values,
            latent,
        }
    }
}
