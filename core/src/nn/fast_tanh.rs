//! A fast `tanh` for burn's pure-Rust `flex` backend, as a burn backend extension.
//!
//! `tanh` is the hidden activation of every SAC network, so it runs on every hidden unit of every
//! forward and backward pass (and the actor's Gaussian head squashes with it too). flex 0.22
//! evaluates it with scalar `f32::tanh` per element and its autodiff backward re-computes
//! `tanh` from the saved input; measured on this project's 2-core machine, that made one
//! [512, 256] SAC update spend more time in `tanh` than in the matrix products. No crate offers
//! a vectorisable `tanh` that plugs into burn's autodiff graph, so this module writes one by
//! hand:
//!
//! - forward: a branch-free rational approximation (odd degree-13 numerator over even degree-6
//!   denominator, the form Eigen and XLA use), within 5e-7 of `f32::tanh` (tested; 7 ulp near
//!   saturation), in a plain loop over the contiguous f32 storage that the compiler vectorises,
//!   compiled again for AVX2 + FMA and for AVX-512 and chosen at run time from what the CPU
//!   has (`nn::simd`; the same IEEE operations in wider registers: bit for bit the same values,
//!   tested on every path the CPU can run);
//! - backward: `grad * (1 - y^2)` from the saved output `y`, so nothing is recomputed.
//!
//! Other backends (tch, CUDA, wgpu) and non-f32 tensors take the backend's own `tanh`.

use super::simd::on_every_path;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::backend::ops::FloatTensorOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, AutodiffBackend, Backend, Dispatch, Flex, backend_extension};
use burn::tensor::{DType, Device, Tensor, TensorData};

/// The extension: one element-wise op, routed to flex and to autodiff over flex.
#[backend_extension(Flex, Autodiff)]
pub trait FastTanhBackend: Backend {
    /// Element-wise `tanh`.
    fn fast_tanh(x: FloatTensor<Self>) -> FloatTensor<Self>;
}

/// `tanh(x)` for one value; the approximation the flex path applies to every element.
#[inline(always)]
pub fn tanh_approx(x: f32) -> f32 {
    // Beyond |x| = 7.9 tanh is 1 in f32; clamping also keeps the polynomials in range.
    const CLAMP: f32 = 7.905_311;
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_6e-3;
    const B4: f32 = 1.185_347e-4;
    const B6: f32 = 1.198_258_4e-6;
    let c = x.clamp(-CLAMP, CLAMP);
    let x2 = c * c;
    let p = c * (A1 + x2 * (A3 + x2 * (A5 + x2 * (A7 + x2 * (A9 + x2 * (A11 + x2 * A13))))));
    let q = B0 + x2 * (B2 + x2 * (B4 + x2 * B6));
    // Very small inputs: tanh(x) = x to f32 precision, and the ratio loses relative accuracy.
    if x.abs() < 4e-4 {
        x
    } else {
        (p / q).clamp(-1.0, 1.0)
    }
}

/// `tanh_approx` of every value, in the widest vectors this CPU has ([`tanh_in_place`] on a
/// copy).
pub fn tanh_all(values: &[f32]) -> Vec<f32> {
    let mut out = values.to_vec();
    tanh_in_place(&mut out);
    out
}

/// `tanh_approx` of every value in place, in the widest vectors this CPU has.
pub fn tanh_in_place(values: &mut [f32]) {
    tanh_in_place_on(super::simd::Path::best(), values);
}

#[inline(always)]
fn tanh_in_place_plain(values: &mut [f32]) {
    values.iter_mut().for_each(|v| *v = tanh_approx(*v));
}

on_every_path! {
    /// `tanh_approx` of every value in place, in `path`'s vectors (the baseline's where this CPU
    /// lacks `path`): every path gives the same values bit for bit (tested).
    pub fn tanh_in_place_on(values: &mut [f32]) = tanh_in_place_plain;
}

