//! Selectors: the learning-free arbitrator's `softmax(Q / eta)` and, for the ablation, a learned
//! selector — a discrete SAC (Christodoulou, 2019) whose action is the actor index.

use crate::nn::{Activation, Mlp, MlpConfig, adam, from_rows, to_vec};
use crate::replay::Batch;
use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, activation};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// `p_l = exp(Q_l / eta) / sum_i exp(Q_i / eta)`, computed stably (shifted by the maximum) so
/// that extreme values neither overflow nor produce NaN. Non-finite `Q_l` get probability 0;
/// if none is finite the distribution is uniform.
pub fn softmax(q: &[f64], eta: f64) -> Vec<f64> {
    let max = q
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return vec![1.0 / q.len().max(1) as f64; q.len()];
    }
    let w: Vec<f64> = q
        .iter()
        .map(|&x| {
            if x.is_finite() {
                ((x - max) / eta).exp()
            } else {
                0.0
            }
        })
        .collect();
    let z: f64 = w.iter().sum();
    w.into_iter().map(|x| x / z).collect()
}

/// Settings of the learned selector. Left out (`null`), the learning rate, entropy
/// coefficient, discount and Polyak coefficient are the task's SAC settings (`sac.policy_lr`,
/// `sac.alpha`, `sac.gamma`, `sac.tau`), so the selector plans over the same horizon as the
/// actors it chooses between.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SelectorConfig {
    /// Hidden widths of its policy and critics.
    pub hidden: Vec<usize>,
    /// Adam learning rate (policy and critics); `None`: `sac.policy_lr`.
    pub lr: Option<f64>,
    /// Entropy coefficient; `None`: `sac.alpha`.
    pub alpha: Option<f64>,
    /// Discount factor; `None`: `sac.gamma`.
    pub gamma: Option<f64>,
    /// Polyak coefficient of its target critics; `None`: `sac.tau`.
    pub tau: Option<f64>,
}

impl Default for SelectorConfig {
    fn default() -> Self {
        Self {
            hidden: vec![256, 256],
            lr: None,
            alpha: None,
            gamma: None,
            tau: None,
        }
    }
}

/// [`SelectorConfig`] with every value given.
#[derive(Clone, Debug, PartialEq)]
pub struct SelectorSettings {
    /// Hidden widths.
    pub hidden: Vec<usize>,
    /// Adam learning rate.
    pub lr: f64,
    /// Entropy coefficient.
    pub alpha: f64,
    /// Discount factor.
    pub gamma: f64,
    /// Polyak coefficient.
    pub tau: f64,
}

impl SelectorConfig {
    /// The settings, the task's SAC values filling what is left out.
    pub fn resolve(&self, sac: &crate::sac::SacConfig) -> SelectorSettings {
        SelectorSettings {
            hidden: self.hidden.clone(),
            lr: self.lr.unwrap_or(sac.policy_lr),
            alpha: self.alpha.unwrap_or(sac.alpha),
            gamma: self.gamma.unwrap_or(sac.gamma),
            tau: self.tau.unwrap_or(sac.tau),
        }
    }
}

#[derive(Module, Debug)]
pub(crate) struct SelectorNets {
    q1: Mlp,
    q2: Mlp,
}

/// The learned selector's policy without gradients: what acting needs.
#[derive(Clone, Debug)]
pub struct SelectorPolicy {
    net: Mlp,
    obs_dim: usize,
    device: Device,
}

impl SelectorPolicy {
    /// Selection probabilities for one observation.
    pub fn probabilities(&self, obs: &[f32]) -> Vec<f64> {
        let logits = self
            .net
            .forward(from_rows(obs.to_vec(), 1, self.obs_dim, &self.device));
        to_vec(activation::softmax(logits, 1))
            .into_iter()
            .map(f64::from)
            .collect()
    }
}

/// A discrete SAC over the choice of actor.
pub struct LearnedSelector {
    pub(crate) config: SelectorSettings,
    obs_dim: usize,
    choices: usize,
    device: Device,
    pub(crate) policy: Mlp,
    pub(crate) critics: SelectorNets,
    pub(crate) targets: SelectorNets,
    pub(crate) policy_optim: ModuleOptimizer,
    pub(crate) critic_optim: ModuleOptimizer,
}

impl std::fmt::Debug for LearnedSelector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LearnedSelector")
            .field("choices", &self.choices)
            .finish()
    }
}

