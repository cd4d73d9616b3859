//! The hand-written SAC update's own training state: [`DenseNet`] weights trained in place,
//! Adam's moments beside them ([`Adam`]), the Polyak average of target networks ([`polyak`]),
//! and the moves to and from burn's [`Mlp`] ([`to_mlp`]) and [`ModuleOptimizer`]
//! ([`OptimRecord`]) at the edges where burn's copies are read (checkpoints, the autodiff
//! paths). A [`DenseNet`] carries the ids of burn's parameters it came from, so a move back
//! needs no burn network kept beside it.
//!
//! Why by hand: through burn, each Adam step runs a dozen tensor ops per parameter, each into a
//! fresh buffer, the Polyak step four more per parameter, and the hand-written passes then
//! copied every weight back out of burn before the next update: together 3 ms of a bf16
//! update's 8.3 ms at the paper's sizes (docs/PERFORMANCE.md). Here each is one pass over
//! buffers that stay put. The step is burn's `Adam` (its `AdaptiveMomentum`, no AMSGrad, no
//! weight decay) op for op in f32, and is tested against burn's own below. Moments travel
//! through burn's own optimiser record (burnpack bytes: tensors `{param id}.momentum.moment_1`
//! and `moment_2`, scalars `{param id}.momentum.time` and `{param id}.__rank`, the parameter's
//! path as metadata), so a checkpoint holds what it held before and either engine resumes the
//! other's state.

use super::dense::{DenseNet, LayerGrad};
use super::simd::on_every_path;
use super::{ADAM_BETA_1, ADAM_BETA_2, ADAM_EPSILON, Mlp, adam};
use burn::module::{Param, ParamId};
use burn::nn::Linear;
use burn::optim::ModuleOptimizer;
use burn::tensor::{Bytes, DType, Device, Tensor, TensorData};
use std::collections::HashMap;

/// One parameter's Adam state; `time` is 0 before its first step (the moments then empty).
#[derive(Clone, Debug, Default, PartialEq)]
struct Moments {
    m: Vec<f32>,
    v: Vec<f32>,
    time: usize,
}

/// Adam's state for every parameter of one network: per layer, the weight's and the bias's
/// (the latter never stepped where burn's layer has no bias).
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    layers: Vec<[Moments; 2]>,
}

/// Burn's `AdaptiveMomentum` step for one parameter, in the same f32 operations.
fn adam_step(w: &mut [f32], g: &[f32], s: &mut Moments, lr: f32) {
    assert_eq!(w.len(), g.len(), "adam: gradient length");
    if s.time == 0 {
        // Burn starts from `m = (1 - b1) g`, which `0 * b1 + (1 - b1) g` equals exactly.
        s.m = vec![0.0; w.len()];
        s.v = vec![0.0; w.len()];
    }
    s.time += 1;
    let (b1, b2) = (ADAM_BETA_1, ADAM_BETA_2);
    let t = i32::try_from(s.time).unwrap_or(i32::MAX);
    let c2 = (1.0 - b2.powi(t)).sqrt();
    let k = AdamConsts {
        b1,
        b2,
        f1: 1.0 - b1,
        f2: 1.0 - b2,
        factor: c2 / (1.0 - b1.powi(t)),
        eps: ADAM_EPSILON * c2,
        lr,
    };
    adam_on(super::simd::Path::best(), w, g, &mut s.m, &mut s.v, k);
}

/// One Adam step's constants, its bias corrections folded in.
#[derive(Clone, Copy)]
struct AdamConsts {
    b1: f32,
    b2: f32,
    f1: f32,
    f2: f32,
    factor: f32,
    eps: f32,
    lr: f32,
}

#[inline(always)]
fn adam_plain(w: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: AdamConsts) {
    let n = w.len();
    let (g, m, v) = (&g[..n], &mut m[..n], &mut v[..n]);
    for i in 0..n {
        m[i] = m[i] * k.b1 + g[i] * k.f1;
        v[i] = v[i] * k.b2 + (g[i] * g[i]) * k.f2;
        w[i] -= (m[i] * k.factor / (v[i].sqrt() + k.eps)) * k.lr;
    }
}

on_every_path! {
    /// The Adam loop in `path`'s vectors, every path the baseline's values bit for bit (tested).
    fn adam_on(w: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: AdamConsts) = adam_plain;
}

