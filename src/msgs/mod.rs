//! Serde mirrors of the ROS 2 messages apc_rl exchanges, and of its own (`msg/*.msg`).
//!
//! Each struct is the message field for field, in the upstream order, so that CDR
//! (de)serialisation of the struct is the message's wire form: serde's struct and tuple
//! encodings are exactly CDR's struct and fixed-array layouts, and `Vec` is a CDR sequence.
//! Every struct also names its ROS type and lists its fields ([`RosMessage`]); a test parses
//! `msg/*.msg` and checks apc_rl's own messages against those lists field by field.
//!
//! Written by hand, not generated: the set is small and fixed, and a generator (rosidl) would
//! need a ROS install, which the default build must not.

use serde::{Deserialize, Serialize};

/// What every mirror knows about itself.
pub trait RosMessage {
    /// The ROS package, e.g. `sensor_msgs`.
    const PACKAGE: &'static str;
    /// The message name, e.g. `JointState`.
    const NAME: &'static str;
    /// `(field name, Rust type as written)` in declaration order.
    const FIELDS: &'static [(&'static str, &'static str)];

    /// `pkg/msg/Name`, as ROS 2 tools and rosbag2 spell it.
    fn ros_type() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }

    /// `pkg::msg::dds_::Name_`, the DDS type name rosidl gives it.
    fn dds_type() -> String {
        format!("{}::msg::dds_::{}_", Self::PACKAGE, Self::NAME)
    }
}

