//! The arbitrator explained per window of decisions: for every [`WINDOW`] decisions the agent
//! stores, per actor, how often it was chosen, its mean `min(Q1, Q2)` at the decisions and the
//! gap between the two best actors' Q, how the reward-shared latents `T~(a; s)` of the steps
//! other actors took fell (share outside the latent bound, mean |z|), how many of its executed
//! actions were clamped to the action bounds, and its mean `log pi` over the window's update
//! rounds.
//!
//! Cumulative counters (the learner's `latents_out_of_bound`) are dominated by the warm-up for
//! the rest of a run; a window says what the arbitrator saw *then*. The agent feeds a
//! [`WindowLog`] from [`super::Agent::observe`] and [`super::Agent::update`]; the node writes the
//! finished windows to the run folder's `windows.csv`.

use serde::{Deserialize, Serialize};

/// Decisions per window.
pub const WINDOW: u64 = 5_000;

/// One finished window.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Window {
    /// Steps stored (the run's, a resumed checkpoint's included) at the window's last decision.
    pub end_step: u64,
    /// Decisions in the window.
    pub decisions: u64,
    /// The share of those that were warm-up decisions.
    pub warmup_share: f64,
    /// Per actor: the share of the decisions that chose it.
    pub chosen_share: Vec<f64>,
    /// Per actor: its mean `min(Q1, Q2)(s, z_l)` at the decisions (after the warm-up; NaN
    /// where none had a finite Q).
    pub mean_q: Vec<f64>,
    /// Mean over the decisions of the best actor's Q minus the second best's: what
    /// `softmax(Q / eta)` separates on (NaN with fewer than two actors or no finite Q).
    pub q_gap: f64,
    /// Per actor: the share of its reward-shared latents outside the latent bound (NaN for
    /// the prior-free actor, whose latent is the action, and for a window with none).
    pub shared_out_of_bound: Vec<f64>,
    /// Per actor: the mean Euclidean norm |z| of its reward-shared latents (NaN likewise).
    pub shared_abs_z: Vec<f64>,
    /// Per actor: the share of the actions it chose that were clamped to the action bounds
    /// (NaN where it was never chosen).
    pub clamped_share: Vec<f64>,
    /// Per actor: the mean over the window's update rounds of its batch's mean `log pi` (NaN
    /// without an update in the window).
    pub mean_log_pi: Vec<f64>,
}

/// Sums of the window in progress.
#[derive(Clone, Debug, Default)]
struct Sums {
    decisions: u64,
    warmup: u64,
    chosen: Vec<u64>,
    q: Vec<(f64, u64)>,
    gap: (f64, u64),
    shared: Vec<u64>,
    out_of_bound: Vec<u64>,
    abs_z: Vec<f64>,
    clamped: Vec<u64>,
    log_pi: Vec<(f64, u64)>,
}

impl Sums {
    fn new(actors: usize) -> Self {
        Self {
            chosen: vec![0; actors],
            q: vec![(0.0, 0); actors],
            shared: vec![0; actors],
            out_of_bound: vec![0; actors],
            abs_z: vec![0.0; actors],
            clamped: vec![0; actors],
            log_pi: vec![(0.0, 0); actors],
            ..Self::default()
        }
    }
}

/// What one stored step tells the window log.
#[derive(Clone, Copy, Debug)]
pub struct DecisionRecord<'a> {
    /// The acting actor.
    pub chosen: usize,
    /// Every actor's `min(Q1, Q2)` at the decision (may be empty or NaN in the warm-up).
    pub q_values: &'a [f64],
    /// A warm-up decision.
    pub warmup: bool,
    /// The executed action was clamped to the action bounds.
    pub clamped: bool,
}

/// The windows of a run: the one in progress and those finished since the last
/// [`WindowLog::take`].
#[derive(Clone, Debug)]
pub struct WindowLog {
    size: u64,
    sums: Sums,
    done: Vec<Window>,
}

fn ratio(num: f64, den: u64) -> f64 {
    if den == 0 { f64::NAN } else { num / den as f64 }
}

impl WindowLog {
    /// A log of `actors` actors with windows of `size` decisions (at least 1).
    pub fn new(actors: usize, size: u64) -> Self {
        Self {
            size: size.max(1),
            sums: Sums::new(actors),
            done: Vec::new(),
        }
    }

    fn actors(&self) -> usize {
        self.sums.chosen.len()
    }

    /// A reward-shared latent `z = T~(a; s)` stored for `actor`, and whether it fell outside
    /// the actor's latent bound.
    pub fn shared_latent(&mut self, actor: usize, z: &[f32], out_of_bound: bool) {
        if actor >= self.actors() {
            return;
        }
        let s = &mut self.sums;
        s.shared[actor] += 1;
        s.out_of_bound[actor] += u64::from(out_of_bound);
        s.abs_z[actor] += z
            .iter()
            .map(|&x| f64::from(x) * f64::from(x))
            .sum::<f64>()
            .sqrt();
    }

    /// One update round's per-actor mean `log pi` (`None` for an actor not updated).
    pub fn update_round(&mut self, log_pi: impl IntoIterator<Item = Option<f64>>) {
        for (slot, lp) in self.sums.log_pi.iter_mut().zip(log_pi) {
            if let Some(lp) = lp.filter(|x| x.is_finite()) {
                slot.0 += lp;
                slot.1 += 1;
            }
        }
    }

