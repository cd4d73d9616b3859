//! Maximum-likelihood fitting of a [`RealNvp`] prior on (state, action) demonstrations, with the
//! paper's inverse-consistency and forward-smoothness penalties (App. B).

use super::{FlowConfig, RealNvp};
use crate::nn::{adam, clip_grad_norm, from_rows, to_vec};
use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};
use rand::Rng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

/// Keeps the penalties' ratios finite when a perturbation is (almost) zero.
const RATIO_EPS: f64 = 1e-8;

/// Demonstrations: unordered (state, action) pairs, row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DemoSet {
    /// State width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// `[len, obs_dim]`
    pub obs: Vec<f32>,
    /// `[len, act_dim]`
    pub actions: Vec<f32>,
}

impl DemoSet {
    /// An empty set.
    pub fn new(obs_dim: usize, act_dim: usize) -> Self {
        Self {
            obs_dim,
            act_dim,
            obs: Vec::new(),
            actions: Vec::new(),
        }
    }

    /// Appends one pair.
    pub fn push(&mut self, obs: &[f32], action: &[f32]) {
        self.obs.extend_from_slice(obs);
        self.actions.extend_from_slice(action);
    }

    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.actions.len().checked_div(self.act_dim).unwrap_or(0)
    }

    /// Whether it has none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The rows `idx`, as `(obs, actions)`.
    pub fn gather(&self, idx: &[usize]) -> (Vec<f32>, Vec<f32>) {
        let (o, a) = (self.obs_dim, self.act_dim);
        let mut obs = Vec::with_capacity(idx.len() * o);
        let mut act = Vec::with_capacity(idx.len() * a);
        for &i in idx {
            obs.extend_from_slice(&self.obs[i * o..(i + 1) * o]);
            act.extend_from_slice(&self.actions[i * a..(i + 1) * a]);
        }
        (obs, act)
    }

    /// Checks shapes and values.
    pub fn validate(&self) -> Result<(), FitError> {
        if self.is_empty() {
            return Err(FitError::Empty);
        }
        if self.obs.len() != self.len() * self.obs_dim
            || !self.actions.len().is_multiple_of(self.act_dim)
        {
            return Err(FitError::Shape {
                obs: self.obs.len(),
                actions: self.actions.len(),
                obs_dim: self.obs_dim,
                act_dim: self.act_dim,
            });
        }
        for i in 0..self.len() {
            let (o, a) = self.gather(&[i]);
            if o.iter().chain(&a).any(|x| !x.is_finite()) {
                return Err(FitError::NonFinite { row: i });
            }
        }
        Ok(())
    }
}

/// Why fitting could not start.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FitError {
    /// No demonstrations.
    #[error("the demonstration set is empty")]
    Empty,
    /// Arrays do not match the declared widths.
    #[error(
        "demonstration arrays of {obs} state and {actions} action values do not split into rows of {obs_dim} and {act_dim}"
    )]
    Shape {
        /// Number of state values.
        obs: usize,
        /// Number of action values.
        actions: usize,
        /// Declared state width.
        obs_dim: usize,
        /// Declared action width.
        act_dim: usize,
    },
    /// A value was NaN or infinite.
    #[error("demonstration row {row} holds a non-finite value")]
    NonFinite {
        /// Row index.
        row: usize,
    },
    /// The loss diverged.
    #[error("the flow loss became non-finite in epoch {epoch}; lower the learning rate")]
    Diverged {
        /// Epoch index.
        epoch: usize,
    },
}

/// What one epoch measured (NLL in nats per demonstration).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochStats {
    /// Epoch index, from 0.
    pub epoch: usize,
    /// Mean total loss (NLL + penalties) over the training batches.
    pub train_loss: f64,
    /// Mean NLL over the training batches.
    pub train_nll: f64,
    /// NLL on the held-out split (`None` when nothing is held out).
    pub heldout_nll: Option<f64>,
}

/// The fitting history.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// One entry per epoch run.
    pub epochs: Vec<EpochStats>,
    /// The epoch whose weights were returned.
    pub best_epoch: usize,
    /// Held-out NLL of the returned weights before any training.
    pub initial_heldout_nll: Option<f64>,
    /// Pairs trained on.
    pub train_len: usize,
    /// Pairs held out.
    pub heldout_len: usize,
    /// Whether early stopping ended the fit.
    pub stopped_early: bool,
    /// Optimiser steps taken.
    pub steps: usize,
    /// How much the score (held-out NLL, or training NLL when nothing is held out) still fell
    /// over the last quarter of the epochs: the best of that quarter against the best before
    /// it, in nats (positive: still improving).
    pub late_improvement: f64,
}

