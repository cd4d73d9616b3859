//! Behaviour priors: the state-conditional RealNVP normalizing flow `T(z; s) -> a` and the
//! identity flow of the prior-free actor, behind one [`Prior`] interface.
//!
//! A prior is fitted once on demonstrations (see [`fit`]) and frozen: online, a latent `z` from
//! a latent policy becomes the action `T(z; s)`, and reward sharing maps any executed action back
//! with the inverse `T~(a; s)`.

mod fit;
pub mod infer;
mod realnvp;
pub mod store;

pub use fit::{
    CONVERGED_NATS, DemoSet, EpochStats, FitError, FitReport, fit, heldout_len, planned_epochs,
};
pub use realnvp::{Coupling, RealNvp};

/// How a coupling computes its log-scale and shift from `(x[:d], s)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Conditioner {
    /// Two nets, `v` and `q`, each with `flow.hidden`; `v = c tanh(raw / c)` with
    /// `c = flow.scale_clamp`; their last layers start at zero, so an untrained flow is the
    /// identity (the paper's App. B: one hidden layer of 256 each).
    #[default]
    Separate,
    /// One net with `flow.hidden` giving `(raw, t)`; `v = w * tanh(raw)` with a learnable
    /// per-dimension scale `w` starting at 1, every layer PyTorch's default initialisation: the
    /// conditioner of the authors' code (two hidden layers of 256), which made the paper's plots.
    Joint,
}

use burn::module::Module;

use rand::Rng;
use serde::{Deserialize, Serialize};

/// Architecture and fitting hyper-parameters of a flow prior (the paper's App. B, Tab. 2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlowConfig {
    /// Number of affine coupling layers (a flip follows each).
    pub couplings: usize,
    /// Separate scale and shift nets, or the authors' joint conditioner.
    pub conditioner: Conditioner,
    /// Hidden widths of each coupling's conditioner net(s).
    pub hidden: Vec<usize>,
    /// Hidden activation of those nets.
    pub activation: crate::nn::Activation,
    /// Variance of the isotropic Gaussian base distribution.
    pub base_variance: f64,
    /// Separate conditioner: log-scales are soft-clamped to `[-scale_clamp, scale_clamp]` (keeps
    /// `exp` finite; the joint conditioner bounds them by `w * tanh`).
    pub scale_clamp: f64,
    /// Adam learning rate.
    pub lr: f64,
    /// Minibatch size.
    pub batch_size: usize,
    /// Passes over the training split (at least; see `min_steps`).
    pub epochs: usize,
    /// At least this many optimiser steps: a small demonstration set gets more epochs, since
    /// 100 passes over 4,000 pairs (6,000 steps) leave a multimodal prior unimodal.
    pub min_steps: usize,
    /// Adam's L2 weight decay (PyTorch's `weight_decay`).
    pub weight_decay: f64,
    /// Global gradient-norm clip.
    pub grad_clip: f64,
    /// Weight of the inverse-consistency penalty.
    pub lambda_ic: f64,
    /// Weight of the forward-smoothness penalty.
    pub lambda_fs: f64,
    /// Standard deviation of the penalties' perturbations.
    pub noise_std: f64,
    /// Fraction of the demonstrations held out to report NLL on.
    pub holdout_fraction: f64,
    /// Stop after this many epochs without a better held-out NLL (`null`: never stop early).
    pub patience: Option<usize>,
}

impl Default for FlowConfig {
    fn default() -> Self {
        Self {
            couplings: 10,
            conditioner: Conditioner::Separate,
            hidden: vec![256],
            activation: crate::nn::Activation::Relu,
            base_variance: 0.2,
            scale_clamp: 5.0,
            lr: 1e-4,
            batch_size: 64,
            epochs: 100,
            min_steps: 20_000,
            weight_decay: 0.0,
            grad_clip: 1.0,
            lambda_ic: 1e-3,
            lambda_fs: 1e-3,
            noise_std: 0.01,
            holdout_fraction: 0.1,
            patience: None,
        }
    }
}

/// The flow of one actor.
#[derive(Clone, Debug)]
pub enum Prior {
    /// `T(z; s) = z`: the prior-free actor acts in action space.
    Identity {
        /// Action width.
        dim: usize,
    },
    /// A fitted conditional RealNVP (held without autodiff: priors are frozen online) and its
    /// acting copy (one state at a time, [`infer`]).
    Flow(Box<RealNvp>, std::sync::Arc<infer::FlowNets>),
}

impl Prior {
    /// A frozen prior from a fitted flow.
    pub fn from_flow(flow: RealNvp) -> Self {
        let flow = flow.valid();
        let nets = std::sync::Arc::new(infer::FlowNets::new(&flow));
        Prior::Flow(Box::new(flow), nets)
    }

    /// Whether `other` is this very prior (the same acting copy, not merely equal weights).
    pub fn is_same(&self, other: &Prior) -> bool {
        match (self, other) {
            (Prior::Identity { dim: a }, Prior::Identity { dim: b }) => a == b,
            (Prior::Flow(_, a), Prior::Flow(_, b)) => std::sync::Arc::ptr_eq(a, b),
            _ => false,
        }
    }

    /// Reads the acting copy's weights through the caches ([`infer::FlowNets::touch`]; the
    /// identity has none).
    pub fn touch(&self, go_on: &mut dyn FnMut() -> bool) -> bool {
        match self {
            Prior::Identity { .. } => true,
            Prior::Flow(_, nets) => nets.touch(go_on),
        }
    }

    /// Whether this is the identity.
    pub fn is_identity(&self) -> bool {
        matches!(self, Prior::Identity { .. })
    }

    /// Action (and latent) width.
    pub fn dim(&self) -> usize {
        match self {
            Prior::Identity { dim } => *dim,
            Prior::Flow(f, _) => f.act_dim(),
        }
    }

    /// `T(z; s)` and `log |det dT/dz|` for one state.
    pub fn forward(&self, z: &[f32], s: &[f32]) -> (Vec<f32>, f32) {
        match self {
            Prior::Identity { .. } => (z.to_vec(), 0.0),
            Prior::Flow(_, nets) => nets.forward(z, s),
        }
    }

    /// `T~(a; s)` and `log |det dT~/da|` for one state.
    pub fn inverse(&self, a: &[f32], s: &[f32]) -> (Vec<f32>, f32) {
        match self {
            Prior::Identity { .. } => (a.to_vec(), 0.0),
            Prior::Flow(_, nets) => nets.inverse(a, s),
        }
    }

    /// A latent drawn from the base distribution (the warm-up's random latent). For the identity
    /// prior, uniform in `[-bound, bound]` (a random action, as SAC's warm-up draws it); for a
    /// flow, `N(0, base_variance I)` clipped to `[-bound, bound]`.
    pub fn sample_base<R: Rng + ?Sized>(&self, bound: f32, rng: &mut R) -> Vec<f32> {
        match self {
            Prior::Identity { dim } => (0..*dim)
                .map(|_| rng.random_range(-bound..=bound))
                .collect(),
            Prior::Flow(f, _) => {
                let std = f.base_variance().sqrt() as f32;
                crate::rng::normal_vec(rng, f.act_dim())
                    .into_iter()
                    .map(|x| (x * std).clamp(-bound, bound))
                    .collect()
            }
        }
    }
}
