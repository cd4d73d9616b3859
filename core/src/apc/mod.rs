//! The APC agent (the paper's Sec. 3): n + 1 actors, each a SAC latent policy behind a frozen
//! flow (actor 0: the identity), composed per step by a selector.
//!
//! - [`Agent::act`]: every actor samples a latent `z_l`; the arbitrator scores
//!   `Q_l = min(Q1, Q2)(s, z_l)` and draws `l ~ softmax(Q / eta)` (or a learned selector draws
//!   `l`); the action is `a = T_l(z_l; s)`.
//! - [`Agent::observe`]: with reward sharing, the executed `a` is mapped into every prior's
//!   latent space with `T~_i(a; s)` and stored for every actor; without it, only for the chosen.
//! - [`Agent::update`]: one SAC update per actor per step once the warm-up is over.
//!
//! The baselines are configurations of the same parts ([`Method`]): SAC (actor 0 alone), PARROT
//! (one prior, no actor 0, no selector), IL and QFilter (actor 0 with an imitation term).

mod policy;
mod selector;
mod shared_critic;
mod train;
pub mod windows;

pub use policy::{Policy, PolicyActor};
pub use selector::{LearnedSelector, SelectorConfig, SelectorPolicy, SelectorSettings, softmax};
pub use train::{EpisodeRecord, LoopError, evaluate, train};

use crate::flow::{DemoSet, Prior, RealNvp};
use crate::replay::{Batch, LatentStore, ReplayError, SharedReplay, Transition};
use crate::rng::{ChaCha8Rng, stream};
use crate::sac::{DemoBatch, Imitation, ImitationMode, Sac, SacConfig, UpdateStats};
use burn::tensor::Device;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Which algorithm the agent runs: APC or one of the paper's baselines.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Actor 0 and one actor per prior, composed by the selector.
    #[default]
    Apc,
    /// Actor 0 alone (priors unused).
    Sac,
    /// One prior-based actor alone.
    Parrot,
    /// Actor 0 with the imitation term on the demonstrations.
    Il,
    /// Actor 0 with the Q-filtered imitation term.
    Qfilter,
}

/// How the acting actor is chosen each step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SelectorKind {
    /// The learning-free arbitrator: `softmax(Q / eta)`.
    #[default]
    Arbitrator,
    /// A discrete SAC over the actor index (the ablation).
    Learned,
}

/// How the arbitrator's probabilities become the executed action (`apc.compose`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Compose {
    /// One actor acts each step, drawn with probability `softmax(Q / eta)` (the paper's APC).
    #[default]
    Select,
    /// Every actor acts: the executed action is `sum_l p_l T_l(z_l; s)`, the arbitrator's
    /// probabilities weighting each actor's action (the paper's future work: a mixture over
    /// actors). Reward sharing maps the blend back through every flow's inverse; the decision
    /// names the actor with the most weight.
    Blend,
}

/// Whose critics judge an actor (`apc.critic`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CriticKind {
    /// Every actor has its own twin critics over its latent space, and every round updates
    /// every actor's critics and policy (the paper's APC).
    #[default]
    PerActor,
    /// One central critic: the prior-free actor's twin critics, over actions, score every
    /// actor (`min Q(s, T_l(z_l; s))`) and learn once per round; only the actor that made the
    /// latest decision updates its policy, through its flow (the paper's future work). A
    /// round then costs one critic and one policy step whatever the number of actors.
    Shared,
}

/// A prior named in the config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorSpec {
    /// The actor's name in logs and messages.
    pub name: String,
    /// Directory of the pre-trained prior.
    pub path: String,
}

