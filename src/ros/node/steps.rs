//! The node's step machine, with no DDS, no learner and no clock of its own: per environment,
//! what one complete observation (lock-step) or one control tick (free-running) means for
//! learning (the transition it closes, whether the episode ended) and how the node answers it
//! (act, the zero command, or nothing); the lock-step assembler that gathers one stamp's
//! messages from several topics; and each environment's timing state ([`liveness`]: when it
//! last spoke, stale inputs, the observation awaiting its action). Lock-step and free-running
//! share the machine; they differ only in how a step's outcome arrives: one StepFeedback with
//! each observation, or every feedback since the last tick. The controller ([`super::inputs`])
//! feeds it and carries out what it asks.

use super::super::io::{Input, Role};
use crate::apc::Decision;
use crate::features::FeatureError;
use crate::msgs::StepFeedback;
use crate::replay::Transition;
use std::collections::BTreeMap;
use std::time::Instant;

mod liveness;
pub(super) use liveness::{Liveness, TickStale};

/// The inputs of one stamp (lock-step) or the newest of each (free-running), with when each
/// arrived: the features' inputs by index (latched ones are held by the environment, not
/// here) and the step's feedback.
#[derive(Default, Debug, Clone)]
pub(super) struct Parts {
    pub inputs: Vec<Option<(Input, Instant)>>,
    pub step: Option<(StepFeedback, Instant)>,
}

impl Parts {
    /// Whether the input of `role` is here.
    pub fn has(&self, role: Role) -> bool {
        self.arrived(role).is_some()
    }

    /// When the input of `role` arrived.
    pub fn arrived(&self, role: Role) -> Option<Instant> {
        match role {
            Role::Input(i) => self.inputs.get(i).and_then(|x| x.as_ref()).map(|x| x.1),
            Role::Step => self.step.as_ref().map(|x| x.1),
        }
    }

    /// The message of input `i`.
    pub fn input(&self, i: usize) -> Option<&Input> {
        self.inputs.get(i).and_then(|x| x.as_ref()).map(|x| &x.0)
    }

    /// Keeps `input` as the input of `role` (feedback only as the step's).
    pub fn put(&mut self, input: Input, role: Role, at: Instant) {
        match (role, input) {
            (Role::Step, Input::Step(m)) => self.step = Some((m, at)),
            (Role::Step, _) | (_, Input::Step(_)) => {}
            (Role::Input(i), input) => {
                if self.inputs.len() <= i {
                    self.inputs.resize(i + 1, None);
                }
                self.inputs[i] = Some((input, at));
            }
        }
    }
}

/// The header stamp of a stamped input, in nanoseconds.
pub(super) fn stamp_of(input: &Input) -> Option<i64> {
    match input {
        Input::Odometry(m) => Some(m.header.stamp.as_nanos()),
        Input::JointState(m) => Some(m.header.stamp.as_nanos()),
        Input::Step(m) => Some(m.header.stamp.as_nanos()),
        Input::Path(_) => None,
    }
}

/// How many stamps the assembler holds incomplete before it drops the oldest.
const PARTIAL_STAMPS: usize = 16;

/// Lock-step: one environment's messages gathered by header stamp until a stamp has all the
/// inputs an observation needs. DDS does not order topics, so the parts of a stamp may come in
/// any order, and a newer stamp may complete first.
#[derive(Debug)]
pub(super) struct Assembler {
    partial: BTreeMap<i64, Parts>,
    newest: i64,
}

/// What offering one message to the [`Assembler`] gave. (Moved once per step, like the
/// messages themselves: boxing the parts would cost an allocation per step for nothing.)
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub(super) enum Offer {
    /// Stamped no later than the observation already complete: ignored.
    Old,
    /// Its stamp still lacks an input.
    Waiting,
    /// Its stamp is complete: the observation's parts (older incomplete stamps are dropped).
    Complete(Parts),
}

impl Assembler {
    pub fn new() -> Self {
        Self {
            partial: BTreeMap::new(),
            newest: i64::MIN,
        }
    }

    /// The stamp of the newest complete observation (`i64::MIN` before the first).
    pub fn newest(&self) -> i64 {
        self.newest
    }

