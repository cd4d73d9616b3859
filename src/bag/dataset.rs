//! From a demonstration bag to the (state, action) pairs a prior is fitted on.
//!
//! Each command message is paired with the observation that was current when it was logged:
//! the newest message of every observation topic logged at or before the command, each no
//! older than the tolerance. The observation goes through the same [`crate::features`] code
//! the node uses, and the command back to an action through the same mapping. Pairs with no
//! observation within the tolerance, a rejected observation, a non-finite or out-of-range action
//! are dropped and counted by reason. StepFeedback messages (`step == 0`) split the episodes.

use super::{Bag, BagError, RawMessage, cdr};
use crate::config::Config;
use crate::features::car::Track;
use crate::features::command::{Command, CommandMapping, PlanarLayout};
use crate::features::spec::{InputRef, InputType, Value};
use crate::flow::DemoSet;
use crate::msgs::{
    Float64MultiArray, JointState, Odometry, Path, StepFeedback, Twist, TwistStamped,
};
use crate::task_features::TaskFeatures;
use std::collections::BTreeMap;

/// The alignment's result.
#[derive(Debug)]
pub struct Dataset {
    /// The kept pairs.
    pub demos: DemoSet,
    /// Episode index of each kept pair.
    pub episode_of: Vec<usize>,
    /// Episodes seen (StepFeedback resets; 1 when the bag has none).
    pub episodes: usize,
    /// Command messages considered.
    pub commands: usize,
    /// Dropped pairs by reason.
    pub dropped: BTreeMap<String, usize>,
    /// Messages that could not be decoded, and storage problems.
    pub bad_messages: Vec<String>,
}

impl Dataset {
    /// A one-paragraph account: kept, dropped and why.
    pub fn report(&self) -> String {
        let dropped: usize = self.dropped.values().sum();
        let mut s = format!(
            "{} command(s), {} pair(s) kept, {dropped} dropped, {} episode(s)",
            self.commands,
            self.demos.len(),
            self.episodes
        );
        for (why, n) in &self.dropped {
            s.push_str(&format!("; {n} {why}"));
        }
        if !self.bad_messages.is_empty() {
            s.push_str(&format!(
                "; {} unreadable message(s)",
                self.bad_messages.len()
            ));
        }
        s
    }
}

/// Why alignment could not run at all.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The bag.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// The config's features or command cannot be built.
    #[error("{0}")]
    Config(String),
    /// Nothing was kept.
    #[error("{bag}: no (state, action) pair survived alignment ({report})")]
    Empty {
        /// The bag.
        bag: String,
        /// What happened.
        report: String,
    },
}

/// The topics a config's features and command read, and the step topic.
pub struct Topics {
    /// Observation topics (input name, topic), in the features' input order.
    pub observations: Vec<(String, String)>,
    /// The command topic.
    pub command: String,
    /// StepFeedback.
    pub step: String,
}

/// The topics `config` needs from a bag: the configured names resolved under the node's
/// namespace (a demonstration bag holds one robot, whatever environments the node serves), so
/// `odom` is `/odom` for a node at the root.
pub fn topics(config: &Config) -> Topics {
    let nc = &config.node;
    let ns = nc.environment_namespace("");
    let name = |t: &crate::config::node::TopicConfig| nc.topic_name(&ns, &t.name);
    let t = &nc.topics;
    let (inputs, _) = crate::task_features::expand(&nc.features, &nc.topics);
    let observations = inputs
        .iter()
        .map(|i| (i.name.clone(), name(&i.topic)))
        .collect();
    Topics {
        observations,
        command: name(&nc.command.topic),
        step: name(&t.step),
    }
}

fn robot(config: &Config) -> Result<crate::robot::Robot, DatasetError> {
    crate::task_features::robot_of(config).map_err(DatasetError::Config)
}