impl Adam {
    /// No state yet (an optimiser that has not stepped).
    pub fn new(net: &DenseNet) -> Self {
        Self {
            layers: net.layers.iter().map(|_| Default::default()).collect(),
        }
    }

    /// One Adam step of `net`'s parameters with `grads` ([`DenseNet::backward`]'s, input
    /// layer first) at learning rate `lr`.
    ///
    /// # Panics
    /// If `grads` or `net` do not have this state's layers and shapes (a bug in the caller).
    pub fn step(&mut self, net: &mut DenseNet, grads: &[LayerGrad], lr: f32) {
        assert_eq!(
            grads.len(),
            net.layers.len(),
            "adam: one gradient per layer"
        );
        assert_eq!(
            self.layers.len(),
            net.layers.len(),
            "adam: one state per layer"
        );
        for ((layer, g), [mw, mb]) in net.layers.iter_mut().zip(grads).zip(&mut self.layers) {
            adam_step(&mut layer.w, &g.w, mw, lr);
            if layer.has_bias {
                adam_step(&mut layer.b, &g.b, mb, lr);
            }
        }
    }

    /// Steps taken (of the first parameter; all step together).
    pub fn time(&self) -> usize {
        self.layers.first().map_or(0, |[w, _]| w.time)
    }
}

/// `target <- (1 - tau) target + tau online`, burn's `Mlp::soft_update` in place.
///
/// # Panics
/// If the two networks' shapes differ.
pub fn polyak(target: &mut DenseNet, online: &DenseNet, tau: f32) {
    assert_eq!(target.layers.len(), online.layers.len(), "polyak: layers");
    let path = super::simd::Path::best();
    for (t, o) in target.layers.iter_mut().zip(&online.layers) {
        assert!(
            t.w.len() == o.w.len() && t.b.len() == o.b.len(),
            "polyak: shapes"
        );
        polyak_on(path, &mut t.w, &o.w, tau);
        if t.has_bias {
            polyak_on(path, &mut t.b, &o.b, tau);
        }
    }
}

on_every_path! {
    /// The Polyak loop in `path`'s vectors, every path the baseline's values bit for bit (tested).
    fn polyak_on(target: &mut [f32], online: &[f32], tau: f32) = polyak_plain;
}

#[inline(always)]
fn polyak_plain(target: &mut [f32], online: &[f32], tau: f32) {
    let keep = 1.0 - tau;
    for (t, &o) in target.iter_mut().zip(online) {
        *t = *t * keep + o * tau;
    }
}

/// A parameter from `value`, as burn's `Param::from_tensor` makes it, under the id `id` (the
/// optimiser's state and the gradients are keyed by it).
fn param<const D: usize>(id: ParamId, value: Tensor<D>) -> Param<Tensor<D>> {
    let mut p = Param::from_tensor(value);
    p.id = id;
    p
}

/// `net`'s weights as burn's `Mlp` on `device`, under the parameter ids `net` was taken from.
pub fn to_mlp(net: &DenseNet, device: &Device) -> Mlp {
    let layers = net
        .layers
        .iter()
        .map(|d| {
            let w = TensorData::new(d.w.clone(), [d.fan_in, d.fan_out]);
            Linear {
                weight: param(d.ids.0, Tensor::<2>::from_data(w, device)),
                bias: d.ids.1.filter(|_| d.has_bias).map(|id| {
                    let data = TensorData::new(d.b.clone(), [d.fan_out]);
                    param(id, Tensor::<1>::from_data(data, device))
                }),
            }
        })
        .collect();
    Mlp {
        layers,
        activation: net.activation(),
    }
}

const MOMENT_1: &str = "momentum.moment_1";
const MOMENT_2: &str = "momentum.moment_2";
const TIME: &str = "momentum.time";
const RANK: &str = "__rank";

/// Burn's Adam record, by parameter id: the moments and step count of each parameter it has
/// stepped.
#[derive(Debug, Default)]
pub struct OptimRecord {
    moments: HashMap<u64, Moments>,
}

