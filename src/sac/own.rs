//! A learner's networks as the hand-written update trains them ([`OwnActor`], [`OwnCritics`]:
//! `nn::train`'s flat weights and Adam moments), and their moves to and from burn's modules and
//! optimisers.
//!
//! While a [`Sac`](super::Sac) holds one of them, it is the truth for those networks, and burn's
//! modules and optimiser for them are stale: `Sac` writes them back only where burn's copies are
//! read (a checkpoint, the autodiff paths of the imitation baselines and of other backends).
//! Building one from burn reads burn's optimiser record, so the hand-written path picks up any
//! state burn had (a resumed checkpoint, an engine switch) and a checkpoint taken from it is
//! what burn's own optimiser would have written.

use super::{Actor, TwinCritic};
use crate::nn::dense::DenseNet;
use crate::nn::train::{Adam, OptimRecord, polyak, to_mlp};
use burn::optim::ModuleOptimizer;
use burn::tensor::Device;

/// The actor's network and its Adam state.
#[derive(Clone, Debug)]
pub(super) struct OwnActor {
    pub net: DenseNet,
    pub adam: Adam,
}

/// The twin critics, their Adam states and their Polyak targets.
#[derive(Clone, Debug)]
pub(super) struct OwnCritics {
    pub q1: DenseNet,
    pub q2: DenseNet,
    pub adam1: Adam,
    pub adam2: Adam,
    pub t1: DenseNet,
    pub t2: DenseNet,
}

impl OwnActor {
    /// `actor`'s weights and `optim`'s state for them.
    ///
    /// # Errors
    /// Where `optim`'s record cannot be read or does not fit the network.
    pub fn from_burn(actor: &Actor, optim: &ModuleOptimizer) -> Result<Self, String> {
        let adam = OptimRecord::read(optim)?.adam(&actor.net)?;
        Ok(Self {
            net: DenseNet::from_mlp(&actor.net),
            adam,
        })
    }

    /// Burn's actor (`like`'s ids and head) with these weights, on `device`.
    pub fn module(&self, like: &Actor, device: &Device) -> Actor {
        Actor {
            net: to_mlp(&self.net, &like.net, device),
            ..like.clone()
        }
    }

    /// Burn's optimiser with this state, for `like`'s parameter ids.
    ///
    /// # Errors
    /// Where burn cannot read the record written.
    pub fn optimizer(&self, like: &Actor) -> Result<ModuleOptimizer, String> {
        OptimRecord::optimizer(&[(&self.adam, &like.net, "net.")])
    }
}

impl OwnCritics {
    /// `critic`'s and `target`'s weights and `optim`'s state for the critics.
    ///
    /// # Errors
    /// Where `optim`'s record cannot be read or does not fit the networks.
    pub fn from_burn(
        critic: &TwinCritic,
        target: &TwinCritic,
        optim: &ModuleOptimizer,
    ) -> Result<Self, String> {
        let record = OptimRecord::read(optim)?;
        Ok(Self {
            adam1: record.adam(&critic.q1)?,
            adam2: record.adam(&critic.q2)?,
            q1: DenseNet::from_mlp(&critic.q1),
            q2: DenseNet::from_mlp(&critic.q2),
            t1: DenseNet::from_mlp(&target.q1),
            t2: DenseNet::from_mlp(&target.q2),
        })
    }

    /// Burn's critics (`like`'s ids) with these weights, on `device`.
    pub fn critic(&self, like: &TwinCritic, device: &Device) -> TwinCritic {
        TwinCritic {
            q1: to_mlp(&self.q1, &like.q1, device),
            q2: to_mlp(&self.q2, &like.q2, device),
        }
    }

    /// Burn's target critics (`like`'s ids) with these weights, on `device` (the plain one).
    pub fn target(&self, like: &TwinCritic, device: &Device) -> TwinCritic {
        TwinCritic {
            q1: to_mlp(&self.t1, &like.q1, device),
            q2: to_mlp(&self.t2, &like.q2, device),
        }
    }

    /// Burn's optimiser with the critics' state, for `like`'s parameter ids.
    ///
    /// # Errors
    /// Where burn cannot read the record written.
    pub fn optimizer(&self, like: &TwinCritic) -> Result<ModuleOptimizer, String> {
        OptimRecord::optimizer(&[
            (&self.adam1, &like.q1, "q1."),
            (&self.adam2, &like.q2, "q2."),
        ])
    }

    /// The targets' Polyak step towards the critics.
    pub fn polyak(&mut self, tau: f32) {
        polyak(&mut self.t1, &self.q1, tau);
        polyak(&mut self.t2, &self.q2, tau);
    }

    /// Runs every network's products on AMX tiles when `on`.
    pub fn set_bf16(&mut self, on: bool) {
        for n in [&mut self.q1, &mut self.q2, &mut self.t1, &mut self.t2] {
            n.set_bf16(on);
        }
    }
}
