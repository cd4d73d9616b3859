//! The agent frozen for acting: every actor's flow, latent policy and critics, and the selector,
//! without gradients, optimisers or replay.
//!
//! [`Agent::act`](super::Agent::act) acts through a policy built on the spot from the live
//! networks (the parameters are shared, not copied); a control thread instead holds a
//! [`Policy`] that the learner replaces from time to time, so acting never waits for a gradient
//! step. Both run this one code path.

use super::{
    ActMode, AgentError, Compose, CriticKind, Decision, SelectorPolicy, Warmup, argmax,
    sample_categorical, softmax,
};
use crate::flow::Prior;
use crate::replay::ReplayError;
use crate::sac::SacPolicy;
use rand::Rng;

/// One actor as acting sees it.
#[derive(Clone, Debug)]
pub struct PolicyActor {
    /// The actor's name.
    pub name: String,
    /// `T(z; s)`.
    pub prior: Prior,
    /// Latent policy and critics.
    pub sac: SacPolicy,
    /// Latents lie in `[-bound, bound]`.
    pub bound: f32,
}

/// A snapshot of the agent that can act (see the module docs).
#[derive(Clone, Debug)]
pub struct Policy {
    /// The actors, in the agent's order.
    pub actors: Vec<PolicyActor>,
    /// The learned selector, when configured.
    pub selector: Option<SelectorPolicy>,
    /// Arbitrator temperature.
    pub eta: f64,
    /// One actor per step, or the probability-weighted blend of every actor's action.
    pub compose: Compose,
    /// Whose critics score an actor: its own, or the prior-free actor's (shared, over actions).
    pub critic: CriticKind,
    /// Actions are clamped to `[-action_bound, action_bound]`.
    pub action_bound: f32,
    /// Observation width.
    pub obs_dim: usize,
    /// Whether the warm-up was over when the snapshot was taken.
    pub learning: bool,
    /// How acting draws while the warm-up lasts.
    pub warmup: Warmup,
    /// Update rounds the learner had done when the snapshot was taken.
    pub update_rounds: u64,
}

impl Policy {
    /// Reads every actor's flow, policy and critics through the caches, so that the next
    /// [`Policy::act`] finds them there (the learned selector, a burn network, is not read), a
    /// layer at a time while `go_on()` says so; `false` if it stopped early.
    pub fn touch(&self, go_on: &mut dyn FnMut() -> bool) -> bool {
        self.actors
            .iter()
            .all(|a| a.prior.touch(go_on) && a.sac.touch(go_on))
    }

