//! The one loop over the node's events (subscriptions, learner replies, parameter changes,
//! service and lifecycle calls), timers and the shutdown signal; and what each lifecycle
//! transition does to the node: configure starts the learner (config, priors, checkpoint) and
//! the environments' topics, activate lets it act and learn, deactivate holds the zero command,
//! pauses learning and writes a checkpoint, cleanup stops the learner after its checkpoint and
//! releases the topics, shutdown ends the process. An unmanaged node (`node.lifecycle: false`)
//! is configured and activated at start.

use super::super::learner::{self, Reply};
use super::super::lifecycle::machine::{Outcome, State};
use super::super::{RunOptions, RunSummary, checkpoint_file};
use super::Event;
use super::configured::Configured;
use super::mode::ModeEvent;
use super::wiring::{Base, watchdog_interval};
use crate::config::node::ControlMode;
use anyhow::Result;
use std::collections::VecDeque;
use std::future::Future;
use std::path::PathBuf;
use std::time::Duration;
use tokio::sync::mpsc::{UnboundedReceiver, UnboundedSender};

/// How long a deactivation waits for its checkpoint to be on disk.
const CHECKPOINT_WAIT: Duration = Duration::from_secs(60);
/// How long the node stays up after answering a shutdown transition.
const SHUTDOWN_ANSWER: Duration = Duration::from_millis(500);

/// The node between its start and its end.
pub(super) struct Loop {
    base: Base,
    rx: UnboundedReceiver<Event>,
    tx: UnboundedSender<Event>,
    options: RunOptions,
    /// Configured: the learner and the environments.
    run: Option<Configured>,
    /// Events that came while a transition waited, handled before new ones.
    backlog: VecDeque<Event>,
    /// The summary of the last configured period that ended (a cleanup's).
    summary: RunSummary,
    last_checkpoint: Result<(), String>,
    /// A configure after a cleanup resumes from the checkpoint the cleanup wrote.
    resume: Option<PathBuf>,
    timeout: Duration,
    watchdog: tokio::time::Interval,
}

impl Loop {
    pub(super) fn new(
        base: Base,
        rx: UnboundedReceiver<Event>,
        tx: UnboundedSender<Event>,
        options: RunOptions,
    ) -> Self {
        let timeout = Duration::from_millis(options.config.node.watchdog_timeout_ms);
        Self {
            base,
            rx,
            tx,
            resume: options.resume.clone(),
            options,
            run: None,
            backlog: VecDeque::new(),
            summary: RunSummary::default(),
            last_checkpoint: Ok(()),
            timeout,
            watchdog: watchdog_interval(timeout),
        }
    }

    /// Runs until `shutdown` resolves, the time or step budget is spent, a fault ends the run,
    /// or a lifecycle shutdown.
    pub(super) async fn run(&mut self, shutdown: impl Future<Output = ()>) -> Result<()> {
        if self.base.lifecycle.is_none() {
            let config = learner::lock(&self.base.live).clone();
            let mut run = Configured::start(
                &mut self.base,
                &self.options,
                config,
                self.resume.clone(),
                &self.tx,
            )?;
            run.activate();
            self.run = Some(run);
        }
        let nc = &self.options.config.node;
        let (status_period, control_period) = (
            Duration::from_secs_f64(nc.status_period_s),
            Duration::from_secs_f64(1.0 / nc.rate_hz),
        );
        let free_running = nc.mode == ControlMode::FreeRunning;
        // The learner's health: a dead learner thread is found within one tick.
        let mut health = tokio::time::interval(Duration::from_millis(50));
        health.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let mut status = tokio::time::interval(status_period);
        status.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let mut control = tokio::time::interval(control_period);
        control.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        // --health-csv: a row every period, the first one period after the start
        let health_period = self.options.health_period.max(Duration::from_millis(100));
        let logging = self.options.health_csv.is_some();
        let mut health_rows =
            tokio::time::interval_at(tokio::time::Instant::now() + health_period, health_period);
        health_rows.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let max_duration = self.options.max_duration;
        let budget = async {
            match max_duration {
                Some(d) => tokio::time::sleep(d).await,
                None => std::future::pending().await,
            }
        };
        tokio::pin!(budget);
        tokio::pin!(shutdown);

        loop {
            if let Some(event) = self.backlog.pop_front() {
                if self.event(event).await? {
                    return Ok(());
                }
                continue;
            }
            let configured = self.run.is_some();
            tokio::select! {
                biased;
                _ = &mut shutdown => {
                    tracing::info!("shutting down");
                    return Ok(());
                }
                _ = &mut budget => {
                    tracing::info!("time budget spent");
                    return Ok(());
                }
                Some(event) = self.rx.recv() => {
                    if self.event(event).await? {
                        return Ok(());
                    }
                }
                _ = control.tick(), if free_running && configured => {
                    let timeout = self.timeout;
                    if let Some(r) = &mut self.run
                        && r.ctl.control_tick(&r.learner, timeout)
                    {
                        return Ok(());
                    }
                }
                _ = self.watchdog.tick(), if !free_running && configured => {
                    if let Some(r) = &mut self.run {
                        r.ctl.watchdog(self.timeout);
                    }
                }
                _ = health.tick() => self.health()?,
                _ = health_rows.tick(), if logging && configured => {
                    if let Some(r) = &mut self.run {
                        r.ctl.write_health_row(&r.learner, self.timeout);
                    }
                }
                _ = status.tick(), if configured => {
                    if let Some(r) = &mut self.run {
                        r.ctl.check_listeners(&self.base.node);
                        r.ctl.publish_status(&r.learner, &self.base.status_pub);
                        r.ctl.publish_diagnostics(&r.learner, &self.base.diagnostics_pub, None);
                    }
                }
            }
        }
    }

