//! The plain training loop over an [`Env`]: act, step, observe, update; and deterministic
//! evaluation. The ROS node runs the same sequence, driven by messages instead of calls.

use super::{ActMode, Agent, AgentError};
use crate::env::{Env, EnvError};
use crate::replay::Transition;
use serde::{Deserialize, Serialize};

/// One finished episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Episode index, from 0.
    pub episode: usize,
    /// Agent step count when it ended.
    pub end_step: u64,
    /// Its length.
    pub length: usize,
    /// Undiscounted return.
    pub episode_return: f64,
    /// Whether the task was solved.
    pub success: bool,
    /// How often each actor acted.
    pub chosen: Vec<u64>,
}

/// Why a loop stopped.
#[derive(Debug, thiserror::Error)]
pub enum LoopError {
    /// The agent refused an input.
    #[error(transparent)]
    Agent(#[from] AgentError),
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] EnvError),
}

fn episode<E: Env + ?Sized>(
    agent: &mut Agent,
    env: &mut E,
    mode: ActMode,
    learn: bool,
    index: usize,
    budget: Option<&mut u64>,
) -> Result<EpisodeRecord, LoopError> {
    let mut obs = env.reset()?;
    let mut rec = EpisodeRecord {
        episode: index,
        end_step: 0,
        length: 0,
        episode_return: 0.0,
        success: false,
        chosen: vec![0; agent.actors.len()],
    };
    let mut left = budget;
    loop {
        let (action, decision) = agent.act(&obs, mode)?;
        let step = env.step(&action)?;
        rec.chosen[decision.chosen] += 1;
        rec.length += 1;
        rec.episode_return += f64::from(step.reward);
        rec.success |= step.info.success;
        if learn {
            agent.observe(
                &Transition {
                    obs,
                    action,
                    reward: step.reward,
                    next_obs: step.obs.clone(),
                    terminated: step.terminated,
                    truncated: step.truncated,
                },
                &decision,
            )?;
            if agent.update_due() {
                agent.update();
            }
        }
        obs = step.obs;
        let out_of_budget = match left.as_deref_mut() {
            Some(n) => {
                *n = n.saturating_sub(1);
                *n == 0
            }
            None => false,
        };
        if step.terminated || step.truncated || out_of_budget {
            rec.end_step = agent.counters().steps;
            return Ok(rec);
        }
    }
}

/// Trains for `steps` environment steps (the last episode may be cut), calling `on_episode`
/// after each episode.
pub fn train<E: Env + ?Sized>(
    agent: &mut Agent,
    env: &mut E,
    steps: u64,
    mut on_episode: impl FnMut(&EpisodeRecord),
) -> Result<Vec<EpisodeRecord>, LoopError> {
    let mut left = steps;
    let mut out = Vec::new();
    while left > 0 {
        let rec = episode(
            agent,
            env,
            ActMode::Explore,
            true,
            out.len(),
            Some(&mut left),
        )?;
        on_episode(&rec);
        out.push(rec);
    }
    Ok(out)
}

/// Runs `episodes` deterministic episodes without learning.
pub fn evaluate<E: Env + ?Sized>(
    agent: &mut Agent,
    env: &mut E,
    episodes: usize,
) -> Result<Vec<EpisodeRecord>, LoopError> {
    (0..episodes)
        .map(|i| episode(agent, env, ActMode::Deterministic, false, i, None))
        .collect()
}
