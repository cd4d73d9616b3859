//! The node's inputs: every event from the subscriptions and the learner, the lock-step
//! assembly and step, the free-running control tick and the lock-step watchdog, each step put
//! through the step machine ([`super::steps`]); and the observation built from a step's
//! messages.

use super::super::io::{self, Incoming, Input, Role};
use super::super::learner::{self, Learner, Reply, Request};
use super::steps::{Offer, Parts, TickStale, stamp_of};
use super::{Controller, Event};
use crate::config::node::ControlMode;
use crate::features::FeatureError;
use crate::features::car::Track;
use crate::features::command::CommandMapping;
use crate::features::spec::{InputRef, Value};
use crate::msgs::{Header, Time};
use crate::ros::fleet::robot::Acting;
use anyhow::Result;
use std::time::{Duration, Instant};

impl Controller {
    /// Handles one event; `Ok(true)` when the run is done.
    pub(super) fn handle(&mut self, event: Event, learner: &Learner) -> Result<bool> {
        match event {
            Event::In(Incoming::Historical { env, topic }) => {
                self.summary.stale += 1;
                let ns = &self.envs[env].namespace;
                self.warn.warn(
                    "historical",
                    &format!(
                        "{ns}: {topic}: ignored a sample written before this node subscribed (DDS history)"
                    ),
                );
            }
            Event::In(Incoming::Undecodable {
                env,
                role: _,
                topic,
                error,
            }) => {
                self.reject(
                    env,
                    "undecodable",
                    &format!("{topic}: cannot decode: {error}"),
                );
                if self.config.node.mode == ControlMode::Lockstep {
                    self.envs[env].steps.forget();
                }
            }
            Event::In(Incoming::Message {
                env,
                role,
                input,
                at,
            }) => {
                if let Role::Input(i) = role
                    && self.features.inputs[i].latched
                {
                    return Ok(self.latched(env, i, input, learner));
                }
                let e = &mut self.envs[env];
                if e.liveness.heard(at) {
                    tracing::info!("{}: inputs resumed", e.namespace);
                }
                match self.config.node.mode {
                    ControlMode::FreeRunning => {
                        if let Input::Step(fb) = &input {
                            e.feedback.push(fb.clone());
                        }
                        e.latest.put(input, role, at);
                    }
                    ControlMode::Lockstep => {
                        let Some(stamp) = stamp_of(&input) else {
                            return Ok(false);
                        };
                        match e.assembler.offer(stamp, role, input, at, &self.needs) {
                            Offer::Old => {
                                self.summary.stale += 1;
                                let topic = e.topic(role).to_string();
                                self.warn.warn(
                                    "old_stamp",
                                    &format!(
                                        "{topic}: message stamped {stamp} ns is older than the step already answered; ignored"
                                    ),
                                );
                            }
                            Offer::Waiting => {}
                            Offer::Complete(parts) => {
                                // DDS does not order topics: a latched input (the track) may
                                // come after the first observation. In lock-step the simulator
                                // waits, so does this.
                                if !e.holds_every_latched(&self.features) {
                                    e.liveness.defer(stamp, parts);
                                    return Ok(false);
                                }
                                return Ok(self.lockstep_step(env, stamp, parts, learner));
                            }
                        }
                    }
                }
            }
            Event::Learner(Reply::Acted {
                env,
                stamp,
                obs,
                result,
                sent,
                started,
                acted,
            }) => {
                let Some(complete) = self.envs[env].liveness.acted(stamp, Instant::now()) else {
                    return Ok(false);
                };
                let header = Header {
                    stamp: Time::from_nanos(stamp),
                    frame_id: String::new(),
                };
                self.answer(env, &header, obs, result);
                if let Some(t) = complete {
                    let total = t.elapsed();
                    let l = &mut self.latencies;
                    l.total.record(total);
                    l.request.record(sent.saturating_duration_since(t));
                    l.learner_wait
                        .record(started.saturating_duration_since(sent));
                    l.act.record(acted.saturating_duration_since(started));
                    l.reply.record(acted.elapsed());
                    if let Some(h) = &mut self.health_log {
                        h.control(total);
                    }
                }
            }
            Event::Learner(Reply::Checkpointed { path, result }) => {
                // A checkpoint that cannot be written (a full disk): the safe state and a
                // non-zero exit rather than learning on with nothing saved.
                if let Err(why) = self.checkpointed(path, result) {
                    return Err(self.fail_safe(&why));
                }
            }
            // applied by the control loop, which owns the watchdog (`set_parameter`) and the
            // lifecycle
            Event::Parameter(..) | Event::Lifecycle(..) => {}
            Event::Service((call, reply)) => self.service(call, reply, learner),
        }
        Ok(false)
    }

