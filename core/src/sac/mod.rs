//! One Soft Actor-Critic learner (Haarnoja et al., 2018), written to read like the paper and
//! CleanRL's `sac_continuous_action.py`: a tanh-squashed Gaussian actor, twin critics with Polyak
//! targets, a fixed or auto-tuned entropy coefficient, and an optional imitation term (IL, or
//! Q-filtered IL after Nair et al., 2018) fed from a demonstration set.
//!
//! APC runs n + 1 of these, one per actor; the actions a learner sees are its own *latent*
//! actions (for the prior-free actor, the real actions). Bootstrapping stops on termination
//! only: a truncated episode still bootstraps from its last observation.

mod fused;
pub mod infer;
mod networks;
mod own;
pub mod products;
mod shared;

pub use crate::nn::Precision;
pub use networks::{Actor, TwinCritic};
pub use shared::ToAction;

use crate::nn::amx;
use crate::nn::dense::DenseNet;
use crate::nn::fast_tanh::is_flex;
use crate::nn::train::to_mlp;
use crate::nn::{Activation, MlpConfig, from_rows, to_vec};
use crate::replay::Batch;
use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use infer::SacNets;
use own::{ActorNets, CriticNets, Head, OwnCritics};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Hyper-parameters of one SAC learner (the paper's App. B, Tab. 1; PointMaze values by default).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Discount factor gamma.
    pub gamma: f64,
    /// Polyak coefficient tau of the target critics.
    pub tau: f64,
    /// Entropy coefficient alpha (the initial value when `autotune_alpha` is on).
    pub alpha: f64,
    /// Learn alpha towards `target_entropy` instead of keeping it fixed.
    pub autotune_alpha: bool,
    /// Target entropy for auto-tuning; `null` means `-action_dim`.
    pub target_entropy: Option<f64>,
    /// Minibatch size of every update.
    pub batch_size: usize,
    /// Adam learning rate of the actor (policy).
    pub policy_lr: f64,
    /// Adam learning rate of the critics (and of alpha).
    pub q_lr: f64,
    /// Hidden widths of the actor.
    pub actor_hidden: Vec<usize>,
    /// Hidden widths of each critic.
    pub critic_hidden: Vec<usize>,
    /// Hidden activation of actor and critics.
    pub activation: Activation,
    /// Lower bound of the actor's log standard deviation.
    pub log_std_min: f64,
    /// Upper bound of the actor's log standard deviation.
    pub log_std_max: f64,
    /// How an update computes its gradients.
    pub engine: UpdateEngine,
    /// The element type of the hand-written update's large matrix products' operands.
    pub precision: Precision,
    /// The element type of the acting copy's weights ([`SacPolicy`]: the policy and the twin
    /// critics that the arbitrator reads, for one observation; sums in f32 either way).
    pub act_precision: Precision,
}

/// How a SAC update computes its gradients ([`SacConfig::engine`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum UpdateEngine {
    /// The hand-written forward and backward passes (`sac::fused`, `nn::dense`) on the flex
    /// backend when no imitation term is in the loss; burn's autodiff otherwise. The same
    /// gradients (tested), an update in 0.75-0.85 of the time here (docs/PERFORMANCE.md).
    #[default]
    Auto,
    /// burn's autodiff always: the reference the hand-written passes are tested against.
    Autodiff,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            gamma: 0.99,
            tau: 0.01,
            alpha: 0.1,
            autotune_alpha: false,
            target_entropy: None,
            batch_size: 256,
            policy_lr: 3e-4,
            q_lr: 1e-3,
            actor_hidden: vec![512, 256],
            critic_hidden: vec![512, 256],
            activation: Activation::Tanh,
            log_std_min: -5.0,
            log_std_max: 2.0,
            engine: UpdateEngine::Auto,
            precision: Precision::F32,
            act_precision: Precision::F32,
        }
    }
}

/// What the critics' half of an update hands to the actor's half ([`Sac::update_critics`]).
#[derive(Clone, Debug)]
pub struct CriticsDone {
    /// The batch's observations, `[len, obs_dim]`.
    obs: Vec<f32>,
    /// The actor loss's reparameterisation noise, `[len, act_dim]`.
    eps_pi: Vec<f32>,
    len: usize,
    q_loss: f32,
    mean_q: f32,
}