    /// Adds `input` (of `role`, stamped `stamp`, arrived `at`); `needs`: the roles a complete
    /// observation has.
    pub fn offer(
        &mut self,
        stamp: i64,
        role: Role,
        input: Input,
        at: Instant,
        needs: &[Role],
    ) -> Offer {
        if stamp <= self.newest {
            return Offer::Old;
        }
        let parts = self.partial.entry(stamp).or_default();
        parts.put(input, role, at);
        if needs.iter().all(|r| parts.has(*r)) {
            let parts = self.partial.remove(&stamp).unwrap_or_default();
            // Anything older can never complete now.
            self.partial = self.partial.split_off(&stamp);
            self.newest = stamp;
            return Offer::Complete(parts);
        }
        while self.partial.len() > PARTIAL_STAMPS {
            self.partial.pop_first();
        }
        Offer::Waiting
    }

    /// Forgets the incomplete stamps and the stamp order: a simulator started again counts its
    /// stamps from its own clock, which may be behind the simulated time of the one that stopped.
    pub fn restart(&mut self) {
        self.partial.clear();
        self.newest = i64::MIN;
    }
}

/// The step the node acted on and has not learnt from yet.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Pending {
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    pub decision: Decision,
}

/// An episode that ended, as the logs report it.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct EpisodeEnd {
    /// The feedback that ended it.
    pub feedback: StepFeedback,
    pub episode_return: f64,
    pub length: usize,
    /// How often each actor was chosen.
    pub chosen: Vec<u64>,
}

/// How the node answers an observation.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Answer {
    /// No command (the last observation of an episode: the simulator awaits none).
    Nothing,
    /// The zero command.
    Zero,
    /// Act on this observation (lock-step: unless the step budget is spent).
    Act(Vec<f32>),
}

/// An input refused: its kind (as counted) and a message naming what was wrong.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Rejected {
    pub kind: String,
    pub message: String,
}

impl From<FeatureError> for Rejected {
    fn from(e: FeatureError) -> Self {
        Self {
            kind: e.kind().to_string(),
            message: e.to_string(),
        }
    }
}

/// What one step asks of the node, in this order: count and report the rejection, store the
/// transition, close the episode, answer.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct StepOut {
    pub rejected: Option<Rejected>,
    pub store: Option<(Transition, Decision)>,
    pub ended: Option<EpisodeEnd>,
    pub answer: Answer,
    /// Free-running: the pending step was dropped, no step feedback having come since its
    /// command (the environment never stepped with it: it steps with the newest command).
    pub superseded: bool,
}

impl StepOut {
    fn answer(answer: Answer) -> Self {
        Self {
            rejected: None,
            store: None,
            ended: None,
            answer,
            superseded: false,
        }
    }
}

/// One environment's episode as the node lives it: the pending step, the episode's return,
/// length and actor choices so far.
#[derive(Debug)]
pub(super) struct Steps {
    pending: Option<Pending>,
    episode_return: f64,
    episode_len: usize,
    episode: u64,
    chosen: Vec<u64>,
    actors: usize,
}

impl Steps {
    /// A machine for an agent of `actors` actors.
    pub fn new(actors: usize) -> Self {
        Self {
            pending: None,
            episode_return: 0.0,
            episode_len: 0,
            episode: 0,
            chosen: Vec::new(),
            actors,
        }
    }

    /// Episodes this node has ended in this environment.
    pub fn episode(&self) -> u64 {
        self.episode
    }

    /// Steps into the current episode.
    pub fn episode_len(&self) -> usize {
        self.episode_len
    }

    /// The command for `action`, chosen by `decision`, went out for observation `obs`: the
    /// next step's outcome closes its transition.
    pub fn acted(&mut self, obs: Vec<f32>, action: Vec<f32>, decision: Decision) {
        self.pending = Some(Pending {
            obs,
            action,
            decision,
        });
    }

    /// `actor` chose a command that went out.
    pub fn chose(&mut self, actor: usize) {
        if self.chosen.len() < self.actors {
            self.chosen.resize(self.actors, 0);
        }
        if let Some(c) = self.chosen.get_mut(actor) {
            *c += 1;
        }
    }

    /// The pending step will not be learnt from (the zero command went out after it, the
    /// inputs went stale, a fault).
    pub fn forget(&mut self) {
        self.pending = None;
    }

    fn begin(&mut self, fb: &StepFeedback) {
        if fb.step == 0 {
            self.pending = None;
            self.episode_return = 0.0;
            self.episode_len = 0;
            self.chosen = vec![0; self.actors];
        }
    }

    fn end(&mut self, fb: &StepFeedback) -> EpisodeEnd {
        let end = EpisodeEnd {
            feedback: fb.clone(),
            episode_return: self.episode_return,
            length: self.episode_len,
            chosen: std::mem::replace(&mut self.chosen, vec![0; self.actors]),
        };
        self.episode += 1;
        self.episode_return = 0.0;
        self.episode_len = 0;
        self.pending = None;
        end
    }

