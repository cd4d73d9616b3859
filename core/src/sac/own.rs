//! Where a learner's networks live: each group (the actor; the twin critics with their targets)
//! is held exactly once, either as burn's modules and optimiser ([`ActorNets::Burn`],
//! [`CriticNets::Burn`]: the autodiff engine, other backends, the imitation baselines' actor)
//! or as the hand-written update's flat weights and Adam moments ([`ActorNets::Own`],
//! [`CriticNets::Own`]: `nn::train`'s buffers, trained in place). Nothing keeps the other form
//! beside it, so no copy can be stale.
//!
//! A group moves from one form to the other when an update of the other engine needs it (it is
//! taken, converted and put back), and is written out into burn's form, leaving the learner as
//! it is, where burn's copy is read: a checkpoint, the critics as constants of an autodiff actor
//! loss, the tests' references. The moves go through burn's own optimiser record, so the
//! hand-written path picks up any state burn had (a resumed checkpoint, an engine switch) and a
//! checkpoint taken from it is what burn's own optimiser would have written.

use super::{Actor, TwinCritic};
use crate::nn::dense::DenseNet;
use crate::nn::train::{Adam, OptimRecord, polyak, to_mlp};
use crate::nn::{Mlp, adam};
use burn::module::Module;
use burn::optim::ModuleOptimizer;
use burn::tensor::Device;

/// The action head an actor's network feeds (what burn's [`Actor`] holds beside its `Mlp`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Head {
    pub act_dim: usize,
    pub bound: f64,
    pub log_std_min: f64,
    pub log_std_max: f64,
}

impl Head {
    /// Burn's actor of this head over `net`.
    pub fn actor(&self, net: Mlp) -> Actor {
        Actor {
            net,
            act_dim: self.act_dim,
            bound: self.bound,
            log_std_min: self.log_std_min,
            log_std_max: self.log_std_max,
        }
    }
}

/// The actor, in one form.
#[derive(Clone)]
pub(crate) enum ActorNets {
    /// Burn's module and Adam.
    Burn {
        actor: Actor,
        optim: ModuleOptimizer,
    },
    /// The hand-written update's network and Adam state.
    Own { net: DenseNet, adam: Adam },
}

/// The twin critics and their Polyak targets, in one form.
#[derive(Clone)]
pub(crate) enum CriticNets {
    /// Burn's modules (the targets on the plain device) and the critics' Adam.
    Burn {
        critic: TwinCritic,
        target: TwinCritic,
        optim: ModuleOptimizer,
    },
    /// The hand-written update's networks and Adam states.
    Own(OwnCritics),
}

/// The twin critics, their Adam states and their Polyak targets as the hand-written update
/// trains them.
#[derive(Clone, Debug)]
pub(crate) struct OwnCritics {
    pub q1: DenseNet,
    pub q2: DenseNet,
    pub adam1: Adam,
    pub adam2: Adam,
    pub t1: DenseNet,
    pub t2: DenseNet,
}

impl ActorNets {
    /// Burn's actor and optimiser for these weights and state (the learner is unchanged).
    ///
    /// # Errors
    /// Where burn cannot read the optimiser record written.
    pub fn to_burn(
        &self,
        head: &Head,
        device: &Device,
    ) -> Result<(Actor, ModuleOptimizer), String> {
        match self {
            Self::Burn { actor, optim } => Ok((actor.clone(), optim.clone())),
            Self::Own { net, adam } => Ok((
                head.actor(to_mlp(net, device)),
                OptimRecord::optimizer(&[(adam, net, "net.")])?,
            )),
        }
    }

    /// The hand-written form of burn's `actor` and `optim`.
    ///
    /// # Errors
    /// Where `optim`'s record cannot be read or does not fit the network.
    pub fn own_from(actor: &Actor, optim: &ModuleOptimizer) -> Result<(DenseNet, Adam), String> {
        let net = DenseNet::from_mlp(&actor.net);
        let adam = OptimRecord::read(optim)?.adam(&net)?;
        Ok((net, adam))
    }

    /// Moves the actor into burn's form (a no-op when it is there).
    pub fn make_burn(&mut self, head: &Head, device: &Device) {
        if let Self::Own { .. } = self {
            let (actor, optim) = self
                .to_burn(head, device)
                .expect("burn reads back the optimiser record written from its own layout");
            *self = Self::Burn { actor, optim };
        }
    }