impl OptimRecord {
    /// Reads `optim`'s state (through its record bytes).
    ///
    /// # Errors
    /// Where burn cannot write or read back its own record, or a moment is not f32.
    pub fn read(optim: &ModuleOptimizer) -> Result<Self, String> {
        let bytes = optim.into_bytes().map_err(|e| format!("{e:?}"))?;
        let reader = burn_pack::Reader::from_bytes(bytes).map_err(|e| e.to_string())?;
        let mut moments: HashMap<u64, Moments> = HashMap::new();
        for (name, value) in reader.scalars() {
            if let Some(id) = name.strip_suffix(&format!(".{TIME}")) {
                let id = id.parse::<u64>().map_err(|e| format!("{name}: {e}"))?;
                let time = usize::try_from(*value).map_err(|e| format!("{name}: {e}"))?;
                moments.entry(id).or_default().time = time;
            }
        }
        for tensor in reader.into_tensors().map_err(|e| e.to_string())? {
            let (name, dtype, shape, id, bytes) = tensor.into_parts().map_err(|e| e.to_string())?;
            let Some(id) = id else { continue };
            let values = TensorData::from_bytes(bytes, shape, dtype)
                .try_to_vec::<f32>()
                .map_err(|e| format!("{name}: {e:?}"))?;
            let entry = moments.entry(id).or_default();
            if name.ends_with(MOMENT_1) {
                entry.m = values;
            } else if name.ends_with(MOMENT_2) {
                entry.v = values;
            }
        }
        Ok(Self { moments })
    }