    /// Lock-step, with the software stop holding: nothing is learnt across the step; the zero
    /// command answers it unless it ended the episode.
    pub fn lockstep_stopped(&mut self, fb: &StepFeedback) -> StepOut {
        self.begin(fb);
        self.pending = None;
        if fb.terminated || fb.truncated {
            let mut out = StepOut::answer(Answer::Nothing);
            out.ended = Some(self.end(fb));
            out
        } else {
            StepOut::answer(Answer::Zero)
        }
    }

    /// Lock-step: the observation `obs` (or why there is none) with its feedback `fb`, which
    /// arrived on `step_topic`. Its reward closes the pending step's transition; a step that
    /// ends the episode is answered with nothing, any other with the action for `obs`.
    pub fn lockstep(
        &mut self,
        fb: &StepFeedback,
        obs: Result<Vec<f32>, FeatureError>,
        step_topic: &str,
    ) -> StepOut {
        self.begin(fb);
        let first = fb.step == 0;
        let ended = fb.terminated || fb.truncated;
        let idle = if ended { Answer::Nothing } else { Answer::Zero };
        if !fb.reward.is_finite() {
            self.pending = None;
            let mut out = StepOut::answer(idle);
            out.rejected = Some(Rejected {
                kind: "non_finite".into(),
                message: format!("{step_topic}: reward is not finite"),
            });
            return out;
        }
        if !first {
            self.episode_return += fb.reward;
            self.episode_len += 1;
        }
        let obs = match obs {
            Ok(obs) => obs,
            Err(err) => {
                self.pending = None;
                let mut out = StepOut::answer(idle);
                out.rejected = Some(err.into());
                if ended {
                    out.ended = Some(self.end(fb));
                }
                return out;
            }
        };
        let mut out = StepOut::answer(Answer::Nothing);
        if let Some(p) = self.pending.take()
            && !first
        {
            out.store = Some((
                Transition {
                    obs: p.obs,
                    action: p.action,
                    reward: fb.reward as f32,
                    next_obs: obs.clone(),
                    terminated: fb.terminated,
                    truncated: fb.truncated,
                },
                p.decision,
            ));
        }
        if ended {
            out.ended = Some(self.end(fb));
        } else {
            out.answer = Answer::Act(obs);
        }
        out
    }

    /// Free-running: one control tick with the newest observation `obs` (or why there is none)
    /// and the `feedback` that arrived since the last tick. Their summed reward closes the
    /// pending step's transition: bootstrapped from `obs`, or terminal; a step across a reset
    /// or a time limit is not stored. The tick acts on `obs`.
    pub fn tick(
        &mut self,
        feedback: &[StepFeedback],
        obs: Result<Vec<f32>, FeatureError>,
    ) -> StepOut {
        let obs = match obs {
            Ok(obs) => obs,
            Err(err) => {
                self.pending = None;
                let mut out = StepOut::answer(Answer::Zero);
                out.rejected = Some(err.into());
                return out;
            }
        };
        let mut out = StepOut::answer(Answer::Nothing);
        let pending = self.pending.take();
        // A tick without feedback since the last leaves nothing to close its step with: the
        // environment did not step with its command, so the step is dropped (and counted).
        out.superseded = pending.is_some() && feedback.is_empty();
        if let Some(p) = pending
            && !feedback.is_empty()
        {
            let reward: f64 = feedback.iter().map(|f| f.reward).sum();
            let ended = feedback.iter().find(|f| f.terminated || f.truncated);
            let reset = feedback.iter().any(|f| f.step == 0);
            if reward.is_finite() {
                self.episode_return += reward;
                self.episode_len += feedback.len();
                match ended {
                    Some(f) if f.terminated => {
                        out.store = Some((
                            Transition {
                                next_obs: p.obs.clone(),
                                obs: p.obs,
                                action: p.action,
                                reward: reward as f32,
                                terminated: true,
                                truncated: false,
                            },
                            p.decision,
                        ));
                    }
                    None if !reset => {
                        out.store = Some((
                            Transition {
                                obs: p.obs,
                                action: p.action,
                                reward: reward as f32,
                                next_obs: obs.clone(),
                                terminated: false,
                                truncated: false,
                            },
                            p.decision,
                        ));
                    }
                    _ => {}
                }
                if let Some(f) = ended {
                    out.ended = Some(self.end(f));
                }
            } else {
                out.rejected = Some(Rejected {
                    kind: "non_finite".into(),
                    message: "step feedback reward is not finite".into(),
                });
            }
        }
        out.answer = Answer::Act(obs);
        out
    }
}

#[cfg(test)]
mod tests;
