//! From messages to the observation vector, and from actions to command messages.
//!
//! One place for both directions, used by the node (`ros/`) and by the bag tools (`bag/`), so a
//! demonstration recorded from a bag and a live observation go through the same code.
//!
//! - [`pointmaze`]: (x, y, vx, vy) from /odom.
//! - [`kitchen`]: FrankaKitchen's 59 numbers from /joint_states, /object_states and
//!   /kettle/odom, joints matched by name.
//! - [`car`]: CarRacing's 16-D symbolic observation from /odom and the /track path (edge
//!   distances, heading error, body velocities, yaw rate, look-ahead waypoints in the car frame).
//! - [`command`]: an action as Twist / TwistStamped / Float64MultiArray / JointState.
//!
//! Every input is checked: a non-finite value, a wrong array length or a missing or unknown
//! joint is a [`FeatureError`] naming what was wrong, never a panic.

pub mod car;
pub mod command;
pub mod joint_limits;
pub mod kitchen;
pub mod limits;
pub mod pointmaze;

use thiserror::Error;

use crate::config::Config;
use crate::node_config::FeaturesConfig;
use crate::robot::Robot;

/// The observation features a config's `node.features` asks for, ready to compute.
#[derive(Debug, Clone)]
pub enum Features {
    /// (x, y, vx, vy) from odometry.
    Pointmaze,
    /// FrankaKitchen's joint, object and kettle states.
    Kitchen(kitchen::KitchenFeatures),
    /// CarRacing's symbolic state.
    Car(car::CarFeatures),
}

/// The robot description `node.command.urdf` names.
pub fn robot_of(config: &Config) -> Result<Robot, String> {
    let path = config
        .node
        .command
        .urdf
        .as_ref()
        .ok_or("node.command.urdf: joint features and commands need the robot description")?;
    Robot::from_urdf_file(path).map_err(|e| e.to_string())
}

impl Features {
    /// Builds the features of `config`, checking their width against `task.obs_dim`.
    pub fn from_config(config: &Config) -> Result<Self, String> {
        let f = match &config.node.features {
            FeaturesConfig::Pointmaze => Self::Pointmaze,
            FeaturesConfig::FrankaKitchen { object_joints } => {
                Self::Kitchen(kitchen::KitchenFeatures {
                    robot_joints: robot_of(config)?.joint_names(),
                    object_joints: if object_joints.is_empty() {
                        kitchen::OBJECT_JOINTS
                            .iter()
                            .map(|s| s.to_string())
                            .collect()
                    } else {
                        object_joints.clone()
                    },
                })
            }
            FeaturesConfig::CarRacing {
                half_width,
                lookahead,
                stride,
            } => Self::Car(car::CarFeatures {
                half_width: *half_width,
                lookahead: *lookahead,
                stride: *stride,
            }),
        };
        if f.dim() != config.task.obs_dim {
            return Err(format!(
                "node.features make {} values but task.obs_dim is {}",
                f.dim(),
                config.task.obs_dim
            ));
        }
        Ok(f)
    }

    /// Width of the observation vector.
    pub fn dim(&self) -> usize {
        match self {
            Self::Pointmaze => 4,
            Self::Kitchen(k) => k.dim(),
            Self::Car(c) => c.dim(),
        }
    }
}

/// Why a message could not become (part of) an observation, or an action a command.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum FeatureError {
    #[error("{topic}: {field} is not finite ({value})")]
    NonFinite {
        topic: String,
        field: String,
        value: f64,
    },
    #[error("{topic}: {field} has {got} values, expected {expected}")]
    WrongLength {
        topic: String,
        field: String,
        got: usize,
        expected: usize,
    },
    #[error("{topic}: joint {joint:?} is missing")]
    MissingJoint { topic: String, joint: String },
    #[error("{topic}: joint {joint:?} is not one of the configured joints")]
    UnknownJoint { topic: String, joint: String },
    #[error("{topic}: {reason}")]
    Invalid { topic: String, reason: String },
}

impl FeatureError {
    /// A short name of the kind of error, for counters and rate-limited logs.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::NonFinite { .. } => "non_finite",
            Self::WrongLength { .. } => "wrong_length",
            Self::MissingJoint { .. } => "missing_joint",
            Self::UnknownJoint { .. } => "unknown_joint",
            Self::Invalid { .. } => "invalid",
        }
    }
}

/// Checks every value of a vector is finite, naming the first that is not.
pub(crate) fn check_finite(
    topic: &str,
    names: &[&str],
    values: &[f64],
) -> Result<(), FeatureError> {
    for (i, &value) in values.iter().enumerate() {
        if !value.is_finite() {
            let field = names
                .get(i)
                .map_or_else(|| format!("value {i}"), |n| n.to_string());
            return Err(FeatureError::NonFinite {
                topic: topic.to_string(),
                field,
                value,
            });
        }
    }
    Ok(())
}
