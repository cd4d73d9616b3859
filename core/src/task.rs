//! The task's interface as the learning core sees it: observation and action widths, the action
//! bound and the episode length. Part of the core (the agent is built from it); the run config
//! holds it under `task:`.

use serde::{Deserialize, Serialize};

/// The task's interface as the learner sees it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    /// Task name (`pointmaze`, `franka_kitchen`, `car_racing`, ...), used in run folders.
    pub name: String,
    /// Width of the observation vector.
    pub obs_dim: usize,
    /// Width of the action vector.
    pub action_dim: usize,
    /// Actions lie in `[-action_bound, action_bound]`.
    #[serde(default = "one")]
    pub action_bound: f64,
    /// Episode length limit (truncation).
    pub max_episode_steps: usize,
}

fn one() -> f64 {
    1.0
}
