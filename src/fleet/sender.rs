//! The robot's side of its steps' delivery, without DDS: each step numbered into the
//! [`Outbox`] and named for its learner, what the learner's heartbeat says it has of this robot,
//! and the steps to send again. The robot's worker (`ros::fleet::robot`) and `apc bench
//! learner`'s stand-in robots send what it gives them.

use super::outbox::Outbox;
use super::transition::to_msg;
use crate::apc::Decision;
use crate::msgs::{Header, LearnerStatus, Transition as Msg};
use crate::replay::Transition;
use std::time::{Duration, Instant};

/// One robot's steps on their way to one learner.
pub struct Sender {
    outbox: Outbox<Msg>,
    capacity: usize,
    robot_id: String,
    learner_id: String,
    spec_hash: String,
    first_seq: u64,
    /// What the learner says it has, stored or in hand: steps after it are sent again.
    received: u64,
    /// The newest step the learner says it stored.
    stored: u64,
}

impl Sender {
    /// `robot_id`'s steps for `learner_id` (agent spec `spec_hash`), numbered from
    /// `first_seq`, at most `capacity` held, unconfirmed ones sent again after `resend_after`.
    pub fn new(
        robot_id: &str,
        learner_id: &str,
        spec_hash: &str,
        first_seq: u64,
        capacity: usize,
        resend_after: Duration,
    ) -> Self {
        Self {
            outbox: Outbox::new(capacity, resend_after, first_seq),
            capacity,
            robot_id: robot_id.to_string(),
            learner_id: learner_id.to_string(),
            spec_hash: spec_hash.to_string(),
            first_seq,
            received: 0,
            stored: 0,
        }
    }

    /// A new step, numbered and held (sent `now`): its message, to send.
    pub fn step(&mut self, header: Header, t: &Transition, d: &Decision, now: Instant) -> Msg {
        // the oldest held once this one is in (a full outbox drops one first)
        let oldest = if self.outbox.len() == self.capacity {
            self.outbox.oldest_seq() + 1
        } else {
            self.outbox.oldest_seq()
        };
        let (robot, spec, learner, first) = (
            &self.robot_id,
            &self.spec_hash,
            &self.learner_id,
            self.first_seq,
        );
        self.outbox.push(
            |seq| {
                let mut m = to_msg(header, robot, seq, first, oldest.min(seq), spec, t, d);
                m.learner_id = learner.clone();
                m
            },
            now,
        )
    }

    /// Takes what heartbeat `s` (of this robot's learner and spec: the caller checks) says
    /// of this robot: steps it stored or holds are not sent again, those its checkpoint holds
    /// leave the outbox.
    pub fn heard(&mut self, s: &LearnerStatus) {
        let at = |v: &[u64], i: usize| v.get(i).copied().unwrap_or(0);
        let (stored, saved, taken) = s
            .robot_ids
            .iter()
            .position(|id| *id == self.robot_id)
            .map_or((0, 0, 0), |i| {
                (
                    at(&s.stored_seq, i),
                    at(&s.saved_seq, i),
                    at(&s.taken_seq, i),
                )
            });
        self.received = stored.max(taken);
        self.stored = stored;
        self.outbox.confirm(saved);
    }

    /// The steps the learner lacks that waited long enough, at most `window`, in order, each
    /// naming the oldest step still held.
    pub fn resends(&mut self, now: Instant, window: usize) -> Vec<Msg> {
        let oldest = self.outbox.oldest_seq();
        self.outbox
            .due(now, self.received, window)
            .into_iter()
            .map(|(_, mut m)| {
                m.oldest_seq = oldest;
                m
            })
            .collect()
    }

    /// What the learner says it has of this robot (stored or in hand).
    pub fn received(&self) -> u64 {
        self.received
    }

    /// The newest step the learner says it stored.
    pub fn stored(&self) -> u64 {
        self.stored
    }

    /// The newest step's number (its first minus one before any).
    pub fn last_seq(&self) -> u64 {
        self.outbox.last_seq()
    }

    /// The outbox: steps held, dropped and sent again.
    pub fn outbox(&self) -> &Outbox<Msg> {
        &self.outbox
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step() -> (Transition, Decision) {
        let t = Transition {
            obs: vec![0.0; 2],
            action: vec![0.5],
            reward: -1.0,
            next_obs: vec![0.1; 2],
            terminated: false,
            truncated: false,
        };
        let d = Decision {
            chosen: 0,
            probabilities: vec![1.0],
            q_values: vec![0.0],
            latent: vec![0.5],
            warmup: false,
            action_clamped: false,
            blended: false,
        };
        (t, d)
    }

    fn status(stored: u64, saved: u64, taken: u64) -> LearnerStatus {
        LearnerStatus {
            robot_ids: vec!["/other".into(), "/r1".into()],
            stored_seq: vec![99, stored],
            saved_seq: vec![99, saved],
            taken_seq: vec![99, taken],
            ..LearnerStatus::default()
        }
    }

    #[test]
    fn steps_are_numbered_for_their_learner_and_sent_again_until_the_learner_has_them() {
        let t0 = Instant::now();
        let later = |ms| t0 + Duration::from_millis(ms);
        let (t, d) = step();
        let mut s = Sender::new("/r1", "learner", "spec", 10, 2, Duration::from_millis(100));
        let m = s.step(Header::default(), &t, &d, t0);
        assert_eq!((m.seq, m.first_seq, m.oldest_seq), (10, 10, 10));
        assert_eq!(
            (m.robot_id.as_str(), m.learner_id.as_str()),
            ("/r1", "learner")
        );
        assert_eq!(m.spec_hash, "spec");
        s.step(Header::default(), &t, &d, later(10));
        // Full: the third drops the first, and names the second as the oldest held.
        let m = s.step(Header::default(), &t, &d, later(20));
        assert_eq!((m.seq, m.oldest_seq), (12, 11));
        assert_eq!((s.outbox().len(), s.outbox().dropped), (2, 1));
        // Nothing heard yet: both held steps go again once they waited, oldest named.
        let again: Vec<(u64, u64)> = s
            .resends(later(200), 10)
            .iter()
            .map(|m| (m.seq, m.oldest_seq))
            .collect();
        assert_eq!(again, [(11, 11), (12, 11)]);
        // The learner holds 11 (another robot's counts are not ours): only 12 goes again.
        s.heard(&status(11, 0, 11));
        assert_eq!((s.received(), s.stored()), (11, 11));
        let again: Vec<u64> = s.resends(later(400), 10).iter().map(|m| m.seq).collect();
        assert_eq!(again, [12]);
        // Its checkpoint holds 12: nothing is held any more.
        s.heard(&status(12, 12, 12));
        assert!(s.outbox().is_empty() && s.resends(later(900), 10).is_empty());
        assert_eq!(s.last_seq(), 12);
    }
}
