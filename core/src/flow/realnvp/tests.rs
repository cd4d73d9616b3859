use super::*;
use crate::backend::test_device;
use crate::flow::FitError;
use crate::flow::{
    CONVERGED_NATS, Conditioner, DemoSet, FitReport, FlowConfig, Prior, fit, planned_epochs,
};
use crate::nn::{from_rows, to_vec};
use crate::rng::{normal_vec, stream};
use proptest::prelude::*;

fn small_config() -> FlowConfig {
    FlowConfig {
        couplings: 4,
        hidden: vec![16],
        ..FlowConfig::default()
    }
}

fn random_flow(obs: usize, act: usize, seed: u64) -> RealNvp {
    random_flow_with(Conditioner::Separate, obs, act, seed)
}

fn random_flow_with(conditioner: Conditioner, obs: usize, act: usize, seed: u64) -> RealNvp {
    RealNvp::new_random(
        &FlowConfig {
            conditioner,
            ..small_config()
        },
        obs,
        act,
        &test_device(),
        &mut stream(seed, "flow"),
    )
}

fn det(mut m: Vec<f64>, n: usize) -> f64 {
    // Gaussian elimination with partial pivoting.
    let mut d = 1.0;
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| m[i * n + c].abs().total_cmp(&m[j * n + c].abs()))
            .unwrap();
        if p != c {
            for k in 0..n {
                m.swap(c * n + k, p * n + k);
            }
            d = -d;
        }
        let pivot = m[c * n + c];
        d *= pivot;
        for r in c + 1..n {
            let f = m[r * n + c] / pivot;
            for k in c..n {
                m[r * n + k] -= f * m[c * n + k];
            }
        }
    }
    d
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn inverse_undoes_forward_and_logdets_cancel(
        seed in 0u64..1000,
        act in 1usize..5,
        joint in any::<bool>(),
        s in prop::collection::vec(-3.0f32..3.0, 3),
        z in prop::collection::vec(-2.0f32..2.0, 4),
    ) {
        let conditioner = if joint { Conditioner::Joint } else { Conditioner::Separate };
        let flow = random_flow_with(conditioner, 3, act, seed);
        let prior = Prior::from_flow(flow);
        let z = &z[..act];
        let (a, ld_fwd) = prior.forward(z, &s);
        let (z_back, ld_inv) = prior.inverse(&a, &s);
        for (x, y) in z.iter().zip(&z_back) {
            prop_assert!((x - y).abs() < 1e-4, "z {z:?} -> {a:?} -> {z_back:?}");
        }
        prop_assert!((ld_fwd + ld_inv).abs() < 1e-4, "{ld_fwd} vs {ld_inv}");
        // And the other way round: T(T~(a)) = a.
        let (z2, _) = prior.inverse(z, &s);
        let (a2, _) = prior.forward(&z2, &s);
        for (x, y) in z.iter().zip(&a2) {
            prop_assert!((x - y).abs() < 1e-4);
        }
    }
}

#[test]
fn log_det_matches_finite_difference_jacobian() {
    for conditioner in [Conditioner::Separate, Conditioner::Joint] {
        log_det_matches_numerical_jacobian_with(conditioner);
    }
}

fn log_det_matches_numerical_jacobian_with(conditioner: Conditioner) {
    let act = 3;
    let flow = random_flow_with(conditioner, 2, act, 11);
    let prior = Prior::from_flow(flow);
    let s = [0.3f32, -0.7];
    for trial in 0..5 {
        let z: Vec<f32> = normal_vec(&mut stream(trial, "z"), act);
        let (_, ld) = prior.forward(&z, &s);
        let h = 1e-2f32;
        let mut jac = vec![0.0f64; act * act];
        for j in 0..act {
            let mut zp = z.clone();
            let mut zm = z.clone();
            zp[j] += h;
            zm[j] -= h;
            let (ap, _) = prior.forward(&zp, &s);
            let (am, _) = prior.forward(&zm, &s);
            for i in 0..act {
                jac[i * act + j] = f64::from(ap[i] - am[i]) / f64::from(2.0 * h);
            }
        }
        let numeric = det(jac, act).abs().ln();
        assert!(
            (numeric - f64::from(ld)).abs() < 2e-2,
            "{conditioner:?}, trial {trial}: finite-difference log|det J| {numeric} vs analytic {ld}"
        );
    }
}