    /// One stored decision, after its shared latents; `end_step` is the steps stored with it.
    /// Closes the window when it is full.
    pub fn decision(&mut self, d: DecisionRecord<'_>, end_step: u64) {
        let n = self.actors();
        let s = &mut self.sums;
        s.decisions += 1;
        s.warmup += u64::from(d.warmup);
        if d.chosen < n {
            s.chosen[d.chosen] += 1;
            s.clamped[d.chosen] += u64::from(d.clamped);
        }
        if !d.warmup && d.q_values.len() == n {
            // Each actor's sum, and the best and second-best finite Q, in one pass.
            let (mut best, mut second) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
            for (slot, &q) in s.q.iter_mut().zip(d.q_values) {
                if q.is_finite() {
                    slot.0 += q;
                    slot.1 += 1;
                    if q > best {
                        (best, second) = (q, best);
                    } else if q > second {
                        second = q;
                    }
                }
            }
            if second.is_finite() {
                s.gap.0 += best - second;
                s.gap.1 += 1;
            }
        }
        if s.decisions >= self.size {
            self.close(end_step);
        }
    }

    fn close(&mut self, end_step: u64) {
        let n = self.actors();
        let s = std::mem::replace(&mut self.sums, Sums::new(n));
        let per = |f: &dyn Fn(usize) -> f64| (0..n).map(f).collect::<Vec<f64>>();
        self.done.push(Window {
            end_step,
            decisions: s.decisions,
            warmup_share: ratio(s.warmup as f64, s.decisions),
            chosen_share: per(&|i| ratio(s.chosen[i] as f64, s.decisions)),
            mean_q: per(&|i| ratio(s.q[i].0, s.q[i].1)),
            q_gap: ratio(s.gap.0, s.gap.1),
            shared_out_of_bound: per(&|i| ratio(s.out_of_bound[i] as f64, s.shared[i])),
            shared_abs_z: per(&|i| ratio(s.abs_z[i], s.shared[i])),
            clamped_share: per(&|i| ratio(s.clamped[i] as f64, s.chosen[i])),
            mean_log_pi: per(&|i| ratio(s.log_pi[i].0, s.log_pi[i].1)),
        });
    }

    /// The windows finished since the last call, oldest first.
    pub fn take(&mut self) -> Vec<Window> {
        std::mem::take(&mut self.done)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(chosen: usize, q: &[f64], warmup: bool, clamped: bool) -> DecisionRecord<'_> {
        DecisionRecord {
            chosen,
            q_values: q,
            warmup,
            clamped,
        }
    }

    #[test]
    fn a_window_closes_after_its_size_and_averages_what_it_saw() {
        let mut log = WindowLog::new(2, 4);
        // Two warm-up decisions (no Q), then two with Q; actor 1 gets two shared latents.
        log.shared_latent(1, &[3.0, 4.0], true); // |z| 5, out of bound
        log.decision(record(0, &[], true, false), 1);
        log.shared_latent(1, &[0.3, 0.4], false); // |z| 0.5, inside
        log.decision(record(0, &[f64::NAN, f64::NAN], true, true), 2);
        log.update_round([Some(-1.0), Some(-2.0)]);
        log.decision(record(1, &[-1.0, -3.0], false, true), 3);
        log.update_round([Some(-3.0), None]);
        assert!(log.take().is_empty(), "the window is not full yet");
        log.decision(record(0, &[-2.0, 1.0], false, false), 4);
        let w = log.take();
        assert_eq!(w.len(), 1);
        let w = &w[0];
        assert_eq!((w.end_step, w.decisions), (4, 4));
        assert_eq!(w.warmup_share, 0.5);
        assert_eq!(w.chosen_share, vec![0.75, 0.25]);
        // Q only from the two decisions after the warm-up.
        assert_eq!(w.mean_q, vec![-1.5, -1.0]);
        // Gaps: (-1) - (-3) = 2 and 1 - (-2) = 3.
        assert_eq!(w.q_gap, 2.5);
        assert!(w.shared_out_of_bound[0].is_nan() && w.shared_abs_z[0].is_nan());
        assert_eq!(w.shared_out_of_bound[1], 0.5);
        assert!((w.shared_abs_z[1] - 2.75).abs() < 1e-6);
        // Actor 0 chose three actions, one clamped; actor 1 one, clamped.
        assert!((w.clamped_share[0] - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(w.clamped_share[1], 1.0);
        assert_eq!(w.mean_log_pi, vec![-2.0, -2.0]);
    }

    #[test]
    fn the_next_window_starts_empty() {
        let mut log = WindowLog::new(1, 2);
        log.update_round([Some(-1.0)]);
        for step in 1..=4 {
            log.decision(record(0, &[1.0], false, false), step);
        }
        let w = log.take();
        assert_eq!(w.iter().map(|w| w.end_step).collect::<Vec<_>>(), vec![2, 4]);
        assert_eq!(w[0].mean_log_pi, vec![-1.0]);
        assert!(
            w[1].mean_log_pi[0].is_nan(),
            "no update in the second window"
        );
        // One actor: no gap to measure.
        assert!(w[0].q_gap.is_nan());
        assert!(log.take().is_empty());
    }
}