/// A fit whose score still fell by more than this over its last quarter has not converged.
pub const CONVERGED_NATS: f64 = 0.05;

impl FitReport {
    /// Held-out NLL of the returned weights.
    pub fn best_heldout_nll(&self) -> Option<f64> {
        self.epochs.get(self.best_epoch).and_then(|e| e.heldout_nll)
    }

    /// Whether the fit had stopped improving: its score fell by at most [`CONVERGED_NATS`] over
    /// the last quarter of its epochs (or early stopping ended it).
    pub fn converged(&self) -> bool {
        self.stopped_early || self.late_improvement <= CONVERGED_NATS
    }
}

/// The best score of the last quarter of `scores` against the best before it (positive:
/// the last quarter improved on everything before); 0 for fewer than 4 epochs.
fn late_improvement(scores: &[f64]) -> f64 {
    if scores.len() < 4 {
        return 0.0;
    }
    let cut = scores.len() - scores.len() / 4;
    let best = |s: &[f64]| s.iter().copied().fold(f64::INFINITY, f64::min);
    best(&scores[..cut]) - best(&scores[cut..])
}

/// Pairs a fit of `pairs` demonstrations holds out (`holdout_fraction` of them, at least one
/// left to train on).
pub fn heldout_len(config: &FlowConfig, pairs: usize) -> usize {
    (((pairs as f64) * config.holdout_fraction).floor() as usize).min(pairs.saturating_sub(1))
}

/// Epochs a fit runs: `epochs`, or more when that many passes over `train_len` pairs would
/// take fewer than `min_steps` optimiser steps.
pub fn planned_epochs(config: &FlowConfig, train_len: usize) -> usize {
    let batches = train_len.div_ceil(config.batch_size.max(1)).max(1);
    config.epochs.max(config.min_steps.div_ceil(batches))
}

/// Mean NLL of `demos` rows `idx` under `flow` (no gradients), in chunks.
pub fn mean_nll(flow: &RealNvp, demos: &DemoSet, idx: &[usize], device: &Device) -> f64 {
    let mut total = 0.0;
    for chunk in idx.chunks(1024) {
        let (o, a) = demos.gather(chunk);
        let n = chunk.len();
        let lp = flow.log_prob(
            from_rows(a, n, demos.act_dim, device),
            from_rows(o, n, demos.obs_dim, device),
        );
        total -= to_vec(lp).iter().map(|&x| f64::from(x)).sum::<f64>();
    }
    total / idx.len().max(1) as f64
}