#[test]
fn batched_and_single_row_evaluation_agree() {
    let flow = random_flow(2, 2, 5);
    let device = test_device();
    let z = vec![0.1f32, -0.2, 0.5, 0.3];
    let s = vec![1.0f32, 0.0, -1.0, 2.0];
    let (a, _) = flow.forward(
        from_rows(z.clone(), 2, 2, &device),
        from_rows(s.clone(), 2, 2, &device),
    );
    let a = to_vec(a);
    let prior = Prior::from_flow(flow);
    for r in 0..2 {
        let (ar, _) = prior.forward(&z[2 * r..2 * r + 2], &s[2 * r..2 * r + 2]);
        assert!((ar[0] - a[2 * r]).abs() < 1e-6 && (ar[1] - a[2 * r + 1]).abs() < 1e-6);
    }
}

#[test]
fn a_new_flow_is_the_identity() {
    let flow = RealNvp::new(&small_config(), 2, 3, &test_device(), &mut stream(0, "f"));
    let (a, ld) = Prior::from_flow(flow).forward(&[0.1, 0.2, -0.3], &[1.0, 1.0]);
    assert_eq!(a, vec![0.1, 0.2, -0.3]);
    assert_eq!(ld, 0.0);
}

#[test]
fn a_new_joint_flow_starts_as_the_authors_with_unit_rescale_and_is_invertible() {
    let config = FlowConfig {
        conditioner: Conditioner::Joint,
        ..small_config()
    };
    let flow = RealNvp::new(&config, 2, 3, &test_device(), &mut stream(0, "f"));
    for c in &flow.couplings {
        assert!(c.scale.is_none() && c.shift.is_none());
        let w = to_vec(c.rescale.as_ref().unwrap().val().unsqueeze_dim::<2>(0));
        assert_eq!(w, vec![1.0; 3 - 3 / 2]);
        // One net giving (raw, t): the config's hidden layer of 16, 2 (D - d) outputs.
        let net = c.net.as_ref().unwrap();
        assert_eq!(net.layers.len(), 2);
        assert_eq!(net.layers[1].weight.dims(), [16, 4]);
    }
    let prior = Prior::from_flow(flow);
    let (a, ld) = prior.forward(&[0.1, 0.2, -0.3], &[1.0, 1.0]);
    assert_ne!(
        a,
        vec![0.1, 0.2, -0.3],
        "PyTorch's default init, not the identity"
    );
    let (z, ld_inv) = prior.inverse(&a, &[1.0, 1.0]);
    for (x, y) in z.iter().zip([0.1, 0.2, -0.3]) {
        assert!((x - y).abs() < 1e-5, "{z:?}");
    }
    assert!((ld + ld_inv).abs() < 1e-5);
}

#[test]
fn min_steps_gives_a_small_set_more_epochs_and_the_report_counts_them() {
    let config = FlowConfig {
        couplings: 2,
        hidden: vec![8],
        batch_size: 50,
        epochs: 3,
        min_steps: 40,
        holdout_fraction: 0.0,
        ..FlowConfig::default()
    };
    // 200 pairs in batches of 50: 4 steps an epoch, so 40 steps take 10 epochs.
    assert_eq!(planned_epochs(&config, 200), 10);
    assert_eq!(planned_epochs(&config, 2000), 3);
    let demos = bimodal(200, 4);
    let (_, report) = fit(&config, &demos, &test_device(), &mut stream(0, "x"), |_| {}).unwrap();
    assert_eq!((report.epochs.len(), report.steps), (10, 40));
    assert_eq!(
        report.best_epoch, 9,
        "nothing held out: the last epoch is kept"
    );
}

#[test]
fn a_fit_still_improving_at_its_end_is_reported_as_not_converged() {
    let config = FlowConfig {
        couplings: 4,
        hidden: vec![32],
        lr: 1e-3,
        batch_size: 64,
        epochs: 8,
        min_steps: 0,
        ..FlowConfig::default()
    };
    let demos = bimodal(1000, 2);
    let (_, short) = fit(&config, &demos, &test_device(), &mut stream(0, "x"), |_| {}).unwrap();
    assert!(
        !short.converged() && short.late_improvement > CONVERGED_NATS,
        "{} nats in the last quarter",
        short.late_improvement
    );
    let flat = FitReport {
        late_improvement: 0.01,
        ..short.clone()
    };
    assert!(flat.converged());
}

