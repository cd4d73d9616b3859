//! What the node publishes: the command for an action (through the configured limiters) or
//! the zero command, the actor selection and its CSV row, TrainingStatus and /diagnostics; and
//! the fail-safe stop.

use super::super::learner::{self, Learner};
use super::super::run_logs::{self, joined};
use super::super::{checkpoint_file, diagnostics};
use super::Controller;
use crate::apc::Decision;
use crate::features::FeatureError;
use crate::features::command::CommandType;
use crate::msgs::{ActorSelection, DiagnosticArray, Header, Time, TrainingStatus};
use ros2_client::Publisher;

impl Controller {
    /// Publishes the answer to an observation: the action's command (remembered as the pending
    /// step), or the zero command when there is no usable action.
    pub(super) fn answer(
        &mut self,
        env: usize,
        header: &Header,
        obs: Vec<f32>,
        result: Result<(Vec<f32>, Decision), String>,
    ) {
        match result {
            Ok((mut action, mut decision)) => {
                // node.command.limits: the command and the stored step are the limited action
                if let Some(l) = &mut self.envs[env].limiter {
                    let mut a: Vec<f64> = action.iter().map(|&x| f64::from(x)).collect();
                    let hits = l.apply(&mut a);
                    if hits.speed || hits.accel {
                        self.summary.limited += 1;
                        decision.action_clamped = true;
                        action = a.iter().map(|&x| x as f32).collect();
                    }
                }
                // node.command.limit_joints: likewise, in joint velocities
                let e = &mut self.envs[env];
                if let Some(l) = &mut e.joint_limiter {
                    let scale = self.config.node.command.scale;
                    let mut v: Vec<f64> = action.iter().map(|&x| f64::from(x) * scale).collect();
                    if l.apply(&mut v, e.joint_positions.as_deref()).any() {
                        self.summary.limited += 1;
                        decision.action_clamped = true;
                        action = v.iter().map(|&x| (x / scale) as f32).collect();
                    }
                }
                if self.publish_action(env, header, &action, &decision) {
                    self.envs[env].steps.acted(obs, action, decision);
                }
            }
            // node.remote.on_learner_lost: zero (logged when the link was lost)
            Err(err) if err == crate::ros::fleet::ZERO_WHILE_LOST => {
                self.publish_zero(env, header);
            }
            Err(err) => {
                self.reject(env, "non_finite_action", &format!("no action: {err}"));
                self.publish_zero(env, header);
            }
        }
    }

    /// Publishes the command for `action` and the decision; `false` when it had to be zero.
    pub(super) fn publish_action(
        &mut self,
        env: usize,
        header: &Header,
        action: &[f32],
        decision: &Decision,
    ) -> bool {
        let kind = self.config.node.command.kind;
        let action64: Vec<f64> = action.iter().map(|&a| f64::from(a)).collect();
        let header = &self.command_header(header);
        match self.mapping.command(kind, &action64, header) {
            Ok(mapped) => {
                let e = &mut self.envs[env];
                if let Err(err) = e.publish_command(mapped.command) {
                    tracing::error!("{}: cannot publish the command: {err}", e.namespace);
                }
                self.summary.commands += 1;
                e.steps.chose(decision.chosen);
                let sel = ActorSelection {
                    header: header.clone(),
                    chosen: decision.chosen as u32,
                    actor_names: self.actor_names.clone(),
                    probabilities: decision.probabilities.clone(),
                    q_values: decision.q_values.clone(),
                    warmup: decision.warmup,
                    action_clamped: decision.action_clamped || mapped.clamped,
                };
                if let Some(csv) = &mut self.selection_csv {
                    let row = run_logs::SelectionRow {
                        env: e.namespace.clone(),
                        episode: e.steps.episode(),
                        step: e.steps.episode_len() as u64,
                        chosen: sel.chosen,
                        warmup: u8::from(sel.warmup),
                        probabilities: joined(&sel.probabilities, 4),
                        q_values: joined(&sel.q_values, 3),
                    }
                    .to_line();
                    if let Err(m) = csv.append(&row) {
                        self.warn.warn("selection_csv", &m);
                    }
                }
                if let Err(err) = e.selection.publish(sel) {
                    self.warn.warn(
                        "publish_selection",
                        &format!("{}: cannot publish ActorSelection: {err:?}", e.namespace),
                    );
                }
                true
            }
            Err(err) => {
                self.reject(env, "non_finite_action", &format!("action refused: {err}"));
                self.publish_zero(env, header);
                false
            }
        }
    }

