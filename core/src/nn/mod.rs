//! Neural-network building blocks on burn: the multi-layer perceptron every other network in the
//! core is made of (SAC actors and critics, the flow couplings' scale and shift nets).
//!
//! Weights are drawn from the caller's seeded generator rather than burn's backend RNG, which is
//! one global generator per backend: tests and learners running in parallel threads would
//! otherwise draw from each other's stream and no run would be repeatable.

pub mod amx;
pub mod dense;
pub mod fast_tanh;
pub mod infer;
pub mod matmul;
pub mod panel;
pub mod simd;
pub mod train;

use burn::module::{Module, ModuleVisitor, Param};
use burn::nn::Linear;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData, activation};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// An element type for operands that are read far more often than they change: the update's
/// large matrix products (`sac.precision`) and the acting copy's weights (`sac.act_precision`).
/// Sums are f32 under either.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// f32.
    #[default]
    F32,
    /// Rounded to bf16 (to nearest, ties to even). In the update's products (the hand-written
    /// passes, [`amx`]): on Intel AMX tiles, products under one tile (16) on a side stay f32,
    /// and where the CPU or kernel has no AMX they stay f32 with a warning; weights, gradients,
    /// Adam and checkpoints stay f32. In the acting copy ([`infer`]): the weights are stored as
    /// bf16 and widened as they are read, on any CPU.
    Bf16,
}

/// The hidden-layer non-linearity of an [`Mlp`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// `tanh`, the paper's choice for SAC actors and critics.
    #[default]
    Tanh,
    /// `ReLU`, the paper's choice for the flow couplings.
    Relu,
}

impl Activation {
    /// Applies the non-linearity element-wise.
    pub fn apply<const D: usize>(self, x: Tensor<D>) -> Tensor<D> {
        match self {
            Activation::Tanh => tanh(x),
            Activation::Relu => activation::relu(x),
        }
    }
}

/// Element-wise `tanh`, the fast path of [`fast_tanh`] on flex (tested against
/// `activation::tanh` below).
pub fn tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    fast_tanh::fast_tanh(x)
}

/// Configuration of an [`Mlp`]: `input -> hidden[0] -> ... -> hidden[k-1] -> output`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// Width of the input vector.
    pub input: usize,
    /// Widths of the hidden layers, in order (may be empty: a single affine map).
    pub hidden: Vec<usize>,
    /// Width of the output vector (no activation on the output layer).
    pub output: usize,
    /// Non-linearity after every hidden layer.
    pub activation: Activation,
}

impl MlpConfig {
    /// A new configuration.
    pub fn new(input: usize, hidden: Vec<usize>, output: usize, activation: Activation) -> Self {
        Self {
            input,
            hidden,
            output,
            activation,
        }
    }

    /// Initialises the network on `device`, every weight and bias drawn from
    /// `U(-1/sqrt(fan_in), 1/sqrt(fan_in))` (PyTorch's `nn.Linear` default) using `rng`.
    pub fn init<R: Rng + ?Sized>(&self, device: &Device, rng: &mut R) -> Mlp {
        let mut widths = Vec::with_capacity(self.hidden.len() + 2);
        widths.push(self.input);
        widths.extend_from_slice(&self.hidden);
        widths.push(self.output);
        let layers = widths
            .windows(2)
            .map(|w| linear_init(w[0], w[1], device, rng))
            .collect();
        Mlp {
            layers,
            activation: self.activation,
        }
    }
}

/// A linear layer `[fan_in] -> [fan_out]` initialised from `rng`.
pub fn linear_init<R: Rng + ?Sized>(
    fan_in: usize,
    fan_out: usize,
    device: &Device,
    rng: &mut R,
) -> Linear {
    let bound = 1.0 / (fan_in.max(1) as f32).sqrt();
    let mut uniform =
        |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-bound..=bound)).collect() };
    let weight = Tensor::<2>::from_data(
        TensorData::new(uniform(fan_in * fan_out), [fan_in, fan_out]),
        device,
    );
    let bias = Tensor::<1>::from_data(TensorData::new(uniform(fan_out), [fan_out]), device);
    Linear {
        weight: Param::from_tensor(weight),
        bias: Some(Param::from_tensor(bias)),
    }
}

/// A fully connected network; see [`MlpConfig`].
#[derive(Module, Debug)]
pub struct Mlp {
    /// The affine layers, input first.
    pub layers: Vec<Linear>,
    /// The hidden non-linearity.
    #[module(skip)]
    pub activation: Activation,
}