    /// One complete lock-step observation; `true` when the step budget is spent.
    fn lockstep_step(&mut self, env: usize, stamp: i64, parts: Parts, learner: &Learner) -> bool {
        let Some((fb, _)) = parts.step.clone() else {
            return false;
        };
        let header = Header {
            stamp: fb.header.stamp,
            frame_id: String::new(),
        };
        let out = if self.acting() {
            let obs = self.observation(env, &parts);
            if obs.is_ok() {
                self.note_positions(env, &parts);
            }
            let topic = self.envs[env].topic(Role::Step).to_string();
            self.envs[env].steps.lockstep(&fb, obs, &topic)
        } else {
            // Stopped or inactive: the zero command, nothing stored or learnt across it.
            self.summary.disabled += 1;
            self.envs[env].steps.lockstep_stopped(&fb)
        };
        let (done, act) = self.carry_out(env, out, &header, learner);
        let Some(obs) = act else {
            return done;
        };
        if done {
            // Budget spent: answer with zero so the simulator is not left waiting for nothing.
            self.publish_zero(env, &header);
            return true;
        }
        if learner
            .requests
            .send(Request::Act {
                env,
                stamp,
                obs,
                sent: Instant::now(),
            })
            .is_err()
        {
            // The learner is gone; the health check ends the run within one tick.
            tracing::error!("the learner thread is gone: no action for step {stamp}");
            self.publish_zero(env, &header);
            return false;
        }
        let complete_at = self.needs.iter().filter_map(|r| parts.arrived(*r)).max();
        self.envs[env].liveness.await_action(stamp, complete_at);
        false
    }

    /// With the joint limiter: remembers the joints' positions of the observation in `parts`
    /// (the robot's order; none when a joint is missing or not finite) for its command.
    fn note_positions(&mut self, env: usize, parts: &Parts) {
        let CommandMapping::Joints { robot, .. } = &self.mapping else {
            return;
        };
        let e = &mut self.envs[env];
        if e.joint_limiter.is_none() {
            return;
        }
        let joints = self
            .features
            .joint_state_input()
            .and_then(|i| match parts.input(i) {
                Some(Input::JointState(js)) => Some(js),
                _ => None,
            });
        e.joint_positions = joints.and_then(|js| {
            robot
                .joints
                .iter()
                .map(|j| {
                    let i = js.name.iter().position(|n| *n == j.name)?;
                    js.position.get(i).copied().filter(|p| p.is_finite())
                })
                .collect()
        });
    }

    /// The observation from `parts` and the latched inputs, in `f32`.
    fn observation(&self, env: usize, parts: &Parts) -> Result<Vec<f32>, FeatureError> {
        let e = &self.envs[env];
        let topics: Vec<&str> = (0..self.features.inputs.len())
            .map(|i| e.topic(Role::Input(i)))
            .collect();
        let messages: Vec<Option<InputRef<'_>>> = (0..self.features.inputs.len())
            .map(|i| {
                if self.features.inputs[i].latched {
                    return e.latched[i].as_ref().map(Value::as_ref);
                }
                match parts.input(i) {
                    Some(Input::Odometry(m)) => Some(InputRef::Odometry(m)),
                    Some(Input::JointState(m)) => Some(InputRef::JointState(m)),
                    _ => None,
                }
            })
            .collect();
        let obs = self.features.spec.observation(&topics, &messages)?;
        Ok(obs.into_iter().map(|x| x as f32).collect())
    }

    /// A latched input's message: held for every later observation (a Path as its track); an
    /// observation that waited for it goes on. `true` when the step budget is spent.
    fn latched(&mut self, env: usize, i: usize, input: Input, learner: &Learner) -> bool {
        let topic = self.envs[env].topic(Role::Input(i)).to_string();
        let value = match input {
            Input::Path(path) => match Track::from_path(&topic, &path) {
                Ok(track) => {
                    tracing::info!("{topic}: track of {} points", path.poses.len());
                    Value::Track(track)
                }
                Err(e) => {
                    self.reject_feature(env, &e);
                    return false;
                }
            },
            Input::Odometry(m) => Value::Odometry(m),
            Input::JointState(m) => Value::JointState(m),
            Input::Step(_) => return false,
        };
        let e = &mut self.envs[env];
        e.latched[i] = Some(value);
        // An observation that came before its map waited for it.
        if e.holds_every_latched(&self.features)
            && let Some((stamp, parts)) = e.liveness.take_deferred()
        {
            return self.lockstep_step(env, stamp, parts, learner);
        }
        false
    }