/// The imitation term added to the actor loss (the IL and QFilter baselines).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ImitationMode {
    /// No imitation term.
    #[default]
    None,
    /// `- weight * log pi(a_demo | s_demo)` on every demonstration in the batch.
    Il,
    /// The same, only where `Q(s_demo, a_demo) > Q(s_demo, pi(s_demo))`.
    QFilter,
}

/// A demonstration minibatch in the learner's action space.
#[derive(Clone, Debug)]
pub struct DemoBatch {
    /// Row-major `[batch, obs_dim]`.
    pub obs: Vec<f32>,
    /// Row-major `[batch, act_dim]`.
    pub actions: Vec<f32>,
    /// Number of rows.
    pub len: usize,
}

/// The imitation term's settings for one update.
#[derive(Clone, Debug)]
pub struct Imitation {
    /// Which term.
    pub mode: ImitationMode,
    /// Its weight in the actor loss.
    pub weight: f64,
    /// The demonstrations to imitate in this update.
    pub batch: DemoBatch,
}

/// What one update measured.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateStats {
    /// Sum of the two critics' mean squared TD errors.
    pub q_loss: f32,
    /// The actor loss, imitation term included.
    pub actor_loss: f32,
    /// The entropy coefficient after the update.
    pub alpha: f32,
    /// Mean of `min(Q1, Q2)` on the batch.
    pub mean_q: f32,
    /// Mean log-probability of the actor's fresh actions.
    pub mean_log_pi: f32,
    /// Fraction of the demonstrations the imitation term used (1 for IL, the filter's pass rate
    /// for QFilter, 0 without imitation).
    pub imitation_fraction: f32,
}

/// Adam on the single scalar `log alpha`; kept by hand because it is one number.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ScalarAdam {
    /// First moment.
    pub m: f64,
    /// Second moment.
    pub v: f64,
    /// Steps taken.
    pub t: u64,
}

impl ScalarAdam {
    fn step(&mut self, param: f64, grad: f64, lr: f64) -> f64 {
        let (b1, b2, eps) = (0.9, 0.999, 1e-8);
        self.t += 1;
        self.m = b1 * self.m + (1.0 - b1) * grad;
        self.v = b2 * self.v + (1.0 - b2) * grad * grad;
        let m_hat = self.m / (1.0 - b1.powi(self.t as i32));
        let v_hat = self.v / (1.0 - b2.powi(self.t as i32));
        param - lr * m_hat / (v_hat.sqrt() + eps)
    }
}

/// A learner's actor and critics without gradients or optimisers: what acting needs, and what a
/// control thread holds while the learner keeps training its own copy.
#[derive(Clone, Debug)]
pub struct SacPolicy {
    nets: std::sync::Arc<SacNets>,
    act_dim: usize,
}

impl SacPolicy {
    /// Samples an action for one observation (the mean action when `deterministic`), through
    /// the acting copy of the networks ([`infer`]).
    pub fn act<R: Rng + ?Sized>(&self, obs: &[f32], deterministic: bool, rng: &mut R) -> Vec<f32> {
        if deterministic {
            self.nets.action(obs, None)
        } else {
            let eps = crate::rng::normal_vec(rng, self.act_dim);
            self.nets.action(obs, Some(&eps))
        }
    }

    /// `min(Q1, Q2)(s, a)` for one observation and action.
    pub fn q_value(&self, obs: &[f32], action: &[f32]) -> f32 {
        self.nets.min_q(obs, action)
    }

    /// Reads the acting copy's weights through the caches ([`SacNets::touch`]).
    pub fn touch(&self, go_on: &mut dyn FnMut() -> bool) -> bool {
        self.nets.touch(go_on)
    }

    /// The policy's and both critics' weights ([`SacNets::params`]).
    pub fn params(&self) -> Vec<f32> {
        self.nets.params()
    }

    /// How many values [`SacPolicy::params`] gives.
    pub fn param_count(&self) -> usize {
        self.nets.param_count()
    }

    /// This policy's shapes with the weights of [`SacPolicy::params`]'s layout from the front
    /// of `values`, and what is left of them; `None` if they are too few.
    pub fn with_params<'a>(&self, values: &'a [f32]) -> Option<(Self, &'a [f32])> {
        let (nets, rest) = self.nets.with_params(values)?;
        Some((
            Self {
                nets: std::sync::Arc::new(nets),
                act_dim: self.act_dim,
            },
            rest,
        ))
    }

    /// Whether this snapshot still holds `sac`'s current networks (no update or restore since).
    pub fn is_current(&self, sac: &Sac) -> bool {
        sac.nets
            .get()
            .is_some_and(|n| std::sync::Arc::ptr_eq(n, &self.nets))
    }
}

