//! The node while configured: the learner thread (the agent with its priors and checkpoint)
//! and every environment's topics, held by the [`Controller`]; how they start (a lifecycle
//! configure, or the start of an unmanaged node), are activated and deactivated, and end
//! (cleanup, shutdown, the end of the run) with the last checkpoint.

use super::super::learner::{self, Learner, Reply, Request};
use super::super::{RunOptions, RunSummary, checkpoint_file, latency, resume_file, run_logs};
use super::env::{EnvState, command_mapping};
use super::mode::{ModeEvent, NodeMode};
use super::wiring::Base;
use super::{Controller, Event, acting_summary};
use crate::config::Config;
use crate::msgs::{Header, Time};
use crate::ros::run_logs::CsvLog;
use crate::ros::warn::Warner;
use crate::task_features::TaskFeatures;
use anyhow::{Result, bail};
use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::Duration;
use tokio::sync::mpsc::{UnboundedReceiver, UnboundedSender};

/// What `config` and `options` ask that can be refused before anything starts: the features,
/// the command's size against the task, a resume with a remote learner. The features and the
/// command's mapping when they can be had.
pub(super) fn check(
    options: &RunOptions,
    config: &Config,
) -> Result<(TaskFeatures, crate::features::command::CommandMapping)> {
    let features = TaskFeatures::from_config(config).map_err(anyhow::Error::msg)?;
    let mapping = command_mapping(config)?;
    if mapping.action_dim() != config.task.action_dim {
        bail!(
            "node.command: the command takes {} actions but task.action_dim is {}",
            mapping.action_dim(),
            config.task.action_dim
        );
    }
    if config.node.learner == crate::config::node::LearnerPlace::Remote && options.resume.is_some()
    {
        bail!("--resume: node.learner is remote, and the learner (apc learn --resume) resumes");
    }
    Ok((features, mapping))
}

/// The learner and the controller of a configured node.
pub(super) struct Configured {
    pub(super) learner: Learner,
    pub(super) ctl: Controller,
}

