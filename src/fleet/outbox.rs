//! The robot's outbox: every step it sent to the learner, kept until a LearnerStatus says the
//! learner's newest checkpoint holds it, at most `node.remote.buffer` of them (the oldest
//! dropped, and counted, when the learner stays away longer than that). A step the learner
//! says it has not received, sent `resend_after` ago or longer, is sent again, in order: after
//! a learner restart (which received only what its checkpoint held), or samples lost on a cut
//! link. The learner's ledger drops what it stored before.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// A step waiting for the learner.
struct Held<T> {
    seq: u64,
    item: T,
    sent: Instant,
}

/// Steps sent and not yet confirmed.
pub struct Outbox<T> {
    held: VecDeque<Held<T>>,
    capacity: usize,
    resend_after: Duration,
    next_seq: u64,
    /// Steps dropped unconfirmed because the outbox was full.
    pub dropped: u64,
    /// Steps sent again.
    pub resent: u64,
}

impl<T: Clone> Outbox<T> {
    /// An empty outbox of `capacity` steps (at least 1) whose first step is number `first`
    /// (at least 1).
    pub fn new(capacity: usize, resend_after: Duration, first: u64) -> Self {
        Self {
            held: VecDeque::new(),
            capacity: capacity.max(1),
            resend_after,
            next_seq: first.max(1),
            dropped: 0,
            resent: 0,
        }
    }

    /// Numbers a new step, made by `make` from its sequence number, and keeps it (sent
    /// `now`); a copy of it, to send.
    pub fn push(&mut self, make: impl FnOnce(u64) -> T, now: Instant) -> T {
        let seq = self.next_seq;
        self.next_seq += 1;
        let item = make(seq);
        if self.held.len() == self.capacity {
            self.held.pop_front();
            self.dropped += 1;
        }
        self.held.push_back(Held {
            seq,
            item: item.clone(),
            sent: now,
        });
        item
    }

    /// The learner's checkpoint holds every step up to `seq`.
    pub fn confirm(&mut self, seq: u64) {
        while self.held.front().is_some_and(|h| h.seq <= seq) {
            self.held.pop_front();
        }
    }

    /// The steps after `received` (the highest the learner says it stored), at most `window`
    /// of them, last sent `resend_after` ago or longer, oldest first, with their numbers; they
    /// count as sent again `now`. The window keeps a burst within what the learner's reader
    /// holds; the next steps go once `received` moves past these.
    pub fn due(&mut self, now: Instant, received: u64, window: usize) -> Vec<(u64, T)> {
        let mut out = Vec::new();
        for h in self
            .held
            .iter_mut()
            .filter(|h| h.seq > received)
            .take(window)
        {
            if now.saturating_duration_since(h.sent) >= self.resend_after {
                h.sent = now;
                out.push((h.seq, h.item.clone()));
            }
        }
        self.resent += out.len() as u64;
        out
    }

    /// The number of the oldest step held (the next one's when none is).
    pub fn oldest_seq(&self) -> u64 {
        self.held.front().map_or(self.next_seq, |h| h.seq)
    }

    /// The number of the newest step (0 before the first).
    pub fn last_seq(&self) -> u64 {
        self.next_seq - 1
    }

    /// Steps held.
    pub fn len(&self) -> usize {
        self.held.len()
    }

    /// No step is held.
    pub fn is_empty(&self) -> bool {
        self.held.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unconfirmed_steps_are_sent_again_in_order_and_a_full_outbox_drops_the_oldest() {
        let t0 = Instant::now();
        let later = |ms| t0 + Duration::from_millis(ms);
        let mut o = Outbox::new(3, Duration::from_millis(100), 1);
        assert_eq!(o.push(|s| (s, 'a'), t0), (1, 'a'));
        assert_eq!(o.push(|s| (s, 'b'), later(50)), (2, 'b'));
        assert!(o.due(later(60), 0, 10).is_empty(), "sent just now");
        assert_eq!(
            o.due(later(120), 0, 10),
            vec![(1, (1, 'a'))],
            "only a waited 100 ms"
        );
        assert!(
            o.due(later(400), 2, 10).is_empty(),
            "received, not yet saved: kept, not sent"
        );
        o.confirm(1);
        assert_eq!(o.due(later(600), 1, 10), vec![(2, (2, 'b'))]);
        // The learner is gone: the outbox fills and drops the oldest.
        for (c, ms) in [('c', 200), ('d', 210), ('e', 220)] {
            o.push(|s| (s, c), later(ms));
        }
        assert_eq!((o.len(), o.dropped), (3, 1));
        // It comes back from a checkpoint that holds 2: c, d, e go again, in order.
        o.confirm(2);
        let again: Vec<u64> = o
            .due(later(800), 2, 2)
            .into_iter()
            .map(|(s, _)| s)
            .collect();
        assert_eq!(again, [3, 4], "a window of two");
        assert_eq!(o.due(later(801), 4, 2)[0].0, 5, "then the next");
        assert_eq!(o.resent, 5);
        assert_eq!(o.oldest_seq(), 3);
        o.confirm(5);
        assert!(o.is_empty());
        assert_eq!((o.oldest_seq(), o.last_seq()), (6, 5));
    }
}