/// Declares a mirror struct and its [`RosMessage`] description from one list of fields.
macro_rules! ros_message {
    (
        $(#[$meta:meta])*
        $package:literal / $name:ident {
            $( $(#[$field_meta:meta])* $field:ident : $ty:ty ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct $name {
            $( $(#[$field_meta])* pub $field: $ty, )*
        }

        impl RosMessage for $name {
            const PACKAGE: &'static str = $package;
            const NAME: &'static str = stringify!($name);
            const FIELDS: &'static [(&'static str, &'static str)] =
                &[ $( (stringify!($field), stringify!($ty)) ),* ];
        }
    };
}

// --- builtin_interfaces / std_msgs ------------------------------------------------------------

ros_message! {
    /// builtin_interfaces/msg/Time.msg
    #[derive(Default, Copy, Eq, Hash, PartialOrd, Ord)]
    "builtin_interfaces" / Time { sec: i32, nanosec: u32 }
}

impl Time {
    pub fn from_nanos(ns: i64) -> Self {
        Self {
            sec: ns.div_euclid(1_000_000_000) as i32,
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        }
    }

    pub fn as_nanos(&self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }
}

ros_message! {
    /// std_msgs/msg/Header.msg
    #[derive(Default)]
    "std_msgs" / Header { stamp: Time, frame_id: String }
}

ros_message! {
    /// std_msgs/msg/Bool.msg (the node's `~/enable`)
    #[derive(Default, Copy, Eq)]
    "std_msgs" / Bool { data: bool }
}

ros_message! {
    /// rosgraph_msgs/msg/Clock.msg (simulated time on /clock)
    #[derive(Default, Copy, Eq)]
    "rosgraph_msgs" / Clock { clock: Time }
}

ros_message! {
    /// diagnostic_msgs/msg/KeyValue.msg
    #[derive(Default)]
    "diagnostic_msgs" / KeyValue { key: String, value: String }
}

ros_message! {
    /// diagnostic_msgs/msg/DiagnosticStatus.msg (`level`: OK 0, WARN 1, ERROR 2, STALE 3)
    #[derive(Default)]
    "diagnostic_msgs" / DiagnosticStatus {
        level: u8,
        name: String,
        message: String,
        hardware_id: String,
        values: Vec<KeyValue>,
    }
}

ros_message! {
    /// diagnostic_msgs/msg/DiagnosticArray.msg, on /diagnostics
    #[derive(Default)]
    "diagnostic_msgs" / DiagnosticArray { header: Header, status: Vec<DiagnosticStatus> }
}

ros_message! {
    /// std_msgs/msg/MultiArrayDimension.msg
    #[derive(Default)]
    "std_msgs" / MultiArrayDimension { label: String, size: u32, stride: u32 }
}

ros_message! {
    /// std_msgs/msg/MultiArrayLayout.msg
    #[derive(Default)]
    "std_msgs" / MultiArrayLayout { dim: Vec<MultiArrayDimension>, data_offset: u32 }
}

ros_message! {
    /// std_msgs/msg/UInt8MultiArray.msg (the large samples of `apc bench dds-sizes`)
    #[derive(Default)]
    "std_msgs" / UInt8MultiArray { layout: MultiArrayLayout, data: Vec<u8> }
}

ros_message! {
    /// std_msgs/msg/Float64MultiArray.msg
    #[derive(Default)]
    "std_msgs" / Float64MultiArray { layout: MultiArrayLayout, data: Vec<f64> }
}

// --- geometry_msgs ----------------------------------------------------------------------------

ros_message! {
    /// geometry_msgs/msg/Point.msg
    #[derive(Default, Copy)]
    "geometry_msgs" / Point { x: f64, y: f64, z: f64 }
}

ros_message! {
    /// geometry_msgs/msg/Vector3.msg
    #[derive(Default, Copy)]
    "geometry_msgs" / Vector3 { x: f64, y: f64, z: f64 }
}

ros_message! {
    /// geometry_msgs/msg/Quaternion.msg (w defaults to 1, as upstream)
    #[derive(Copy)]
    "geometry_msgs" / Quaternion { x: f64, y: f64, z: f64, w: f64 }
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

ros_message! {
    /// geometry_msgs/msg/Pose.msg
    #[derive(Default, Copy)]
    "geometry_msgs" / Pose { position: Point, orientation: Quaternion }
}

ros_message! {
    /// geometry_msgs/msg/Twist.msg
    #[derive(Default, Copy)]
    "geometry_msgs" / Twist { linear: Vector3, angular: Vector3 }
}

ros_message! {
    /// geometry_msgs/msg/TwistStamped.msg
    #[derive(Default)]
    "geometry_msgs" / TwistStamped { header: Header, twist: Twist }
}

ros_message! {
    /// geometry_msgs/msg/PoseStamped.msg
    #[derive(Default)]
    "geometry_msgs" / PoseStamped { header: Header, pose: Pose }
}

/// The `float64[36]` row-major 6 x 6 covariance of the `*WithCovariance` messages.
///
/// A wrapper because serde implements arrays only up to 32 elements; it is serialised as a
/// tuple, which is CDR's fixed-size array (no length prefix).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Self([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serde_big_array::BigArray::serialize(&self.0, serializer)
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        serde_big_array::BigArray::deserialize(deserializer).map(Self)
    }
}

ros_message! {
    /// geometry_msgs/msg/PoseWithCovariance.msg
    #[derive(Default, Copy)]
    "geometry_msgs" / PoseWithCovariance { pose: Pose, covariance: Covariance }
}

ros_message! {
    /// geometry_msgs/msg/TwistWithCovariance.msg
    #[derive(Default, Copy)]
    "geometry_msgs" / TwistWithCovariance { twist: Twist, covariance: Covariance }
}

// --- sensor_msgs / nav_msgs -------------------------------------------------------------------

ros_message! {
    /// sensor_msgs/msg/JointState.msg
    #[derive(Default)]
    "sensor_msgs" / JointState {
        header: Header,
        name: Vec<String>,
        position: Vec<f64>,
        velocity: Vec<f64>,
        effort: Vec<f64>,
    }
}

ros_message! {
    /// nav_msgs/msg/Odometry.msg
    #[derive(Default)]
    "nav_msgs" / Odometry {
        header: Header,
        child_frame_id: String,
        pose: PoseWithCovariance,
        twist: TwistWithCovariance,
    }
}

ros_message! {
    /// nav_msgs/msg/Path.msg
    #[derive(Default)]
    "nav_msgs" / Path { header: Header, poses: Vec<PoseStamped> }
}

// --- apc_rl's own: msg/*.msg ------------------------------------------------------------------

ros_message! {
    /// msg/StepFeedback.msg: the outcome of one environment step (from the robot side).
    #[derive(Default)]
    "apc_rl" / StepFeedback {
        header: Header,
        reward: f64,
        terminated: bool,
        truncated: bool,
        success: bool,
        episode: u32,
        step: u32,
    }
}

ros_message! {
    /// msg/ActorSelection.msg: one decision of the selector.
    #[derive(Default)]
    "apc_rl" / ActorSelection {
        header: Header,
        chosen: u32,
        actor_names: Vec<String>,
        probabilities: Vec<f64>,
        q_values: Vec<f64>,
        warmup: bool,
        action_clamped: bool,
    }
}

ros_message! {
    /// msg/TrainingStatus.msg: the node's learning and safety counters, once a second.
    #[derive(Default)]
    "apc_rl" / TrainingStatus {
        header: Header,
        steps: u64,
        episodes: u64,
        actor_names: Vec<String>,
        updates: Vec<u64>,
        critic_loss: Vec<f64>,
        actor_loss: Vec<f64>,
        alpha: Vec<f64>,
        latents_out_of_bound: Vec<f64>,
        updates_per_step: f64,
        success_rate: f64,
        episode_return: f64,
        rejected_inputs: u64,
        zero_commands: u64,
        stale_inputs: u64,
        limited_commands: u64,
        learner_link: String,
        snapshot_version: u64,
        snapshot_age_s: f64,
    }
}

ros_message! {
    /// msg/Transition.msg: one executed step of a robot acting for a remote learner.
    #[derive(Default)]
    "apc_rl" / Transition {
        header: Header,
        robot_id: String,
        learner_id: String,
        seq: u64,
        first_seq: u64,
        oldest_seq: u64,
        spec_hash: String,
        obs: Vec<f32>,
        action: Vec<f32>,
        reward: f32,
        next_obs: Vec<f32>,
        terminated: bool,
        truncated: bool,
        chosen: u32,
        latent: Vec<f32>,
        blended: bool,
        probabilities: Vec<f64>,
        q_values: Vec<f64>,
        warmup: bool,
        action_clamped: bool,
    }
}

ros_message! {
    /// msg/PolicySnapshot.msg: one chunk of a learner's policy snapshot.
    #[derive(Default)]
    "apc_rl" / PolicySnapshot {
        header: Header,
        learner_id: String,
        spec_hash: String,
        version: u64,
        learning: bool,
        chunk: u32,
        chunks: u32,
        values: u32,
        encoding: String,
        data: Vec<u8>,
    }
}

ros_message! {
    /// msg/LearnerStatus.msg: a learner's heartbeat, with what it stored of each robot.
    #[derive(Default)]
    "apc_rl" / LearnerStatus {
        header: Header,
        learner_id: String,
        spec_hash: String,
        version: u64,
        steps: u64,
        robot_ids: Vec<String>,
        stored_seq: Vec<u64>,
        saved_seq: Vec<u64>,
        taken_seq: Vec<u64>,
    }
}

pub mod schema;
pub mod type_hashes;

// --- lifecycle_msgs ---------------------------------------------------------------------------

/// lifecycle_msgs (their own module: apc_rl has a Transition of its own).
pub mod lifecycle {
    use super::RosMessage;
    use serde::{Deserialize, Serialize};

    ros_message! {
        /// lifecycle_msgs/msg/State.msg (`id` one of its PRIMARY_STATE_* / TRANSITION_STATE_*).
        #[derive(Default)]
        "lifecycle_msgs" / State { id: u8, label: String }
    }

    ros_message! {
        /// lifecycle_msgs/msg/Transition.msg (`id` one of its TRANSITION_* constants).
        #[derive(Default)]
        "lifecycle_msgs" / Transition { id: u8, label: String }
    }

    ros_message! {
        /// lifecycle_msgs/msg/TransitionDescription.msg
        #[derive(Default)]
        "lifecycle_msgs" / TransitionDescription {
            transition: Transition,
            start_state: State,
            goal_state: State,
        }
    }

    ros_message! {
        /// lifecycle_msgs/msg/TransitionEvent.msg (`timestamp` in nanoseconds).
        #[derive(Default)]
        "lifecycle_msgs" / TransitionEvent {
            timestamp: u64,
            transition: Transition,
            start_state: State,
            goal_state: State,
        }
    }
}

#[cfg(test)]
mod tests;