/// Fits a new flow on `demos`. Returns the weights with the best held-out NLL (the last ones when
/// nothing is held out) and the history; `on_epoch` sees each epoch's figures as they come.
pub fn fit<R: Rng + ?Sized>(
    config: &FlowConfig,
    demos: &DemoSet,
    device: &Device,
    rng: &mut R,
    mut on_epoch: impl FnMut(&EpochStats),
) -> Result<(RealNvp, FitReport), FitError> {
    demos.validate()?;
    let train_device = device.clone().autodiff();
    let plain = device.clone().inner();
    let (obs_dim, act_dim) = (demos.obs_dim, demos.act_dim);

    let mut idx: Vec<usize> = (0..demos.len()).collect();
    idx.shuffle(rng);
    let heldout_len = heldout_len(config, demos.len());
    let (heldout, train) = idx.split_at(heldout_len);
    let mut train = train.to_vec();

    let mut flow = RealNvp::new(config, obs_dim, act_dim, &train_device, rng);
    let mut optim = if config.weight_decay > 0.0 {
        adam()
            .with_weight_decay(Some(burn::optim::decay::WeightDecayConfig::new(
                config.weight_decay as f32,
            )))
            .init()
    } else {
        adam().init()
    };
    let heldout_nll =
        |f: &RealNvp| (!heldout.is_empty()).then(|| mean_nll(&f.valid(), demos, heldout, &plain));
    let initial_heldout_nll = heldout_nll(&flow);

    let mut report = FitReport {
        epochs: Vec::new(),
        best_epoch: 0,
        initial_heldout_nll,
        train_len: train.len(),
        heldout_len,
        stopped_early: false,
        steps: 0,
        late_improvement: 0.0,
    };
    let mut best: Option<(f64, RealNvp)> = None;
    let mut scores = Vec::new();
    let sigma = config.noise_std;
    for epoch in 0..planned_epochs(config, train.len()) {
        train.shuffle(rng);
        let (mut loss_sum, mut nll_sum, mut batches) = (0.0, 0.0, 0usize);
        for chunk in train.chunks(config.batch_size.max(1)) {
            let n = chunk.len();
            let (o, a) = demos.gather(chunk);
            let s = from_rows(o, n, obs_dim, &train_device); // [n, obs]
            let a = from_rows(a, n, act_dim, &train_device); // [n, D]
            let eps_a = from_rows(
                scaled_normal(rng, n * act_dim, sigma),
                n,
                act_dim,
                &train_device,
            );
            let delta_z = from_rows(
                scaled_normal(rng, n * act_dim, sigma),
                n,
                act_dim,
                &train_device,
            );
            let s2 = Tensor::cat(vec![s.clone(), s], 0); // [2n, obs]

            // One inverse pass over [a; a + eps]: the NLL and the inverse-consistency penalty.
            let (z_all, logdet_all) = flow.inverse(
                Tensor::cat(vec![a.clone(), a + eps_a.clone()], 0),
                s2.clone(),
            );
            let z = z_all.clone().slice([0..n, 0..act_dim]);
            let z_eps = z_all.slice([n..2 * n, 0..act_dim]);
            let logdet = logdet_all.slice([0..n, 0..1]);
            let nll = (flow.base_log_prob(z.clone()) + logdet).mean().neg();
            // The reference latent is a constant (as the authors' code has it): the penalty
            // moves the perturbed latent towards it, not both towards each other.
            let ic = ratio(z_eps - z.clone().detach(), eps_a);

            // One forward pass over [z; z + delta]: the forward-smoothness penalty.
            let z = z.detach();
            let (a_all, _) = flow.forward(Tensor::cat(vec![z.clone(), z + delta_z.clone()], 0), s2);
            let a0 = a_all.clone().slice([0..n, 0..act_dim]);
            let a1 = a_all.slice([n..2 * n, 0..act_dim]);
            let fs = ratio(a1 - a0, delta_z);

            let loss =
                nll.clone() + ic.mul_scalar(config.lambda_ic) + fs.mul_scalar(config.lambda_fs);
            let loss_value = f64::from(loss.clone().detach().into_scalar::<f32>());
            if !loss_value.is_finite() {
                return Err(FitError::Diverged { epoch });
            }
            loss_sum += loss_value;
            nll_sum += f64::from(nll.into_scalar::<f32>());
            batches += 1;
            let grads = GradientsParams::from_grads(loss.backward(), &flow);
            let grads = clip_grad_norm(grads, &flow, config.grad_clip);
            flow = optim.step(config.lr, flow, grads);
            report.steps += 1;
        }
        let stats = EpochStats {
            epoch,
            train_loss: loss_sum / batches.max(1) as f64,
            train_nll: nll_sum / batches.max(1) as f64,
            heldout_nll: heldout_nll(&flow),
        };
        on_epoch(&stats);
        let score = stats.heldout_nll.unwrap_or(stats.train_nll);
        scores.push(score);
        report.epochs.push(stats);
        if best.as_ref().is_none_or(|(b, _)| score < *b) {
            best = Some((score, flow.valid()));
            report.best_epoch = epoch;
        } else if config
            .patience
            .is_some_and(|p| epoch - report.best_epoch >= p)
        {
            report.stopped_early = true;
            break;
        }
    }
    let flow = match best {
        Some((_, f)) if !heldout.is_empty() => f,
        _ => flow.valid(),
    };
    if heldout.is_empty() {
        report.best_epoch = report.epochs.len().saturating_sub(1);
    }
    report.late_improvement = late_improvement(&scores);
    Ok((flow, report))
}

/// `mean(||num||^2 / (||den||^2 + eps))` over rows.
fn ratio(num: Tensor<2>, den: Tensor<2>) -> Tensor<1> {
    let n2 = num.powi_scalar(2).sum_dim(1);
    let d2 = den.powi_scalar(2).sum_dim(1).add_scalar(RATIO_EPS);
    (n2 / d2).mean()
}

fn scaled_normal<R: Rng + ?Sized>(rng: &mut R, n: usize, std: f64) -> Vec<f32> {
    crate::rng::normal_vec(rng, n)
        .into_iter()
        .map(|x| x * std as f32)
        .collect()
}
