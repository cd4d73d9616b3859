//! From messages to the observation vector, and from actions to command messages.
//!
//! One place for both directions, used by the node (`ros/`) and by the bag tools (`bag/`), so a
//! demonstration recorded from a bag and a live observation go through the same code.
//!
//! - [`spec`]: features as data (named inputs, terms, normalisation): what every config
//!   computes its observation with; the task presets are written in it (`config::node::FeaturesConfig`).
//! - [`pointmaze`], [`kitchen`], [`car`]: the three tasks' features written by hand, the
//!   reference their presets are tested against (the track and the car frame are used by
//!   `spec`'s `track_frame` term).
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
pub mod spec;

use thiserror::Error;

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
