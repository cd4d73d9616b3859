//! # apc_rl
//!
//! Adaptive Policy Composition (APC) on ROS 2 robots: the learning core ([`apc_core`], whose
//! modules appear here under their own names: [`apc`], [`sac`], [`flow`], [`replay`], [`nn`],
//! [`env`], [`checkpoint`], ...) and everything that connects it to a robot.
//!
//! ## The adapters over the core
//!
//! - [`config`]: the run file (the agent's spec, the backend, the flows' fitting and the node's
//!   section [`config::node`]), every key declared once in [`config::keys`], checked whole
//!   before anything starts.
//! - [`features`], [`task_features`], [`robot`]: from messages to observations and from
//!   actions to commands, one task descriptor for every reader of a robot's topics, the URDF.
//! - [`ros`]: the node of `apc run` (topics and QoS on ros2-client, parameters, services,
//!   diagnostics, DDS Security, the learner thread, run logs) and the recorder.
//! - [`msgs`], [`bag`]: the messages as serde mirrors, rosbag2 bags read and written.
//! - [`launch`]: `apc launch`.
//! - [`fleet`]: what robots and a learner in another process send each other (snapshots in
//!   chunks, numbered steps, the learner's ledger), without DDS; [`ros::fleet`] runs them.
//!
//! Nothing here is imported by the core: it is another crate, and its dependency tree has no
//! ROS, DDS, bags or CLI in it.

// The learning core, a crate of its own (apc_core) so that the compiler keeps it free of ROS:
// its modules appear here under the same names.
pub use apc_core::{apc, atomic_file, backend, checkpoint, env, flow, nn, replay, rng, sac, task};

pub mod bag;
pub mod config;
pub mod features;
pub mod fleet;
pub mod launch;
pub mod msgs;
pub mod robot;
pub mod ros;
pub mod task_features;
