//! # apc_rl
//!
//! Adaptive Policy Composition (APC) for robots: several behaviour priors (state-conditional
//! normalizing flows pre-trained on demonstrations) composed with a prior-free actor by a
//! learning-free arbitrator, each actor a SAC learner in its flow's latent space.
//!
//! ## How the parts connect
//!
//! - [`nn`]: the MLP every network is built from.
//! - [`sac`]: one SAC learner ([`sac::Sac`]): tanh-squashed Gaussian actor, twin critics,
//!   Polyak targets, fixed or tuned alpha, optional IL / QFilter imitation term.
//! - [`flow`]: the priors ([`flow::Prior`]): the conditional RealNVP `T(z; s)` with its inverse
//!   and log-determinants, the identity of the prior-free actor, and maximum-likelihood
//!   [`flow::fit`]ting with the paper's penalties.
//! - [`replay`]: one shared ring of transitions plus each actor's latents, so reward sharing
//!   does not cost one buffer per actor.
//! - [`apc`]: the [`apc::Agent`] — `act` (sample every actor's latent, score with its critic,
//!   choose by `softmax(Q / eta)`, map through the chosen flow), `observe` (reward sharing
//!   through every prior's inverse), `update` (one SAC update per actor) — and the baselines
//!   as configurations of the same parts.
//! - [`env`]: the [`env::Env`] trait, the core's only view of the world, and a point-mass task.
//! - [`task`], [`apc::AgentSpec`], [`checkpoint`], [`backend`], [`rng`]: the task's interface,
//!   what an agent is built from, atomic whole-agent checkpoints, the one place the compute
//!   backend is chosen, seeded random streams. [`config`] (the run file: the agent's spec, the
//!   backend and the node's section) sits above the core.
//!
//! The core knows no ROS, DDS or Python; adapters depend on it, never the reverse.
//!
//! ```no_run
//! use apc_rl::apc::{train, Agent};
//! use apc_rl::config::Config;
//! use apc_rl::env::{PointMass, PointMassConfig};
//! use apc_rl::rng::stream;
//!
//! # fn main() -> anyhow::Result<()> {
//! let config = Config::load("config/pointmaze.yaml")?;
//! let device = config.backend.device()?;
//! let mut agent = Agent::from_spec(&config.agent_spec(), vec![], None, &device)?;
//! let mut env = PointMass::new(PointMassConfig::default(), stream(config.seed, "env"));
//! let episodes = train(&mut agent, &mut env, 10_000, |e| println!("{} {:.1}", e.episode, e.episode_return))?;
//! apc_rl::checkpoint::save(&agent, &config.agent_spec(), "runs/agent.ckpt")?;
//! # Ok(()) }
//! ```

pub mod apc;
pub mod atomic_file;
pub mod backend;
pub mod bag;
pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod env;
pub mod feature_config;
pub mod features;
pub mod flow;
pub mod launch;
pub mod msgs;
pub mod nn;
pub mod node_config;
pub mod replay;
pub mod rng;
pub mod robot;
pub mod ros;
pub mod sac;
pub mod task;
