//! Dense networks trained by hand: the forward pass of an [`Mlp`] over a minibatch that keeps
//! every layer's output ([`Trace`]), and its backward pass to the parameters' and the input's
//! gradients, on the gemm crate's matrix products over row-major buffers.
//!
//! Why by hand: one SAC update is a dozen products of `[256, 512]`-sized matrices and a few
//! hundred element-wise ops. Through burn's autodiff every op is a graph node, a fresh tensor
//! and a dispatch, and the update measured at 58 % of the time its products alone take
//! (docs/PERFORMANCE.md). No crate offers an MLP's backward pass over preallocated buffers that
//! also plugs into burn's optimisers, so this module writes the two passes out; the SAC losses'
//! own derivatives are in `sac::fused`. The gradients come back per layer in burn's layout;
//! `nn::train` steps the network's own weights with them (the SAC update); in the tests,
//! `register_grads` hands them to burn's optimisers to compare with autodiff.
//! Both passes are tested against burn's autodiff below.
//!
//! - products run on [`matmul`](super::matmul) (the gemm crate) on the calling thread, or on AMX
//!   tiles in bf16 ([`amx`]): at these sizes gemm's own split over two threads made a whole
//!   update slower (docs/PERFORMANCE.md), so the callers run independent networks side by side
//!   instead (the twin critics, `sac::fused`);
//! - `tanh` is [`tanh_approx`](super::fast_tanh::tanh_approx), the approximation the flex path
//!   trains and acts with, and its derivative `1 - y^2` is taken from the saved output.

use super::amx;
use super::fast_tanh::bias_tanh_rows;
pub use super::matmul::Product;
use super::matmul::matmul_new;
use super::simd::{Path, on_every_path};
use super::{Activation, Mlp, linear_weights};
use burn::module::ParamId;

/// One affine layer, weights `[fan_in, fan_out]` row-major (burn's `Linear` layout).
#[derive(Clone, Debug)]
pub(super) struct Layer {
    pub(super) w: Vec<f32>,
    /// Zeros, never trained, where burn's layer has no bias (`has_bias` false).
    pub(super) b: Vec<f32>,
    pub(super) has_bias: bool,
    pub(super) fan_in: usize,
    pub(super) fan_out: usize,
    /// The ids of burn's parameters this layer was taken from (weight, bias): what burn keys an
    /// optimiser's state and a gradient by, so that the network can go back to burn
    /// ([`to_mlp`](super::train::to_mlp)) without a burn copy kept beside it.
    pub(super) ids: (ParamId, Option<ParamId>),
}

/// An [`Mlp`]'s weights, taken out of burn and trained in place (`nn::train`), with the ids of
/// burn's parameters they belong to.
#[derive(Clone, Debug)]
pub struct DenseNet {
    pub(super) layers: Vec<Layer>,
    activation: Activation,
    /// Whether the large products run in bf16 on AMX tiles ([`DenseNet::with_bf16`]).
    bf16: bool,
}

/// One forward pass over a minibatch: its input and every layer's output (after the
/// activation on hidden layers), which the backward pass reads.
#[derive(Clone, Debug)]
pub struct Trace {
    rows: usize,
    acts: Vec<Vec<f32>>,
}

impl Trace {
    /// The network's output, `[rows, output]` row-major.
    pub fn output(&self) -> &[f32] {
        self.acts.last().map_or(&[], Vec::as_slice)
    }
}

/// The gradient of one layer's weights (`[fan_in, fan_out]`) and bias (`[fan_out]`).
#[derive(Clone, Debug, PartialEq)]
pub struct LayerGrad {
    /// d loss / d weight.
    pub w: Vec<f32>,
    /// d loss / d bias.
    pub b: Vec<f32>,
}

impl DenseNet {
    /// Copies `mlp`'s weights (a layer without bias gets zeros, which `nn::train` never steps).
    pub fn from_mlp(mlp: &Mlp) -> Self {
        let layers = mlp
            .layers
            .iter()
            .map(|l| {
                let [fan_in, fan_out] = l.weight.dims();
                let (w, b) = linear_weights(l);
                Layer {
                    w,
                    b,
                    has_bias: l.bias.is_some(),
                    fan_in,
                    fan_out,
                    ids: (l.weight.id, l.bias.as_ref().map(|b| b.id)),
                }
            })
            .collect();
        Self {
            layers,
            activation: mlp.activation,
            bf16: false,
        }
    }