    /// The learner's health and the software stop, every 50 ms.
    fn health(&mut self) -> Result<()> {
        if let Some(r) = &mut self.run
            && let Some(why) = r.learner.failure()
        {
            r.ctl
                .publish_diagnostics(&r.learner, &self.base.diagnostics_pub, Some(&why));
            return Err(r.ctl.fail_safe(&why));
        }
        let mut latest = None;
        while let Ok(Some((m, _))) = self.base.enable_sub.take() {
            latest = Some(m.data);
        }
        let enable = &mut self.base.enable;
        // Asked only once a value has come (ros2-client logs an error for a reader that no
        // writer has matched yet), and only where a lost publisher matters.
        let publishers = if enable.required && (latest.is_some() || enable.value.is_some()) {
            self.base.enable_sub.get_publisher_count(&self.base.node)
        } else {
            0
        };
        let enabled = enable.update(latest, publishers);
        if let Some(r) = &mut self.run {
            r.ctl.mode.on(ModeEvent::Enable(enabled));
        }
        Ok(())
    }

    /// One event; `Ok(true)` ends the run.
    async fn event(&mut self, event: Event) -> Result<bool> {
        match event {
            Event::Lifecycle((transition, reply)) => {
                let (success, end) = self.change_state(&transition).await;
                let _ = reply.send(success);
                if end {
                    // the shutdown's answer goes out (and is acknowledged) before DDS closes
                    tokio::time::sleep(SHUTDOWN_ANSWER).await;
                }
                return Ok(end);
            }
            Event::Parameter(name, value) => match &mut self.run {
                Some(r) => {
                    if let Some(t) = r.ctl.set_parameter(&name, &value, &r.learner) {
                        self.timeout = t;
                        self.watchdog = watchdog_interval(t);
                    }
                }
                None => tracing::info!("parameter {name} set: in effect from the next configure"),
            },
            Event::Service((_, reply)) if self.run.is_none() => {
                let _ = reply.send((
                    false,
                    "the node is unconfigured: configure it first (~/change_state)".into(),
                ));
            }
            event => {
                if let Some(r) = &mut self.run {
                    return r.ctl.handle(event, &r.learner);
                }
            }
        }
        Ok(false)
    }

