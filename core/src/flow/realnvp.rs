//! The conditional RealNVP (Dinh et al., 2017; conditioned on the state as in PARROT):
//! affine couplings `y[d:] = x[d:] * exp(v(x[:d], s)) + q(x[:d], s)`, each followed by a flip of
//! the dimension order. The conditioner giving `(v, q)` is either two nets (the paper's
//! description) or one net with a learnable log-scale factor (the authors' code); see
//! [`super::Conditioner`].

use super::{Conditioner, FlowConfig};
use crate::nn::{Mlp, MlpConfig};
use burn::module::{Module, Param};
use burn::tensor::{Device, Tensor};
use rand::Rng;

const LOG_2PI: f64 = 1.837_877_066_409_345_5;

/// One affine coupling layer.
#[derive(Module, Debug)]
pub struct Coupling {
    /// Separate conditioner: log-scale net `v : (x[:d], s) -> R^(D-d)`.
    pub scale: Option<Mlp>,
    /// Separate conditioner: shift net `q : (x[:d], s) -> R^(D-d)`.
    pub shift: Option<Mlp>,
    /// Joint conditioner: `(x[:d], s) -> (raw, q)`, `R^(2 (D-d))`.
    pub net: Option<Mlp>,
    /// Joint conditioner: `v = rescale * tanh(raw)`, `[D - d]`.
    pub rescale: Option<Param<Tensor<1>>>,
    /// Number of pass-through dimensions `d`.
    #[module(skip)]
    pub split: usize,
    /// Total width `D`.
    #[module(skip)]
    pub dim: usize,
    /// Soft clamp of the log-scale.
    #[module(skip)]
    pub scale_clamp: f64,
}

impl Coupling {
    /// `(v, q)` conditioned on the pass-through part and the state.
    ///
    /// # Shapes
    /// - `x1`: `[batch, d]`, `s`: `[batch, obs]` -> `(v, q)`, each `[batch, D - d]`
    fn scale_shift(&self, x1: Tensor<2>, s: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let h = if self.split == 0 {
            s
        } else {
            Tensor::cat(vec![x1, s], 1)
        };
        match (&self.net, &self.rescale, &self.scale, &self.shift) {
            (Some(net), Some(w), _, _) => {
                let out = net.forward(h); // [batch, 2 (D - d)]
                let [batch, width] = out.dims();
                let half = width / 2;
                let raw = out.clone().slice([0..batch, 0..half]);
                let q = out.slice([0..batch, half..width]);
                let v = raw.tanh() * w.val().unsqueeze_dim::<2>(0);
                (v, q)
            }
            (_, _, Some(scale), Some(shift)) => {
                let raw = scale.forward(h.clone());
                let c = self.scale_clamp;
                let v = raw.div_scalar(c).tanh().mul_scalar(c);
                (v, shift.forward(h))
            }
            _ => unreachable!("a coupling is built with one of the two conditioners"),
        }
    }

    fn split_cols(&self, x: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let [batch, _] = x.dims();
        (
            x.clone().slice([0..batch, 0..self.split]),
            x.slice([0..batch, self.split..self.dim]),
        )
    }

    /// # Shapes
    /// - `x`: `[batch, D]`, `s`: `[batch, obs]` -> `(y [batch, D], log|det| [batch, 1])`
    pub fn forward(&self, x: Tensor<2>, s: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let (x1, x2) = self.split_cols(x);
        let (v, q) = self.scale_shift(x1.clone(), s);
        let y2 = x2 * v.clone().exp() + q;
        (join(x1, y2), v.sum_dim(1))
    }

    /// # Shapes
    /// - `y`: `[batch, D]`, `s`: `[batch, obs]` -> `(x [batch, D], log|det| [batch, 1])`
    pub fn inverse(&self, y: Tensor<2>, s: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let (y1, y2) = self.split_cols(y);
        let (v, q) = self.scale_shift(y1.clone(), s);
        let x2 = (y2 - q) * v.clone().neg().exp();
        (join(y1, x2), v.sum_dim(1).neg())
    }
}

fn join(a: Tensor<2>, b: Tensor<2>) -> Tensor<2> {
    if a.dims()[1] == 0 {
        b
    } else {
        Tensor::cat(vec![a, b], 1)
    }
}

/// Reverses the order of the action dimensions (its own inverse, unit Jacobian).
fn flip(x: Tensor<2>) -> Tensor<2> {
    x.flip([1])
}

/// A state-conditional RealNVP: `T(z; s) = a`, `T~(a; s) = z`.
#[derive(Module, Debug)]
pub struct RealNvp {
    /// The couplings, applied in order by [`RealNvp::forward`].
    pub couplings: Vec<Coupling>,
    /// Action width `D`.
    #[module(skip)]
    pub act_dim: usize,
    /// State width.
    #[module(skip)]
    pub obs_dim: usize,
    /// Variance of the base `N(0, sigma^2 I)`.
    #[module(skip)]
    pub base_variance: f64,
}

