//! # apc_rl
//!
//! Adaptive Policy Composition (APC) for robots.
pub mod backend;
pub mod flow;
pub mod nn;
pub mod replay;
pub mod rng;
pub mod sac;
pub mod apc;
pub mod env;
pub mod config;
pub mod checkpoint;
