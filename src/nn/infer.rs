//! Single-observation inference for acting and for reward sharing: the networks' weights copied
//! out of burn once and evaluated with plain loops.
//!
//! Acting evaluates, for one observation, every actor's policy and critics and one flow, and
//! reward sharing evaluates every prior's inverse flow once per step. At batch size 1 a dense
//! layer is a matrix-vector product whose cost is reading the weights; burn runs it through its
//! general tensor path (shape checks, dispatch, a GEMM kernel tuned for larger matrices), which
//! measured about twice the time of a plain loop here (`apc bench act`, docs/PERFORMANCE.md). No
//! maintained crate offers small-MLP inference with burn's weight layout, so this module is
//! written by hand:
//!
//! - weights stay in burn's `[in, out]` row-major layout; `y = b + sum_i x_i W[i, :]` walks them
//!   once, row by row (contiguous, vectorised by the compiler), and skips rows whose input is 0
//!   (half of a ReLU layer's);
//! - `tanh` is [`tanh_approx`], the same approximation the flex backend trains with.
//!
//! This module holds the plain-loop MLP ([`Net`]) and the closeness check the copies are tested
//! with; each network's copy lives beside it and is checked against it there:
//! `sac::infer::SacNets` (policy and twin critics) and `flow::infer::FlowNets` (the couplings).
//! The frozen priors build theirs once, a SAC learner after each update when it is next asked
//! to act.

use super::fast_tanh::tanh_approx;
use super::{Activation, Mlp, linear_weights};

/// One affine layer, weights `[fan_in, fan_out]` row-major.
#[derive(Clone, Debug)]
struct Layer {
    w: Vec<f32>,
    b: Vec<f32>,
}

impl Layer {
    /// `out = b + x W`.
    fn apply(&self, x: &[f32], out: &mut Vec<f32>) {
        out.clear();
        out.extend_from_slice(&self.b);
        for (&xi, row) in x.iter().zip(self.w.chunks_exact(self.b.len())) {
            if xi == 0.0 {
                continue;
            }
            for (o, &wv) in out.iter_mut().zip(row) {
                *o += xi * wv;
            }
        }
    }
}

/// A fully connected network (see [`Mlp`]).
#[derive(Clone, Debug)]
pub struct Net {
    layers: Vec<Layer>,
    activation: Activation,
}

impl Net {
    /// Copies `mlp`'s weights.
    pub fn from_mlp(mlp: &Mlp) -> Self {
        let layers = mlp
            .layers
            .iter()
            .map(|l| {
                let (w, b) = linear_weights(l);
                Layer { w, b }
            })
            .collect();
        Self {
            layers,
            activation: mlp.activation,
        }
    }

    /// Copies the weights of a training copy ([`DenseNet`](super::dense::DenseNet)).
    pub fn from_dense(net: &super::dense::DenseNet) -> Self {
        Self {
            layers: net
                .layers()
                .map(|(w, b)| Layer {
                    w: w.to_vec(),
                    b: b.to_vec(),
                })
                .collect(),
            activation: net.activation(),
        }
    }

    /// The network's output for one input row (callers check its width: the agent validates
    /// observations before acting).
    pub fn forward(&self, x: &[f32]) -> Vec<f32> {
        debug_assert_eq!(
            self.layers
                .first()
                .map_or(x.len(), |l| l.w.len() / l.b.len().max(1)),
            x.len(),
            "input width"
        );
        let mut h = x.to_vec();
        let mut next = Vec::new();
        let last = self.layers.len().saturating_sub(1);
        for (i, layer) in self.layers.iter().enumerate() {
            layer.apply(&h, &mut next);
            if i < last {
                match self.activation {
                    Activation::Tanh => next.iter_mut().for_each(|v| *v = tanh_approx(*v)),
                    Activation::Relu => next.iter_mut().for_each(|v| *v = v.max(0.0)),
                }
            }
            std::mem::swap(&mut h, &mut next);
        }
        h
    }
}

/// Test helper: `a` and `b` agree within `tol` relative (plus absolute `tol` near zero).
#[cfg(test)]
pub(crate) fn assert_close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() <= tol * (1.0 + y.abs()), "{what}: {x} vs {y}");
    }
}
