//! The config's `node.features`: a preset (the three tasks) or custom inputs and terms, and a
//! preset's expansion into them, so all features are one list of inputs and terms
//! (`task_features::TaskFeatures` resolves it).

use super::{TopicConfig, Topics};
use crate::features::kitchen::OBJECT_JOINTS;
use crate::features::spec::{InputType, JointField, JointNames, OtherJoints, TermSpec};
use serde::{Deserialize, Serialize};

/// How messages become the observation vector (DESIGN: features per task).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FeaturesConfig {
    /// (x, y, vx, vy) from `topics.odom`.
    Pointmaze,
    /// 59-D from `topics.joint_states` (the URDF's joints), `topics.object_states` and
    /// `topics.kettle_odom`.
    FrankaKitchen {
        /// Object joints in observation order; empty = FrankaKitchen's 14.
        #[serde(default)]
        object_joints: Vec<String>,
    },
    /// 16-D from `topics.odom` and `topics.track`.
    CarRacing {
        /// Half the road width in metres.
        #[serde(default = "half_width")]
        half_width: f64,
        /// Look-ahead waypoints.
        #[serde(default = "five")]
        lookahead: usize,
        /// Every `stride`-th centre-line point.
        #[serde(default = "one")]
        stride: usize,
    },
    /// Any robot: named inputs and the observation's terms over them (docs/ROBOTS.md). The
    /// three presets above are shorthands of it (`task_features::expand`).
    Custom {
        /// The topics the observation reads.
        inputs: Vec<InputConfig>,
        /// The observation's terms, in order (each a one-key map, `- joints: {...}`, also when
        /// the config is written back out).
        #[serde(with = "serde_yaml::with::singleton_map_recursive")]
        observation: Vec<crate::features::spec::TermSpec>,
    },
}

/// One named input of custom features: a topic and its message type.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputConfig {
    /// The name terms refer to it by.
    pub name: String,
    /// The topic (relative names resolve under each environment namespace) and its QoS.
    pub topic: TopicConfig,
    /// `odometry`, `joint_state` or `path`.
    #[serde(rename = "type")]
    pub kind: crate::features::spec::InputType,
    /// Latched: its newest message serves every later observation (a map, a track) and is not
    /// part of each step; an observation waits until it has come. Give the topic
    /// transient-local QoS.
    #[serde(default)]
    pub latched: bool,
}

fn half_width() -> f64 {
    6.667
}
fn five() -> usize {
    5
}
fn one() -> usize {
    1
}

impl InputConfig {
    /// The name and type, as the features resolve them.
    pub fn info(&self) -> crate::features::spec::InputInfo {
        crate::features::spec::InputInfo {
            name: self.name.clone(),
            kind: self.kind,
        }
    }
}

fn input(name: &str, topic: &TopicConfig, kind: InputType, latched: bool) -> InputConfig {
    InputConfig {
        name: name.into(),
        topic: topic.clone(),
        kind,
        latched,
    }
}

fn odometry(input: &str, fields: &[&str]) -> TermSpec {
    TermSpec::Odometry {
        input: input.into(),
        fields: fields.iter().map(|f| f.to_string()).collect(),
        normalize: None,
    }
}

fn joints(input: &str, field: JointField, names: JointNames) -> TermSpec {
    TermSpec::Joints {
        input: input.into(),
        field,
        names,
        others: OtherJoints::Error,
        normalize: None,
    }
}

impl FeaturesConfig {
    /// The inputs and terms of these features (a preset's inputs are the named `topics`).
    pub fn expand(&self, topics: &Topics) -> (Vec<InputConfig>, Vec<TermSpec>) {
        match self {
            FeaturesConfig::Pointmaze => (
                vec![input("odom", &topics.odom, InputType::Odometry, false)],
                vec![odometry(
                    "odom",
                    &[
                        "pose.pose.position.x",
                        "pose.pose.position.y",
                        "twist.twist.linear.x",
                        "twist.twist.linear.y",
                    ],
                )],
            ),
            FeaturesConfig::FrankaKitchen { object_joints } => {
                let objects = JointNames::List(if object_joints.is_empty() {
                    OBJECT_JOINTS.iter().map(|s| s.to_string()).collect()
                } else {
                    object_joints.clone()
                });
                let urdf = || JointNames::Keyword("urdf".into());
                (
                    vec![
                        input(
                            "joint_states",
                            &topics.joint_states,
                            InputType::JointState,
                            false,
                        ),
                        input(
                            "object_states",
                            &topics.object_states,
                            InputType::JointState,
                            false,
                        ),
                        input(
                            "kettle_odom",
                            &topics.kettle_odom,
                            InputType::Odometry,
                            false,
                        ),
                    ],
                    vec![
                        joints("joint_states", JointField::Position, urdf()),
                        joints("joint_states", JointField::Velocity, urdf()),
                        joints("object_states", JointField::Position, objects.clone()),
                        odometry(
                            "kettle_odom",
                            &[
                                "pose.pose.position.x",
                                "pose.pose.position.y",
                                "pose.pose.position.z",
                                "pose.pose.orientation.w",
                                "pose.pose.orientation.x",
                                "pose.pose.orientation.y",
                                "pose.pose.orientation.z",
                            ],
                        ),
                        joints("object_states", JointField::Velocity, objects),
                        odometry(
                            "kettle_odom",
                            &[
                                "twist.twist.linear.x",
                                "twist.twist.linear.y",
                                "twist.twist.linear.z",
                                "twist.twist.angular.x",
                                "twist.twist.angular.y",
                                "twist.twist.angular.z",
                            ],
                        ),
                    ],
                )
            }
            FeaturesConfig::CarRacing {
                half_width,
                lookahead,
                stride,
            } => (
                vec![
                    input("odom", &topics.odom, InputType::Odometry, false),
                    input("track", &topics.track, InputType::Path, true),
                ],
                vec![TermSpec::TrackFrame {
                    odom: "odom".into(),
                    track: "track".into(),
                    half_width: *half_width,
                    lookahead: *lookahead,
                    stride: *stride,
                }],
            ),
            FeaturesConfig::Custom {
                inputs,
                observation,
            } => (inputs.clone(), observation.clone()),
        }
    }
}