    /// A `~/change_state` call: the transition it asks for, carried out; `(success, end)`.
    async fn change_state(&mut self, asked: &crate::msgs::lifecycle::Transition) -> (bool, bool) {
        let Some(lifecycle) = &self.base.lifecycle else {
            return (false, false);
        };
        let edge = match lifecycle.begin(asked) {
            Ok(edge) => edge,
            Err(why) => {
                tracing::warn!("~/change_state: {why}");
                return (false, false);
            }
        };
        let outcome = match edge.goal {
            State::Configuring => self.configure(),
            State::Activating => {
                if let Some(r) = &mut self.run {
                    r.activate();
                }
                tracing::info!("activated: acting and learning");
                Outcome::Success
            }
            State::Deactivating => {
                self.deactivate().await;
                Outcome::Success
            }
            State::CleaningUp | State::ShuttingDown => {
                self.release(false).await;
                Outcome::Success
            }
            other => unreachable!("no primary transition leads to {}", other.label()),
        };
        let Some(lifecycle) = &self.base.lifecycle else {
            unreachable!("a lifecycle node stays one");
        };
        let state = lifecycle.finish(outcome);
        if outcome != Outcome::Success {
            tracing::warn!(
                "~/change_state: {} failed: the node is {}",
                edge.label,
                state.label()
            );
        }
        (outcome == Outcome::Success, state == State::Finalized)
    }

    /// Configure: the config as the parameters have set it, checked; the learner with its
    /// priors and checkpoint; the environments' topics. A failure is logged with its cause and
    /// leaves the node unconfigured.
    fn configure(&mut self) -> Outcome {
        let config = learner::lock(&self.base.live).clone();
        match Configured::start(
            &mut self.base,
            &self.options,
            config,
            self.resume.clone(),
            &self.tx,
        ) {
            Ok(run) => {
                self.run = Some(run);
                tracing::info!("configured: inactive, holding the zero command until activated");
                Outcome::Success
            }
            Err(e) => {
                tracing::error!("configure failed: {e:#}");
                Outcome::Failure
            }
        }
    }

    /// Deactivate: the zero command, learning paused, and a checkpoint waited for (a failed one
    /// is logged as the error it is; the node is inactive either way, its robot stopped).
    async fn deactivate(&mut self) {
        let Some(r) = &mut self.run else {
            return;
        };
        let Some(file) = r.deactivate() else {
            tracing::info!(
                "deactivated: zero command held, learning paused (no checkpoint directory)"
            );
            return;
        };
        let deadline = tokio::time::Instant::now() + CHECKPOINT_WAIT;
        loop {
            match tokio::time::timeout_at(deadline, self.rx.recv()).await {
                Ok(Some(Event::Learner(Reply::Checkpointed { path, result }))) if path == file => {
                    // logged (and its failure named) by `checkpointed`
                    let _ = r.ctl.checkpointed(path, result);
                    return;
                }
                Ok(Some(Event::Learner(reply))) => {
                    // a late action is not published: no stamp is awaited any more
                    let _ = r.ctl.handle(Event::Learner(reply), &r.learner);
                }
                Ok(Some(other)) => self.backlog.push_back(other),
                Ok(None) => return,
                Err(_) => {
                    tracing::error!(
                        "deactivate: checkpoint {} not written within {} s",
                        file.display(),
                        CHECKPOINT_WAIT.as_secs()
                    );
                    return;
                }
            }
        }
    }

    /// Cleanup, shutdown and the end of the node: the learner stopped after its last checkpoint
    /// (`failed`: a fault ends the run), the environments' topics released; the next configure
    /// resumes from that checkpoint.
    async fn release(&mut self, failed: bool) {
        let Some(run) = self.run.take() else {
            return;
        };
        let dir = run.ctl.checkpoint_dir.clone();
        let (summary, last) = run
            .finish(&mut self.rx, &mut self.backlog, &self.base, failed)
            .await;
        if last.is_ok()
            && let Some(d) = dir
            && checkpoint_file(&d).exists()
        {
            self.resume = Some(d);
        }
        tracing::info!(
            "released: {} transitions stored, {} episodes in this configured period",
            summary.transitions,
            summary.episodes
        );
        self.summary = summary;
        self.last_checkpoint = last;
    }

    /// The end of the node: a configured run finished (its last checkpoint written); its
    /// summary (or the last configured period's), DDS to close, the last checkpoint's outcome.
    pub(super) async fn finish(mut self, failed: bool) -> (RunSummary, Base, Result<(), String>) {
        self.release(failed).await;
        (self.summary, self.base, self.last_checkpoint)
    }
}