    /// Lock-step watchdog: zero when an environment that had been talking falls silent.
    pub(super) fn watchdog(&mut self, timeout: Duration) {
        let now = Instant::now();
        for env in 0..self.envs.len() {
            let e = &mut self.envs[env];
            let Some(silence) = e.liveness.lockstep_silent(now, timeout) else {
                continue;
            };
            let header = Header {
                stamp: Time::from_nanos(e.assembler.newest().max(0)),
                frame_id: String::new(),
            };
            tracing::warn!(
                "{}: no observation for {:.0} ms (watchdog {} ms): zero command",
                e.namespace,
                silence.as_secs_f64() * 1e3,
                timeout.as_millis()
            );
            // The pending transition stays: in lock-step a slow simulator step is not lost
            // data, and the next observation (if it comes) still closes it. The stamp order
            // restarts: a simulator started again counts its stamps from its own clock, which
            // may be behind the simulated time of the one that stopped.
            e.assembler.restart();
            self.summary.stale += 1;
            self.publish_zero(env, &header);
        }
    }

    /// Free-running control tick: act on the newest observation of every environment.
    pub(super) fn control_tick(&mut self, learner: &Learner, timeout: Duration) -> bool {
        let (rounds, acting) = {
            let s = learner::lock(&learner.stats);
            let acting = s.remote.as_ref().map(|r| r.acting).unwrap_or_default();
            (s.update_rounds, acting)
        };
        if self.policy.is_none() || rounds != self.policy_rounds {
            self.policy = Some(learner::lock(&learner.policy).clone());
            self.policy_rounds = rounds;
        }
        let now = Instant::now();
        let header = Header {
            stamp: Time::from_nanos(self.now_ns()),
            frame_id: String::new(),
        };
        let mut done = false;
        for env in 0..self.envs.len() {
            if !self.acting() {
                // Stopped or inactive: the zero command on every tick, nothing stored across it.
                self.envs[env].steps.forget();
                self.envs[env].feedback.clear();
                self.summary.disabled += 1;
                self.publish_zero(env, &header);
                continue;
            }
            let e = &self.envs[env];
            let fresh = self.step_roles.iter().all(|r| {
                e.latest
                    .arrived(*r)
                    .is_some_and(|t| now.duration_since(t) < timeout)
            });
            if !fresh {
                let e = &mut self.envs[env];
                match e.liveness.tick_stale() {
                    TickStale::Unheard => continue,
                    TickStale::Newly => {
                        tracing::warn!(
                            "{}: newest observation older than {} ms: zero command",
                            e.namespace,
                            timeout.as_millis()
                        );
                        self.summary.stale += 1;
                    }
                    TickStale::Still => {}
                }
                self.envs[env].steps.forget();
                self.publish_zero(env, &header);
                continue;
            }
            let parts = self.envs[env].latest.clone();
            let feedback = std::mem::take(&mut self.envs[env].feedback);
            let obs = self.observation(env, &parts);
            if obs.is_ok() {
                self.note_positions(env, &parts);
            }
            let out = self.envs[env].steps.tick(&feedback, obs);
            let (spent, act) = self.carry_out(env, out, &header, learner);
            done |= spent;
            let Some(obs) = act else {
                continue;
            };
            let Some(policy) = &self.policy else {
                continue;
            };
            let started = Instant::now();
            // node.remote.on_learner_lost, while the learner is lost
            let result = match acting {
                Acting::Zero => Err(crate::ros::fleet::ZERO_WHILE_LOST.to_string()),
                Acting::Deterministic => policy
                    .act(&obs, crate::apc::ActMode::Deterministic, &mut self.rng)
                    .map_err(|e| e.to_string()),
                Acting::Normal => policy
                    .act(&obs, self.act_mode, &mut self.rng)
                    .map_err(|e| e.to_string()),
            };
            self.answer(env, &header, obs, result);
            let tick = started.elapsed();
            self.latencies.tick.record(tick);
            if let Some(h) = &mut self.health_log {
                h.control(tick);
            }
        }
        done
    }

    /// ROS time: the newest /clock with use_sim_time, the wall clock otherwise.
    pub(super) fn now_ns(&self) -> i64 {
        match &self.sim_time {
            Some(t) => t.load(std::sync::atomic::Ordering::Relaxed),
            None => io::wall_clock_ns(),
        }
    }
}
