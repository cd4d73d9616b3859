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
//! - `tanh` is [`tanh_approx`], the same approximation the flex backend trains with;
//! - the loop is compiled three times, for the build's baseline (plain x86-64: SSE2), for AVX2 +
//!   FMA and for AVX-512F, chosen at run time from what the CPU has (`nn::simd`, as
//!   `fast_tanh` does; every path gives the baseline's values bit for bit, tested on each path
//!   the CPU can run); four rows are added per pass over the output. Wider vectors shorten a
//!   warm act, a bf16 one most, whose widening SSE2 does slowly (`apc bench act`,
//!   docs/PERFORMANCE.md);
//! - with [`Precision::Bf16`] (`sac.act_precision`) the weights are kept as bf16 (rounded to
//!   nearest even once, when copied) and widened to f32 as they are read, sums in f32: half the
//!   bytes to read. A warm act of 2 actors takes two thirds of the f32 time, one on a core
//!   that was idle (the node's lock-step) 10-20 % less (docs/PERFORMANCE.md).
//!
//! This module holds the plain-loop MLP ([`Net`]) and the closeness check the copies are tested
//! with; each network's copy lives beside it and is checked against it there:
//! `sac::infer::SacNets` (policy and twin critics) and `flow::infer::FlowNets` (the couplings).
//! The frozen priors build theirs once, a SAC learner at the end of each update round
//! (`Agent::update`).

use super::Precision;
use super::amx::to_bf16;
use super::fast_tanh::tanh_approx;
use super::{Activation, Mlp, linear_weights};

/// A layer's weights as the acting copy keeps them.
#[derive(Clone, Debug)]
enum Weights {
    F32(Vec<f32>),
    /// The upper 16 bits of each weight rounded to bf16 ([`to_bf16`]).
    Bf16(Vec<u16>),
}

/// One affine layer, weights `[fan_in, fan_out]` row-major.
#[derive(Clone, Debug)]
struct Layer {
    w: Weights,
    b: Vec<f32>,
}

impl Layer {
    fn fan_in(&self) -> usize {
        let len = match &self.w {
            Weights::F32(w) => w.len(),
            Weights::Bf16(w) => w.len(),
        };
        len / self.b.len().max(1)
    }

    fn new(w: Vec<f32>, b: Vec<f32>, precision: Precision) -> Self {
        let w = match precision {
            Precision::F32 => Weights::F32(w),
            Precision::Bf16 => Weights::Bf16(w.iter().map(|&x| to_bf16(x)).collect()),
        };
        Self { w, b }
    }

    /// One value of every 64-byte line of the weights and the bias, summed (see [`Net::touch`]).
    fn touch(&self) -> f32 {
        let w = match &self.w {
            Weights::F32(w) => w.iter().step_by(16).sum::<f32>(),
            Weights::Bf16(w) => w
                .iter()
                .step_by(32)
                .map(|&h| f32::from_bits(u32::from(h) << 16))
                .sum(),
        };
        w + self.b.iter().step_by(16).sum::<f32>()
    }

    /// `out = b + x W`, in the widest vectors this CPU has.
    fn apply(&self, x: &[f32], out: &mut Vec<f32>) {
        self.apply_on(super::simd::Path::best(), x, out);
    }

    /// `out = b + x W` in `path`'s vectors (the baseline's where this CPU lacks `path`).
    fn apply_on(&self, path: super::simd::Path, x: &[f32], out: &mut Vec<f32>) {
        use super::simd::Path;
        out.clear();
        out.extend_from_slice(&self.b);
        match path {
            // SAFETY: the CPU has the path's instructions, checked in the guard.
            #[cfg(target_arch = "x86_64")]
            Path::Avx512 if path.is_available() => unsafe { self.add_rows_avx512(x, out) },
            // SAFETY: likewise.
            #[cfg(target_arch = "x86_64")]
            Path::Avx2 if path.is_available() => unsafe { self.add_rows_avx2(x, out) },
            _ => self.add_rows(x, out),
        }
    }