    /// Moves the actor into the hand-written form (a no-op when it is there) and returns it.
    pub fn make_own(&mut self) -> (&mut DenseNet, &mut Adam) {
        if let Self::Burn { actor, optim } = self {
            let (net, adam) = Self::own_from(actor, optim)
                .expect("burn's own optimiser record fits its networks (checked at restore)");
            *self = Self::Own { net, adam };
        }
        match self {
            Self::Own { net, adam } => (net, adam),
            _ => unreachable!("made own above"),
        }
    }
}

impl CriticNets {
    /// Burn's critics, targets (on `plain`) and optimiser for these weights and states (the
    /// learner is unchanged).
    ///
    /// # Errors
    /// Where burn cannot read the optimiser record written.
    pub fn to_burn(
        &self,
        device: &Device,
        plain: &Device,
    ) -> Result<(TwinCritic, TwinCritic, ModuleOptimizer), String> {
        match self {
            Self::Burn {
                critic,
                target,
                optim,
            } => Ok((critic.clone(), target.clone(), optim.clone())),
            Self::Own(own) => Ok((
                own.critic(device),
                TwinCritic {
                    q1: to_mlp(&own.t1, plain),
                    q2: to_mlp(&own.t2, plain),
                },
                OptimRecord::optimizer(&[
                    (&own.adam1, &own.q1, "q1."),
                    (&own.adam2, &own.q2, "q2."),
                ])?,
            )),
        }
    }

    /// Burn's critics alone (without gradients' bookkeeping), for reading them.
    pub fn critic(&self, device: &Device) -> TwinCritic {
        match self {
            Self::Burn { critic, .. } => critic.clone(),
            Self::Own(own) => own.critic(device),
        }
    }

    /// Moves the critics into burn's form (a no-op when they are there).
    pub fn make_burn(&mut self, device: &Device, plain: &Device) {
        if let Self::Own(_) = self {
            let (critic, target, optim) = self
                .to_burn(device, plain)
                .expect("burn reads back the optimiser record written from its own layout");
            *self = Self::Burn {
                critic,
                target,
                optim,
            };
        }
    }

    /// Moves the critics into the hand-written form (a no-op when they are there) and
    /// returns them.
    pub fn make_own(&mut self) -> &mut OwnCritics {
        if let Self::Burn {
            critic,
            target,
            optim,
        } = self
        {
            let own = OwnCritics::from_burn(critic, target, optim)
                .expect("burn's own optimiser record fits its networks (checked at restore)");
            *self = Self::Own(own);
        }
        match self {
            Self::Own(own) => own,
            _ => unreachable!("made own above"),
        }
    }

    /// The targets' Polyak step towards the critics, in whichever form they are; the two
    /// targets on two cores when `side_by_side`.
    pub fn polyak(&mut self, tau: f64, side_by_side: bool) {
        match self {
            Self::Burn { critic, target, .. } => {
                *target = target.clone().soft_update(critic, tau);
            }
            Self::Own(own) => {
                let OwnCritics { q1, q2, t1, t2, .. } = own;
                let tau = tau as f32;
                super::fused::pair(side_by_side, || polyak(t1, q1, tau), || polyak(t2, q2, tau));
            }
        }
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
        let (q1, q2) = (
            DenseNet::from_mlp(&critic.q1),
            DenseNet::from_mlp(&critic.q2),
        );
        Ok(Self {
            adam1: record.adam(&q1)?,
            adam2: record.adam(&q2)?,
            q1,
            q2,
            t1: DenseNet::from_mlp(&target.q1),
            t2: DenseNet::from_mlp(&target.q2),
        })
    }

    /// Burn's critics with these weights, on `device`.
    pub fn critic(&self, device: &Device) -> TwinCritic {
        TwinCritic {
            q1: to_mlp(&self.q1, device),
            q2: to_mlp(&self.q2, device),
        }
    }

    /// Runs every network's products on AMX tiles when `on`.
    pub fn set_bf16(&mut self, on: bool) {
        for n in [&mut self.q1, &mut self.q2, &mut self.t1, &mut self.t2] {
            n.set_bf16(on);
        }
    }
}

/// A fresh actor and critics in burn's form, their optimisers not yet stepped.
pub(crate) fn fresh(actor: Actor, critic: TwinCritic) -> (ActorNets, CriticNets) {
    let target = critic.valid();
    (
        ActorNets::Burn {
            actor,
            optim: adam().init(),
        },
        CriticNets::Burn {
            critic,
            target,
            optim: adam().init(),
        },
    )
}