/// `tanh_approx(v + bias[j])` of every value `v` in column `j` of the rows `values` holds
/// (`[rows, bias.len()]` row-major), in place, in the widest vectors this CPU has: a hidden
/// layer's bias and activation in one pass over its product.
///
/// # Panics
/// If `values` is not a whole number of rows.
pub fn bias_tanh_rows(values: &mut [f32], bias: &[f32]) {
    bias_tanh_rows_on(super::simd::Path::best(), values, bias);
}

#[inline(always)]
fn bias_tanh_rows_plain(values: &mut [f32], bias: &[f32]) {
    assert!(
        !bias.is_empty() && values.len().is_multiple_of(bias.len()),
        "bias_tanh_rows: {} values in rows of {}",
        values.len(),
        bias.len()
    );
    for row in values.chunks_exact_mut(bias.len()) {
        for (v, &b) in row.iter_mut().zip(bias) {
            *v = tanh_approx(*v + b);
        }
    }
}

on_every_path! {
    /// [`bias_tanh_rows`] in `path`'s vectors (the baseline's where this CPU lacks `path`): every
    /// path gives the same values bit for bit (tested).
    ///
    /// # Panics
    /// If `values` is not a whole number of rows.
    pub fn bias_tanh_rows_on(values: &mut [f32], bias: &[f32]) = bias_tanh_rows_plain;
}

/// The loop for the build's baseline target.
pub fn tanh_all_baseline(values: &[f32]) -> Vec<f32> {
    let mut out = vec![0.0f32; values.len()];
    for (o, &v) in out.iter_mut().zip(values) {
        *o = tanh_approx(v);
    }
    out
}

impl FastTanhBackend for Flex {
    fn fast_tanh(x: FloatTensor<Self>) -> FloatTensor<Self> {
        if x.dtype() != DType::F32 {
            return Flex::float_tanh(x);
        }
        let shape = x.layout().shape().clone();
        let out: Vec<f32> = match x.as_slice::<f32>() {
            Some(values) => tanh_all(values),
            None => {
                let contiguous = x.to_contiguous();
                contiguous
                    .as_slice::<f32>()
                    .map(tanh_all)
                    .unwrap_or_default()
            }
        };
        if out.len() != shape.num_elements() {
            return Flex::float_tanh(x);
        }
        burn::backend::flex::FlexTensor::from_data(TensorData::new(out, shape))
    }
}

/// The backward step: `dL/dx = dL/dy * (1 - y^2)` with the saved output `y`.
#[derive(Debug)]
struct FastTanhBackward;

impl<B: Backend> Backward<B, 1> for FastTanhBackward {
    type State = B::FloatTensorPrimitive;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let y = ops.state;
        unary::<B, _>(ops.parents, ops.node, grads, |grad| {
            let one_minus_y2 =
                B::float_add_scalar(B::float_neg(B::float_mul(y.clone(), y)), 1f32.into());
            B::float_mul(grad, one_minus_y2)
        });
    }
}

