//! The fleet's pure parts: what crosses between robots acting for a learner in another process
//! (`node.learner: remote`) and that learner (`apc learn`), without DDS. The processes
//! themselves are [`crate::ros::fleet`].
//!
//! - [`spec`]: the agent spec's hash, which both sides compare before they trust each other's
//!   samples;
//! - [`snapshot`]: a policy snapshot cut into chunks small enough for every DDS peer, and put
//!   back together on the robot;
//! - [`ledger`]: the learner's record of what each robot's steps it stored (each sequence
//!   number once);
//! - [`outbox`]: the robot's bounded buffer of steps the learner has not yet said it stored,
//!   sent again when they stay unconfirmed;
//! - [`sender`]: the robot's side of its steps' delivery (numbering, the learner's acks, what
//!   goes again), over the outbox;
//! - [`transition`]: a step as `apc_rl/msg/Transition` and back.

pub mod ledger;
pub mod outbox;
pub mod sender;
pub mod snapshot;
pub mod spec;
pub mod transition;
