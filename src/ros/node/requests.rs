//! What is asked of the node at run time: a settable parameter, a service call
//! (`~/save_checkpoint`, `~/set_learning`, `~/set_explore`), a checkpoint's outcome.

use super::super::learner::{Learner, Request};
use super::super::{checkpoint_file, params, services};
use super::Controller;
use crate::apc::ActMode;
use std::path::PathBuf;
use std::time::Duration;

impl Controller {
    /// Applies a settable parameter (validated by [`params::check`]) and logs it; returns the
    /// new watchdog timeout when that changed.
    pub(super) fn set_parameter(
        &mut self,
        name: &str,
        value: &ros2_client::ParameterValue,
        learner: &Learner,
    ) -> Option<Duration> {
        let updated = match params::check(&self.config, name, value) {
            Ok(c) => c,
            Err(e) => {
                tracing::error!("parameter {name}: {e}");
                return None;
            }
        };
        let (old, new) = (&self.config, &updated);
        let mut timeout = None;
        match name {
            "apc.eta" => {
                tracing::info!("parameter apc.eta: {} -> {}", old.apc.eta, new.apc.eta);
                let _ = learner.requests.send(Request::SetEta(new.apc.eta));
                if let Some(p) = &mut self.policy {
                    p.eta = new.apc.eta;
                }
            }
            "node.watchdog_timeout_ms" => {
                tracing::info!(
                    "parameter node.watchdog_timeout_ms: {} -> {}",
                    old.node.watchdog_timeout_ms,
                    new.node.watchdog_timeout_ms
                );
                timeout = Some(Duration::from_millis(new.node.watchdog_timeout_ms));
            }
            "node.warn_period_s" => {
                tracing::info!(
                    "parameter node.warn_period_s: {} -> {}",
                    old.node.warn_period_s,
                    new.node.warn_period_s
                );
                self.warn.period = Duration::from_secs_f64(new.node.warn_period_s);
            }
            other => tracing::error!("parameter {other}: no run-time effect defined"),
        }
        self.config = updated;
        timeout
    }

    /// A checkpoint's outcome: logged, answered to a waiting `~/save_checkpoint`; a failure is
    /// returned as the message naming the file and the cause.
    pub(super) fn checkpointed(
        &mut self,
        path: PathBuf,
        result: Result<u64, String>,
    ) -> Result<(), String> {
        let answer = match &result {
            Ok(steps) => (
                true,
                format!("checkpoint {} at step {steps}", path.display()),
            ),
            Err(e) => (false, format!("checkpoint {} failed: {e}", path.display())),
        };
        if let Some(i) = self.pending_saves.iter().position(|(p, _)| *p == path) {
            let (_, reply) = self.pending_saves.remove(i);
            let _ = reply.send(answer.clone());
        }
        match result {
            Ok(_) => {
                tracing::info!("{}", answer.1);
                self.summary.checkpoint = Some(path);
                Ok(())
            }
            Err(_) => {
                tracing::error!("{}", answer.1);
                Err(answer.1)
            }
        }
    }

    /// Answers a service call ([`services`]); a checkpoint is answered once it is written.
    pub(super) fn service(
        &mut self,
        call: services::Call,
        reply: tokio::sync::oneshot::Sender<(bool, String)>,
        learner: &Learner,
    ) {
        use services::Call;
        let sent = |r: Request| learner.requests.send(r).is_ok();
        // a SetBool's answer: what it switched to, logged, or why it could not
        let switched = |ok: bool, service: &str, what: &str| {
            if ok {
                tracing::info!("{service}: {what}");
                (true, what.to_string())
            } else {
                (false, "the learner has stopped".to_string())
            }
        };
        let answer = match call {
            Call::SaveCheckpoint => match &self.checkpoint_dir {
                None => (
                    false,
                    "no checkpoint directory: start apc run with --checkpoint-dir DIR or set \
                     node.checkpoint.dir"
                        .to_string(),
                ),
                Some(dir) => {
                    let file = checkpoint_file(dir);
                    if sent(Request::Checkpoint(file.clone())) {
                        tracing::info!("~/save_checkpoint: writing {}", file.display());
                        self.pending_saves.push((file, reply));
                        return;
                    }
                    (false, "the learner has stopped".to_string())
                }
            },
            Call::SetLearning(on) => {
                let what = match (on, self.mode.active()) {
                    (true, true) => "learning resumed",
                    (true, false) => "learning resumes when the node is activated",
                    (false, _) => "learning paused",
                };
                let ok = sent(Request::SetLearning(on && self.mode.active()));
                if ok {
                    self.learning_paused = !on;
                }
                switched(ok, "~/set_learning", what)
            }
            Call::SetExplore(on) => {
                let what = if on {
                    "exploring (sampled latents and actor)"
                } else {
                    "acting deterministically (mean latents, most probable actor)"
                };
                let ok = sent(Request::SetExplore(on));
                if ok {
                    self.act_mode = if on {
                        ActMode::Explore
                    } else {
                        ActMode::Deterministic
                    };
                }
                switched(ok, "~/set_explore", what)
            }
        };
        let _ = reply.send(answer);
    }
}