impl<B: Backend + FastTanhBackend, C: CheckpointStrategy> FastTanhBackend for Autodiff<B, C> {
    fn fast_tanh(x: FloatTensor<Self>) -> FloatTensor<Self> {
        let prep = FastTanhBackward
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful();
        let inner = <Autodiff<B, C> as AutodiffBackend>::inner(x);
        let y = B::fast_tanh(inner);
        match prep {
            OpsKind::Tracked(prep) => prep.finish(y.clone(), y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        }
    }
}

/// Whether `device` (with or without autodiff) is burn's flex backend.
pub fn is_flex(device: &Device) -> bool {
    device.clone().inner() == Device::flex()
}

/// Element-wise `tanh`: the fast path on flex, the backend's own `tanh` elsewhere.
pub fn fast_tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if !is_flex(&x.device()) {
        return x.tanh();
    }
    Tensor::from_dispatch(<Dispatch as FastTanhBackend>::fast_tanh(x.into_dispatch()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn approximation_is_within_5e7_of_f32_tanh_everywhere() {
        let mut worst = 0.0f32;
        // Dense grid over [-12, 12] plus the special values.
        let grid = (-1_200_000..=1_200_000).map(|i| i as f32 * 1e-5);
        for x in grid.chain([0.0, -0.0, 1e-30, -1e-30, f32::MAX, f32::MIN]) {
            let err = (tanh_approx(x) - x.tanh()).abs();
            worst = worst.max(err);
        }
        assert!(worst < 5e-7, "worst error {worst}");
        assert_eq!(tanh_approx(f32::INFINITY), 1.0);
        assert_eq!(tanh_approx(f32::NEG_INFINITY), -1.0);
        assert!(tanh_approx(f32::NAN).is_nan(), "NaN must stay NaN");
    }

    #[test]
    fn every_vector_path_gives_the_baseline_loop_s_values_bit_for_bit() {
        let values: Vec<f32> = (-200_000..200_000)
            .map(|i| i as f32 * 7.3e-5)
            .chain([
                0.0,
                -0.0,
                1e-30,
                3e-4,
                5e-4,
                8.0,
                -8.0,
                f32::MAX,
                f32::MIN,
                f32::NAN,
            ])
            .chain([f32::INFINITY, f32::NEG_INFINITY])
            .collect();
        let plain = tanh_all_baseline(&values);
        let fast = tanh_all(&values);
        assert_eq!(plain.len(), fast.len());
        for ((a, b), x) in plain.iter().zip(&fast).zip(&values) {
            assert_eq!(a.to_bits(), b.to_bits(), "tanh({x}): {a} vs {b}");
        }
        for (a, x) in plain.iter().zip(&values) {
            assert_eq!(a.to_bits(), tanh_approx(*x).to_bits());
        }
        let mut in_place = values.clone();
        tanh_in_place(&mut in_place);
        for ((a, b), x) in plain.iter().zip(&in_place).zip(&values) {
            assert_eq!(a.to_bits(), b.to_bits(), "in place tanh({x}): {a} vs {b}");
        }
        // Every path this CPU can run, each against the baseline's values.
        for path in crate::nn::simd::Path::available() {
            let mut on_path = values.clone();
            tanh_in_place_on(path, &mut on_path);
            for ((a, b), x) in plain.iter().zip(&on_path).zip(&values) {
                assert_eq!(a.to_bits(), b.to_bits(), "{path:?} tanh({x}): {a} vs {b}");
            }
        }
    }

    #[test]
    fn bias_and_tanh_in_one_pass_are_the_sum_s_tanh_on_every_path() {
        // rows of 37 (no multiple of a vector's width), a bias spanning tanh's whole range
        let bias: Vec<f32> = (0..37).map(|j| j as f32 * 0.41 - 7.5).collect();
        let values: Vec<f32> = (0..37 * 301)
            .map(|i| (i as f32 * 0.013).sin() * 9.0)
            .collect();
        let want: Vec<f32> = values
            .iter()
            .enumerate()
            .map(|(i, &v)| tanh_approx(v + bias[i % 37]))
            .collect();
        for path in crate::nn::simd::Path::available() {
            let mut got = values.clone();
            bias_tanh_rows_on(path, &mut got, &bias);
            for (i, (a, b)) in got.iter().zip(&want).enumerate() {
                assert_eq!(a.to_bits(), b.to_bits(), "{path:?} [{i}]: {a} vs {b}");
            }
        }
        let mut best = values.clone();
        bias_tanh_rows(&mut best, &bias);
        assert_eq!(best, want);
    }

    #[test]
    fn strided_input_gives_the_same_values_as_contiguous_input() {
        let device = Device::flex();
        let values: Vec<f32> = (0..12).map(|i| i as f32 * 0.37 - 2.0).collect();
        let x = Tensor::<2>::from_data(TensorData::new(values, [3, 4]), &device);
        let transposed = fast_tanh(x.clone().transpose())
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let reference = x
            .tanh()
            .transpose()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert_eq!(transposed.len(), 12);
        for (a, b) in transposed.iter().zip(&reference) {
            assert!((a - b).abs() < 5e-7, "{a} vs {b}");
        }
    }
}