/// Settings of the agent (APC's own and the run's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ApcConfig {
    /// APC or a baseline.
    pub method: Method,
    /// Arbitrator temperature eta.
    pub eta: f64,
    /// Store every step for every actor (the reward-sharing trick).
    pub reward_sharing: bool,
    /// Arbitrator or learned selector.
    pub selector: SelectorKind,
    /// One actor per step, or a blend of every actor's action.
    pub compose: Compose,
    /// Critics per actor, or one shared critic over actions.
    pub critic: CriticKind,
    /// Transitions of random actions (random actor, latent from the base distribution) before
    /// learning; with N environments a vector step is N transitions (the authors' 10,000 vector
    /// steps of 5 PointMaze environments are 50,000).
    pub learning_starts: u64,
    /// One update round (an update of every actor) every this many stored transitions: 1 is
    /// one round per transition; N with N environments is the authors' one round per vector
    /// step.
    pub update_every: u64,
    /// Shared replay capacity in steps.
    pub buffer_size: usize,
    /// Prior-based actors' latents lie in `[-latent_bound, latent_bound]`.
    pub latent_bound: f64,
    /// Reward sharing: clip a mapped-back latent `T~(a; s)` that falls outside the bound
    /// before storing it. Off (the authors' way), it is stored as it is: clipped, it would
    /// label the step with a latent whose `T(z; s)` is another action. Either way such latents
    /// are counted.
    pub clip_shared_latents: bool,
    /// Weight of the IL / QFilter imitation term.
    pub imitation_weight: f64,
    /// Spread the actors' updates over the cores (same results as one after another).
    pub parallel_updates: bool,
    /// The learned selector's settings (used with `selector: learned`).
    pub learned_selector: SelectorConfig,
    /// The behaviour priors, one actor each.
    pub priors: Vec<PriorSpec>,
}

impl Default for ApcConfig {
    fn default() -> Self {
        Self {
            method: Method::Apc,
            eta: 1.0,
            reward_sharing: true,
            selector: SelectorKind::Arbitrator,
            compose: Compose::Select,
            critic: CriticKind::PerActor,
            learning_starts: 1000,
            update_every: 1,
            buffer_size: 1_000_000,
            latent_bound: 1.0,
            clip_shared_latents: false,
            imitation_weight: 1.0,
            parallel_updates: true,
            learned_selector: SelectorConfig::default(),
            priors: Vec::new(),
        }
    }
}

/// Why the agent refused something.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// The observation or transition was malformed.
    #[error(transparent)]
    Input(#[from] ReplayError),
    /// The configuration does not fit the priors or demonstrations given.
    #[error("agent setup: {0}")]
    Setup(String),
    /// A network produced a non-finite action.
    #[error("actor `{actor}` produced a non-finite action")]
    NonFiniteAction {
        /// The actor's name.
        actor: String,
    },
}

/// How [`Agent::act`] draws.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActMode {
    /// Training: the warm-up's acting ([`Warmup`]) until learning starts, then sampled latents
    /// and a sampled actor.
    #[default]
    Explore,
    /// Evaluation: mean latents and the most probable actor.
    Deterministic,
}

impl ActMode {
    /// [`ActMode::Explore`] when `on`, else [`ActMode::Deterministic`] (the node's
    /// `~/set_explore`).
    pub fn explore(on: bool) -> Self {
        if on {
            Self::Explore
        } else {
            Self::Deterministic
        }
    }
}

/// What an agent is built from, and all its weights depend on: the task's interface, the seed,
/// the SAC and agent settings. A checkpoint stores it and is resumed only under an equal one,
/// so the rest of a run config (the node's section, the backend) may change between the two.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentSpec {
    /// The task's interface.
    pub task: crate::task::TaskConfig,
    /// Seed of every random stream.
    pub seed: u64,
    /// The SAC learners' settings.
    pub sac: SacConfig,
    /// The agent's settings.
    pub apc: ApcConfig,
}

/// How the agent acts while its warm-up lasts (the first `apc.learning_starts` steps, before
/// any update). Deterministic acting ([`ActMode::Deterministic`]) is never a warm-up.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Warmup {
    /// A uniformly random actor, its latent drawn from its base distribution: the prior-free
    /// actor then acts uniformly at random in the action box (the paper's and SAC's warm-up;
    /// for simulation).
    #[default]
    Random,
    /// A uniformly random *prior* actor, its latent drawn from the flow's base distribution:
    /// actions distributed as the demonstrations were. Needs at least one prior.
    Priors,
    /// The zero action every step: the robot holds still while the first states are stored.
    Zero,
    /// No special warm-up acting: the untrained actors through the arbitrator, as after it.
    Policy,
}

/// What the selector decided in one step (for diagnostics and for [`Agent::observe`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// Index of the acting actor.
    pub chosen: usize,
    /// Selection probability of every actor.
    pub probabilities: Vec<f64>,
    /// `min(Q1, Q2)(s, z_l)` of every actor's latent.
    pub q_values: Vec<f64>,
    /// The chosen actor's latent action.
    pub latent: Vec<f32>,
    /// Whether this was a warm-up (random) step.
    pub warmup: bool,
    /// Whether the flow's action fell outside the action bounds and was clamped.
    pub action_clamped: bool,
    /// The action was a blend of every actor's (`apc.compose: blend`): no actor's latent is
    /// the executed action's, so reward sharing maps it back for every actor.
    #[serde(default)]
    pub blended: bool,
}