    /// A fault the node cannot recover from (the learner thread is gone, a checkpoint cannot be
    /// written): every environment gets the zero command, nothing more is stored or learned,
    /// and the run ends with an error naming the cause and the last good checkpoint.
    pub(super) fn fail_safe(&mut self, why: &str) -> anyhow::Error {
        tracing::error!("{why}: zero command on every environment, learning stopped");
        self.mode.on(super::mode::ModeEvent::Fault);
        for env in 0..self.envs.len() {
            let header = Header {
                stamp: Time::from_nanos(self.envs[env].assembler.newest().max(0)),
                frame_id: String::new(),
            };
            self.publish_zero(env, &header);
            self.envs[env].liveness.cancel_awaiting();
            self.envs[env].steps.forget();
        }
        let last = self
            .checkpoint_dir
            .as_ref()
            .map(|d| checkpoint_file(d))
            .filter(|f| f.exists());
        anyhow::anyhow!(
            "{why}; the robot was sent the zero command and learning stopped; {}",
            match last {
                Some(f) => format!("the last good checkpoint is {}", f.display()),
                None => "no checkpoint had been written".to_string(),
            }
        )
    }

    /// The header a command goes out with: the stamp it answers (lock-step) or the time it was
    /// made (free-running), and for TwistStamped the configured frame.
    pub(super) fn command_header(&self, header: &Header) -> Header {
        Header {
            stamp: header.stamp,
            frame_id: match self.config.node.command.kind {
                CommandType::TwistStamped => self.config.node.command.frame_id.clone(),
                _ => header.frame_id.clone(),
            },
        }
    }

    pub(super) fn publish_zero(&mut self, env: usize, header: &Header) {
        let kind = self.config.node.command.kind;
        let header = &self.command_header(header);
        match self.mapping.zero(kind, header) {
            Ok(zero) => {
                let e = &mut self.envs[env];
                if let Some(l) = &mut e.limiter {
                    l.stopped();
                }
                if let Some(l) = &mut e.joint_limiter {
                    l.stopped();
                }
                if let Err(err) = e.publish_command(zero) {
                    tracing::error!("{}: cannot publish the zero command: {err}", e.namespace);
                }
                self.summary.zero_commands += 1;
            }
            Err(err) => tracing::error!("cannot build the zero command: {err}"),
        }
    }

    /// Once a status period: an environment that was sent commands while no subscriber of the
    /// command's type was matched on its topic is counted (`RunSummary::unheard`) and warned
    /// about, naming the topic and the type: its commands reach no one.
    pub(super) fn check_listeners(&mut self, node: &ros2_client::Node) {
        let kind = self.config.node.command.kind;
        for e in &mut self.envs {
            let sent = std::mem::take(&mut e.unchecked_commands);
            if sent > 0 && e.command.subscribers(node) == 0 {
                self.summary.unheard += 1;
                self.warn.warn(
                    "unheard_commands",
                    &format!(
                        "{}: {sent} command(s) of type {kind:?} on {} reached no subscriber: none \
                         of that type is matched there (one of another type is not)",
                        e.namespace, e.command_topic
                    ),
                );
            }
        }
    }

    pub(super) fn reject_feature(&mut self, env: usize, err: &FeatureError) {
        self.reject(env, err.kind(), &err.to_string());
    }

    pub(super) fn reject(&mut self, env: usize, kind: &str, message: &str) {
        *self.summary.rejected.entry(kind.to_string()).or_default() += 1;
        let ns = &self.envs[env].namespace;
        self.warn.warn(
            &format!("{env}/{kind}"),
            &format!("{ns}: rejected input ({kind}): {message}; zero command"),
        );
    }