    /// The state of `net`'s parameters, found by the ids of burn's parameters it was taken
    /// from (fresh for those the record has not stepped).
    ///
    /// # Errors
    /// Where a moment's length is not its parameter's.
    pub fn adam(&self, net: &DenseNet) -> Result<Adam, String> {
        let take = |id: u64, len: usize, what: &str| -> Result<Moments, String> {
            match self.moments.get(&id) {
                Some(s) if s.time > 0 => {
                    if s.m.len() != len || s.v.len() != len {
                        return Err(format!(
                            "{what}: moments of {} and {} values for a parameter of {len}",
                            s.m.len(),
                            s.v.len()
                        ));
                    }
                    Ok(s.clone())
                }
                _ => Ok(Moments::default()),
            }
        };
        let layers = net
            .layers
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let w = take(
                    l.ids.0.val(),
                    l.fan_in * l.fan_out,
                    &format!("layer {i} weight"),
                )?;
                let b = match l.ids.1.filter(|_| l.has_bias) {
                    Some(id) => take(id.val(), l.fan_out, &format!("layer {i} bias"))?,
                    None => Moments::default(),
                };
                Ok([w, b])
            })
            .collect::<Result<_, String>>()?;
        Ok(Adam { layers })
    }

    /// Burn's optimiser holding `parts`' states: each an [`Adam`], the network it steps (whose
    /// burn ids key the state) and that network's path in its module (`"net."`, `"q1."`).
    ///
    /// # Errors
    /// Where burn cannot read the record written.
    pub fn optimizer(parts: &[(&Adam, &DenseNet, &str)]) -> Result<ModuleOptimizer, String> {
        let mut tensors = Vec::new();
        let mut scalars = Vec::new();
        let mut paths = Vec::new();
        for (adam, net, prefix) in parts {
            for (i, (l, [mw, mb])) in net.layers.iter().zip(&adam.layers).enumerate() {
                let mut one = |id: u64, state: &Moments, dims: Vec<usize>, name: &str| {
                    if state.time == 0 {
                        return;
                    }
                    for (key, values) in [(MOMENT_1, &state.m), (MOMENT_2, &state.v)] {
                        tensors.push(burn_pack::Tensor::new(
                            format!("{id}.{key}"),
                            DType::F32,
                            dims.clone(),
                            Some(id),
                            Bytes::from_elems(values.clone()),
                        ));
                    }
                    scalars.push((format!("{id}.{TIME}"), state.time));
                    scalars.push((format!("{id}.{RANK}"), dims.len()));
                    paths.push((id.to_string(), format!("{prefix}layers.{i}.{name}")));
                };
                one(l.ids.0.val(), mw, vec![l.fan_in, l.fan_out], "weight");
                if let Some(id) = l.ids.1.filter(|_| l.has_bias) {
                    one(id.val(), mb, vec![l.fan_out], "bias");
                }
            }
        }
        let mut writer = burn_pack::Writer::new(tensors);
        for (key, value) in scalars {
            writer = writer.with_scalar(&key, burn_pack::Scalar::from(value));
        }
        for (key, value) in paths {
            writer = writer.with_metadata(&key, &value);
        }
        let bytes = writer.into_bytes().map_err(|e| e.to_string())?;
        adam()
            .init()
            .from_bytes(bytes)
            .map_err(|e| format!("{e:?}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::test_device;
    use crate::nn::dense::register_grads;
    use crate::nn::{Activation, MlpConfig};
    use crate::rng::{normal_vec, stream};
    use burn::module::Module;
    use burn::optim::GradientsParams;

    fn weights(mlp: &Mlp) -> Vec<f32> {
        dense_weights(&DenseNet::from_mlp(mlp))
    }

    fn dense_weights(net: &DenseNet) -> Vec<f32> {
        net.layers()
            .flat_map(|(w, b)| w.iter().chain(b).copied())
            .collect()
    }

    fn random_grads(net: &DenseNet, seed: u64) -> Vec<LayerGrad> {
        let mut rng = stream(seed, "grads");
        net.layers()
            .map(|(w, b)| LayerGrad {
                w: normal_vec(&mut rng, w.len()),
                b: normal_vec(&mut rng, b.len()),
            })
            .collect()
    }

    fn mlp(seed: u64) -> Mlp {
        let device = test_device().autodiff();
        MlpConfig::new(5, vec![16, 8], 3, Activation::Tanh).init(&device, &mut stream(seed, "m"))
    }

    fn burn_step(opt: &mut ModuleOptimizer, m: Mlp, grads: &[LayerGrad], lr: f64) -> Mlp {
        let mut g = GradientsParams::new();
        register_grads(&m, grads.to_vec(), &test_device(), &mut g);
        opt.step(lr, m, g)
    }

    fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!(
                (x - y).abs() <= tol * (1.0 + y.abs()),
                "{what}[{i}]: {x} against {y}"
            );
        }
    }

    #[test]
    fn adam_steps_as_burns_adam_does_and_the_state_moves_both_ways() {
        let lr = 3e-3;
        let mut burn_mlp = mlp(1);
        let mut burn_opt = adam().init();
        let mut net = DenseNet::from_mlp(&burn_mlp);
        let mut ours = Adam::new(&net);
        // Five steps each way from the same start and gradients.
        for k in 0..5 {
            let g = random_grads(&net, k);
            burn_mlp = burn_step(&mut burn_opt, burn_mlp, &g, lr);
            ours.step(&mut net, &g, lr as f32);
            close(&dense_weights(&net), &weights(&burn_mlp), 1e-6, "weights");
        }
        assert_eq!(ours.time(), 5);
        // Burn's state read into ours equals ours.
        let read = OptimRecord::read(&burn_opt)
            .unwrap()
            .adam(&DenseNet::from_mlp(&burn_mlp))
            .unwrap();
        for (a, b) in read.layers.iter().zip(&ours.layers) {
            for (x, y) in a.iter().zip(b) {
                assert_eq!(x.time, y.time);
                close(&x.m, &y.m, 1e-6, "m");
                close(&x.v, &y.v, 1e-6, "v");
            }
        }
        // Ours written into a fresh burn optimiser steps on as ours does.
        let written = to_mlp(&net, &test_device().autodiff());
        let mut handed = OptimRecord::optimizer(&[(&ours, &net, "")]).unwrap();
        let g = random_grads(&net, 99);
        let after = burn_step(&mut handed, written, &g, lr);
        ours.step(&mut net, &g, lr as f32);
        close(
            &dense_weights(&net),
            &weights(&after),
            1e-6,
            "after hand-over",
        );
        // A moment written wrong changes the next step (the record really carries them).
        let mut wrong = ours.clone();
        wrong.layers[0][0].m.iter_mut().for_each(|m| *m += 1.0);
        let after_net = DenseNet::from_mlp(&after);
        let mut wrong_opt = OptimRecord::optimizer(&[(&wrong, &after_net, "")]).unwrap();
        let stepped = burn_step(&mut wrong_opt, after.clone(), &g, lr);
        let mut right_opt = OptimRecord::optimizer(&[(&ours, &after_net, "")]).unwrap();
        let right = burn_step(&mut right_opt, after, &g, lr);
        assert_ne!(weights(&stepped), weights(&right));
    }

    #[test]
    fn a_fresh_state_and_a_layer_without_bias_round_trip() {
        let device = test_device().autodiff();
        let mut m = mlp(2);
        m.layers[1].bias = None;
        let net = DenseNet::from_mlp(&m);
        let fresh = Adam::new(&net);
        let opt = OptimRecord::optimizer(&[(&fresh, &net, "")]).unwrap();
        assert_eq!(OptimRecord::read(&opt).unwrap().adam(&net).unwrap(), fresh);
        // Stepping leaves the missing bias at zero and out of the record.
        let (mut net, mut state) = (net, fresh);
        let g = random_grads(&net, 3);
        state.step(&mut net, &g, 1e-2);
        assert!(net.layers[1].b.iter().all(|&b| b == 0.0));
        let back = to_mlp(&net, &device);
        assert!(back.layers[1].bias.is_none());
        let opt = OptimRecord::optimizer(&[(&state, &net, "")]).unwrap();
        let back_net = DenseNet::from_mlp(&back);
        assert_eq!(
            OptimRecord::read(&opt).unwrap().adam(&back_net).unwrap(),
            state
        );
        // The same ids: burn's gradients find the parameters.
        for (a, b) in back.layers.iter().zip(&m.layers) {
            assert_eq!(a.weight.id, b.weight.id);
        }
        // A record for another network's shapes is refused, naming the layer.
        let other = mlp(4);
        let mut bigger =
            MlpConfig::new(6, vec![16, 8], 3, Activation::Tanh).init(&device, &mut stream(5, "m"));
        for (b, o) in bigger.layers.iter_mut().zip(&other.layers) {
            b.weight.id = o.weight.id;
        }
        let other_net = DenseNet::from_mlp(&other);
        let mut other_state = Adam::new(&other_net);
        let mut other_net = other_net;
        let g = random_grads(&other_net, 6);
        other_state.step(&mut other_net, &g, 1e-2);
        let opt = OptimRecord::optimizer(&[(&other_state, &other_net, "")]).unwrap();
        let err = OptimRecord::read(&opt)
            .unwrap()
            .adam(&DenseNet::from_mlp(&bigger))
            .unwrap_err();
        assert!(err.contains("layer 0 weight"), "{err}");
    }

    #[test]
    fn adam_and_polyak_give_the_baseline_s_values_on_every_path() {
        // 1001 values (no multiple of a vector's width), gradients of both signs and scales
        let n = 1001i32;
        let w0: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
        let g: Vec<f32> = (0..n)
            .map(|i| (i as f32 * 0.11).cos() * 10f32.powi(i % 7 - 4))
            .collect();
        let m0: Vec<f32> = (0..n).map(|i| (i as f32 * 0.05).sin() * 1e-2).collect();
        let v0: Vec<f32> = (0..n)
            .map(|i| (i as f32 * 0.07).cos().abs() * 1e-3)
            .collect();
        let k = AdamConsts {
            b1: 0.9,
            b2: 0.999,
            f1: 0.1,
            f2: 0.001,
            factor: 1.7,
            eps: 3e-9,
            lr: 3e-4,
        };
        let run = |path| {
            let (mut w, mut m, mut v) = (w0.clone(), m0.clone(), v0.clone());
            adam_on(path, &mut w, &g, &mut m, &mut v, k);
            let mut t = w0.clone();
            polyak_on(path, &mut t, &g, 0.005);
            (w, m, v, t)
        };
        let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        let want = run(crate::nn::simd::Path::Baseline);
        assert_ne!(want.0, w0, "the step moved the weights");
        for path in crate::nn::simd::Path::available() {
            let got = run(path);
            assert_eq!(bits(&got.0), bits(&want.0), "{path:?}: weights");
            assert_eq!(bits(&got.1), bits(&want.1), "{path:?}: first moment");
            assert_eq!(bits(&got.2), bits(&want.2), "{path:?}: second moment");
            assert_eq!(bits(&got.3), bits(&want.3), "{path:?}: polyak");
        }
    }

    #[test]
    fn polyak_is_burns_soft_update() {
        let (a, b) = (mlp(7), mlp(8));
        let want = a.valid().soft_update(&b, 0.005);
        let mut t = DenseNet::from_mlp(&a);
        polyak(&mut t, &DenseNet::from_mlp(&b), 0.005);
        close(&dense_weights(&t), &weights(&want), 1e-7, "polyak");
    }
}