/// One SAC learner: networks, targets, optimisers and the entropy coefficient.
pub struct Sac {
    /// Its hyper-parameters.
    pub config: SacConfig,
    obs_dim: usize,
    /// The training device (with autodiff).
    device: Device,
    /// The actor's action head (action width, bound, log-sigma range).
    head: Head,
    /// The actor and its Adam state, held once ([`own`]: burn's form or the hand-written one).
    actor: ActorNets,
    /// The twin critics, their Polyak targets and their Adam state, held once.
    critics: CriticNets,
    pub(crate) log_alpha: f64,
    pub(crate) alpha_optim: ScalarAdam,
    pub(crate) updates: u64,
    /// The acting networks copied out of the current networks, made when first needed after
    /// they changed (see [`infer`]).
    nets: std::sync::OnceLock<std::sync::Arc<SacNets>>,
    /// Whether an update may run its twin critics' passes on two cores ([`Sac::set_side_by_side`]).
    side_by_side: bool,
}

/// A learner's networks and optimisers as burn holds them: what a checkpoint stores.
pub(crate) struct BurnState {
    pub actor: Actor,
    pub critic: TwinCritic,
    pub critic_target: TwinCritic,
    pub actor_optim: ModuleOptimizer,
    pub critic_optim: ModuleOptimizer,
}

impl Sac {
    /// A new learner for observations of `obs_dim` and actions in `[-bound, bound]^act_dim`,
    /// trained on `device` (an autodiff device), its weights drawn from `rng`.
    pub fn new<R: Rng + ?Sized>(
        config: SacConfig,
        obs_dim: usize,
        act_dim: usize,
        bound: f64,
        device: &Device,
        rng: &mut R,
    ) -> Self {
        let device = device.clone().autodiff();
        if config.precision == Precision::Bf16 && !amx::available() {
            // Once a process, not once a learner.
            static WARNED: std::sync::Once = std::sync::Once::new();
            WARNED.call_once(|| {
                tracing::warn!(
                    "sac.precision: bf16 asks for AMX tiles, which this CPU or kernel does not \
                     offer: the update's products run in f32"
                );
            });
        }
        let head = Head {
            act_dim,
            bound,
            log_std_min: config.log_std_min,
            log_std_max: config.log_std_max,
        };
        let actor = head.actor(
            MlpConfig::new(
                obs_dim,
                config.actor_hidden.clone(),
                2 * act_dim,
                config.activation,
            )
            .init(&device, rng),
        );
        let critic_config = MlpConfig::new(
            obs_dim + act_dim,
            config.critic_hidden.clone(),
            1,
            config.activation,
        );
        let critic = TwinCritic {
            q1: critic_config.init(&device, rng),
            q2: critic_config.init(&device, rng),
        };
        let (actor, critics) = own::fresh(actor, critic);
        let log_alpha = config.alpha.ln();
        Self {
            config,
            obs_dim,
            device,
            head,
            actor,
            critics,
            log_alpha,
            alpha_optim: ScalarAdam::default(),
            updates: 0,
            nets: std::sync::OnceLock::new(),
            side_by_side: true,
        }
    }

    /// Whether this learner's updates may run the twin critics' passes on two cores (the
    /// default): on when it updates alone, off while other learners' updates share the cores.
    pub fn set_side_by_side(&mut self, on: bool) {
        self.side_by_side = on;
    }

    /// Whether its updates may run the twin critics' passes on two cores.
    pub fn side_by_side(&self) -> bool {
        self.side_by_side
    }

    /// The current entropy coefficient.
    pub fn alpha(&self) -> f64 {
        self.log_alpha.exp()
    }

    /// Updates performed so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action (latent) width.
    pub fn act_dim(&self) -> usize {
        self.head.act_dim
    }

    /// Bound of the actions this learner emits.
    pub fn bound(&self) -> f64 {
        self.head.bound
    }