impl Mlp {
    /// # Shapes
    /// - `x`: `[batch, input]`
    /// - returns `[batch, output]`
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        let mut h = x;
        for (i, layer) in self.layers.iter().enumerate() {
            h = layer.forward(h);
            if i < last {
                h = self.activation.apply(h);
            }
        }
        h
    }

    /// Width of the input vector.
    pub fn input_width(&self) -> usize {
        self.layers[0].weight.dims()[0]
    }

    /// Moves every parameter of `self` towards `source` by Polyak averaging:
    /// `theta <- tau * theta_source + (1 - tau) * theta` (target networks).
    pub fn soft_update(self, source: &Mlp, tau: f64) -> Mlp {
        let layers = self
            .layers
            .into_iter()
            .zip(source.layers.iter())
            .map(|(target, online)| {
                let mix = |t: Tensor<2>, o: Tensor<2>| t.mul_scalar(1.0 - tau) + o.mul_scalar(tau);
                let weight = mix(target.weight.val(), online.weight.val().inner());
                let bias = match (target.bias, online.bias.as_ref()) {
                    (Some(tb), Some(ob)) => {
                        let t = tb.val().unsqueeze_dim::<2>(0);
                        let o = ob.val().inner().unsqueeze_dim::<2>(0);
                        Some(Param::from_tensor(mix(t, o).squeeze_dim::<1>(0)))
                    }
                    _ => None,
                };
                Linear {
                    weight: Param::from_tensor(weight),
                    bias,
                }
            })
            .collect();
        Mlp {
            layers,
            activation: self.activation,
        }
    }
}

/// Adam's first-moment decay (burn's and PyTorch's default).
pub const ADAM_BETA_1: f32 = 0.9;
/// Adam's second-moment decay (burn's and PyTorch's default).
pub const ADAM_BETA_2: f32 = 0.999;
/// Adam's epsilon: PyTorch's (burn's default is 1e-5).
pub const ADAM_EPSILON: f32 = 1e-8;

/// The Adam every optimiser in the crate uses: burn's defaults with PyTorch's epsilon (1e-8),
/// as the reference implementation runs it (and `nn::train` by hand).
pub fn adam() -> AdamConfig {
    AdamConfig::new()
        .with_beta_1(ADAM_BETA_1)
        .with_beta_2(ADAM_BETA_2)
        .with_epsilon(ADAM_EPSILON)
}

/// Scales all of `module`'s gradients together so that their joint L2 norm is at most
/// `max_norm` (PyTorch's `clip_grad_norm_`). burn's own `GradientClipping::Norm` clips each
/// parameter tensor separately, which is a different operation.
pub fn clip_grad_norm<M: Module>(
    grads: GradientsParams,
    module: &M,
    max_norm: f64,
) -> GradientsParams {
    struct SumSquares<'a> {
        grads: &'a GradientsParams,
        total: f64,
    }
    impl ModuleVisitor for SumSquares<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.get::<D>(param.id) {
                let sq: f32 = g.powi_scalar(2).sum().into_scalar();
                self.total += f64::from(sq);
            }
        }
    }
    struct Scale {
        grads: GradientsParams,
        factor: f64,
    }
    impl ModuleVisitor for Scale {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.remove::<D>(param.id) {
                self.grads
                    .register::<D>(param.id, g.mul_scalar(self.factor));
            }
        }
    }
    let mut sum = SumSquares {
        grads: &grads,
        total: 0.0,
    };
    module.visit(&mut sum);
    let norm = sum.total.sqrt();
    if !norm.is_finite() || norm <= max_norm {
        return grads;
    }
    let mut scale = Scale {
        grads,
        factor: max_norm / (norm + 1e-6),
    };
    module.visit(&mut scale);
    scale.grads
}

/// A linear layer's weights (`[fan_in, fan_out]` row-major) and bias (zeros for a layer without
/// one), copied out of burn: what the acting copy (`infer`) and the training copy (`dense`) hold.
pub(crate) fn linear_weights(l: &Linear) -> (Vec<f32>, Vec<f32>) {
    let fan_out = l.weight.dims()[1];
    // Read as data (`to_vec`), no tensor op: an op on a parameter that is tracked (autodiff) puts a node
    // into that parameter's graph, and a parameter no update replaces (a critic that is not
    // trained, a policy that is not stepped) would keep every such node, which every later
    // backward pass then walks.
    let bias = l
        .bias
        .as_ref()
        .map_or_else(|| vec![0.0; fan_out], |b| to_vec(b.val()));
    (to_vec(l.weight.val()), bias)
}

