//! The frozen prior's acting copy ([`FlowNets`]: `T(z; s)` and `T~(a; s)` for one state, plain
//! loops, see `nn::infer`), beside the RealNVP it copies and checked against it both ways.

use super::RealNvp;
use crate::nn::Precision;
use crate::nn::infer::Net;
use crate::nn::to_vec;

/// A coupling's conditioner (see `flow::Conditioner`).
#[derive(Clone, Debug)]
enum ConditionerNets {
    /// `v = c tanh(scale(h) / c)`, `q = shift(h)`.
    Separate { scale: Net, shift: Net, clamp: f32 },
    /// `(raw, q) = net(h)`, `v = rescale * tanh(raw)`.
    Joint { net: Net, rescale: Vec<f32> },
}

/// One affine coupling (see `flow::realnvp::Coupling`).
#[derive(Clone, Debug)]
struct CouplingNets {
    conditioner: ConditionerNets,
    split: usize,
}

impl CouplingNets {
    /// Bounded log-scale and shift given the pass-through part and the state.
    fn scale_shift(&self, x1: &[f32], s: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let mut h = Vec::with_capacity(x1.len() + s.len());
        h.extend_from_slice(x1);
        h.extend_from_slice(s);
        match &self.conditioner {
            ConditionerNets::Separate {
                scale,
                shift,
                clamp,
            } => {
                let v = scale
                    .forward(&h)
                    .into_iter()
                    .map(|r| (r / clamp).tanh() * clamp)
                    .collect();
                (v, shift.forward(&h))
            }
            ConditionerNets::Joint { net, rescale } => {
                let mut out = net.forward(&h);
                let q = out.split_off(rescale.len());
                let v = out.iter().zip(rescale).map(|(r, w)| w * r.tanh()).collect();
                (v, q)
            }
        }
    }
}

/// A frozen state-conditional RealNVP: `T(z; s)` and `T~(a; s)` for one state.
#[derive(Clone, Debug)]
pub struct FlowNets {
    couplings: Vec<CouplingNets>,
}

impl FlowNets {
    /// Copies `flow`'s weights.
    pub fn new(flow: &RealNvp) -> Self {
        let couplings = flow
            .couplings
            .iter()
            .map(|c| CouplingNets {
                conditioner: match (&c.net, &c.rescale, &c.scale, &c.shift) {
                    (Some(net), Some(w), _, _) => ConditionerNets::Joint {
                        net: Net::from_mlp(net, Precision::F32),
                        rescale: to_vec(w.val().unsqueeze_dim::<2>(0)),
                    },
                    (_, _, Some(scale), Some(shift)) => ConditionerNets::Separate {
                        scale: Net::from_mlp(scale, Precision::F32),
                        shift: Net::from_mlp(shift, Precision::F32),
                        clamp: c.scale_clamp as f32,
                    },
                    _ => unreachable!("a coupling is built with one of the two conditioners"),
                },
                split: c.split,
            })
            .collect();
        Self { couplings }
    }

    /// Every conditioner's [`Net::touch`] while `go_on()` says so; `false` if it stopped early.
    pub fn touch(&self, go_on: &mut dyn FnMut() -> bool) -> bool {
        self.couplings.iter().all(|c| match &c.conditioner {
            ConditionerNets::Separate { scale, shift, .. } => {
                scale.touch(go_on) && shift.touch(go_on)
            }
            ConditionerNets::Joint { net, .. } => net.touch(go_on),
        })
    }

    /// `T(z; s)` and `log |det dT/dz|`: couplings in order, dimensions reversed after each.
    pub fn forward(&self, z: &[f32], s: &[f32]) -> (Vec<f32>, f32) {
        let mut x = z.to_vec();
        let mut logdet = 0.0;
        for c in &self.couplings {
            let (v, q) = c.scale_shift(&x[..c.split], s);
            for ((xj, vj), qj) in x[c.split..].iter_mut().zip(&v).zip(&q) {
                *xj = *xj * vj.exp() + qj;
            }
            logdet += v.iter().sum::<f32>();
            x.reverse();
        }
        (x, logdet)
    }

    /// `T~(a; s)` and `log |det dT~/da|`: couplings in reverse order, each undone.
    pub fn inverse(&self, a: &[f32], s: &[f32]) -> (Vec<f32>, f32) {
        let mut y = a.to_vec();
        let mut logdet = 0.0;
        for c in self.couplings.iter().rev() {
            y.reverse();
            let (v, q) = c.scale_shift(&y[..c.split], s);
            for ((yj, vj), qj) in y[c.split..].iter_mut().zip(&v).zip(&q) {
                *yj = (*yj - qj) * (-vj).exp();
            }
            logdet -= v.iter().sum::<f32>();
        }
        (y, logdet)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::test_device;
    use crate::flow::{Conditioner, FlowConfig};
    use crate::nn::from_rows;
    use crate::nn::infer::assert_close as close;
    use crate::rng::{normal_vec, stream};

    #[test]
    fn flow_nets_give_the_burn_flow_both_ways() {
        for conditioner in [Conditioner::Separate, Conditioner::Joint] {
            flow_nets_match(conditioner);
        }
    }

    fn flow_nets_match(conditioner: Conditioner) {
        let device = test_device();
        let config = FlowConfig {
            couplings: 6,
            hidden: vec![32, 16],
            conditioner,
            ..FlowConfig::default()
        };
        let (obs, act) = (5, 9);
        let flow = RealNvp::new_random(&config, obs, act, &device, &mut stream(3, "t"));
        let nets = FlowNets::new(&flow);
        let mut rng = stream(4, "t");
        for _ in 0..20 {
            let s = normal_vec(&mut rng, obs);
            let z: Vec<f32> = normal_vec(&mut rng, act).iter().map(|x| 0.5 * x).collect();
            let (a, ld) = nets.forward(&z, &s);
            let (burn_a, burn_ld) = flow.forward(
                from_rows(z.clone(), 1, act, &device),
                from_rows(s.clone(), 1, obs, &device),
            );
            close(&a, &to_vec(burn_a), 1e-4, "T(z; s)");
            close(&[ld], &to_vec(burn_ld), 1e-4, "log det T");
            let (z_back, ld_inv) = nets.inverse(&a, &s);
            let (burn_z, burn_ld_inv) = flow.inverse(
                from_rows(a.clone(), 1, act, &device),
                from_rows(s.clone(), 1, obs, &device),
            );
            close(&z_back, &to_vec(burn_z), 1e-4, "T~(a; s)");
            close(&[ld_inv], &to_vec(burn_ld_inv), 1e-4, "log det T~");
            close(&z_back, &z, 1e-4, "T~(T(z)) = z");
        }
    }
}
