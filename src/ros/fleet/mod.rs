//! The fleet over DDS: a robot acting for a learner in another process (`node.learner:
//! remote`, [`robot`]) and that learner (`apc learn`, [`learner`]). What they send each other
//! is [`crate::fleet`]'s; docs/FLEET.md draws the picture.

pub mod learner;
pub mod robot;

/// What a robot in remote mode says instead of an action while it has no learner and
/// `node.remote.on_learner_lost` is `zero`: the node publishes the zero command for it.
pub const ZERO_WHILE_LOST: &str =
    "no learner: the zero command (node.remote.on_learner_lost: zero)";