    /// The node's health on /diagnostics ([`diagnostics`]); `failure`: the learner has died.
    pub(super) fn publish_diagnostics(
        &mut self,
        learner: &Learner,
        publisher: &Publisher<DiagnosticArray>,
        failure: Option<&str>,
    ) {
        let s = learner::lock(&learner.stats).clone();
        let rejected: u64 = self.summary.rejected.values().sum();
        let stale = self.summary.stale;
        let health = diagnostics::Health {
            enabled: self.mode.enabled(),
            inactive: !self.mode.active(),
            rejected: (rejected, rejected - self.reported.0.min(rejected)),
            stale: (stale, stale - self.reported.1.min(stale)),
            zero_commands: self.summary.zero_commands,
            limited: self.summary.limited,
            steps: s.steps,
            update_rounds: s.update_rounds,
            learning: s.steps >= s.learning_starts,
            paused: self.learning_paused,
            learner_failure: failure.map(String::from),
            remote: s.remote.clone(),
        };
        self.reported = (rejected, stale);
        let header = Header {
            stamp: Time::from_nanos(self.now_ns()),
            frame_id: String::new(),
        };
        let report = diagnostics::report(&self.config.node.fully_qualified_name(), header, &health);
        if let Err(err) = publisher.publish(report) {
            self.warn.warn(
                "publish_diagnostics",
                &format!("cannot publish /diagnostics: {err:?}"),
            );
        }
    }

    /// `--health-csv`: the period's row (see [`crate::ros::health_log`]).
    pub(super) fn write_health_row(&mut self, learner: &Learner, watchdog: std::time::Duration) {
        let Some(log) = &mut self.health_log else {
            return;
        };
        let counts = {
            let s = learner::lock(&learner.stats);
            crate::ros::health_log::Counts {
                steps: s.steps,
                update_rounds: s.remote.as_ref().map_or(s.update_rounds, |r| r.version),
                commands: self.summary.commands,
                zero_commands: self.summary.zero_commands,
                superseded: self.summary.superseded,
            }
        };
        let gaps = self.envs.iter_mut().map(|e| &mut e.gaps);
        if let (_, Err(m)) = log.row(counts, gaps, watchdog) {
            self.warn.warn("health_csv", &m);
        }
    }

    pub(super) fn publish_status(
        &mut self,
        learner: &Learner,
        publisher: &Publisher<TrainingStatus>,
    ) {
        let s = learner::lock(&learner.stats).clone();
        let after_warmup = s.steps.saturating_sub(s.learning_starts);
        let status = TrainingStatus {
            header: Header {
                stamp: Time::from_nanos(self.now_ns()),
                frame_id: String::new(),
            },
            steps: s.steps,
            episodes: self.summary.episodes,
            actor_names: s.actor_names.clone(),
            updates: s.updates.clone(),
            critic_loss: s.critic_loss.clone(),
            actor_loss: s.actor_loss.clone(),
            alpha: s.alpha.clone(),
            latents_out_of_bound: s.latents_out_of_bound.clone(),
            updates_per_step: if after_warmup == 0 {
                0.0
            } else {
                s.update_rounds as f64 / after_warmup as f64
            },
            success_rate: self.success_rate(),
            episode_return: self.last_return,
            rejected_inputs: self.summary.rejected.values().sum(),
            zero_commands: self.summary.zero_commands,
            stale_inputs: self.summary.stale,
            limited_commands: self.summary.limited,
            learner_link: s
                .remote
                .as_ref()
                .map_or(String::new(), |r| r.link.name().into()),
            snapshot_version: s.remote.as_ref().map_or(0, |r| r.version),
            snapshot_age_s: s
                .remote
                .as_ref()
                .and_then(|r| r.snapshot_age_s)
                .unwrap_or(f64::NAN),
        };
        tracing::debug!(
            "status: steps {} episodes {} success {:.2} rejected {} zero {}",
            status.steps,
            status.episodes,
            status.success_rate,
            status.rejected_inputs,
            status.zero_commands
        );
        if let Err(err) = publisher.publish(status) {
            self.warn.warn(
                "publish_status",
                &format!("cannot publish TrainingStatus: {err:?}"),
            );
        }
    }
}