    /// The device it trains on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    fn target_entropy(&self) -> f64 {
        self.config
            .target_entropy
            .unwrap_or(-(self.head.act_dim as f64))
    }

    /// The plain (no autodiff) device the target critics live on in burn's form.
    fn plain(&self) -> Device {
        self.device.clone().inner()
    }

    /// Marks the networks as changed (after an update): the acting copy is made anew when
    /// next needed.
    fn networks_changed(&mut self) {
        self.nets = std::sync::OnceLock::new();
    }

    /// Whether `burn`'s optimiser states fit its networks, which the hand-written update
    /// reads them into: a checkpoint's are checked before it is restored, so that a bad one
    /// fails its load rather than a later update.
    ///
    /// # Errors
    /// Naming the optimiser and the layer that does not fit.
    pub(crate) fn check(burn: &BurnState) -> Result<(), String> {
        ActorNets::own_from(&burn.actor, &burn.actor_optim).map_err(|e| format!("actor: {e}"))?;
        OwnCritics::from_burn(&burn.critic, &burn.critic_target, &burn.critic_optim)
            .map_err(|e| format!("critics: {e}"))?;
        Ok(())
    }

    /// Puts in burn's networks and optimisers (a checkpoint's, [`Sac::check`]ed); the
    /// hand-written update takes them over at its next update.
    pub(crate) fn restore(&mut self, burn: BurnState) {
        self.actor = ActorNets::Burn {
            actor: burn.actor,
            optim: burn.actor_optim,
        };
        self.critics = CriticNets::Burn {
            critic: burn.critic,
            target: burn.critic_target,
            optim: burn.critic_optim,
        };
        self.networks_changed();
    }

    /// The networks and optimisers written out in burn's form (the learner is unchanged).
    ///
    /// # Errors
    /// Where burn cannot read the optimiser record written (a bug).
    pub(crate) fn burn_state(&self) -> Result<BurnState, String> {
        let (actor, actor_optim) = self.actor.to_burn(&self.head, &self.device)?;
        let (critic, critic_target, critic_optim) =
            self.critics.to_burn(&self.device, &self.plain())?;
        Ok(BurnState {
            actor,
            critic,
            critic_target,
            actor_optim,
            critic_optim,
        })
    }

    /// The current policy and critics as burn's modules (for checkpoints' layouts, and for
    /// tests and references that evaluate them with burn).
    pub fn modules(&self) -> (Actor, TwinCritic) {
        let actor = match &self.actor {
            ActorNets::Burn { actor, .. } => actor.clone(),
            ActorNets::Own { net, .. } => self.head.actor(to_mlp(net, &self.device)),
        };
        (actor, self.critics.critic(&self.device))
    }

    /// Whether the hand-written update runs its products on AMX tiles.
    fn tiles(&self) -> bool {
        self.config.precision == Precision::Bf16 && amx::available()
    }

    /// The acting copy of the current networks.
    fn acting_nets(&self) -> SacNets {
        use crate::nn::infer::Net;
        let precision = self.config.act_precision;
        let actor = match &self.actor {
            ActorNets::Burn { actor, .. } => Net::from_mlp(&actor.net, precision),
            ActorNets::Own { net, .. } => Net::from_dense(net, precision),
        };
        let (q1, q2) = match &self.critics {
            CriticNets::Burn { critic, .. } => (
                Net::from_mlp(&critic.q1, precision),
                Net::from_mlp(&critic.q2, precision),
            ),
            CriticNets::Own(own) => (
                Net::from_dense(&own.q1, precision),
                Net::from_dense(&own.q2, precision),
            ),
        };
        SacNets::from_nets(&self.head, actor, q1, q2)
    }

    /// The networks frozen for acting (the acting copy is made once per update).
    pub fn policy(&self) -> SacPolicy {
        let nets = self
            .nets
            .get_or_init(|| std::sync::Arc::new(self.acting_nets()))
            .clone();
        SacPolicy {
            nets,
            act_dim: self.head.act_dim,
        }
    }

    /// Samples an action for one observation (the mean action when `deterministic`).
    pub fn act<R: Rng + ?Sized>(&self, obs: &[f32], deterministic: bool, rng: &mut R) -> Vec<f32> {
        self.policy().act(obs, deterministic, rng)
    }

    /// `min(Q1, Q2)(s, a)` for one observation and action.
    pub fn q_value(&self, obs: &[f32], action: &[f32]) -> f32 {
        self.policy().q_value(obs, action)
    }

    /// One gradient step of critics, actor and (if tuned) alpha on `batch`, then a Polyak step
    /// of the target critics. `imitation` adds the IL / QFilter term to the actor loss.
    /// The same as [`Sac::update_critics`] followed by [`Sac::update_actor`].
    pub fn update<R: Rng + ?Sized>(
        &mut self,
        batch: &Batch,
        imitation: Option<&Imitation>,
        rng: &mut R,
    ) -> UpdateStats {
        let critics = self.update_critics(batch, rng);
        self.update_actor(critics, imitation, rng)
    }

    /// The first half of [`Sac::update`]: the critics' gradient step on the TD target
    /// `r + gamma (1 - terminated) (min Q_target(s', a') - alpha log pi(a'|s'))`, `a' ~ pi(s')`.
    /// Its result is the input of the second half, which may run on another thread.
    pub fn update_critics<R: Rng + ?Sized>(&mut self, batch: &Batch, rng: &mut R) -> CriticsDone {
        let n = batch.len;
        let eps_next = crate::rng::normal_vec(rng, n * self.head.act_dim);
        let eps_pi = crate::rng::normal_vec(rng, n * self.head.act_dim);
        let (q_loss, mean_q) = if self.fused(false) {
            self.critic_step_fused(batch, &eps_next)
        } else {
            self.critic_step_autodiff(batch, eps_next)
        };
        CriticsDone {
            obs: batch.obs.clone(),
            eps_pi,
            len: n,
            q_loss,
            mean_q,
        }
    }

    /// The second half of [`Sac::update`]: the actor's gradient step on
    /// `mean(alpha log pi(a|s) - min Q(s, a))`, `a ~ pi(s)` (plus the imitation term), the
    /// entropy coefficient's and the target critics' Polyak step.
    pub fn update_actor<R: Rng + ?Sized>(
        &mut self,
        critics: CriticsDone,
        imitation: Option<&Imitation>,
        rng: &mut R,
    ) -> UpdateStats {
        let imitation = imitation.filter(|im| im.mode != ImitationMode::None && im.batch.len > 0);
        let (actor_loss, mean_log_pi, imitation_fraction) = if self.fused(imitation.is_some()) {
            let (loss, mean_log_pi) =
                self.actor_step_fused(&critics.obs, &critics.eps_pi, critics.len);
            (loss, mean_log_pi, 0.0)
        } else {
            self.actor_step_autodiff(critics.obs, critics.eps_pi, critics.len, imitation, rng)
        };

        self.alpha_step(mean_log_pi);
        self.critics.polyak(self.config.tau, self.side_by_side);
        self.updates += 1;
        // The acting copy is made here, on the updating thread (in parallel with the other
        // actors' updates), rather than on the acting path.
        self.networks_changed();
        let _ = self.policy();

        UpdateStats {
            q_loss: critics.q_loss,
            actor_loss,
            alpha: self.alpha() as f32,
            mean_q: critics.mean_q,
            mean_log_pi,
            imitation_fraction,
        }
    }

    /// The entropy coefficient's step when it is tuned: d/d(log alpha) of
    /// `-(log alpha * (log pi + H_target)).mean()`, given the batch's mean `log pi`.
    fn alpha_step(&mut self, mean_log_pi: f32) {
        if self.config.autotune_alpha {
            let grad = -(f64::from(mean_log_pi) + self.target_entropy());
            self.log_alpha = self
                .alpha_optim
                .step(self.log_alpha, grad, self.config.q_lr);
        }
    }

    /// Whether an update takes the hand-written passes of `sac::fused` ([`UpdateEngine::Auto`]
    /// on flex; an imitation term always goes through autodiff).
    fn fused(&self, imitation: bool) -> bool {
        self.config.engine == UpdateEngine::Auto && !imitation && is_flex(&self.device)
    }

    fn fused_head(&self) -> fused::Head {
        fused::Head {
            act_dim: self.head.act_dim,
            bound: self.head.bound as f32,
            log_std_min: self.head.log_std_min as f32,
            log_std_max: self.head.log_std_max as f32,
        }
    }

    /// The critics' step through burn's autodiff, actor and critics in burn's form, with the
    /// loss's value and the batch's mean `min(Q1, Q2)`; `eps_next` is the TD target's noise.
    fn critic_step_autodiff(&mut self, batch: &Batch, eps_next: Vec<f32>) -> (f32, f32) {
        self.actor.make_burn(&self.head, &self.device);
        self.critics.make_burn(&self.device, &self.plain());
        let (ActorNets::Burn { actor, .. }, CriticNets::Burn { critic, target, .. }) =
            (&self.actor, &self.critics)
        else {
            unreachable!("both made burn above")
        };
        let (loss, q_loss, mean_q) = self.critic_loss(actor, critic, target, batch, eps_next);
        let grads = GradientsParams::from_grads(loss.backward(), critic);
        self.apply_critic_grads(grads);
        (q_loss, mean_q)
    }

    /// Adam's step of the critics (in burn's form) on `grads`.
    fn apply_critic_grads(&mut self, grads: GradientsParams) {
        let lr = self.config.q_lr;
        if let CriticNets::Burn { critic, optim, .. } = &mut self.critics {
            *critic = optim.step(lr, critic.clone(), grads);
        }
    }

    /// Adam's step of the policy (in burn's form) on `grads`.
    fn apply_actor_grads(&mut self, grads: GradientsParams) {
        let lr = self.config.policy_lr;
        if let ActorNets::Burn { actor, optim } = &mut self.actor {
            *actor = optim.step(lr, actor.clone(), grads);
        }
    }

    /// The critics' loss `sum_i mean((Q_i(s, a) - y)^2)` through burn's autodiff, with its
    /// value and the batch's mean `min(Q1, Q2)`; `eps_next` is the TD target's noise.
    fn critic_loss(
        &self,
        actor: &Actor,
        critic: &TwinCritic,
        target: &TwinCritic,
        batch: &Batch,
        eps_next: Vec<f32>,
    ) -> (Tensor<1>, f32, f32) {
        let n = batch.len;
        let eps_next = from_rows(eps_next, n, self.head.act_dim, &self.plain());
        let next_q_value = self.td_target(actor, target, batch, eps_next); // [batch, 1]
        self.regression_loss(critic, batch, next_q_value)
    }

    /// `sum_i mean((Q_i(s, a) - y)^2)` over `batch`'s observations and actions, `y`
    /// (`[batch, 1]`) a constant, with its value and the batch's mean `min(Q1, Q2)`.
    fn regression_loss(
        &self,
        critic: &TwinCritic,
        batch: &Batch,
        next_q_value: Tensor<2>,
    ) -> (Tensor<1>, f32, f32) {
        let n = batch.len;
        let obs = from_rows(batch.obs.clone(), n, self.obs_dim, &self.device);
        let actions = from_rows(batch.action.clone(), n, self.head.act_dim, &self.device);
        let (qf1, qf2) = critic.forward(obs, actions);
        let qf1_loss = (qf1.clone() - next_q_value.clone()).powi_scalar(2).mean();
        let qf2_loss = (qf2.clone() - next_q_value).powi_scalar(2).mean();
        let qf_loss = qf1_loss + qf2_loss;
        let mean_q = to_vec(qf1.min_pair(qf2).detach().mean().unsqueeze::<2>())[0];
        let q_loss = to_vec(qf_loss.clone().detach().unsqueeze::<2>())[0];
        (qf_loss, q_loss, mean_q)
    }

    /// The critics' TD target `r + gamma * (1 - terminated) * (min Q_target(s', a') - alpha log pi(a'|s'))`
    /// with `a' ~ pi(s')` drawn with the noise `eps`.
    ///
    /// # Shapes
    /// - returns `[batch, 1]` (no gradient)
    fn td_target(
        &self,
        actor: &Actor,
        target: &TwinCritic,
        batch: &Batch,
        eps: Tensor<2>,
    ) -> Tensor<2> {
        let device = self.plain();
        let n = batch.len;
        let next_obs = from_rows(batch.next_obs.clone(), n, self.obs_dim, &device);
        let reward = from_rows(batch.reward.clone(), n, 1, &device); // [batch, 1]
        let not_done: Vec<f32> = batch
            .terminated
            .iter()
            .map(|&t| if t { 0.0 } else { 1.0 })
            .collect();
        let not_done = from_rows(not_done, n, 1, &device); // [batch, 1]
        let (next_action, next_log_pi) = actor.valid().sample(next_obs.clone(), eps);
        let min_q_next_target =
            target.min_q(next_obs, next_action) - next_log_pi.mul_scalar(self.alpha()); // [batch, 1]
        reward + not_done * min_q_next_target.mul_scalar(self.config.gamma)
    }

    /// The critics' step by hand (`sac::fused`, `nn::train`), critics in the hand-written
    /// form, with the loss's value and the batch's mean `min(Q1, Q2)`.
    fn critic_step_fused(&mut self, batch: &Batch, eps_next: &[f32]) -> (f32, f32) {
        let done = self.critic_grads_fused(batch, eps_next);
        let lr = self.config.q_lr as f32;
        let own::OwnCritics {
            q1,
            q2,
            adam1,
            adam2,
            ..
        } = self.critics.make_own();
        let (g1, g2) = (&done.q1, &done.q2);
        fused::pair(
            self.side_by_side,
            || adam1.step(q1, g1, lr),
            || adam2.step(q2, g2, lr),
        );
        (done.q_loss, done.mean_q)
    }

    /// The critics' gradients by hand, critics in the hand-written form. The actor is read as
    /// it is held (copied for the pass where burn trains it, with an imitation term).
    fn critic_grads_fused(&mut self, batch: &Batch, eps_next: &[f32]) -> fused::CriticGrads {
        let head = self.fused_head();
        let (alpha, gamma) = (self.alpha() as f32, self.config.gamma as f32);
        let (side_by_side, tiles) = (self.side_by_side, self.tiles());
        let critics = self.critics.make_own();
        critics.set_bf16(tiles);
        let burn_actor;
        let actor = match &mut self.actor {
            ActorNets::Own { net, .. } => {
                net.set_bf16(tiles);
                &*net
            }
            ActorNets::Burn { actor, .. } => {
                burn_actor = DenseNet::from_mlp(&actor.net).with_bf16(tiles);
                &burn_actor
            }
        };
        let nets = fused::Nets {
            actor,
            q1: &critics.q1,
            q2: &critics.q2,
        };
        // Side by side, the pass starts on a worker of rayon's pool (`fused::on_pool`).
        fused::on_pool(side_by_side, || {
            fused::critic_grads(
                &nets,
                &critics.t1,
                &critics.t2,
                &head,
                batch,
                eps_next,
                alpha,
                gamma,
                side_by_side,
            )
        })
    }

    /// The actor's step through burn's autodiff, the actor in burn's form (the critics, held as
    /// they are, are constants here), with the loss's value, the mean log-probability and the
    /// imitation fraction.
    fn actor_step_autodiff<R: Rng + ?Sized>(
        &mut self,
        obs: Vec<f32>,
        eps_pi: Vec<f32>,
        n: usize,
        imitation: Option<&Imitation>,
        rng: &mut R,
    ) -> (f32, f32, f32) {
        self.actor.make_burn(&self.head, &self.device);
        let critic = self.critics.critic(&self.device).no_grad();
        let ActorNets::Burn { actor, .. } = &self.actor else {
            unreachable!("made burn above")
        };
        let (loss, value, mean_log_pi, fraction) =
            self.actor_loss(actor, &critic, obs, eps_pi, n, imitation, rng);
        let grads = GradientsParams::from_grads(loss.backward(), actor);
        self.apply_actor_grads(grads);
        (value, mean_log_pi, fraction)
    }

    /// `mean(alpha log pi(z|s) - min Q(s, T(z; s)))` over `obs` (`[n, obs_dim]`), `z ~ pi(s)`
    /// drawn with `eps`, `critic` and `T` (`to_action`, the identity when `None`) constants,
    /// through burn's autodiff; the loss and `log pi` per row.
    fn policy_loss(
        &self,
        actor: &Actor,
        critic: &TwinCritic,
        obs: Vec<f32>,
        eps: Vec<f32>,
        n: usize,
        to_action: ToAction<'_>,
    ) -> (Tensor<1>, Tensor<2>) {
        let device = &self.device;
        let obs = from_rows(obs, n, self.obs_dim, device);
        let eps = from_rows(eps, n, self.head.act_dim, device);
        let (z, log_pi) = actor.sample(obs.clone(), eps); // [batch, act], [batch, 1]
        let action = match to_action {
            Some(t) => t(z, obs.clone()),
            None => z,
        };
        let min_qf_pi = critic.min_q(obs, action);
        let loss = (log_pi.clone().mul_scalar(self.alpha()) - min_qf_pi).mean();
        (loss, log_pi)
    }

    /// The actor's loss `mean(alpha log pi(a|s) - min Q(s, a))`, `a ~ pi(s)` with the noise
    /// `eps_pi`, plus the imitation term, through burn's autodiff (the critics constants), with
    /// its value, the mean log-probability and the imitation fraction.
    #[allow(clippy::too_many_arguments)]
    fn actor_loss<R: Rng + ?Sized>(
        &self,
        actor: &Actor,
        critic: &TwinCritic,
        obs: Vec<f32>,
        eps_pi: Vec<f32>,
        n: usize,
        imitation: Option<&Imitation>,
        rng: &mut R,
    ) -> (Tensor<1>, f32, f32, f32) {
        let (mut actor_loss, log_pi) = self.policy_loss(actor, critic, obs, eps_pi, n, None);
        let mut imitation_fraction = 0.0;
        if let Some(im) = imitation {
            let (term, fraction) = self.imitation_loss(actor, im, critic, rng);
            actor_loss = actor_loss + term.mul_scalar(im.weight);
            imitation_fraction = fraction;
        }
        let value = to_vec(actor_loss.clone().detach().unsqueeze::<2>())[0];
        let mean_log_pi = to_vec(log_pi.detach().mean().unsqueeze::<2>())[0];
        (actor_loss, value, mean_log_pi, imitation_fraction)
    }

    /// The imitation term (to be minimised) of `actor` on `im`'s demonstrations and the
    /// fraction of them it used: `- log pi(a_demo | s_demo)` on all (IL), or only where the
    /// critics rate the demonstration above the policy's own action (QFilter).
    fn imitation_loss<R: Rng + ?Sized>(
        &self,
        actor: &Actor,
        im: &Imitation,
        critic: &TwinCritic,
        rng: &mut R,
    ) -> (Tensor<1>, f32) {
        let device = &self.device;
        let n = im.batch.len;
        let demo_obs = from_rows(im.batch.obs.clone(), n, self.obs_dim, device);
        let demo_act = from_rows(im.batch.actions.clone(), n, self.head.act_dim, device);
        let log_prob = actor.log_prob(demo_obs.clone(), demo_act.clone()); // [batch, 1]
        match im.mode {
            ImitationMode::QFilter => {
                let plain = self.plain();
                let critic = critic.valid();
                let actor = actor.valid();
                let s = demo_obs.inner();
                let noise = crate::rng::normal_vec(rng, n * self.head.act_dim);
                let eps = from_rows(noise, n, self.head.act_dim, &plain);
                let q_demo = critic.min_q(s.clone(), demo_act.inner());
                let q_pi = critic.min_q(s.clone(), actor.sample(s, eps).0);
                let mask = q_demo.greater(q_pi).float(); // [batch, 1]
                let kept = to_vec(mask.clone().sum().unsqueeze::<2>())[0];
                // A mean over the whole batch, filtered rows counting zero (as the authors
                // weight it): with a misaligned prior the few rows kept are not imitated harder.
                let loss = -(log_prob * mask).sum().div_scalar(n as f64);
                (loss, kept / n as f32)
            }
            _ => (-log_prob.mean(), 1.0),
        }
    }

    /// The actor's step by hand (`sac::fused`, `nn::train`), actor and critics in the
    /// hand-written form, with the loss's value and the mean log-probability.
    fn actor_step_fused(&mut self, obs: &[f32], eps_pi: &[f32], n: usize) -> (f32, f32) {
        let done = self.actor_grads_fused(obs, eps_pi, n);
        let lr = self.config.policy_lr as f32;
        let (net, adam) = self.actor.make_own();
        adam.step(net, &done.grads, lr);
        (done.actor_loss, done.mean_log_pi)
    }

    /// The actor's gradients by hand, actor and critics in the hand-written form.
    fn actor_grads_fused(&mut self, obs: &[f32], eps_pi: &[f32], n: usize) -> fused::ActorGrads {
        let head = self.fused_head();
        let alpha = self.alpha() as f32;
        let (side_by_side, tiles) = (self.side_by_side, self.tiles());
        let critics = self.critics.make_own();
        critics.set_bf16(tiles);
        let (net, _) = self.actor.make_own();
        net.set_bf16(tiles);
        let nets = fused::Nets {
            actor: net,
            q1: &critics.q1,
            q2: &critics.q2,
        };
        fused::on_pool(side_by_side, || {
            fused::actor_grads(&nets, &head, obs, eps_pi, n, alpha, side_by_side)
        })
    }
}

impl std::fmt::Debug for Sac {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sac")
            .field("obs_dim", &self.obs_dim)
            .field("act_dim", &self.head.act_dim)
            .field("updates", &self.updates)
            .field("alpha", &self.alpha())
            .finish()
    }
}

#[cfg(test)]
mod tests;
