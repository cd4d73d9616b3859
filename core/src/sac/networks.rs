//! The networks of one SAC learner: the tanh-squashed Gaussian actor and the twin critics.

use crate::nn::Mlp;
use burn::module::Module;
use burn::tensor::Tensor;

pub(super) const LOG_SQRT_2PI: f64 = 0.918_938_533_204_672_7;
/// Keeps `log(1 - tanh(u)^2)` finite where the squashed action reaches its bound.
pub(super) const SQUASH_EPS: f64 = 1e-6;

/// A tanh-squashed diagonal Gaussian policy: `a = bound * tanh(u)`, `u ~ N(mu(s), sigma(s)^2)`.
#[derive(Module, Debug)]
pub struct Actor {
    /// `obs -> [mu, raw log sigma]`, `2 * act_dim` outputs.
    pub net: Mlp,
    /// Action width.
    #[module(skip)]
    pub act_dim: usize,
    /// Actions lie in `[-bound, bound]`.
    #[module(skip)]
    pub bound: f64,
    /// Lower bound of log sigma.
    #[module(skip)]
    pub log_std_min: f64,
    /// Upper bound of log sigma.
    #[module(skip)]
    pub log_std_max: f64,
}

impl Actor {
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]`
    /// - returns `(mu, log_std)`, each `[batch, act_dim]`
    pub fn forward(&self, obs: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let out = self.net.forward(obs); // [batch, 2 * act]
        let [batch, _] = out.dims();
        let mean = out.clone().slice([0..batch, 0..self.act_dim]);
        let raw = out.slice([0..batch, self.act_dim..2 * self.act_dim]);
        // Squash log sigma smoothly into [min, max] (CleanRL's bounded log-std).
        let log_std = crate::nn::tanh(raw)
            .add_scalar(1.0)
            .mul_scalar(0.5 * (self.log_std_max - self.log_std_min))
            .add_scalar(self.log_std_min);
        (mean, log_std)
    }

    /// Reparameterised sample with the standard-normal noise `eps`.
    ///
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]`, `eps`: `[batch, act_dim]`
    /// - returns `(action [batch, act_dim], log_prob [batch, 1])`
    pub fn sample(&self, obs: Tensor<2>, eps: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let (mean, log_std) = self.forward(obs);
        let x_t = mean + log_std.clone().exp() * eps.clone(); // pre-squash sample u
        let y_t = crate::nn::tanh(x_t);
        // log N(u; mu, sigma) with (u - mu) / sigma = eps.
        let normal_log_prob = eps.powi_scalar(2).mul_scalar(-0.5) - log_std - LOG_SQRT_2PI;
        let log_prob = normal_log_prob - self.squash_log_det(y_t.clone());
        (y_t.mul_scalar(self.bound), log_prob.sum_dim(1))
    }

    /// The deterministic action `bound * tanh(mu(s))`.
    ///
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]` -> `[batch, act_dim]`
    pub fn mean_action(&self, obs: Tensor<2>) -> Tensor<2> {
        crate::nn::tanh(self.forward(obs).0).mul_scalar(self.bound)
    }

    /// `log pi(a | s)` of given actions (used by the imitation term). Actions on or beyond the
    /// bound are pulled inside it so the inverse tanh stays finite.
    ///
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]`, `action`: `[batch, act_dim]` -> `[batch, 1]`
    pub fn log_prob(&self, obs: Tensor<2>, action: Tensor<2>) -> Tensor<2> {
        let (mean, log_std) = self.forward(obs);
        let y = action
            .div_scalar(self.bound)
            .clamp(-1.0 + SQUASH_EPS, 1.0 - SQUASH_EPS);
        // atanh(y) = 0.5 * ln((1 + y) / (1 - y))
        let u = (y.clone().add_scalar(1.0) / y.clone().neg().add_scalar(1.0))
            .log()
            .mul_scalar(0.5);
        let z = (u - mean) / log_std.clone().exp();
        let normal_log_prob = z.powi_scalar(2).mul_scalar(-0.5) - log_std - LOG_SQRT_2PI;
        (normal_log_prob - self.squash_log_det(y)).sum_dim(1)
    }

    /// `log |d a / d u|` per dimension for `a = bound * tanh(u)`, given `y = tanh(u)`.
    fn squash_log_det(&self, y: Tensor<2>) -> Tensor<2> {
        y.powi_scalar(2)
            .neg()
            .add_scalar(1.0)
            .mul_scalar(self.bound)
            .add_scalar(SQUASH_EPS)
            .log()
    }
}

/// Two independent critics `Q1, Q2 : (s, a) -> R`.
#[derive(Module, Debug)]
pub struct TwinCritic {
    /// First critic.
    pub q1: Mlp,
    /// Second critic.
    pub q2: Mlp,
}

impl TwinCritic {
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]`, `action`: `[batch, act_dim]`
    /// - returns `(Q1, Q2)`, each `[batch, 1]`
    pub fn forward(&self, obs: Tensor<2>, action: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let x = Tensor::cat(vec![obs, action], 1); // [batch, obs + act]
        (self.q1.forward(x.clone()), self.q2.forward(x))
    }

    /// `min(Q1, Q2)`.
    ///
    /// # Shapes
    /// - returns `[batch, 1]`
    pub fn min_q(&self, obs: Tensor<2>, action: Tensor<2>) -> Tensor<2> {
        let (q1, q2) = self.forward(obs, action);
        q1.min_pair(q2)
    }

    /// Polyak step of a target towards `online`.
    pub fn soft_update(self, online: &TwinCritic, tau: f64) -> TwinCritic {
        TwinCritic {
            q1: self.q1.soft_update(&online.q1, tau),
            q2: self.q2.soft_update(&online.q2, tau),
        }
    }
}