/// One actor: its flow, its latent SAC and its share of the replay.
#[derive(Debug)]
pub struct ActorSlot {
    /// Name (`prior_free` or the prior's name).
    pub name: String,
    /// `T(z; s)`.
    pub prior: Prior,
    /// The latent policy and its critics.
    pub sac: Sac,
    /// Its transitions.
    pub store: LatentStore,
    /// Latents lie in `[-bound, bound]`.
    pub bound: f32,
    /// Latents from `T~(a; s)` stored for this actor (reward sharing: steps another actor took).
    pub shared_latents: u64,
    /// Of those, the latents that fell outside the bound (clipped only with
    /// `clip_shared_latents`).
    pub out_of_bound_latents: u64,
    /// Latents from `T~(a; s)` that were non-finite and were not stored.
    pub dropped_latents: u64,
}

impl ActorSlot {
    /// The share of the reward-shared latents `T~(a; s)` stored for this actor that fell
    /// outside its bound (NaN before the first; 0 for an actor whose latent is the action).
    pub fn out_of_bound_fraction(&self) -> f64 {
        if self.store.uses_actions() {
            0.0
        } else if self.shared_latents == 0 {
            f64::NAN
        } else {
            self.out_of_bound_latents as f64 / self.shared_latents as f64
        }
    }
}

/// Counters of the agent.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    /// Steps observed.
    pub steps: u64,
    /// Updates done (one per actor per step after the warm-up).
    pub update_rounds: u64,
    /// Actions clamped to the action bounds.
    pub clamped_actions: u64,
}

/// The APC agent.
#[derive(Debug)]
pub struct Agent {
    config: ApcConfig,
    sac_config: SacConfig,
    obs_dim: usize,
    act_dim: usize,
    action_bound: f32,
    /// The actors, prior-free first when present.
    pub actors: Vec<ActorSlot>,
    replay: SharedReplay,
    pub(crate) selector: Option<LearnedSelector>,
    pub(crate) selector_store: LatentStore,
    demos: Option<DemoSet>,
    pub(crate) act_rng: ChaCha8Rng,
    pub(crate) update_rng: ChaCha8Rng,
    pub(crate) counters: Counters,
    /// The acting snapshot, kept from one act to the next while it is current (making one
    /// clones every actor's modules, about 0.1 ms that the control path need not pay each
    /// step); made anew at the end of each update round, on the updating thread.
    pub(crate) acting: Option<Policy>,
    /// How acting draws during the warm-up.
    warmup: Warmup,
    /// Whether a learner updating alone may run its passes side by side on rayon's pool
    /// ([`Agent::set_side_by_side`]).
    side_by_side: bool,
    /// The arbitrator's figures per window of decisions ([`windows`]).
    windows: windows::WindowLog,
    /// The actor of the latest decision observed: the one a shared critic's round updates.
    last_chosen: usize,
}

impl Agent {
    /// Whether a learner that updates alone (one actor, or updates not spread over the cores)
    /// may run its twin critics' passes side by side on rayon's pool (on by default). Off for
    /// updates at background priority: the pool's threads keep the priority they started with,
    /// so the work handed to them would no longer run in the background.
    pub fn set_side_by_side(&mut self, on: bool) {
        self.side_by_side = on;
    }