impl RealNvp {
    /// A freshly initialised flow; weights from `rng`. With separate scale and shift nets their
    /// output layers start at zero, so an untrained flow is the identity; the joint conditioner
    /// starts from PyTorch's default initialisation, as the authors' code does.
    pub fn new<R: Rng + ?Sized>(
        config: &FlowConfig,
        obs_dim: usize,
        act_dim: usize,
        device: &Device,
        rng: &mut R,
    ) -> Self {
        Self::init(config, obs_dim, act_dim, device, rng, true)
    }

    /// A flow with every layer random (not the identity): for tests and benchmarks that need a
    /// non-trivial map without fitting one.
    pub fn new_random<R: Rng + ?Sized>(
        config: &FlowConfig,
        obs_dim: usize,
        act_dim: usize,
        device: &Device,
        rng: &mut R,
    ) -> Self {
        Self::init(config, obs_dim, act_dim, device, rng, false)
    }

    fn init<R: Rng + ?Sized>(
        config: &FlowConfig,
        obs_dim: usize,
        act_dim: usize,
        device: &Device,
        rng: &mut R,
        identity: bool,
    ) -> Self {
        let start = |m: Mlp| if identity { zero_last_layer(m) } else { m };
        let split = act_dim / 2;
        let out = act_dim - split;
        let net = |width: usize| {
            MlpConfig::new(
                split + obs_dim,
                config.hidden.clone(),
                width,
                config.activation,
            )
        };
        let couplings = (0..config.couplings)
            .map(|_| {
                let mut c = Coupling {
                    scale: None,
                    shift: None,
                    net: None,
                    rescale: None,
                    split,
                    dim: act_dim,
                    scale_clamp: config.scale_clamp,
                };
                match config.conditioner {
                    Conditioner::Separate => {
                        c.scale = Some(start(net(out).init(device, rng)));
                        c.shift = Some(start(net(out).init(device, rng)));
                    }
                    Conditioner::Joint => {
                        c.net = Some(net(2 * out).init(device, rng));
                        // `new_random` (tests, benchmarks) also draws the rescale.
                        let w: Vec<f32> = if identity {
                            vec![1.0; out]
                        } else {
                            (0..out).map(|_| rng.random_range(0.5..1.5)).collect()
                        };
                        c.rescale = Some(Param::from_tensor(Tensor::<1>::from_data(
                            burn::tensor::TensorData::new(w, [out]),
                            device,
                        )));
                    }
                }
                c
            })
            .collect();
        Self {
            couplings,
            act_dim,
            obs_dim,
            base_variance: config.base_variance,
        }
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// State width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Variance of the base distribution.
    pub fn base_variance(&self) -> f64 {
        self.base_variance
    }

    /// `T(z; s)` and `log |det dT/dz|`.
    ///
    /// # Shapes
    /// - `z`: `[batch, D]`, `s`: `[batch, obs]` -> `(a [batch, D], [batch, 1])`
    pub fn forward(&self, z: Tensor<2>, s: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let [batch, _] = z.dims();
        let mut logdet = Tensor::<2>::zeros([batch, 1], &z.device());
        let mut x = z;
        for coupling in &self.couplings {
            let (y, ld) = coupling.forward(x, s.clone());
            x = flip(y);
            logdet = logdet + ld;
        }
        (x, logdet)
    }

    /// `T~(a; s)` and `log |det dT~/da|`.
    ///
    /// # Shapes
    /// - `a`: `[batch, D]`, `s`: `[batch, obs]` -> `(z [batch, D], [batch, 1])`
    pub fn inverse(&self, a: Tensor<2>, s: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let [batch, _] = a.dims();
        let mut logdet = Tensor::<2>::zeros([batch, 1], &a.device());
        let mut y = a;
        for coupling in self.couplings.iter().rev() {
            let (x, ld) = coupling.inverse(flip(y), s.clone());
            y = x;
            logdet = logdet + ld;
        }
        (y, logdet)
    }

    /// `log N(z; 0, sigma^2 I)` per row.
    ///
    /// # Shapes
    /// - `z`: `[batch, D]` -> `[batch, 1]`
    pub fn base_log_prob(&self, z: Tensor<2>) -> Tensor<2> {
        let var = self.base_variance;
        let d = self.act_dim as f64;
        z.powi_scalar(2)
            .sum_dim(1)
            .div_scalar(-2.0 * var)
            .sub_scalar(0.5 * d * (LOG_2PI + var.ln()))
    }

    /// `log p(a | s) = log N(T~(a; s)) + log |det dT~/da|` per row.
    ///
    /// # Shapes
    /// - `a`: `[batch, D]`, `s`: `[batch, obs]` -> `[batch, 1]`
    pub fn log_prob(&self, a: Tensor<2>, s: Tensor<2>) -> Tensor<2> {
        let (z, logdet) = self.inverse(a, s);
        self.base_log_prob(z) + logdet
    }
}

fn zero_last_layer(mut mlp: Mlp) -> Mlp {
    if let Some(last) = mlp.layers.last_mut() {
        // Fresh parameters (not `Param::map`, which would drop the gradient requirement).
        last.weight = Param::from_tensor(last.weight.val().zeros_like());
        last.bias = last
            .bias
            .take()
            .map(|b| Param::from_tensor(b.val().zeros_like()));
    }
    mlp
}

#[cfg(test)]
mod tests;