    /// [`Layer::add_rows`] compiled for AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn add_rows_avx512(&self, x: &[f32], out: &mut [f32]) {
        self.add_rows(x, out);
    }

    /// [`Layer::add_rows`] compiled for AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn add_rows_avx2(&self, x: &[f32], out: &mut [f32]) {
        self.add_rows(x, out);
    }

    /// `out += x W` for the build's baseline target (and, inlined, for the wider paths).
    #[inline(always)]
    fn add_rows(&self, x: &[f32], out: &mut [f32]) {
        match &self.w {
            Weights::F32(w) => add_rows(x, w, out, |v| v),
            Weights::Bf16(w) => add_rows(x, w, out, |h| f32::from_bits(u32::from(h) << 16)),
        }
    }
}

/// `out += sum_i x_i W[i, :]` over the rows whose input is not 0 (half of a ReLU layer's), four
/// rows per pass over `out` so that it is loaded and stored a quarter as often.
#[inline(always)]
fn add_rows<T: Copy>(x: &[f32], w: &[T], out: &mut [f32], widen: impl Fn(T) -> f32) {
    let n = out.len();
    let mut rows = [(0.0f32, 0usize); 4];
    let mut held = 0;
    for (i, &xi) in x.iter().enumerate() {
        if xi == 0.0 {
            continue;
        }
        rows[held] = (xi, i * n);
        held += 1;
        if held == 4 {
            let [(x0, r0), (x1, r1), (x2, r2), (x3, r3)] = rows;
            let (w0, w1, w2, w3) = (
                &w[r0..r0 + n],
                &w[r1..r1 + n],
                &w[r2..r2 + n],
                &w[r3..r3 + n],
            );
            for j in 0..n {
                out[j] +=
                    x0 * widen(w0[j]) + x1 * widen(w1[j]) + x2 * widen(w2[j]) + x3 * widen(w3[j]);
            }
            held = 0;
        }
    }
    for &(xi, r) in &rows[..held] {
        for (o, &wv) in out.iter_mut().zip(&w[r..r + n]) {
            *o += xi * widen(wv);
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
    /// Copies `mlp`'s weights, kept in `precision`.
    pub fn from_mlp(mlp: &Mlp, precision: Precision) -> Self {
        let layers = mlp
            .layers
            .iter()
            .map(|l| {
                let (w, b) = linear_weights(l);
                Layer::new(w, b, precision)
            })
            .collect();
        Self {
            layers,
            activation: mlp.activation,
        }
    }

    /// Copies the weights of a training copy ([`DenseNet`](super::dense::DenseNet)), kept in
    /// `precision`.
    pub fn from_dense(net: &super::dense::DenseNet, precision: Precision) -> Self {
        Self {
            layers: net
                .layers()
                .map(|(w, b)| Layer::new(w.to_vec(), b.to_vec(), precision))
                .collect(),
            activation: net.activation(),
        }
    }

    /// Every weight and bias as f32, layer by layer (each layer's `[fan_in, fan_out]` weights,
    /// then its bias): what a policy snapshot carries to a robot (`Policy::learner_params`).
    /// A bf16 copy gives its rounded values.
    pub fn params(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.param_count());
        for layer in &self.layers {
            match &layer.w {
                Weights::F32(w) => out.extend_from_slice(w),
                Weights::Bf16(w) => {
                    out.extend(w.iter().map(|&h| f32::from_bits(u32::from(h) << 16)))
                }
            }
            out.extend_from_slice(&layer.b);
        }
        out
    }

    /// How many values [`Net::params`] gives.
    pub fn param_count(&self) -> usize {
        self.layers
            .iter()
            .map(|l| l.fan_in() * l.b.len() + l.b.len())
            .sum()
    }

    /// This network's shapes, activation and precision with the values of [`Net::params`]'s
    /// layout, read from the front of `values`; returns the network and what is left of
    /// `values`, or `None` if they are fewer than [`Net::param_count`].
    pub fn with_params<'a>(&self, values: &'a [f32]) -> Option<(Self, &'a [f32])> {
        let mut rest = values;
        let mut layers = Vec::with_capacity(self.layers.len());
        for layer in &self.layers {
            let (n_w, n_b) = (layer.fan_in() * layer.b.len(), layer.b.len());
            if rest.len() < n_w + n_b {
                return None;
            }
            let (w, tail) = rest.split_at(n_w);
            let (b, tail) = tail.split_at(n_b);
            let w = match &layer.w {
                Weights::F32(_) => Weights::F32(w.to_vec()),
                Weights::Bf16(_) => Weights::Bf16(w.iter().map(|&x| to_bf16(x)).collect()),
            };
            layers.push(Layer { w, b: b.to_vec() });
            rest = tail;
        }
        Some((
            Self {
                layers,
                activation: self.activation,
            },
            rest,
        ))
    }

    /// Reads one value of every cache line of the weights and biases, so that the next
    /// [`Net::forward`] finds them in the caches (the learner's keep-warm pass,
    /// `Agent::warm_acting`), a layer at a time while `go_on()` says so; `false` if it
    /// stopped early.
    pub fn touch(&self, go_on: &mut dyn FnMut() -> bool) -> bool {
        for layer in &self.layers {
            if !go_on() {
                return false;
            }
            std::hint::black_box(layer.touch());
        }
        true
    }

    /// The network's output for one input row (callers check its width: the agent validates
    /// observations before acting).
    pub fn forward(&self, x: &[f32]) -> Vec<f32> {
        debug_assert_eq!(
            self.layers.first().map_or(x.len(), |l| l.fan_in()),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::amx::from_bf16;
    use crate::rng::{normal_vec, stream};

    /// `b + x W` one row at a time, as plainly as it can be written.
    fn plain(x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
        let mut out = b.to_vec();
        for (i, &xi) in x.iter().enumerate() {
            for (j, o) in out.iter_mut().enumerate() {
                *o += xi * w[i * b.len() + j];
            }
        }
        out
    }

    /// Inputs with a third of them 0 (the rows the layer skips), at odd places.
    fn input(n: usize, seed: u64) -> Vec<f32> {
        let mut x = normal_vec(&mut stream(seed, "x"), n);
        x.iter_mut().step_by(3).for_each(|v| *v = 0.0);
        x
    }

    #[test]
    fn a_layer_gives_the_plain_loops_output_in_either_precision() {
        // fan-ins that leave 0-3 rows after the blocks of four; widths under, at and past a
        // vector of 16
        for (fan_in, fan_out) in [(1, 1), (3, 7), (4, 16), (5, 33), (9, 512), (68, 100)] {
            let w = normal_vec(&mut stream(fan_in as u64, "w"), fan_in * fan_out);
            let b = normal_vec(&mut stream(fan_out as u64, "b"), fan_out);
            let x = input(fan_in, 7);
            let rounded: Vec<f32> = w.iter().map(|&v| from_bf16(to_bf16(v))).collect();
            for (precision, weights) in [(Precision::F32, &w), (Precision::Bf16, &rounded)] {
                let layer = Layer::new(w.clone(), b.clone(), precision);
                let mut out = Vec::new();
                layer.apply(&x, &mut out);
                let what = format!("{fan_in} x {fan_out} in {precision:?}");
                assert_close(&out, &plain(&x, weights, &b), 1e-5, &what);
                // The dispatched loop (the widest path the CPU has) and the baseline build's
                // add the same terms in the same order.
                let mut baseline = b.clone();
                layer.add_rows(&x, &mut baseline);
                assert_eq!(out, baseline, "{what}: dispatched against baseline");
                // Every path this CPU can run, bit for bit the baseline's.
                for path in crate::nn::simd::Path::available() {
                    let mut on_path = Vec::new();
                    layer.apply_on(path, &x, &mut on_path);
                    assert_eq!(on_path, baseline, "{what}: {path:?} against baseline");
                }
            }
        }
    }

    #[test]
    fn bf16_weights_move_a_layer_by_their_rounding_only() {
        let (fan_in, fan_out) = (68, 512);
        let w = normal_vec(&mut stream(1, "w"), fan_in * fan_out);
        let b = vec![0.0; fan_out];
        let x = input(fan_in, 2);
        let (mut f32_out, mut bf16_out) = (Vec::new(), Vec::new());
        Layer::new(w.clone(), b.clone(), Precision::F32).apply(&x, &mut f32_out);
        Layer::new(w, b, Precision::Bf16).apply(&x, &mut bf16_out);
        let norm = |v: &[f32]| v.iter().map(|x| x * x).sum::<f32>().sqrt();
        let diff: Vec<f32> = f32_out.iter().zip(&bf16_out).map(|(a, b)| a - b).collect();
        let relative = norm(&diff) / norm(&f32_out);
        // bf16 keeps 8 significant bits: each weight moves by at most 2^-9 of itself
        assert!(relative < 4e-3, "relative error {relative}");
        assert!(relative > 1e-5, "the weights were not rounded ({relative})");
    }
}