    /// Builds the agent for `config.method`: actor 0 (unless PARROT), one actor per prior (APC,
    /// PARROT), the learned selector if asked for. `demos` feed IL / QFilter, in action space.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        config: ApcConfig,
        sac_config: SacConfig,
        obs_dim: usize,
        act_dim: usize,
        action_bound: f64,
        priors: Vec<(String, RealNvp)>,
        demos: Option<DemoSet>,
        device: &Device,
        seed: u64,
    ) -> Result<Self, AgentError> {
        for (name, flow) in &priors {
            if flow.obs_dim() != obs_dim || flow.act_dim() != act_dim {
                return Err(AgentError::Setup(format!(
                    "prior `{name}` maps {} -> {} but the task has observations of {obs_dim} and actions of {act_dim}",
                    flow.obs_dim(),
                    flow.act_dim()
                )));
            }
        }
        let use_prior_free = config.method != Method::Parrot;
        if config.critic == CriticKind::Shared && !use_prior_free {
            return Err(AgentError::Setup(
                "apc.critic: shared needs the prior-free actor (its critics, over actions, are the shared ones); PARROT has none".into(),
            ));
        }
        let prior_actors: Vec<(String, RealNvp)> = match config.method {
            Method::Apc => priors,
            Method::Parrot => {
                if priors.len() != 1 {
                    return Err(AgentError::Setup(format!(
                        "PARROT uses exactly one prior; {} given",
                        priors.len()
                    )));
                }
                priors
            }
            Method::Sac | Method::Il | Method::Qfilter => Vec::new(),
        };
        if matches!(config.method, Method::Il | Method::Qfilter) {
            match &demos {
                None => {
                    return Err(AgentError::Setup(
                        "IL and QFilter need a demonstration set".into(),
                    ));
                }
                Some(d) if d.obs_dim != obs_dim || d.act_dim != act_dim || d.is_empty() => {
                    return Err(AgentError::Setup(format!(
                        "the demonstration set ({} pairs of {} -> {}) does not fit the task ({obs_dim} -> {act_dim})",
                        d.len(),
                        d.obs_dim,
                        d.act_dim
                    )));
                }
                Some(_) => {}
            }
        }
        let mut slots = Vec::new();
        let mut add = |name: String, prior: Prior, bound: f64| {
            let index = slots.len();
            let mut init = stream(seed, &format!("actor{index}/init"));
            let sac = Sac::new(
                sac_config.clone(),
                obs_dim,
                act_dim,
                bound,
                device,
                &mut init,
            );
            // The prior-free actor's latents are the executed actions (T is the identity and
            // its bound the action bound), which the shared ring holds already.
            let store = if prior.is_identity() && bound == action_bound {
                LatentStore::actions(act_dim)
            } else {
                LatentStore::new(act_dim)
            };
            slots.push(ActorSlot {
                name,
                prior,
                sac,
                store,
                bound: bound as f32,
                shared_latents: 0,
                out_of_bound_latents: 0,
                dropped_latents: 0,
            });
        };
        if use_prior_free {
            add(
                "prior_free".into(),
                Prior::Identity { dim: act_dim },
                action_bound,
            );
        }
        for (name, flow) in prior_actors {
            add(name, Prior::from_flow(flow), config.latent_bound);
        }
        crate::backend::prepare(device, slots.len(), config.parallel_updates);
        let selector = (config.selector == SelectorKind::Learned && slots.len() > 1).then(|| {
            LearnedSelector::new(
                config.learned_selector.resolve(&sac_config),
                obs_dim,
                slots.len(),
                device,
                &mut stream(seed, "selector/init"),
            )
        });
        Ok(Self {
            windows: windows::WindowLog::new(slots.len(), windows::WINDOW),
            replay: SharedReplay::new(obs_dim, act_dim, config.buffer_size),
            config,
            sac_config,
            obs_dim,
            act_dim,
            action_bound: action_bound as f32,
            actors: slots,
            selector,
            selector_store: LatentStore::new(1),
            demos,
            act_rng: stream(seed, "act"),
            update_rng: stream(seed, "update"),
            counters: Counters::default(),
            acting: None,
            warmup: Warmup::Random,
            side_by_side: true,
            last_chosen: 0,
        })
    }

    /// [`Agent::new`] from a spec (what a run config's `agent_spec()` gives).
    pub fn from_spec(
        spec: &AgentSpec,
        priors: Vec<(String, RealNvp)>,
        demos: Option<DemoSet>,
        device: &Device,
    ) -> Result<Self, AgentError> {
        Self::new(
            spec.apc.clone(),
            spec.sac.clone(),
            spec.task.obs_dim,
            spec.task.action_dim,
            spec.task.action_bound,
            priors,
            demos,
            device,
            spec.seed,
        )
    }

    /// Sets how the agent acts during its warm-up; [`Warmup::Priors`] needs a prior actor.
    pub fn set_warmup(&mut self, warmup: Warmup) -> Result<(), AgentError> {
        if warmup == Warmup::Priors && self.actors.iter().all(|a| a.prior.is_identity()) {
            return Err(AgentError::Setup(
                "the `priors` warm-up needs a prior (apc.priors lists none, or the method uses none)"
                    .into(),
            ));
        }
        self.warmup = warmup;
        self.acting = None;
        Ok(())
    }

    /// How the agent acts during its warm-up.
    pub fn warmup(&self) -> Warmup {
        self.warmup
    }

    /// The agent's settings.
    pub fn config(&self) -> &ApcConfig {
        &self.config
    }

    /// The SAC settings every actor shares.
    pub fn sac_config(&self) -> &SacConfig {
        &self.sac_config
    }

    /// Counters (steps, update rounds, clamped actions).
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The actors' names, in index order.
    pub fn actor_names(&self) -> Vec<String> {
        self.actors.iter().map(|a| a.name.clone()).collect()
    }

    /// The shared replay.
    pub fn replay(&self) -> &SharedReplay {
        &self.replay
    }

    /// Replaces the replay memory (a resumed run's; see `checkpoint::load_replay`, which checks
    /// that it fits).
    pub(crate) fn set_replay(
        &mut self,
        shared: SharedReplay,
        stores: Vec<LatentStore>,
        selector: LatentStore,
    ) {
        self.replay = shared;
        for (actor, store) in self.actors.iter_mut().zip(stores) {
            actor.store = store;
        }
        self.selector_store = selector;
    }

    /// The arbitrator's temperature eta.
    pub fn eta(&self) -> f64 {
        self.config.eta
    }

    /// Sets the arbitrator's temperature (a run-time change: `softmax(Q / eta)` from the next
    /// decision on). `eta` must be finite and positive, as in a config.
    pub fn set_eta(&mut self, eta: f64) -> Result<(), AgentError> {
        if !(eta.is_finite() && eta > 0.0) {
            return Err(AgentError::Setup(format!(
                "apc.eta must be a finite number > 0, got {eta}"
            )));
        }
        self.config.eta = eta;
        Ok(())
    }

    /// Whether the warm-up is over.
    pub fn learning(&self) -> bool {
        self.counters.steps >= self.config.learning_starts
    }

    /// Whether the transition just stored is owed an update round: after the warm-up, every
    /// `update_every`-th transition.
    pub fn update_due(&self) -> bool {
        self.learning()
            && self
                .counters
                .steps
                .is_multiple_of(self.config.update_every.max(1))
    }

    /// The agent frozen for acting (see [`Policy`]); cheap, the parameters are shared.
    pub fn policy(&self) -> Policy {
        Policy {
            actors: self
                .actors
                .iter()
                .map(|a| PolicyActor {
                    name: a.name.clone(),
                    prior: a.prior.clone(),
                    sac: a.sac.policy(),
                    bound: a.bound,
                })
                .collect(),
            selector: self.selector.as_ref().map(LearnedSelector::policy),
            eta: self.config.eta,
            compose: self.config.compose,
            critic: self.config.critic,
            action_bound: self.action_bound,
            obs_dim: self.obs_dim,
            learning: self.learning(),
            warmup: self.warmup,
            update_rounds: self.counters.update_rounds,
        }
    }

    /// Whether `policy` acts as [`Agent::policy`] would now: the same warm-up state, update
    /// rounds, and every actor's networks and prior unchanged.
    fn is_current(&self, policy: &Policy) -> bool {
        policy.learning == self.learning()
            && policy.warmup == self.warmup
            && policy.eta == self.config.eta
            && policy.update_rounds == self.counters.update_rounds
            && policy.actors.len() == self.actors.len()
            && policy
                .actors
                .iter()
                .zip(&self.actors)
                .all(|(p, a)| p.sac.is_current(&a.sac) && p.prior.is_same(&a.prior))
    }

    /// Whether the acting snapshot holds the current networks (no update round since it was
    /// made), so that the next [`Agent::act`] makes no copy.
    pub fn acting_is_current(&self) -> bool {
        self.acting.as_ref().is_some_and(|p| self.is_current(p))
    }

    /// The acting snapshot, taken out of its slot: the one kept if still current, else a new one.
    fn take_current_policy(&mut self) -> Policy {
        match self.acting.take() {
            Some(p) if self.is_current(&p) => p,
            _ => self.policy(),
        }
    }

    /// Reads the acting snapshot's weights through the caches, a layer at a time while `go_on()`
    /// says so, so that the next [`Agent::act`] does not read them from memory; makes the
    /// snapshot first if there is none (an update round makes it, a restore does not). The
    /// node's learner calls it while it waits for the next lock-step observation
    /// (`node.keep_warm_us`), stopping as soon as a request comes; acting is unchanged by it.
    pub fn warm_acting(&mut self, go_on: &mut dyn FnMut() -> bool) {
        let policy = self.take_current_policy();
        policy.touch(go_on);
        self.acting = Some(policy);
    }

    /// Chooses an actor and returns the action to execute with the decision behind it.
    pub fn act(&mut self, obs: &[f32], mode: ActMode) -> Result<(Vec<f32>, Decision), AgentError> {
        let policy = self.take_current_policy();
        let acted = policy.act(obs, mode, &mut self.act_rng);
        self.acting = Some(policy);
        let (action, decision) = acted?;
        if decision.action_clamped {
            self.counters.clamped_actions += 1;
        }
        Ok((action, decision))
    }

    /// Stores an executed step. `decision` is what [`Agent::act`] returned for it.
    pub fn observe(
        &mut self,
        transition: &Transition,
        decision: &Decision,
    ) -> Result<(), AgentError> {
        if decision.chosen >= self.actors.len() || decision.latent.len() != self.act_dim {
            return Err(AgentError::Setup(format!(
                "decision names actor {} with a latent of {} values; the agent has {} actors of width {}",
                decision.chosen,
                decision.latent.len(),
                self.actors.len(),
                self.act_dim
            )));
        }
        let id = self.replay.push(transition)?;
        let oldest = self.replay.oldest_id();
        for (i, actor) in self.actors.iter_mut().enumerate() {
            if i != decision.chosen && !self.config.reward_sharing {
                actor.store.prune(oldest);
                continue;
            }
            if actor.store.uses_actions() {
                actor.store.push(id, &transition.action, oldest)?;
                continue;
            }
            let own = i == decision.chosen && !decision.blended;
            let z = if own {
                decision.latent.clone()
            } else {
                actor.prior.inverse(&transition.action, &transition.obs).0
            };
            if z.iter().any(|x| !x.is_finite()) {
                actor.dropped_latents += 1;
                continue;
            }
            let b = actor.bound;
            let z: Vec<f32> = if own {
                z
            } else {
                let out_of_bound = z.iter().any(|x| x.abs() > b);
                self.windows.shared_latent(i, &z, out_of_bound);
                actor.shared_latents += 1;
                if out_of_bound {
                    actor.out_of_bound_latents += 1;
                    if self.config.clip_shared_latents {
                        z.iter().map(|x| x.clamp(-b, b)).collect()
                    } else {
                        z
                    }
                } else {
                    z
                }
            };
            actor.store.push(id, &z, oldest)?;
        }
        if self.selector.is_some() {
            self.selector_store
                .push(id, &[decision.chosen as f32], oldest)?;
        }
        self.counters.steps += 1;
        self.last_chosen = decision.chosen;
        self.windows.decision(
            windows::DecisionRecord {
                chosen: decision.chosen,
                q_values: &decision.q_values,
                warmup: decision.warmup,
                clamped: decision.action_clamped,
            },
            self.counters.steps,
        );
        Ok(())
    }

    /// The windows of decisions finished since the last call ([`windows`]), oldest first.
    pub fn take_windows(&mut self) -> Vec<windows::Window> {
        self.windows.take()
    }

    /// One update of every actor (and of the learned selector), once the warm-up is over.
    /// Returns one entry per actor; `None` for an actor with nothing to learn from yet.
    pub fn update(&mut self) -> Vec<Option<UpdateStats>> {
        if !self.learning() {
            return vec![None; self.actors.len()];
        }
        if self.config.critic == CriticKind::Shared && self.actors.len() > 1 {
            let out = shared_critic::round(self);
            return self.round_done(out);
        }
        let batch_size = self.sac_config.batch_size;
        let imitation_mode = match self.config.method {
            Method::Il => ImitationMode::Il,
            Method::Qfilter => ImitationMode::QFilter,
            _ => ImitationMode::None,
        };
        // Batches, imitation samples and each actor's noise seed are drawn in actor order from
        // the one update stream, so the result does not depend on how the updates are run.
        let mut work = Vec::with_capacity(self.actors.len());
        for (i, actor) in self.actors.iter().enumerate() {
            let Some(batch) = self
                .replay
                .sample(&actor.store, batch_size, &mut self.update_rng)
            else {
                work.push(None);
                continue;
            };
            let imitation = match (&self.demos, imitation_mode) {
                (Some(demos), mode) if mode != ImitationMode::None && i == 0 => {
                    let idx: Vec<usize> = (0..batch_size)
                        .map(|_| self.update_rng.random_range(0..demos.len()))
                        .collect();
                    let (obs, actions) = demos.gather(&idx);
                    Some(Imitation {
                        mode,
                        weight: self.config.imitation_weight,
                        batch: DemoBatch {
                            obs,
                            actions,
                            len: batch_size,
                        },
                    })
                }
                _ => None,
            };
            let seed: u64 = self.update_rng.random();
            work.push(Some((batch, imitation, seed)));
        }
        // The n + 1 learners are independent. With more than one, their updates are spread over
        // the cores (the paper's cost grows with the number of actors); see `parallel_updates`.
        let spread = self.actors.len() > 1 && self.config.parallel_updates;
        for actor in &mut self.actors {
            actor.sac.set_side_by_side(self.side_by_side && !spread);
        }
        let out: Vec<Option<UpdateStats>> = if spread {
            parallel_updates(&mut self.actors, work)
        } else {
            self.actors
                .iter_mut()
                .zip(work)
                .map(|(actor, job)| {
                    job.map(|(batch, imitation, seed)| {
                        let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
                        actor.sac.update(&batch, imitation.as_ref(), &mut rng)
                    })
                })
                .collect()
        };
        self.round_done(out)
    }

    /// The end of an update round: the learned selector's update, the round counted, its
    /// figures logged, the next act's snapshot made.
    fn round_done(&mut self, out: Vec<Option<UpdateStats>>) -> Vec<Option<UpdateStats>> {
        if let Some(selector) = &mut self.selector
            && let Some(batch) = self.replay.sample(
                &self.selector_store,
                self.sac_config.batch_size,
                &mut self.update_rng,
            )
        {
            selector.update(&batch);
        }
        self.counters.update_rounds += 1;
        self.windows.update_round(
            out.iter()
                .map(|u| u.as_ref().map(|u| f64::from(u.mean_log_pi))),
        );
        // The next act's snapshot, made here (on the updating thread) rather than on the
        // control path.
        self.acting = Some(self.policy());
        out
    }
}