    /// Whether its products run in bf16 on AMX tiles.
    pub fn bf16(&self) -> bool {
        self.bf16
    }

    /// The same network with its products of at least a tile a side in bf16 on AMX tiles
    /// (`nn::amx`) when `on`.
    ///
    /// # Panics
    /// If `on` where [`amx::available`] is false (the caller checks it).
    pub fn with_bf16(mut self, on: bool) -> Self {
        self.set_bf16(on);
        self
    }

    /// [`DenseNet::with_bf16`] in place.
    ///
    /// # Panics
    /// If `on` where [`amx::available`] is false (the caller checks it).
    pub fn set_bf16(&mut self, on: bool) {
        assert!(!on || amx::available(), "bf16 products without AMX");
        self.bf16 = on;
    }

    /// `a · b` into a new buffer: on the tiles when this network uses them and the product
    /// is worth it, else gemm's (written once, [`matmul_new`]), on two cores when `halves`.
    fn product(&self, a: &[f32], b: &[f32], p: Product, halves: bool) -> Vec<f32> {
        if self.bf16 && amx::worth(p.m, p.k, p.n) {
            let mut c = vec![0.0f32; p.m * p.n];
            amx::matmul(&mut c, a, b, p);
            c
        } else {
            matmul_new(a, b, p, halves)
        }
    }

    /// The layers' weights (`[fan_in, fan_out]` row-major) and biases, input first.
    pub fn layers(&self) -> impl Iterator<Item = (&[f32], &[f32])> {
        self.layers.iter().map(|l| (l.w.as_slice(), l.b.as_slice()))
    }

    /// The hidden non-linearity.
    pub fn activation(&self) -> Activation {
        self.activation
    }

    /// Width of the input.
    pub fn input_width(&self) -> usize {
        self.layers.first().map_or(0, |l| l.fan_in)
    }

    /// Width of the output.
    pub fn output_width(&self) -> usize {
        self.layers.last().map_or(0, |l| l.fan_out)
    }

    /// The forward pass over `rows` inputs (`x` is `[rows, input]` row-major), on the calling
    /// thread.
    ///
    /// # Panics
    /// If `x` is not `rows * input` long.
    pub fn forward(&self, x: Vec<f32>, rows: usize) -> Trace {
        self.forward_on(x, rows, false)
    }

    /// [`DenseNet::forward`], each product on two cores when `halves` (for a pass nothing else
    /// runs beside).
    pub fn forward_on(&self, x: Vec<f32>, rows: usize, halves: bool) -> Trace {
        assert_eq!(x.len(), rows * self.input_width(), "dense forward: input");
        let last = self.layers.len().saturating_sub(1);
        let mut acts = Vec::with_capacity(self.layers.len() + 1);
        acts.push(x);
        for (i, layer) in self.layers.iter().enumerate() {
            let mut z = self.product(
                &acts[i],
                &layer.w,
                Product::new(rows, layer.fan_in, layer.fan_out),
                halves,
            );
            // the bias, and a hidden layer's activation, in one pass over the product
            let b = &layer.b;
            match (i < last, self.activation) {
                (true, Activation::Tanh) => bias_tanh_rows(&mut z, b),
                (true, Activation::Relu) => for_rows(&mut z, b, |v, b| (v + b).max(0.0)),
                (false, _) => for_rows(&mut z, b, |v, b| v + b),
            }
            acts.push(z);
        }
        Trace { rows, acts }
    }

    /// The backward pass of `trace` for the output gradient `d_out` (`[rows, output]`):
    /// each layer's parameter gradients, input first, when `params`, and the input's gradient
    /// (`[rows, input]`) when `input`.
    ///
    /// # Panics
    /// If `d_out` does not have the trace's output shape.
    pub fn backward(
        &self,
        trace: &Trace,
        d_out: Vec<f32>,
        params: bool,
        input: bool,
    ) -> (Vec<LayerGrad>, Option<Vec<f32>>) {
        self.backward_on(trace, d_out, params, input, false)
    }

    /// [`DenseNet::backward`], each product on two cores when `halves`.
    pub fn backward_on(
        &self,
        trace: &Trace,
        d_out: Vec<f32>,
        params: bool,
        input: bool,
        halves: bool,
    ) -> (Vec<LayerGrad>, Option<Vec<f32>>) {
        self.pass_back(trace, d_out, params, input.then_some(0), halves)
    }

