//! The node's own control latency: from a complete observation to its command handed to DDS,
//! split into its four parts (the control loop's way to the act request, the request's wait for
//! the learner thread, the act itself, and the reply's way back to the command), so that a slow
//! answer can be told apart from a slow transport (the bridge measures the whole round trip on
//! its clock) and a slow hand-off from a slow act.
//!
//! Recorded in HDR histograms (the `hdrhistogram` crate: fixed memory, 3 significant digits,
//! microseconds up to a minute), so a node that runs for days keeps the same footprint.

use hdrhistogram::Histogram;
use std::time::Duration;

/// Percentiles of one latency, microseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatencyReport {
    /// Samples recorded.
    pub count: u64,
    /// Median.
    pub p50_us: u64,
    /// 99th percentile.
    pub p99_us: u64,
    /// Largest.
    pub max_us: u64,
}

impl std::fmt::Display for LatencyReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "median {:.2} ms, p99 {:.2} ms, max {:.2} ms ({} steps)",
            self.p50_us as f64 / 1e3,
            self.p99_us as f64 / 1e3,
            self.max_us as f64 / 1e3,
            self.count
        )
    }
}

/// One latency's histogram (`None` only if hdrhistogram refused the bounds below, which a test
/// rules out: the latency is then not measured, and the control path never panics for it).
#[derive(Clone, Debug)]
pub struct Latency(Option<Histogram<u64>>);

impl Default for Latency {
    fn default() -> Self {
        // 1 us .. 60 s at 3 significant digits: a few tens of kB.
        Self(Histogram::new_with_bounds(1, 60_000_000, 3).ok())
    }
}

impl Latency {
    /// Records one sample (longer than a minute is recorded as a minute).
    pub fn record(&mut self, d: Duration) {
        let us = u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        if let Some(h) = &mut self.0 {
            h.saturating_record(us.max(1));
        }
    }

    /// Samples longer than `d` (to the histogram's 3 significant digits: a sample within 0.1 %
    /// above `d` may count as equal to it).
    pub fn count_above(&self, d: Duration) -> u64 {
        let us = u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        match &self.0 {
            Some(h) if h.max() > us => {
                let first = h.highest_equivalent(us).saturating_add(1);
                h.count_between(first, h.max())
            }
            _ => 0,
        }
    }

    /// Forgets every sample.
    pub fn reset(&mut self) {
        if let Some(h) = &mut self.0 {
            h.reset();
        }
    }

    /// The percentiles so far; `None` before the first sample.
    pub fn report(&self) -> Option<LatencyReport> {
        let h = self.0.as_ref()?;
        (!h.is_empty()).then(|| LatencyReport {
            count: h.len(),
            p50_us: h.value_at_quantile(0.5),
            p99_us: h.value_at_quantile(0.99),
            max_us: h.max(),
        })
    }
}

/// The node's latencies in one run: lock-step's observation -> command in its four parts, and
/// free-running's control tick -> command (there commands follow the control clock, not
/// observations).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatencySummary {
    /// Observation complete (its last topic received) -> command published.
    pub total: Option<LatencyReport>,
    /// Of which: the observation built and the act request sent to the learner thread.
    #[serde(default)]
    pub request: Option<LatencyReport>,
    /// Of which: the act request waiting for the learner thread (its wake-up, an update round
    /// still running).
    pub learner_wait: Option<LatencyReport>,
    /// Of which: the act itself (selector, actors, flows).
    pub act: Option<LatencyReport>,
    /// Of which: the act's reply back on the control loop and the command handed to DDS.
    #[serde(default)]
    pub reply: Option<LatencyReport>,
    /// Free-running: a control tick's act on the control loop's thread (with the learner's
    /// newest policy snapshot) through its command handed to DDS.
    #[serde(default)]
    pub tick: Option<LatencyReport>,
}

/// The histograms behind a [`LatencySummary`].
#[derive(Clone, Debug, Default)]
pub struct Latencies {
    /// See [`LatencySummary::total`].
    pub total: Latency,
    /// See [`LatencySummary::request`].
    pub request: Latency,
    /// See [`LatencySummary::learner_wait`].
    pub learner_wait: Latency,
    /// See [`LatencySummary::act`].
    pub act: Latency,
    /// See [`LatencySummary::reply`].
    pub reply: Latency,
    /// See [`LatencySummary::tick`].
    pub tick: Latency,
}

impl Latencies {
    /// The percentiles so far.
    pub fn summary(&self) -> LatencySummary {
        LatencySummary {
            total: self.total.report(),
            request: self.request.report(),
            learner_wait: self.learner_wait.report(),
            act: self.act.report(),
            reply: self.reply.report(),
            tick: self.tick.report(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_known_samples() {
        let mut l = Latency::default();
        assert!(l.0.is_some(), "hdrhistogram takes the bounds");
        assert_eq!(l.report(), None);
        // 1..=1000 us: median 500, p99 990, max 1000 (3 significant digits are exact here).
        for us in 1..=1000u64 {
            l.record(Duration::from_micros(us));
        }
        let r = l.report().unwrap();
        assert_eq!(r.count, 1000);
        assert_eq!(r.p50_us, 500);
        assert_eq!(r.p99_us, 990);
        assert_eq!(r.max_us, 1000);
    }

    #[test]
    fn one_slow_sample_in_a_hundred_sets_the_p99_but_not_the_median() {
        let mut l = Latency::default();
        for i in 0..200 {
            let us = if i % 100 == 0 { 8_000 } else { 900 };
            l.record(Duration::from_micros(us));
        }
        let r = l.report().unwrap();
        assert_eq!(r.p50_us, 900);
        assert_eq!(r.p99_us, 900);
        assert!((7_990..=8_010).contains(&r.max_us), "{r:?}");
        l.record(Duration::from_micros(8_000));
        l.record(Duration::from_micros(8_000));
        let r = l.report().unwrap();
        assert!(
            r.p99_us >= 7_990,
            "3 of 202 slow: the p99 is the slow value, {r:?}"
        );
        assert_eq!(r.p50_us, 900);
    }

    #[test]
    fn samples_above_a_bound_are_counted_and_a_reset_forgets_them() {
        let mut l = Latency::default();
        for ms in [10, 20, 99, 100, 101, 150, 3000] {
            l.record(Duration::from_millis(ms));
        }
        assert_eq!(l.count_above(Duration::from_millis(100)), 3);
        assert_eq!(l.count_above(Duration::from_secs(5)), 0);
        assert_eq!(l.count_above(Duration::ZERO), 7);
        l.reset();
        assert_eq!((l.report(), l.count_above(Duration::ZERO)), (None, 0));
    }

    #[test]
    fn out_of_range_samples_are_clamped_not_lost() {
        let mut l = Latency::default();
        l.record(Duration::ZERO);
        l.record(Duration::from_secs(3600));
        let r = l.report().unwrap();
        assert_eq!(r.count, 2);
        assert_eq!(r.p50_us, 1);
        assert!(r.max_us >= 59_000_000);
    }
}