/// One actor's update job: its batch, imitation batch and noise seed.
type UpdateJob = (Batch, Option<Imitation>, u64);

/// Where one actor's update stands in [`parallel_updates`] (n + 1 of them per round: their
/// size does not matter).
#[allow(clippy::large_enum_variant)]
enum Stage {
    /// Nothing to do.
    Idle,
    /// Waiting for its critics' half.
    Queued(UpdateJob),
    /// Critics done; the actor's half can run.
    CriticsDone(Box<(crate::sac::CriticsDone, Option<Imitation>, ChaCha8Rng)>),
    /// Both halves done.
    Done(UpdateStats),
}

/// Updates every actor on a pool of one worker per core. Each update is two tasks, the critics'
/// half and the actor's half (which needs the first): all critics' halves are queued before all
/// actors' halves, so n + 1 updates of about equal cost keep the cores busy to the end (five
/// updates on two cores take five half-updates each, not three whole ones). Each actor draws
/// from its own seeded stream in the same order as [`Sac::update`], so the result equals
/// updating one after another (tested).
fn parallel_updates(
    actors: &mut [ActorSlot],
    work: Vec<Option<UpdateJob>>,
) -> Vec<Option<UpdateStats>> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::{Condvar, Mutex};
    let n = actors.len();
    let slots: Vec<(Mutex<(&mut ActorSlot, Stage)>, Condvar)> = actors
        .iter_mut()
        .zip(work)
        .map(|(actor, job)| {
            let stage = job.map_or(Stage::Idle, Stage::Queued);
            (Mutex::new((actor, stage)), Condvar::new())
        })
        .collect();
    let next = AtomicUsize::new(0);
    let workers = std::thread::available_parallelism()
        .map_or(1, std::num::NonZeroUsize::get)
        .clamp(1, n);
    let work = || {
        loop {
            let task = next.fetch_add(1, Ordering::SeqCst);
            if task >= 2 * n {
                return;
            }
            let (lock, ready) = &slots[task % n];
            let mut guard = lock
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            if task < n {
                // The critics' half.
                let (actor, stage) = &mut *guard;
                if let Stage::Queued((batch, imitation, seed)) =
                    std::mem::replace(stage, Stage::Idle)
                {
                    let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
                    // A panicking update leaves this actor without a result this round (and
                    // Idle, so its actor's half does not wait for it); the others go on.
                    let critics = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        actor.sac.update_critics(&batch, &mut rng)
                    }));
                    match critics {
                        Ok(c) => *stage = Stage::CriticsDone(Box::new((c, imitation, rng))),
                        Err(_) => tracing::error!("the update of actor `{}` panicked", actor.name),
                    }
                }
                ready.notify_all();
            } else {
                // The actor's half: wait until its critics' half has run.
                while matches!(guard.1, Stage::Queued(_)) {
                    guard = ready
                        .wait(guard)
                        .unwrap_or_else(std::sync::PoisonError::into_inner);
                }
                let (actor, stage) = &mut *guard;
                if let Stage::CriticsDone(done) = std::mem::replace(stage, Stage::Idle) {
                    let (critics, imitation, mut rng) = *done;
                    let stats = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        actor
                            .sac
                            .update_actor(critics, imitation.as_ref(), &mut rng)
                    }));
                    match stats {
                        Ok(stats) => *stage = Stage::Done(stats),
                        Err(_) => tracing::error!("the update of actor `{}` panicked", actor.name),
                    }
                }
            }
        }
    };
    // The calling thread is one of the workers: a round starts one thread fewer, and waits for
    // the others' end while it works instead of asleep from the start.
    std::thread::scope(|scope| {
        for _ in 1..workers {
            scope.spawn(work);
        }
        work();
    });
    slots
        .into_iter()
        .map(|(lock, _)| {
            match lock
                .into_inner()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .1
            {
                Stage::Done(stats) => Some(stats),
                _ => None,
            }
        })
        .collect()
}

