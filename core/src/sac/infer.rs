//! The SAC learner's acting copy ([`SacNets`]: policy and twin critics for one observation,
//! plain loops, see `nn::infer`), beside the networks it copies and checked against them.

#[cfg(test)]
use super::Actor;
use super::own::Head;
use crate::nn::fast_tanh::tanh_approx;
use crate::nn::infer::Net;

/// A SAC learner's acting networks: policy and twin critics.
#[derive(Clone, Debug)]
pub struct SacNets {
    actor: Net,
    q1: Net,
    q2: Net,
    act_dim: usize,
    bound: f32,
    log_std_min: f32,
    log_std_max: f32,
}

impl SacNets {
    /// Copies the weights of `actor` and `critic`, kept in `precision` (the tests' way; the
    /// learner copies its own networks with [`SacNets::from_nets`]).
    #[cfg(test)]
    pub fn new(actor: &Actor, critic: &super::TwinCritic, precision: crate::nn::Precision) -> Self {
        let head = Head {
            act_dim: actor.act_dim,
            bound: actor.bound,
            log_std_min: actor.log_std_min,
            log_std_max: actor.log_std_max,
        };
        Self::from_nets(
            &head,
            Net::from_mlp(&actor.net, precision),
            Net::from_mlp(&critic.q1, precision),
            Net::from_mlp(&critic.q2, precision),
        )
    }

    /// Acting networks already copied, with `head`'s action head (its width, bound and
    /// log-sigma range).
    pub(crate) fn from_nets(head: &Head, actor: Net, q1: Net, q2: Net) -> Self {
        Self {
            actor,
            q1,
            q2,
            act_dim: head.act_dim,
            bound: head.bound as f32,
            log_std_min: head.log_std_min as f32,
            log_std_max: head.log_std_max as f32,
        }
    }

    /// `bound * tanh(mu(s) + sigma(s) * eps)`, or `bound * tanh(mu(s))` without `eps`
    /// ([`Actor::sample`] / [`Actor::mean_action`] for one row).
    pub fn action(&self, obs: &[f32], eps: Option<&[f32]>) -> Vec<f32> {
        let out = self.actor.forward(obs);
        let (mean, raw) = out.split_at(self.act_dim);
        let half_range = 0.5 * (self.log_std_max - self.log_std_min);
        (0..self.act_dim)
            .map(|j| {
                let u = match eps {
                    Some(eps) => {
                        let log_std = (tanh_approx(raw[j]) + 1.0) * half_range + self.log_std_min;
                        mean[j] + log_std.exp() * eps[j]
                    }
                    None => mean[j],
                };
                tanh_approx(u) * self.bound
            })
            .collect()
    }

    /// The policy's and both critics' [`Net::touch`] while `go_on()` says so; `false` if it
    /// stopped early.
    pub fn touch(&self, go_on: &mut dyn FnMut() -> bool) -> bool {
        self.actor.touch(go_on) && self.q1.touch(go_on) && self.q2.touch(go_on)
    }

    /// The policy's, then both critics' [`Net::params`].
    pub fn params(&self) -> Vec<f32> {
        let mut out = self.actor.params();
        out.extend(self.q1.params());
        out.extend(self.q2.params());
        out
    }

    /// How many values [`SacNets::params`] gives.
    pub fn param_count(&self) -> usize {
        self.actor.param_count() + self.q1.param_count() + self.q2.param_count()
    }

    /// These networks with the values of [`SacNets::params`]'s layout from the front of
    /// `values`, and what is left of them; `None` if they are too few.
    pub fn with_params<'a>(&self, values: &'a [f32]) -> Option<(Self, &'a [f32])> {
        let (actor, rest) = self.actor.with_params(values)?;
        let (q1, rest) = self.q1.with_params(rest)?;
        let (q2, rest) = self.q2.with_params(rest)?;
        Some((
            Self {
                actor,
                q1,
                q2,
                act_dim: self.act_dim,
                bound: self.bound,
                log_std_min: self.log_std_min,
                log_std_max: self.log_std_max,
            },
            rest,
        ))
    }

    /// `min(Q1, Q2)(s, a)`.
    pub fn min_q(&self, obs: &[f32], action: &[f32]) -> f32 {
        let mut x = Vec::with_capacity(obs.len() + action.len());
        x.extend_from_slice(obs);
        x.extend_from_slice(action);
        self.q1.forward(&x)[0].min(self.q2.forward(&x)[0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::test_device;
    use crate::nn::Precision;
    use crate::nn::infer::assert_close as close;
    use crate::nn::{from_rows, to_vec};
    use crate::rng::{normal_vec, stream};
    use crate::sac::{Sac, SacConfig};

    #[test]
    fn sac_nets_give_the_burn_networks_outputs() {
        let device = test_device();
        let config = SacConfig {
            actor_hidden: vec![64, 32],
            critic_hidden: vec![64, 32],
            ..SacConfig::default()
        };
        let (obs, act) = (11, 4);
        let sac = Sac::new(config, obs, act, 0.8, &device, &mut stream(1, "t"));
        let (actor, critic) = sac.modules();
        let nets = SacNets::new(&actor, &critic, Precision::F32);
        let bf16 = SacNets::new(&actor, &critic, Precision::Bf16);
        let mut rng = stream(2, "t");
        for _ in 0..20 {
            let s: Vec<f32> = normal_vec(&mut rng, obs).iter().map(|x| 3.0 * x).collect();
            let eps = normal_vec(&mut rng, act);
            let burn_s = from_rows(s.clone(), 1, obs, &device);
            let burn_mean = to_vec(actor.mean_action(burn_s.clone()));
            let burn_sample = to_vec(
                actor
                    .sample(burn_s.clone(), from_rows(eps.clone(), 1, act, &device))
                    .0,
            );
            close(&nets.action(&s, None), &burn_mean, 1e-5, "mean action");
            // bf16 weights: within their rounding (8 significant bits) of the same outputs
            close(&bf16.action(&s, None), &burn_mean, 2e-2, "bf16 mean action");
            close(&nets.action(&s, Some(&eps)), &burn_sample, 1e-5, "sample");
            let a = nets.action(&s, Some(&eps));
            let burn_q = to_vec(critic.min_q(burn_s, from_rows(a.clone(), 1, act, &device)));
            close(&[nets.min_q(&s, &a)], &burn_q, 1e-5, "min Q");
            close(&[bf16.min_q(&s, &a)], &burn_q, 2e-2, "bf16 min Q");
            assert_ne!(
                bf16.min_q(&s, &a),
                nets.min_q(&s, &a),
                "bf16 weights are rounded"
            );
        }
    }
}