impl Configured {
    /// Starts the learner (priors, and the checkpoint in `resume` if given) and subscribes every
    /// environment, for `config` (the file with the parameters set so far); the node acts once
    /// [`Configured::activate`]d.
    pub(super) fn start(
        base: &mut Base,
        options: &RunOptions,
        config: Config,
        resume: Option<PathBuf>,
        tx: &UnboundedSender<Event>,
    ) -> Result<Self> {
        config.validate("the configuration with its parameters")?;
        let (features, mapping) = check(options, &config)?;
        let nc = &config.node;
        let checkpoint_dir = options
            .checkpoint_dir
            .clone()
            .or_else(|| options.resume.clone())
            .or_else(|| nc.checkpoint.dir.as_ref().map(PathBuf::from));
        let checkpoint_dir = if nc.learner == crate::config::node::LearnerPlace::Remote {
            if checkpoint_dir.is_some() {
                tracing::info!(
                    "node.learner is remote: the learner writes the checkpoints; none are written here"
                );
            }
            None
        } else {
            checkpoint_dir
        };
        let resume = resume.as_deref().map(resume_file).transpose()?;

        // node.learner: remote: the learner's topics on this node, read and written on the
        // learner thread's place
        let link = match nc.learner {
            crate::config::node::LearnerPlace::Local => None,
            crate::config::node::LearnerPlace::Remote => Some(
                super::super::fleet::robot::RobotLink::new(&mut base.node, &config)?,
            ),
        };
        let reply_tx = tx.clone();
        let learner = Learner::start(
            config.clone(),
            resume,
            options.demos.clone(),
            options.inject_learner_panic_at,
            options.windows_csv.clone(),
            link,
            move |r| {
                // Fails only once the control loop is gone (shutting down): nothing to tell.
                let _ = reply_tx.send(Event::Learner(r));
            },
        )?;
        // not learning until activated
        let _ = learner.requests.send(Request::SetLearning(false));
        let actor_names = learner::lock(&learner.stats).actor_names.clone();

        let env_namespaces: Vec<String> = nc
            .environments
            .iter()
            .map(|e| nc.environment_namespace(e))
            .collect();
        let mut envs = Vec::new();
        for (i, ns) in env_namespaces.iter().enumerate() {
            envs.push(EnvState::new(
                i,
                ns,
                actor_names.len(),
                &mut base.node,
                &config,
                &features,
                tx,
            )?);
        }
        tracing::info!(
            "node {} on domain {}: {} environment(s) {:?}, {:?} mode, actors {:?}, command {:?} on {}",
            nc.fully_qualified_name(),
            options.domain_id,
            envs.len(),
            env_namespaces,
            nc.mode,
            actor_names,
            nc.command.kind,
            envs.iter()
                .map(|e| e.command_topic.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
        if learner.resumed_steps > 0 {
            tracing::info!("resumed at step {}", learner.resumed_steps);
        }
        tracing::info!("{}", acting_summary(&config, learner.resumed_steps));

        let ctl = Controller {
            step_roles: super::step_roles(&features),
            needs: super::step_roles(&features)
                .into_iter()
                .chain([super::Role::Step])
                .collect(),
            features,
            mapping,
            envs,
            actor_names,
            summary: RunSummary::default(),
            latencies: latency::Latencies::default(),
            health_log: match &options.health_csv {
                Some(p) => Some(super::super::health_log::HealthLog::open(p)?),
                None => None,
            },
            learning_clock: None,
            last_store: None,
            warn: Warner::new(Duration::from_secs_f64(nc.warn_period_s)),
            checkpoint_dir,
            csv: match &options.episodes_csv {
                Some(p) => Some(CsvLog::open(p, run_logs::EPISODES_HEADER)?),
                None => None,
            },
            selection_csv: match &options.selection_csv {
                Some(p) => Some(CsvLog::open(p, run_logs::SELECTION_HEADER)?),
                None => None,
            },
            recent: VecDeque::new(),
            last_return: f64::NAN,
            rng: crate::rng::stream(config.seed, "node/act"),
            policy: None,
            policy_rounds: u64::MAX,
            max_steps: options.max_steps,
            act_mode: nc.acting.mode,
            mode: NodeMode::configured(base.enable.enabled),
            sim_time: base.sim_time.clone(),
            learning_paused: !nc.acting.learn,
            reported: (0, 0),
            pending_saves: Vec::new(),
            progress: options
                .progress
                .then(|| super::wiring::progress_bar(options.max_steps)),
            step_offset: learner.resumed_steps,
            config,
        };
        Ok(Self { learner, ctl })
    }

    /// Acting and learning (unless `~/set_learning false` or `node.acting.learn: false` says
    /// otherwise); the software stop still holds the node when it says so.
    pub(super) fn activate(&mut self) {
        let c = &mut self.ctl;
        c.mode.on(ModeEvent::Activate);
        let _ = self
            .learner
            .requests
            .send(Request::SetLearning(!c.learning_paused));
    }

    /// The zero command from now on, nothing stored, learning paused: free-running, to every
    /// environment at once; lock-step, to an observation still waiting for its action (stamped
    /// with it, the action on its way not published) and to every observation after. Returns
    /// the checkpoint file asked for (none without a checkpoint directory), whose outcome
    /// comes as a [`Reply::Checkpointed`].
    pub(super) fn deactivate(&mut self) -> Option<PathBuf> {
        let c = &mut self.ctl;
        c.mode.on(ModeEvent::Deactivate);
        let free_running = c.config.node.mode == crate::config::node::ControlMode::FreeRunning;
        for env in 0..c.envs.len() {
            let stamp = match c.envs[env].liveness.cancel_awaiting() {
                Some(stamp) => Some(stamp),
                None => free_running.then(|| c.now_ns()),
            };
            if let Some(stamp) = stamp {
                let header = Header {
                    stamp: Time::from_nanos(stamp),
                    frame_id: String::new(),
                };
                c.publish_zero(env, &header);
            }
            c.envs[env].steps.forget();
        }
        let _ = self.learner.requests.send(Request::SetLearning(false));
        let file = checkpoint_file(c.checkpoint_dir.as_ref()?);
        self.learner
            .requests
            .send(Request::Checkpoint(file.clone()))
            .ok()?;
        tracing::info!("deactivated: writing {}", file.display());
        Some(file)
    }

    /// Stops the learner after its last checkpoint (when there is a checkpoint directory) and
    /// returns the run's summary and the last checkpoint's outcome; `failed`: a fault ends the
    /// run. Events that came meanwhile and are not the
    /// learner's go to `backlog`.
    pub(super) async fn finish(
        mut self,
        rx: &mut UnboundedReceiver<Event>,
        backlog: &mut VecDeque<Event>,
        base: &Base,
        failed: bool,
    ) -> (RunSummary, Result<(), String>) {
        let ctl = &mut self.ctl;
        ctl.mode.on(ModeEvent::Release);
        let last = ctl.checkpoint_dir.as_ref().map(|d| checkpoint_file(d));
        self.learner.stop(last);
        let mut last_checkpoint = Ok(());
        while let Ok(event) = rx.try_recv() {
            match event {
                Event::Learner(Reply::Checkpointed { path, result }) => {
                    if let Err(why) = ctl.checkpointed(path, result) {
                        last_checkpoint = Err(why);
                    }
                }
                Event::Learner(_) | Event::In(_) => {}
                other => backlog.push_back(other),
            }
        }
        ctl.publish_status(&self.learner, &base.status_pub);
        let (last_round_end, (rounds, secs)) = {
            let stats = learner::lock(&self.learner.stats);
            ctl.summary.agent_steps = stats.steps;
            ctl.summary.update_rounds = stats.update_rounds;
            ctl.summary.remote = stats.remote.clone();
            (stats.last_round_end, stats.round_time)
        };
        ctl.summary.latency = ctl.latencies.summary();
        if let (Some((from, n0)), Some(stored)) = (ctl.learning_clock, ctl.last_store) {
            // Owed rounds (`after_act`) that ran after the last store are part of the work.
            let to = last_round_end.map_or(stored, |r| r.max(stored));
            let secs = to.duration_since(from).as_secs_f64();
            let n = ctl.summary.transitions - n0;
            ctl.summary.learning_steps_per_s = (secs > 0.0 && n > 0).then(|| n as f64 / secs);
        }
        ctl.summary.update_round_ms = (rounds > 0).then(|| 1e3 * secs / rounds as f64);
        let superseded = ctl.summary.superseded;
        if superseded > 0 {
            tracing::info!(
                "{superseded} of {} commands were superseded before their environment stepped \
                 (no step feedback before the next tick): their steps were not stored",
                ctl.summary.commands
            );
        }
        if let Some(pb) = &ctl.progress {
            pb.finish_and_clear();
        }
        // A fault ended the run after the zero commands went out: give DDS a moment to deliver
        // them (and resend what was lost) before their writers are destroyed.
        if failed {
            tokio::time::sleep(Duration::from_millis(300)).await;
        }
        let summary = std::mem::take(&mut ctl.summary);
        (summary, last_checkpoint)
    }
}
