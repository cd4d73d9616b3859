//! Carrying out what the step machine asks ([`super::steps::StepOut`]): a rejection counted and
//! warned, a transition sent to the learner (and the checkpoints and step budget that count
//! them), an episode logged, the zero command.

use super::super::checkpoint_file;
use super::super::learner::{self, Learner, Request};
use super::super::run_logs::{self, joined};
use super::Controller;
use super::steps::{Answer, EpisodeEnd, StepOut};
use crate::apc::Decision;
use crate::msgs::Header;
use crate::replay::Transition;

impl Controller {
    /// Carries out `out` for environment `env` (a zero command goes out with `header`);
    /// returns whether the step budget is spent and the observation to act on, if any.
    pub(super) fn carry_out(
        &mut self,
        env: usize,
        out: StepOut,
        header: &Header,
        learner: &Learner,
    ) -> (bool, Option<Vec<f32>>) {
        if let Some(r) = out.rejected {
            self.reject(env, &r.kind, &r.message);
        }
        if out.superseded {
            self.summary.superseded += 1;
        }
        let mut done = false;
        if let Some((transition, decision)) = out.store {
            done = self.store(learner, transition, decision);
        }
        if let Some(end) = out.ended {
            self.end_episode(env, end, learner);
        }
        match out.answer {
            Answer::Nothing => (done, None),
            Answer::Zero => {
                self.publish_zero(env, header);
                (done, None)
            }
            Answer::Act(obs) => (done, Some(obs)),
        }
    }

    /// Sends a transition to the learner; `true` when the step budget is spent.
    fn store(&mut self, learner: &Learner, transition: Transition, decision: Decision) -> bool {
        if learner
            .requests
            .send(Request::Observe {
                transition,
                decision,
            })
            .is_err()
        {
            tracing::error!("the learner thread is gone: a transition was not stored");
            return false;
        }
        self.summary.transitions += 1;
        let steps = learner.resumed_steps + self.summary.transitions;
        let now = std::time::Instant::now();
        if self.learning_clock.is_none()
            && self.config.node.acting.learn
            && steps > self.config.apc.learning_starts
        {
            self.learning_clock = Some((now, self.summary.transitions));
        }
        self.last_store = Some(now);
        let every = self.config.node.checkpoint.every_steps;
        if every > 0
            && steps.is_multiple_of(every)
            && let Some(dir) = &self.checkpoint_dir
        {
            let _ = learner
                .requests
                .send(Request::Checkpoint(checkpoint_file(dir)));
        }
        if let Some(pb) = &self.progress {
            pb.set_position(self.summary.transitions);
        }
        self.max_steps
            .is_some_and(|m| self.summary.transitions >= m)
    }

    /// Logs an episode that ended, appends its `episodes.csv` row and reports it.
    fn end_episode(&mut self, env: usize, end: EpisodeEnd, learner: &Learner) {
        let fb = &end.feedback;
        let (ret, len) = (end.episode_return, end.length);
        let e = &self.envs[env];
        tracing::info!(
            "{} episode {}: return {ret:.2}, {len} steps, {}",
            e.namespace,
            fb.episode,
            if fb.success {
                "success"
            } else if fb.terminated {
                "terminated"
            } else {
                "truncated"
            }
        );
        if let Some(csv) = &mut self.csv {
            let chosen: Vec<String> = end.chosen.iter().map(u64::to_string).collect();
            // The learner's latest per-actor figures (NaN before its first update).
            let (mean_q, mean_log_pi, out_of_bound) = {
                let s = learner::lock(&learner.stats);
                (
                    joined(&s.mean_q, 3),
                    joined(&s.mean_log_pi, 4),
                    joined(&s.latents_out_of_bound, 4),
                )
            };
            let row = run_logs::EpisodeRow {
                env: e.namespace.clone(),
                episode: u64::from(fb.episode),
                end_step: self.step_offset + self.summary.transitions,
                length: len as u64,
                episode_return: ret,
                success: u8::from(fb.success),
                chosen_per_actor: chosen.join(";"),
                mean_q,
                mean_log_pi,
                latents_out_of_bound: out_of_bound,
            }
            .to_line();
            if let Err(m) = csv.append(&row) {
                self.warn.warn("episodes_csv", &m);
            }
        }
        self.summary.episodes += 1;
        self.recent.push_back(fb.success);
        while self.recent.len() > 20 {
            self.recent.pop_front();
        }
        self.last_return = ret;
        if let Some(pb) = &self.progress {
            let favoured = crate::apc::favoured_actor(&self.actor_names, &end.chosen);
            pb.set_message(format!(
                "episodes {} | success {:.0}% (last 20) | return {ret:.1} | favours {favoured}",
                self.summary.episodes,
                100.0 * self.success_rate()
            ));
        }
    }

    pub(super) fn success_rate(&self) -> f64 {
        if self.recent.is_empty() {
            return 0.0;
        }
        self.recent.iter().filter(|s| **s).count() as f64 / self.recent.len() as f64
    }
}