/// Aligns the demonstrations in `bag` for `config`; `tolerance_ns` bounds an observation's age.
pub fn align(bag: &Bag, config: &Config, tolerance_ns: i64) -> Result<Dataset, DatasetError> {
    let topics = topics(config);
    let mut names: Vec<&str> = topics
        .observations
        .iter()
        .map(|(_, t)| t.as_str())
        .collect();
    names.push(&topics.command);
    bag.require(&names)?;
    let has_step = bag.topic(&topics.step).is_some();
    if has_step {
        names.push(&topics.step);
    }
    for name in &names {
        let ty = &bag
            .topic(name)
            .map(|t| t.ros_type.clone())
            .unwrap_or_default();
        if crate::msgs::schema::definition(ty).is_none() {
            return Err(BagError::UnknownType {
                bag: bag.dir.clone(),
                topic: name.to_string(),
                ros_type: ty.clone(),
            }
            .into());
        }
    }
    let read = bag.read(&names)?;

    let command_type = bag
        .topic(&topics.command)
        .map(|t| t.ros_type.clone())
        .unwrap_or_default();
    let mapping = match command_type.as_str() {
        "geometry_msgs/msg/Twist" | "geometry_msgs/msg/TwistStamped" => CommandMapping::Planar {
            layout: config
                .node
                .command
                .layout
                .unwrap_or(PlanarLayout::Holonomic),
        },
        _ => CommandMapping::joints(
            robot(config)?,
            config.node.command.scale,
            &config.node.command.joints,
        )
        .map_err(DatasetError::Config)?,
    };
    let features = TaskFeatures::from_config(config).map_err(DatasetError::Config)?;
    let input_topics: Vec<&str> = topics
        .observations
        .iter()
        .map(|(_, t)| t.as_str())
        .collect();

    let mut out = Dataset {
        demos: DemoSet::new(config.task.obs_dim, config.task.action_dim),
        episode_of: Vec::new(),
        episodes: if has_step { 0 } else { 1 },
        commands: 0,
        dropped: BTreeMap::new(),
        bad_messages: read.problems.clone(),
    };
    let dropped =
        |out: &mut Dataset, why: &str| *out.dropped.entry(why.to_string()).or_default() += 1;
    // The newest message of each input, and when it was logged.
    let mut latest: Vec<Option<(Value, i64)>> = vec![None; features.inputs.len()];
    let bound = config.task.action_bound;

    fn decode<T: serde::de::DeserializeOwned>(m: &RawMessage, bad: &mut Vec<String>) -> Option<T> {
        match cdr::decode::<T>(&m.data) {
            Ok(v) => Some(v),
            Err(e) => {
                bad.push(format!("{} at {} ns: {e}", m.topic, m.log_time));
                None
            }
        }
    }

    for m in &read.messages {
        let t = m.log_time;
        if m.topic == topics.step {
            if let Some(fb) = decode::<StepFeedback>(m, &mut out.bad_messages)
                && fb.step == 0
            {
                out.episodes += 1;
            }
            continue;
        }
        if m.topic == topics.command {
            let command = match command_type.as_str() {
                "geometry_msgs/msg/Twist" => {
                    decode::<Twist>(m, &mut out.bad_messages).map(Command::Twist)
                }
                "geometry_msgs/msg/TwistStamped" => {
                    decode::<TwistStamped>(m, &mut out.bad_messages).map(Command::TwistStamped)
                }
                "std_msgs/msg/Float64MultiArray" => {
                    decode::<Float64MultiArray>(m, &mut out.bad_messages)
                        .map(Command::Float64MultiArray)
                }
                _ => decode::<JointState>(m, &mut out.bad_messages).map(Command::JointState),
            };
            let Some(command) = command else { continue };
            out.commands += 1;
            let fresh = |at: i64| t - at <= tolerance_ns && at <= t;
            let obs: Result<Vec<f64>, String> = {
                let (mut unlatched, mut stale) = (None, false);
                let refs: Vec<Option<InputRef<'_>>> = features
                    .inputs
                    .iter()
                    .zip(&latest)
                    .map(|(input, l)| match l {
                        // a latched input (the track) serves however old it is
                        Some((v, at)) if input.latched || fresh(*at) => Some(v.as_ref()),
                        _ => {
                            if input.latched {
                                unlatched.get_or_insert(input.name.as_str());
                            } else {
                                stale = true;
                            }
                            None
                        }
                    })
                    .collect();
                match (unlatched, stale) {
                    (Some(name), _) => Err(format!("no {name} yet")),
                    (None, true) => Err("no observation within the tolerance".into()),
                    (None, false) => features
                        .spec
                        .observation(&input_topics, &refs)
                        .map_err(|e| e.kind().to_string()),
                }
            };
            let obs = match obs {
                Ok(o) => o,
                Err(why) => {
                    dropped(&mut out, &format!("observation: {why}"));
                    continue;
                }
            };
            let action = match mapping.action(&topics.command, &command) {
                Ok(a) => a,
                Err(e) => {
                    dropped(&mut out, &format!("command: {}", e.kind()));
                    continue;
                }
            };
            if action.iter().any(|a| !a.is_finite()) {
                dropped(&mut out, "action: non_finite");
                continue;
            }
            if action.iter().any(|a| a.abs() > bound * (1.0 + 1e-9)) {
                dropped(&mut out, "action: out_of_range");
                continue;
            }
            let o32: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
            let a32: Vec<f32> = action.iter().map(|&x| x as f32).collect();
            out.demos.push(&o32, &a32);
            out.episode_of.push(out.episodes.saturating_sub(1));
            continue;
        }
        if let Some(i) = input_topics.iter().position(|x| *x == m.topic) {
            let value = match features.inputs[i].kind {
                InputType::Odometry => {
                    decode::<Odometry>(m, &mut out.bad_messages).map(Value::Odometry)
                }
                InputType::JointState => {
                    decode::<JointState>(m, &mut out.bad_messages).map(Value::JointState)
                }
                InputType::Path => decode::<Path>(m, &mut out.bad_messages).and_then(|p| {
                    match Track::from_path(&m.topic, &p) {
                        Ok(tr) => Some(Value::Track(tr)),
                        Err(e) => {
                            out.bad_messages.push(e.to_string());
                            None
                        }
                    }
                }),
            };
            if let Some(v) = value {
                latest[i] = Some((v, t));
            }
        }
    }
    if out.demos.is_empty() {
        return Err(DatasetError::Empty {
            bag: bag.dir.display().to_string(),
            report: out.report(),
        });
    }
    Ok(out)
}
