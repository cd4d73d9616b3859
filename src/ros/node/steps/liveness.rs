//! One environment's timing state, pure: the caller passes in the clock's readings. It owns when
//! the environment last spoke, whether its inputs have gone stale, the lock-step observation
//! waiting for its action, and an observation waiting for a latched input (the track). The
//! lock-step watchdog, the free-running tick and the learner's replies ask it what a reading
//! means; the tests below drive every transition with made-up instants.

use super::Parts;
use std::time::{Duration, Instant};

/// A lock-step observation sent to the learner and not answered yet.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Awaiting {
    stamp: i64,
    /// When the observation was complete (its last topic received).
    complete_at: Option<Instant>,
}

/// What a free-running tick with inputs older than the watchdog means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(in crate::ros::node) enum TickStale {
    /// The environment never spoke: no command yet.
    Unheard,
    /// The inputs have just gone stale: say so once, and the zero command.
    Newly,
    /// Still stale: the zero command.
    Still,
}

/// One environment's timing state.
#[derive(Debug, Default)]
pub(in crate::ros::node) struct Liveness {
    last_heard: Option<Instant>,
    stale: bool,
    awaiting: Option<Awaiting>,
    deferred: Option<(i64, Parts)>,
}

impl Liveness {
    /// A message arrived at `at`; `true` when it ends a stale spell (the inputs resumed).
    pub fn heard(&mut self, at: Instant) -> bool {
        self.last_heard = Some(at);
        std::mem::take(&mut self.stale)
    }

    /// Lock-step: observation `stamp`, complete at `complete_at`, waits for its action.
    pub fn await_action(&mut self, stamp: i64, complete_at: Option<Instant>) {
        self.awaiting = Some(Awaiting { stamp, complete_at });
    }

    /// Lock-step: the learner's action for `stamp` came at `now`. `Some(complete_at)` when it
    /// answers the observation awaited (which is then answered, and counts as the environment
    /// speaking: the watchdog measures silence from the command); `None` for any other stamp (a
    /// reply to an observation already answered with zero), which is to be dropped.
    pub fn acted(&mut self, stamp: i64, now: Instant) -> Option<Option<Instant>> {
        match self.awaiting {
            Some(a) if a.stamp == stamp => {
                self.awaiting = None;
                self.last_heard = Some(now);
                Some(a.complete_at)
            }
            _ => None,
        }
    }

    /// The observation awaiting its action is answered another way (the zero command: a
    /// deactivation, a fault): its stamp, and no action for it will be published.
    pub fn cancel_awaiting(&mut self) -> Option<i64> {
        self.awaiting.take().map(|a| a.stamp)
    }

    /// Lock-step: observation `stamp` is complete but a latched input it needs has not come.
    pub fn defer(&mut self, stamp: i64, parts: Parts) {
        self.deferred = Some((stamp, parts));
    }

    /// The observation that waited for a latched input, once it has come.
    pub fn take_deferred(&mut self) -> Option<(i64, Parts)> {
        self.deferred.take()
    }

    /// Lock-step watchdog at `now`: the silence, when an environment that had spoken, with no
    /// action outstanding (a slow update round is not the robot's silence) and not stale
    /// already, has been silent for `timeout` or more. It is stale from then on, until heard.
    pub fn lockstep_silent(&mut self, now: Instant, timeout: Duration) -> Option<Duration> {
        let last = self.last_heard?;
        let silence = now.saturating_duration_since(last);
        if self.stale || self.awaiting.is_some() || silence < timeout {
            return None;
        }
        self.stale = true;
        Some(silence)
    }

    /// Free-running: a tick found the newest inputs older than the watchdog.
    pub fn tick_stale(&mut self) -> TickStale {
        if self.last_heard.is_none() {
            TickStale::Unheard
        } else if std::mem::replace(&mut self.stale, true) {
            TickStale::Still
        } else {
            TickStale::Newly
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn the_lockstep_watchdog_fires_once_per_silence_and_never_before_the_first_message() {
        let t0 = Instant::now();
        let mut l = Liveness::default();
        // Never spoken: no zero command however long the wait (the simulator is starting).
        assert_eq!(l.lockstep_silent(t0 + 10_000 * MS, 100 * MS), None);
        assert!(!l.heard(t0));
        assert_eq!(l.lockstep_silent(t0 + 99 * MS, 100 * MS), None);
        assert_eq!(l.lockstep_silent(t0 + 150 * MS, 100 * MS), Some(150 * MS));
        // Stale: once, not on every watchdog tick.
        assert_eq!(l.lockstep_silent(t0 + 300 * MS, 100 * MS), None);
        // The next message ends the spell; the silence counts from it.
        assert!(l.heard(t0 + 400 * MS));
        assert!(!l.heard(t0 + 410 * MS));
        assert_eq!(l.lockstep_silent(t0 + 500 * MS, 100 * MS), None);
        assert_eq!(l.lockstep_silent(t0 + 510 * MS, 100 * MS), Some(100 * MS));
    }

    #[test]
    fn an_observation_awaiting_its_action_is_no_silence_and_its_reply_restarts_the_clock() {
        let t0 = Instant::now();
        let mut l = Liveness::default();
        l.heard(t0);
        l.await_action(7, Some(t0));
        // A 2 s update round before the act: the robot waits for the node, not the reverse.
        assert_eq!(l.lockstep_silent(t0 + 2000 * MS, 100 * MS), None);
        // A reply to another stamp is dropped and changes nothing.
        assert_eq!(l.acted(6, t0 + 2000 * MS), None);
        assert_eq!(l.acted(7, t0 + 2000 * MS), Some(Some(t0)));
        assert_eq!(l.acted(7, t0 + 2001 * MS), None, "answered once");
        assert_eq!(l.lockstep_silent(t0 + 2050 * MS, 100 * MS), None);
        assert_eq!(l.lockstep_silent(t0 + 2100 * MS, 100 * MS), Some(100 * MS));
    }

    #[test]
    fn a_cancelled_observation_takes_no_late_action() {
        let t0 = Instant::now();
        let mut l = Liveness::default();
        l.heard(t0);
        assert_eq!(l.cancel_awaiting(), None);
        l.await_action(3, None);
        assert_eq!(l.cancel_awaiting(), Some(3));
        assert_eq!(
            l.acted(3, t0 + MS),
            None,
            "the zero command answered it already"
        );
    }

    #[test]
    fn free_running_staleness_is_said_once_and_not_before_the_first_message() {
        let t0 = Instant::now();
        let mut l = Liveness::default();
        assert_eq!(l.tick_stale(), TickStale::Unheard);
        l.heard(t0);
        assert_eq!(l.tick_stale(), TickStale::Newly);
        assert_eq!(l.tick_stale(), TickStale::Still);
        assert!(l.heard(t0 + MS), "resumed");
        assert_eq!(l.tick_stale(), TickStale::Newly);
    }

    #[test]
    fn a_deferred_observation_is_taken_once() {
        let mut l = Liveness::default();
        assert!(l.take_deferred().is_none());
        l.defer(5, Parts::default());
        assert_eq!(l.take_deferred().map(|(s, _)| s), Some(5));
        assert!(l.take_deferred().is_none());
    }
}
