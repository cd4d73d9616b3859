//! # apc_core
//!
//! The learning core of apc_rl, Adaptive Policy Composition (APC): several behaviour priors (state-conditional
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
//!   backend is chosen, seeded random streams.
//! - [`memory`]: the allocator's policy for a learning process (freed buffers kept mapped from
//!   one update round to the next), set once by a program that learns.
//!
//! The core knows no ROS, DDS, bags, Python or command line: its dependency tree has none of
//! them, and the ROS package (the crate apc_rl, with the run file's `config`) depends on it,
//! never the reverse.
//!
//! ```no_run
//! use apc_core::apc::{train, Agent, AgentSpec, ApcConfig};
//! use apc_core::backend::BackendKind;
//! use apc_core::env::{PointMass, PointMassConfig};
//! use apc_core::rng::stream;
//! use apc_core::sac::SacConfig;
//!
//! # fn main() -> anyhow::Result<()> {
//! let task = PointMassConfig::default();
//! let spec = AgentSpec { task: task.task(), seed: 0, sac: SacConfig::default(), apc: ApcConfig::default() };
//! let device = BackendKind::default().device()?;
//! let mut agent = Agent::from_spec(&spec, vec![], None, &device)?;
//! let mut env = PointMass::new(task, stream(spec.seed, "env"));
//! let episodes = train(&mut agent, &mut env, 10_000, |e| println!("{} {:.1}", e.episode, e.episode_return))?;
//! apc_core::checkpoint::save(&agent, &spec, "runs/agent.ckpt")?;
//! # Ok(()) }
//! ```

pub mod apc;
pub mod atomic_file;
pub mod backend;
pub mod checkpoint;
pub mod env;
pub mod flow;
pub mod memory;
pub mod nn;
pub mod replay;
pub mod rng;
pub mod sac;
pub mod task;