#[test]
fn weight_decay_shrinks_the_fitted_weights() {
    let base = FlowConfig {
        couplings: 2,
        hidden: vec![16],
        lr: 1e-2,
        batch_size: 64,
        epochs: 5,
        min_steps: 0,
        holdout_fraction: 0.0,
        ..FlowConfig::default()
    };
    let norm = |f: &RealNvp| -> f32 {
        f.couplings
            .iter()
            .flat_map(|c| c.scale.iter().chain(&c.shift))
            .flat_map(|m| &m.layers)
            .map(|l| to_vec(l.weight.val()).iter().map(|w| w * w).sum::<f32>())
            .sum()
    };
    let demos = bimodal(500, 3);
    let fit_with = |wd: f64| {
        let c = FlowConfig {
            weight_decay: wd,
            ..base.clone()
        };
        fit(&c, &demos, &test_device(), &mut stream(0, "x"), |_| {})
            .unwrap()
            .0
    };
    let (plain, decayed) = (fit_with(0.0), fit_with(0.5));
    assert!(
        norm(&decayed) < norm(&plain),
        "{} vs {}",
        norm(&decayed),
        norm(&plain)
    );
}

/// Two state-dependent clusters: 70 % near (0.5 + 0.3 s, 0.5), 30 % near (-0.5, -0.5 - 0.3 s).
fn bimodal(n: usize, seed: u64) -> DemoSet {
    use rand::Rng;
    let mut rng = stream(seed, "bimodal");
    let mut set = DemoSet::new(1, 2);
    for _ in 0..n {
        let s: f32 = rng.random_range(-1.0..1.0);
        let noise = normal_vec(&mut rng, 2);
        let a = if rng.random_bool(0.7) {
            [0.5 + 0.3 * s + 0.05 * noise[0], 0.5 + 0.05 * noise[1]]
        } else {
            [-0.5 + 0.05 * noise[0], -0.5 - 0.3 * s + 0.05 * noise[1]]
        };
        set.push(&[s], &a);
    }
    set
}

#[test]
fn fitting_a_bimodal_distribution_lowers_heldout_nll_and_samples_both_modes() {
    let config = FlowConfig {
        couplings: 6,
        hidden: vec![64],
        lr: 2e-3,
        batch_size: 128,
        epochs: 40,
        min_steps: 0,
        ..FlowConfig::default()
    };
    let demos = bimodal(3000, 1);
    let device = test_device();
    let mut epochs_seen = 0;
    let (flow, report) = fit(&config, &demos, &device, &mut stream(1, "fit"), |_| {
        epochs_seen += 1
    })
    .unwrap();
    assert_eq!(epochs_seen, report.epochs.len());
    let before = report.initial_heldout_nll.unwrap();
    let after = report.best_heldout_nll().unwrap();
    assert!(after < before - 1.0, "held-out NLL {before} -> {after}");

    let prior = Prior::from_flow(flow);
    let mut rng = stream(2, "sample");
    for s in [-0.5f32, 0.5] {
        let (mut in_a, mut in_b, n) = (0, 0, 1000);
        for _ in 0..n {
            let z = prior.sample_base(10.0, &mut rng);
            let (a, _) = prior.forward(&z, &[s]);
            let da = (a[0] - (0.5 + 0.3 * s)).hypot(a[1] - 0.5);
            let db = (a[0] + 0.5).hypot(a[1] - (-0.5 - 0.3 * s));
            if da < 0.25 {
                in_a += 1;
            } else if db < 0.25 {
                in_b += 1;
            }
        }
        let frac_a = in_a as f64 / n as f64;
        let frac_b = in_b as f64 / n as f64;
        assert!(
            (frac_a - 0.7).abs() < 0.1,
            "s={s}: {frac_a} of samples in mode A"
        );
        assert!(
            (frac_b - 0.3).abs() < 0.1,
            "s={s}: {frac_b} of samples in mode B"
        );
    }
}

#[test]
fn fitting_refuses_bad_demonstrations_with_a_named_error() {
    let config = small_config();
    let device = test_device();
    let empty = DemoSet::new(1, 2);
    assert_eq!(
        fit(&config, &empty, &device, &mut stream(0, "x"), |_| {}).unwrap_err(),
        FitError::Empty
    );
    let mut bad = bimodal(10, 0);
    bad.actions[7] = f32::NAN;
    assert_eq!(
        fit(&config, &bad, &device, &mut stream(0, "x"), |_| {}).unwrap_err(),
        FitError::NonFinite { row: 3 }
    );
}