    /// Every actor's latent policy and critics, in actor order ([`SacPolicy::params`]): what
    /// the learner sends a robot. The flows are not in it (they do not change while learning;
    /// a robot loads its own), nor is a learned selector.
    pub fn learner_params(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.learner_param_count());
        for a in &self.actors {
            out.extend(a.sac.params());
        }
        out
    }

    /// How many values [`Policy::learner_params`] gives.
    pub fn learner_param_count(&self) -> usize {
        self.actors.iter().map(|a| a.sac.param_count()).sum()
    }

    /// This policy (its flows, eta, bounds) acting with the learner's networks `values`
    /// ([`Policy::learner_params`] of an agent of the same spec), its warm-up over or not
    /// (`learning`), after `update_rounds` rounds. A learned selector cannot be carried.
    pub fn with_learner_params(
        &self,
        values: &[f32],
        learning: bool,
        update_rounds: u64,
    ) -> Result<Self, AgentError> {
        if self.selector.is_some() {
            return Err(AgentError::Setup(
                "a policy with a learned selector cannot take a learner's snapshot".into(),
            ));
        }
        let expected = self.learner_param_count();
        if values.len() != expected {
            return Err(AgentError::Setup(format!(
                "the snapshot holds {} values; this agent's networks have {expected}",
                values.len()
            )));
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Err(AgentError::Setup(
                "the snapshot holds a non-finite weight".into(),
            ));
        }
        let mut rest = values;
        let mut actors = Vec::with_capacity(self.actors.len());
        for a in &self.actors {
            let (sac, tail) = a
                .sac
                .with_params(rest)
                .ok_or_else(|| AgentError::Setup("the snapshot ends early".into()))?;
            rest = tail;
            actors.push(PolicyActor { sac, ..a.clone() });
        }
        Ok(Self {
            actors,
            learning,
            update_rounds,
            ..self.clone()
        })
    }

    /// Chooses an actor and returns the action to execute with the decision behind it.
    pub fn act<R: Rng + ?Sized>(
        &self,
        obs: &[f32],
        mode: ActMode,
        rng: &mut R,
    ) -> Result<(Vec<f32>, Decision), AgentError> {
        if obs.len() != self.obs_dim {
            return Err(ReplayError::Shape {
                field: "obs",
                got: obs.len(),
                expected: self.obs_dim,
            }
            .into());
        }
        if obs.iter().any(|x| !x.is_finite()) {
            return Err(ReplayError::NonFinite { field: "obs" }.into());
        }
        let k = self.actors.len();
        let warmup = mode == ActMode::Explore && !self.learning;
        let uniform = vec![1.0 / k as f64; k];
        // `apc.compose: blend`: the executed action, every actor's weighted.
        let mut blended = None;
        // The chosen actor's action, where arbitrating already computed it (a shared critic).
        let mut known = None;
        let (chosen, latent, probabilities, q_values) = match (warmup, self.warmup) {
            (true, Warmup::Random) => {
                let chosen = rng.random_range(0..k);
                let actor = &self.actors[chosen];
                (
                    chosen,
                    actor.prior.sample_base(actor.bound, rng),
                    uniform,
                    vec![0.0; k],
                )
            }
            (true, Warmup::Priors) => {
                let priors: Vec<usize> = (0..k)
                    .filter(|&i| !self.actors[i].prior.is_identity())
                    .collect();
                if priors.is_empty() {
                    return Err(AgentError::Setup(
                        "the `priors` warm-up needs a prior actor".into(),
                    ));
                }
                let chosen = priors[rng.random_range(0..priors.len())];
                let actor = &self.actors[chosen];
                let mut p = vec![0.0; k];
                priors
                    .iter()
                    .for_each(|&i| p[i] = 1.0 / priors.len() as f64);
                (
                    chosen,
                    actor.prior.sample_base(actor.bound, rng),
                    p,
                    vec![0.0; k],
                )
            }
            (true, Warmup::Zero) => {
                // The prior-free actor's latent of the zero action is zero; without one, the
                // first actor's latent of it (clipped to its bound; the action is zeroed below).
                let chosen = (0..k)
                    .find(|&i| self.actors[i].prior.is_identity())
                    .unwrap_or(0);
                let actor = &self.actors[chosen];
                let (mut z, _) = actor.prior.inverse(&vec![0.0; actor.prior.dim()], obs);
                z.iter_mut()
                    .for_each(|x| *x = x.clamp(-actor.bound, actor.bound));
                (chosen, z, uniform, vec![0.0; k])
            }
            _ => {
                let (mut latents, mut actions, probabilities, q_values) =
                    self.arbitrate(obs, mode == ActMode::Deterministic, rng);
                let blend = self.compose == Compose::Blend;
                // A blend names the actor with the most weight; nothing is drawn for it.
                let chosen = if blend || mode == ActMode::Deterministic {
                    argmax(&probabilities)
                } else {
                    sample_categorical(&probabilities, rng)
                };
                if blend {
                    blended = Some(self.blend(obs, &latents, &actions, &probabilities)?);
                }
                known = actions.swap_remove(chosen);
                (chosen, latents.swap_remove(chosen), probabilities, q_values)
            }
        };
        let is_blend = blended.is_some();
        let mut action = match blended {
            Some(action) => action,
            None => {
                let actor = &self.actors[chosen];
                let mut action = known.unwrap_or_else(|| actor.prior.forward(&latent, obs).0);
                if warmup && self.warmup == Warmup::Zero {
                    action.iter_mut().for_each(|x| *x = 0.0);
                }
                if action.iter().any(|x| !x.is_finite()) {
                    return Err(AgentError::NonFiniteAction {
                        actor: actor.name.clone(),
                    });
                }
                action
            }
        };
        let b = self.action_bound;
        let action_clamped = action.iter().any(|x| x.abs() > b);
        if action_clamped {
            action.iter_mut().for_each(|x| *x = x.clamp(-b, b));
        }
        Ok((
            action,
            Decision {
                chosen,
                probabilities,
                q_values,
                latent,
                warmup,
                action_clamped,
                blended: is_blend,
            },
        ))
    }

    /// `sum_l p_l T_l(z_l; s)`: every actor's action weighted by its selection probability
    /// (`apc.compose: blend`); `actions` holds those arbitrating computed already.
    fn blend(
        &self,
        obs: &[f32],
        latents: &[Vec<f32>],
        actions: &[Option<Vec<f32>>],
        probabilities: &[f64],
    ) -> Result<Vec<f32>, AgentError> {
        let mut action = vec![0.0f64; self.actors.first().map_or(0, |a| a.prior.dim())];
        for (((actor, z), known), &p) in self
            .actors
            .iter()
            .zip(latents)
            .zip(actions)
            .zip(probabilities)
        {
            let computed;
            let a: &[f32] = match known {
                Some(a) => a,
                None => {
                    computed = actor.prior.forward(z, obs).0;
                    &computed
                }
            };
            if a.iter().any(|x| !x.is_finite()) {
                return Err(AgentError::NonFiniteAction {
                    actor: actor.name.clone(),
                });
            }
            for (sum, x) in action.iter_mut().zip(a) {
                *sum += p * f64::from(*x);
            }
        }
        Ok(action.into_iter().map(|x| x as f32).collect())
    }

    /// Every actor's latent, its action where scoring needed it (a shared critic scores
    /// `T_l(z_l; s)`; per-actor critics score the latent and leave it `None`), its Q estimate,
    /// and the selection probabilities.
    #[allow(clippy::type_complexity)]
    fn arbitrate<R: Rng + ?Sized>(
        &self,
        obs: &[f32],
        deterministic: bool,
        rng: &mut R,
    ) -> (Vec<Vec<f32>>, Vec<Option<Vec<f32>>>, Vec<f64>, Vec<f64>) {
        let k = self.actors.len();
        let mut latents = Vec::with_capacity(k);
        let mut actions = Vec::with_capacity(k);
        let mut q_values = Vec::with_capacity(k);
        for actor in &self.actors {
            let z = actor.sac.act(obs, deterministic, rng);
            let (q, action) = match self.critic {
                CriticKind::PerActor => (actor.sac.q_value(obs, &z), None),
                // The shared critics are the prior-free actor's (actor 0), over actions.
                CriticKind::Shared => {
                    let a = actor.prior.forward(&z, obs).0;
                    (self.actors[0].sac.q_value(obs, &a), Some(a))
                }
            };
            q_values.push(f64::from(q));
            latents.push(z);
            actions.push(action);
        }
        let probabilities = match &self.selector {
            Some(sel) => sel.probabilities(obs),
            None => softmax(&q_values, self.eta),
        };
        (latents, actions, probabilities, q_values)
    }
}