/// Flattens a tensor (`[batch, width]`, or a bias `[width]`) to a row-major `Vec<f32>`, reading
/// its data (no tensor op).
pub fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .unwrap_or_default()
}

/// Builds a `[rows, cols]` tensor from row-major data.
///
/// # Panics
/// If `data.len() != rows * cols` (a bug in the caller).
pub fn from_rows(data: Vec<f32>, rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::<2>::from_data(TensorData::new(data, [rows, cols]), device)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::test_device;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn same_seed_gives_same_weights_and_outputs() {
        let device = test_device();
        let config = MlpConfig::new(3, vec![8, 4], 2, Activation::Tanh);
        let a = config.init(&device, &mut ChaCha8Rng::seed_from_u64(7));
        let b = config.init(&device, &mut ChaCha8Rng::seed_from_u64(7));
        let c = config.init(&device, &mut ChaCha8Rng::seed_from_u64(8));
        let x = from_rows(vec![0.1, -0.2, 0.3, 1.0, 2.0, -3.0], 2, 3, &device);
        let ya = to_vec(a.forward(x.clone()));
        let yb = to_vec(b.forward(x.clone()));
        let yc = to_vec(c.forward(x));
        assert_eq!(ya, yb);
        assert_ne!(ya, yc);
        assert_eq!(ya.len(), 4);
    }

    #[test]
    fn forward_matches_hand_computed_two_layer_relu() {
        // 1 -> 2 -> 1 with weights set by hand.
        let device = test_device();
        let mut mlp = MlpConfig::new(1, vec![2], 1, Activation::Relu)
            .init(&device, &mut ChaCha8Rng::seed_from_u64(0));
        let set = |w: Vec<f32>, i: usize, o: usize, b: Vec<f32>| Linear {
            weight: Param::from_tensor(from_rows(w, i, o, &device)),
            bias: Some(Param::from_tensor(Tensor::<1>::from_data(
                TensorData::new(b, [o]),
                &device,
            ))),
        };
        mlp.layers[0] = set(vec![1.0, -1.0], 1, 2, vec![0.0, 0.5]);
        mlp.layers[1] = set(vec![2.0, 3.0], 2, 1, vec![-1.0]);
        let y = to_vec(mlp.forward(from_rows(vec![2.0, -2.0], 2, 1, &device)));
        // x=2: h=[2, relu(-1.5)=0] -> 4 - 1 = 3; x=-2: h=[0, 2.5] -> 7.5 - 1 = 6.5
        assert_eq!(y, vec![3.0, 6.5]);
    }

    #[test]
    fn fast_tanh_matches_the_reference_tanh_and_its_gradient() {
        let device = test_device().autodiff();
        let values: Vec<f32> = (-400..=400).map(|i| i as f32 * 0.025).collect(); // [-10, 10]
        let n = values.len();
        let grad_of = |f: &dyn Fn(Tensor<2>) -> Tensor<2>| {
            let x = from_rows(values.clone(), 1, n, &device).require_grad();
            let y = f(x.clone());
            let out = to_vec(y.clone().inner());
            let grads = y.sum().backward();
            (out, to_vec(x.grad(&grads).unwrap()))
        };
        let (fast, fast_grad) = grad_of(&|x| tanh(x));
        let (slow, slow_grad) = grad_of(&|x| activation::tanh(x));
        for i in 0..n {
            assert!(
                (fast[i] - slow[i]).abs() < 1e-6,
                "tanh({}) {} vs {}",
                values[i],
                fast[i],
                slow[i]
            );
            assert!(
                (fast_grad[i] - slow_grad[i]).abs() < 1e-5,
                "tanh'({})",
                values[i]
            );
        }
    }

    #[test]
    fn soft_update_moves_target_by_tau() {
        let device = test_device();
        let config = MlpConfig::new(2, vec![3], 1, Activation::Tanh);
        let online = config.init(&device, &mut ChaCha8Rng::seed_from_u64(1));
        let target = config.init(&device, &mut ChaCha8Rng::seed_from_u64(2));
        let w_on = to_vec(online.layers[0].weight.val());
        let w_tg = to_vec(target.layers[0].weight.val());
        let updated = target.soft_update(&online, 0.25);
        let w_new = to_vec(updated.layers[0].weight.val());
        for ((n, o), t) in w_new.iter().zip(&w_on).zip(&w_tg) {
            assert!((n - (0.25 * o + 0.75 * t)).abs() < 1e-6);
        }
    }
}