/// Puts the calling thread below every other (Linux: `SCHED_IDLE` for this thread only; nice
/// +19 where that is refused; nothing elsewhere). Threads it starts inherit the policy, so a
/// whole update round (and its [`parallel_updates`] workers) run in the background.
///
/// A thread of normal priority that wakes up (a DDS receive, the control loop) then takes the
/// core at once. Under a nice value alone the kernel's wakeup preemption still lets the running
/// thread finish its time slice, and a command waited whole scheduler ticks (4-8 ms here) for a
/// core. Failure is harmless and ignored.
pub fn background_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: gettid takes nothing; sched_setscheduler reads the sched_param it is given, which
    // lives for the call; both act on the calling thread only.
    unsafe {
        let tid = libc::gettid();
        let param = libc::sched_param { sched_priority: 0 };
        if libc::sched_setscheduler(tid, libc::SCHED_IDLE, &raw const param) != 0 {
            libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, 19);
        }
    }
}

/// "`name` `p`%": the actor chosen most often in `counts` (per actor, in `names`' order) and its
/// share, for progress lines; empty when there are no actors.
pub fn favoured_actor(names: &[String], counts: &[u64]) -> String {
    let total: u64 = counts.iter().sum();
    counts
        .iter()
        .enumerate()
        .max_by_key(|(_, c)| **c)
        .map(|(i, c)| {
            format!(
                "{} {:.0}%",
                names.get(i).map_or("?", String::as_str),
                100.0 * *c as f64 / total.max(1) as f64
            )
        })
        .unwrap_or_default()
}

/// The index of the largest probability (the first of equals).
pub fn argmax(p: &[f64]) -> usize {
    p.iter()
        .enumerate()
        .fold((0, f64::NEG_INFINITY), |(bi, bv), (i, &v)| {
            if v > bv { (i, v) } else { (bi, bv) }
        })
        .0
}

/// Draws an index with probabilities `p` (which sum to 1).
pub fn sample_categorical<R: Rng + ?Sized>(p: &[f64], rng: &mut R) -> usize {
    let u: f64 = rng.random();
    let mut acc = 0.0;
    for (i, &pi) in p.iter().enumerate() {
        acc += pi;
        if u < acc {
            return i;
        }
    }
    p.len() - 1
}

#[cfg(test)]
mod tests;