impl LearnedSelector {
    /// A new selector over `choices` actors.
    pub fn new<R: Rng + ?Sized>(
        config: SelectorSettings,
        obs_dim: usize,
        choices: usize,
        device: &Device,
        rng: &mut R,
    ) -> Self {
        let device = device.clone().autodiff();
        let net = MlpConfig::new(obs_dim, config.hidden.clone(), choices, Activation::Tanh);
        let policy = net.init(&device, rng);
        let critics = SelectorNets {
            q1: net.init(&device, rng),
            q2: net.init(&device, rng),
        };
        let targets = critics.valid();
        Self {
            config,
            obs_dim,
            choices,
            device,
            policy,
            critics,
            targets,
            policy_optim: adam().init(),
            critic_optim: adam().init(),
        }
    }

    /// The policy network frozen for acting.
    pub fn policy(&self) -> SelectorPolicy {
        SelectorPolicy {
            net: self.policy.valid(),
            obs_dim: self.obs_dim,
            device: self.device.clone().inner(),
        }
    }

    /// Selection probabilities for one observation.
    pub fn probabilities(&self, obs: &[f32]) -> Vec<f64> {
        self.policy().probabilities(obs)
    }

    /// One discrete-SAC update on a batch whose `action` column holds the chosen index.
    pub fn update(&mut self, batch: &Batch) -> f32 {
        let n = batch.len;
        let k = self.choices;
        let device = self.device.clone();
        let plain = device.clone().inner();
        let alpha = self.config.alpha;

        // Target: r + gamma (1 - d) sum_a' p(a'|s') (min Q_t(s', a') - alpha log p(a'|s')).
        let next_obs = from_rows(batch.next_obs.clone(), n, self.obs_dim, &plain);
        let logits = self.policy.valid().forward(next_obs.clone());
        let p_next = activation::softmax(logits.clone(), 1);
        let logp_next = activation::log_softmax(logits, 1);
        let q_next = self
            .targets
            .q1
            .forward(next_obs.clone())
            .min_pair(self.targets.q2.forward(next_obs));
        let v_next = (p_next * (q_next - logp_next.mul_scalar(alpha))).sum_dim(1); // [n, 1]
        let not_done: Vec<f32> = batch
            .terminated
            .iter()
            .map(|&t| if t { 0.0 } else { 1.0 })
            .collect();
        let y = from_rows(batch.reward.clone(), n, 1, &plain)
            + from_rows(not_done, n, 1, &plain) * v_next.mul_scalar(self.config.gamma);

        let mut one_hot = vec![0.0f32; n * k];
        for (r, &a) in batch.action.iter().enumerate() {
            one_hot[r * k + (a as usize).min(k - 1)] = 1.0;
        }
        let one_hot = from_rows(one_hot, n, k, &device);
        let obs = from_rows(batch.obs.clone(), n, self.obs_dim, &device);
        let q1 = (self.critics.q1.forward(obs.clone()) * one_hot.clone()).sum_dim(1);
        let q2 = (self.critics.q2.forward(obs.clone()) * one_hot).sum_dim(1);
        let loss = (q1 - y.clone()).powi_scalar(2).mean() + (q2 - y).powi_scalar(2).mean();
        let loss_value = to_vec(loss.clone().detach().unsqueeze::<2>())[0];
        let grads = GradientsParams::from_grads(loss.backward(), &self.critics);
        self.critics = self
            .critic_optim
            .step(self.config.lr, self.critics.clone(), grads);

        // Policy: E_s sum_a p(a|s) (alpha log p(a|s) - min Q(s, a)).
        let critics = self.critics.valid();
        let q = critics
            .q1
            .forward(obs.clone().inner())
            .min_pair(critics.q2.forward(obs.clone().inner()));
        let logits = self.policy.forward(obs);
        let p = activation::softmax(logits.clone(), 1);
        let logp = activation::log_softmax(logits, 1);
        let policy_loss = (p * (logp.mul_scalar(alpha) - q)).sum_dim(1).mean();
        let grads = GradientsParams::from_grads(policy_loss.backward(), &self.policy);
        self.policy = self
            .policy_optim
            .step(self.config.lr, self.policy.clone(), grads);

        self.targets = SelectorNets {
            q1: self
                .targets
                .q1
                .clone()
                .soft_update(&self.critics.q1, self.config.tau),
            q2: self
                .targets
                .q2
                .clone()
                .soft_update(&self.critics.q2, self.config.tau),
        };
        loss_value
    }
}