    /// The input's gradient alone, and of its columns `from..` only (`[rows, input - from]`):
    /// the first layer's product then reads only those columns' weights.
    ///
    /// # Panics
    /// If `d_out` does not have the trace's output shape, or `from` is past the input.
    pub fn input_gradient(&self, trace: &Trace, d_out: Vec<f32>, from: usize) -> Vec<f32> {
        assert!(
            from < self.input_width(),
            "dense input gradient: from {from}"
        );
        self.pass_back(trace, d_out, false, Some(from), false)
            .1
            .unwrap_or_default()
    }

    /// [`DenseNet::input_gradient`] of the trace's rows `rows` alone (`[rows.len(), input -
    /// from]`, in `rows`' order), for the output gradient of those rows `d_rows`
    /// (`[rows.len(), output]`): the other rows' output gradient is zero, so their input
    /// gradient is too, and their share of the products is skipped. Each row's gradient is the
    /// one the whole batch's pass gives it (the passes mix no rows).
    ///
    /// # Panics
    /// If a row is past the trace's, `d_rows` is not `rows.len() * output` long, or `from` is
    /// past the input.
    pub fn input_gradient_of_rows(
        &self,
        trace: &Trace,
        rows: &[usize],
        d_rows: Vec<f32>,
        from: usize,
    ) -> Vec<f32> {
        // Every hidden layer's output for those rows: the backward reads no more (the input only
        // for the parameters' gradients, the output not at all).
        let last = trace.acts.len().saturating_sub(1);
        let acts = trace
            .acts
            .iter()
            .enumerate()
            .map(|(i, act)| {
                if i == 0 || i == last || trace.rows == 0 {
                    return Vec::new();
                }
                let width = act.len() / trace.rows;
                let mut part = Vec::with_capacity(rows.len() * width);
                for &r in rows {
                    part.extend_from_slice(&act[r * width..(r + 1) * width]);
                }
                part
            })
            .collect();
        let part = Trace {
            rows: rows.len(),
            acts,
        };
        self.input_gradient(&part, d_rows, from)
    }

    /// The backward pass; `input`: the input gradient's columns from this one on, if wanted.
    fn pass_back(
        &self,
        trace: &Trace,
        d_out: Vec<f32>,
        params: bool,
        input: Option<usize>,
        halves: bool,
    ) -> (Vec<LayerGrad>, Option<Vec<f32>>) {
        let rows = trace.rows;
        assert_eq!(
            d_out.len(),
            rows * self.output_width(),
            "dense backward: d_out"
        );
        let mut grads = Vec::with_capacity(if params { self.layers.len() } else { 0 });
        let mut d = d_out; // d loss / d (this layer's pre-activation output)
        for i in (0..self.layers.len()).rev() {
            let layer = &self.layers[i];
            let x = &trace.acts[i];
            if params {
                let w = self.product(
                    x,
                    &d,
                    Product::new(layer.fan_in, rows, layer.fan_out).a_t(true),
                    halves,
                );
                let mut b = vec![0.0f32; layer.fan_out];
                column_sums_on(Path::best(), &mut b, &d);
                grads.push(LayerGrad { w, b });
            }
            // Below the first layer, only the input's columns `from..` (the weights' rows
            // `from..`, the transposed operand's first `from` rows skipped).
            let from = match (i, input) {
                (0, None) => break,
                (0, Some(from)) => from,
                _ => 0,
            };
            let width = layer.fan_in - from;
            let mut dx = self.product(
                &d,
                &layer.w[from * layer.fan_out..],
                Product::new(rows, layer.fan_out, width).b_t(true),
                halves,
            );
            if i > 0 {
                // x is the previous layer's activated output.
                match self.activation {
                    Activation::Tanh => tanh_grad_on(Path::best(), &mut dx, x),
                    Activation::Relu => {
                        for (g, &y) in dx.iter_mut().zip(x) {
                            if y <= 0.0 {
                                *g = 0.0;
                            }
                        }
                    }
                }
            }
            d = dx;
        }
        grads.reverse();
        let d_input = (input.is_some() && !self.layers.is_empty()).then_some(d);
        (grads, d_input)
    }
}

#[inline(always)]
fn tanh_grad_plain(g: &mut [f32], y: &[f32]) {
    for (g, &y) in g.iter_mut().zip(y) {
        *g *= 1.0 - y * y;
    }
}

on_every_path! {
    /// `g *= 1 - y^2` element by element: a gradient through `tanh` from its saved output `y`.
    fn tanh_grad_on(g: &mut [f32], y: &[f32]) = tanh_grad_plain;
}

