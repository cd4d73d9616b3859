//! The core's only view of the world: the [`Env`] trait. The ROS 2 node implements it over
//! topics; [`PointMass`] is a small pure-Rust task for tests and benchmarks, so learning can be
//! checked without Python or DDS.

mod point_mass;

pub use point_mass::{PointMass, PointMassConfig};

/// What one step returned.
#[derive(Clone, Debug, PartialEq)]
pub struct StepResult {
    /// The next observation (the final one when the episode ended).
    pub obs: Vec<f32>,
    /// Reward of the step.
    pub reward: f32,
    /// A terminal state was reached (success or failure): do not bootstrap.
    pub terminated: bool,
    /// The episode was cut short (time limit): bootstrap.
    pub truncated: bool,
    /// Extra facts about the step.
    pub info: StepInfo,
}

/// Extra facts about a step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepInfo {
    /// The task counts this step as solved.
    pub success: bool,
}

/// Why an environment could not act.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// The action had the wrong length or a non-finite value.
    #[error("invalid action: {0}")]
    InvalidAction(String),
    /// The environment (simulator, robot, transport) failed.
    #[error("environment failure: {0}")]
    Failure(String),
}

/// An episodic control task.
pub trait Env {
    /// Width of observations.
    fn obs_dim(&self) -> usize;
    /// Width of actions (each in `[-1, 1]`).
    fn action_dim(&self) -> usize;
    /// Starts a new episode and returns its first observation.
    fn reset(&mut self) -> Result<Vec<f32>, EnvError>;
    /// Applies one action.
    fn step(&mut self, action: &[f32]) -> Result<StepResult, EnvError>;
}
