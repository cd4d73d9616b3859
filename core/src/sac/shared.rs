//! A SAC learner's steps when the critic is not its own (`apc.critic: shared`): one learner's
//! twin critics, in action space, judge every actor, and an actor acting in a flow's latent
//! space is trained through that flow.
//!
//! - [`Sac::td_target_through`]: `r + gamma (1 - terminated) (min Q_target(s', T(z'; s')) -
//!   alpha log pi(z'|s'))`, `z' ~ pi(s')`, this learner's policy, another's targets;
//! - [`Sac::critic_step_towards`]: the critics' gradient step on a given target;
//! - [`Sac::actor_step_through`]: the policy's gradient step on `mean(alpha log pi(z|s) -
//!   min Q(s, T(z; s)))`, `T` and `Q` constants, the gradient flowing through `T` into `z`.
//!
//! All three run through burn's autodiff (the hand-written passes of `sac::fused` know no map
//! between the policy's output and the critics' input).

use super::{ActorNets, CriticNets, Sac, TwinCritic};
use crate::nn::{from_rows, to_vec};
use crate::replay::Batch;
use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::Tensor;

/// A map from a batch of latents and their observations to the critics' actions (`T(z; s)`),
/// or `None` for the identity.
pub type ToAction<'a> = Option<&'a dyn Fn(Tensor<2>, Tensor<2>) -> Tensor<2>>;

impl Sac {
    /// The twin critics as burn's modules on the training device, gradients off: constants for
    /// another learner's [`Sac::actor_step_through`].
    pub fn critic_constant(&self) -> TwinCritic {
        self.critics.critic(&self.device).no_grad()
    }

    /// The target critics as burn's modules on the plain device (for [`Sac::td_target_through`]).
    pub fn target_critic(&mut self) -> TwinCritic {
        self.critics.make_burn(&self.device, &self.plain());
        match &self.critics {
            CriticNets::Burn { target, .. } => target.clone(),
            CriticNets::Own(_) => unreachable!("made burn above"),
        }
    }

    /// The TD target of `batch` for critics whose targets are `target`, the next action this
    /// learner's `T(z'; s')` with `z' ~ pi(s')` drawn with the noise `eps` (`[len, act_dim]`),
    /// its entropy term `alpha log pi(z'|s')` in its own (latent) space; `gamma` the critics'
    /// discount. One value per row.
    pub fn td_target_through(
        &self,
        target: &TwinCritic,
        batch: &Batch,
        eps: Vec<f32>,
        to_action: ToAction<'_>,
        gamma: f64,
    ) -> Vec<f32> {
        let device = self.plain();
        let n = batch.len;
        let (actor, _) = self.modules();
        let next_obs = from_rows(batch.next_obs.clone(), n, self.obs_dim, &device);
        let eps = from_rows(eps, n, self.head.act_dim, &device);
        let (z, log_pi) = actor.valid().sample(next_obs.clone(), eps);
        let action = match to_action {
            Some(t) => t(z, next_obs.clone()),
            None => z,
        };
        let q = target.min_q(next_obs, action) - log_pi.mul_scalar(self.alpha()); // [n, 1]
        let q = to_vec(q);
        (0..n)
            .map(|i| {
                let go_on = if batch.terminated[i] { 0.0 } else { 1.0 };
                batch.reward[i] + go_on * gamma as f32 * q[i]
            })
            .collect()
    }

    /// One gradient step of the twin critics on `sum_i mean((Q_i(s, a) - y)^2)` over `batch`'s
    /// observations and actions, then the targets' Polyak step; the loss and the batch's mean
    /// `min(Q1, Q2)`.
    pub fn critic_step_towards(&mut self, batch: &Batch, y: Vec<f32>) -> (f32, f32) {
        self.critics.make_burn(&self.device, &self.plain());
        let CriticNets::Burn { critic, .. } = &self.critics else {
            unreachable!("made burn above")
        };
        let n = batch.len;
        let y = from_rows(y, n, 1, &self.plain());
        let (loss, q_loss, mean_q) = self.regression_loss(critic, batch, y);
        let grads = GradientsParams::from_grads(loss.backward(), critic);
        self.apply_critic_grads(grads);
        self.critics.polyak(self.config.tau, self.side_by_side);
        self.networks_changed();
        (q_loss, mean_q)
    }

    /// One gradient step of the policy on `mean(alpha log pi(z|s) - min Q(s, T(z; s)))` over
    /// `obs` (`[n, obs_dim]`), `z ~ pi(s)` drawn with `eps`, `critic` a constant
    /// ([`Sac::critic_constant`]) and `T` (`to_action`, on the training device) too; then the
    /// entropy coefficient's step when it is tuned. The loss and the mean `log pi`.
    pub fn actor_step_through(
        &mut self,
        obs: Vec<f32>,
        eps: Vec<f32>,
        n: usize,
        critic: &TwinCritic,
        to_action: ToAction<'_>,
    ) -> (f32, f32) {
        self.actor.make_burn(&self.head, &self.device);
        let ActorNets::Burn { actor, .. } = &self.actor else {
            unreachable!("made burn above")
        };
        let (loss, log_pi) = self.policy_loss(actor, critic, obs, eps, n, to_action);
        let value = to_vec(loss.clone().detach().unsqueeze::<2>())[0];
        let mean_log_pi = to_vec(log_pi.detach().mean().unsqueeze::<2>())[0];
        let grads = GradientsParams::from_grads(loss.backward(), actor);
        self.apply_actor_grads(grads);
        self.alpha_step(mean_log_pi);
        self.updates += 1;
        self.networks_changed();
        (value, mean_log_pi)
    }
}