#[inline(always)]
fn column_sums_plain(sums: &mut [f32], rows: &[f32]) {
    for row in rows.chunks_exact(sums.len()) {
        for (s, &v) in sums.iter_mut().zip(row) {
            *s += v;
        }
    }
}

on_every_path! {
    /// Adds each column of `rows` (`[.., sums.len()]`) to `sums`, row by row: a bias's gradient.
    fn column_sums_on(sums: &mut [f32], rows: &[f32]) = column_sums_plain;
}

/// `f(v, bias[j])` for every value `v` in column `j` of the rows of `z` (`[rows, bias.len()]`).
fn for_rows(z: &mut [f32], bias: &[f32], f: impl Fn(f32, f32) -> f32) {
    for row in z.chunks_exact_mut(bias.len()) {
        for (v, &b) in row.iter_mut().zip(bias) {
            *v = f(*v, b);
        }
    }
}

/// Registers `grads` (from [`DenseNet::backward`] of `mlp`'s copy) as the gradients of `mlp`'s
/// parameters, as tensors on `device` (the plain device an optimiser step takes): how the tests
/// hand the passes' gradients to burn's optimiser, the reference `nn::train` is checked against.
///
/// # Panics
/// If `grads` does not have one entry per layer of `mlp`.
#[cfg(test)]
pub(crate) fn register_grads(
    mlp: &Mlp,
    grads: Vec<LayerGrad>,
    device: &burn::tensor::Device,
    into: &mut burn::optim::GradientsParams,
) {
    use burn::tensor::{Tensor, TensorData};
    assert_eq!(grads.len(), mlp.layers.len(), "one gradient per layer");
    for (layer, g) in mlp.layers.iter().zip(grads) {
        let dims = layer.weight.dims();
        into.register::<2>(
            layer.weight.id,
            Tensor::<2>::from_data(TensorData::new(g.w, dims), device),
        );
        if let Some(bias) = &layer.bias {
            let n = g.b.len();
            into.register::<1>(
                bias.id,
                Tensor::<1>::from_data(TensorData::new(g.b, [n]), device),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::test_device;
    use crate::nn::matmul::tests::close;
    use crate::nn::{MlpConfig, from_rows, to_vec};
    use crate::rng::{normal_vec, stream};
    use burn::module::Module;
    use burn::optim::GradientsParams;

    /// Forward output, parameter gradients and input gradient of a random network under the
    /// loss `sum(out * w_out)`, by hand and by burn's autodiff.
    fn check_against_autodiff(activation: Activation, hidden: Vec<usize>) {
        let device = test_device().autodiff();
        let (rows, input, output) = (37, 6, 5);
        let mut rng = stream(11, "dense");
        let mlp = MlpConfig::new(input, hidden, output, activation).init(&device, &mut rng);
        let x = normal_vec(&mut rng, rows * input);
        let w_out = normal_vec(&mut rng, rows * output);

        let xt = from_rows(x.clone(), rows, input, &device).require_grad();
        let out = mlp.forward(xt.clone());
        let burn_out = to_vec(out.clone().inner());
        let loss = (out * from_rows(w_out.clone(), rows, output, &device)).sum();
        let mut grads = loss.backward();
        let burn_dx = to_vec(xt.grad(&grads).unwrap());
        let burn_params = GradientsParams::from_module(&mut grads, &mlp);

        let net = DenseNet::from_mlp(&mlp.valid());
        let trace = net.forward(x, rows);
        close(trace.output(), &burn_out, 1e-5, "output");
        let (layer_grads, dx) = net.backward(&trace, w_out, true, true);
        close(&dx.unwrap(), &burn_dx, 1e-4, "input gradient");
        for (l, (layer, g)) in mlp.layers.iter().zip(&layer_grads).enumerate() {
            let gw = to_vec(burn_params.get::<2>(layer.weight.id).unwrap());
            close(&g.w, &gw, 1e-4, &format!("layer {l} weight gradient"));
            let bias = layer.bias.as_ref().unwrap();
            let gb = burn_params.get::<1>(bias.id).unwrap();
            close(
                &g.b,
                &to_vec(gb.unsqueeze_dim::<2>(0)),
                1e-4,
                &format!("layer {l} bias gradient"),
            );
        }

        // Registered, they are what burn's autodiff would hand the optimiser.
        let mut registered = GradientsParams::new();
        register_grads(&mlp, layer_grads, &test_device(), &mut registered);
        assert_eq!(registered.len(), burn_params.len());
    }

    #[test]
    fn tanh_network_s_gradients_are_burn_autodiff_s() {
        check_against_autodiff(Activation::Tanh, vec![16, 8]);
    }

    #[test]
    fn relu_network_s_gradients_are_burn_autodiff_s() {
        check_against_autodiff(Activation::Relu, vec![12]);
    }

    #[test]
    fn input_gradient_alone_skips_the_parameters() {
        let device = test_device();
        let mlp =
            MlpConfig::new(3, vec![4], 2, Activation::Tanh).init(&device, &mut stream(1, "d"));
        let net = DenseNet::from_mlp(&mlp);
        let trace = net.forward(vec![0.5; 6], 2);
        let (params, dx) = net.backward(&trace, vec![1.0; 4], false, true);
        assert!(params.is_empty());
        assert_eq!(dx.map(|d| d.len()), Some(6));
        let (params, dx) = net.backward(&trace, vec![1.0; 4], true, false);
        assert_eq!(params.len(), 2);
        assert!(dx.is_none());
        // the input gradient's last columns alone are the whole one's
        let (_, whole) = net.backward(&trace, vec![1.0; 4], false, true);
        let whole = whole.unwrap();
        let tail = net.input_gradient(&trace, vec![1.0; 4], 1);
        let want: Vec<f32> = whole
            .chunks_exact(3)
            .flat_map(|r| r[1..].to_vec())
            .collect();
        assert_eq!(tail.len(), 4);
        close(&tail, &want, 1e-6, "input gradient from column 1");
    }

    #[test]
    fn the_backward_s_own_loops_give_the_baseline_s_values_on_every_path() {
        let mut rng = stream(4, "dense/paths");
        let (rows, width) = (37, 45);
        let g = normal_vec(&mut rng, rows * width);
        let y: Vec<f32> = normal_vec(&mut rng, rows * width)
            .iter()
            .map(|v| v.tanh())
            .collect();
        let mut want_g = g.clone();
        tanh_grad_plain(&mut want_g, &y);
        let mut want_b = vec![0.5f32; width];
        column_sums_plain(&mut want_b, &g);
        assert!(
            (want_b[3] - (0.5 + (0..rows).map(|r| g[r * width + 3]).sum::<f32>())).abs() < 1e-4
        );
        for path in Path::available() {
            let mut got_g = g.clone();
            tanh_grad_on(path, &mut got_g, &y);
            let mut got_b = vec![0.5f32; width];
            column_sums_on(path, &mut got_b, &g);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&got_g),
                bits(&want_g),
                "tanh gradient, {}",
                path.name()
            );
            assert_eq!(
                bits(&got_b),
                bits(&want_b),
                "bias gradient, {}",
                path.name()
            );
        }
    }

    #[test]
    fn the_input_gradient_of_some_rows_is_the_whole_batch_s_for_those_rows() {
        let device = test_device();
        let mlp = MlpConfig::new(5, vec![32, 16], 1, Activation::Tanh)
            .init(&device, &mut stream(2, "rows"));
        let net = DenseNet::from_mlp(&mlp);
        let rows = 9;
        let x = normal_vec(&mut stream(3, "rows/x"), rows * 5);
        let trace = net.forward(x, rows);
        let picked = [7usize, 0, 4, 5];
        // The whole batch's pass with the other rows' output gradient zero ...
        let mut d = vec![0.0f32; rows];
        for (k, &r) in picked.iter().enumerate() {
            d[r] = 0.25 - 0.1 * k as f32;
        }
        let whole = net.input_gradient(&trace, d.clone(), 2);
        // ... gives those rows what the pass over them alone gives, and the others zero.
        let part =
            net.input_gradient_of_rows(&trace, &picked, picked.iter().map(|&r| d[r]).collect(), 2);
        assert_eq!(part.len(), picked.len() * 3);
        for (k, &r) in picked.iter().enumerate() {
            close(
                &part[k * 3..(k + 1) * 3],
                &whole[r * 3..(r + 1) * 3],
                1e-6,
                &format!("row {r}"),
            );
        }
        for r in (0..rows).filter(|r| !picked.contains(r)) {
            assert!(whole[r * 3..(r + 1) * 3].iter().all(|&v| v == 0.0));
        }
        assert!(
            net.input_gradient_of_rows(&trace, &[], Vec::new(), 2)
                .is_empty()
        );
    }
}
