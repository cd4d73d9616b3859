//! The learner's ledger of every robot's steps: the highest sequence number stored per robot,
//! so that a step sent again (after a lost link, or to a learner resumed from a checkpoint)
//! is stored once, and the counts `apc learn --summary` reports. It is saved beside the
//! checkpoint (`robots.json`) and restored with it: a robot keeps each step until a checkpoint
//! holds it, so a learner killed between two checkpoints loses none.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What the learner does with a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Admit {
    /// Store it.
    Store,
    /// Already stored: drop it.
    Duplicate,
    /// Steps before it are missing and the robot still holds them: hold it until they come
    /// ([`Reorder`]); the robot sends them again.
    Early,
}

/// One robot's counts.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RobotCounts {
    /// The highest sequence number stored.
    pub stored_seq: u64,
    /// The highest sequence number in the newest checkpoint.
    pub saved_seq: u64,
    /// Steps received (stored or not).
    pub received: u64,
    /// Steps stored.
    pub stored: u64,
    /// Steps dropped because they were stored before.
    pub duplicates: u64,
    /// Steps that came before earlier ones (held until those came).
    pub early: u64,
    /// Sequence numbers skipped over (steps the robot dropped from its full buffer, or lost).
    pub missing: u64,
}

/// Every robot's counts, by robot id.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Ledger {
    /// By robot id.
    pub robots: BTreeMap<String, RobotCounts>,
}

impl Ledger {
    /// Whether step `seq` of `robot` is to be stored, `first` being its run's first number and
    /// `oldest` the oldest step the robot still holds; counts it. Steps are stored in their
    /// order: one at or below the highest stored is a duplicate; one after a gap waits for the
    /// gap's steps while the robot holds them (a reader that fell behind lost them; the robot
    /// sends them again), and is stored over the gap, counted missing, once the robot has
    /// dropped them. Numbers between the last run's and a new run's first were never used.
    pub fn admit(&mut self, robot: &str, seq: u64, first: u64, oldest: u64) -> Admit {
        let r = self.robots.entry(robot.to_string()).or_default();
        r.received += 1;
        if seq <= r.stored_seq {
            r.duplicates += 1;
            return Admit::Duplicate;
        }
        let next = (r.stored_seq + 1).max(first);
        if seq > next && oldest <= next {
            r.early += 1;
            return Admit::Early;
        }
        r.missing += seq - next;
        Admit::Store
    }

    /// Step `seq` of `robot` was stored (after [`Ledger::admit`] said so and the agent took it).
    pub fn stored(&mut self, robot: &str, seq: u64) {
        let r = self.robots.entry(robot.to_string()).or_default();
        r.stored += 1;
        r.stored_seq = r.stored_seq.max(seq);
    }

    /// Step `seq` of `robot` was admitted and the agent refused it: done with, not stored.
    pub fn refused(&mut self, robot: &str, seq: u64) {
        let r = self.robots.entry(robot.to_string()).or_default();
        r.stored_seq = r.stored_seq.max(seq);
    }

    /// A checkpoint now holds every step stored so far.
    pub fn saved(&mut self) {
        self.robots
            .values_mut()
            .for_each(|r| r.saved_seq = r.stored_seq);
    }

    /// Robot ids with their highest stored and highest checkpointed sequence numbers
    /// (LearnerStatus's three lists).
    pub fn acks(&self) -> (Vec<String>, Vec<u64>, Vec<u64>) {
        let mut out = (Vec::new(), Vec::new(), Vec::new());
        for (id, r) in &self.robots {
            out.0.push(id.clone());
            out.1.push(r.stored_seq);
            out.2.push(r.saved_seq);
        }
        out
    }
}

/// The learner's hold of each robot's steps that came before earlier ones, at most `limit`
/// per robot (beyond that an early step is dropped; the robot sends it again).
pub struct Reorder<T> {
    held: BTreeMap<String, BTreeMap<u64, T>>,
    limit: usize,
}

impl<T> Reorder<T> {
    /// Holds at most `limit` steps per robot.
    pub fn new(limit: usize) -> Self {
        Self {
            held: BTreeMap::new(),
            limit,
        }
    }

    /// Holds step `seq` of `robot`; `false` if the robot's hold is full.
    pub fn hold(&mut self, robot: &str, seq: u64, item: T) -> bool {
        let h = self.held.entry(robot.to_string()).or_default();
        if h.len() >= self.limit && !h.contains_key(&seq) {
            return false;
        }
        h.insert(seq, item);
        true
    }

    /// The held step of `robot` that comes right after `stored` (the highest stored), if any;
    /// older held steps (stored meanwhile) are forgotten.
    pub fn next(&mut self, robot: &str, stored: u64) -> Option<(u64, T)> {
        let h = self.held.get_mut(robot)?;
        while let Some(entry) = h.first_entry() {
            if *entry.key() <= stored {
                entry.remove();
                continue;
            }
            if *entry.key() == stored + 1 {
                return Some(entry.remove_entry());
            }
            return None;
        }
        None
    }

    /// The robots with steps held (each a gap waiting for lost steps).
    pub fn robots(&self) -> std::collections::BTreeSet<String> {
        self.held
            .iter()
            .filter(|(_, h)| !h.is_empty())
            .map(|(id, _)| id.clone())
            .collect()
    }

    /// Steps held, every robot's.
    pub fn len(&self) -> usize {
        self.held.values().map(BTreeMap::len).sum()
    }

    /// No step is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_step_is_stored_once_and_gaps_and_repeats_are_counted() {
        let mut l = Ledger::default();
        for seq in [1, 2, 3] {
            assert_eq!(l.admit("a", seq, 1, 1), Admit::Store);
            l.stored("a", seq);
        }
        // Sent again after a lost link: 2 and 3 are stored already, 4 is new.
        for (seq, want) in [
            (2, Admit::Duplicate),
            (3, Admit::Duplicate),
            (4, Admit::Store),
        ] {
            assert_eq!(l.admit("a", seq, 1, 2), want);
            if want == Admit::Store {
                l.stored("a", seq);
            }
        }
        // 5 and 6 were lost on the way while the robot holds them: 7 waits for them.
        assert_eq!(l.admit("a", 7, 1, 5), Admit::Early);
        // The robot then dropped 5 and 6 from its full buffer: 7 is stored over the gap.
        assert_eq!(l.admit("a", 7, 1, 7), Admit::Store);
        l.stored("a", 7);
        // Another robot counts on its own.
        assert_eq!(l.admit("b", 1, 1, 1), Admit::Store);
        let a = &l.robots["a"];
        assert_eq!(
            (
                a.received,
                a.stored,
                a.duplicates,
                a.early,
                a.missing,
                a.stored_seq
            ),
            (8, 5, 2, 1, 2, 7)
        );
        assert_eq!(
            l.acks(),
            (vec!["a".to_string(), "b".into()], vec![7, 0], vec![0, 0])
        );
        l.saved();
        assert_eq!(l.acks().2, vec![7, 0]);
        // The robot restarted: its new run numbers on from 1000; 8..999 were never used.
        assert_eq!(l.admit("a", 1000, 1000, 1000), Admit::Store);
        l.stored("a", 1000);
        assert_eq!(l.robots["a"].missing, 2, "still only the two it dropped");
        // Early steps wait in order until the gap fills; a full hold refuses more.
        let mut r = Reorder::new(2);
        assert!(r.hold("a", 10, 'x') && r.hold("a", 9, 'y') && !r.hold("a", 11, 'z'));
        assert_eq!(r.next("a", 7), None, "8 has not come");
        assert_eq!(r.next("a", 8), Some((9, 'y')));
        assert_eq!(r.next("a", 9), Some((10, 'x')));
        assert!(r.is_empty() && r.next("b", 0).is_none());
        // Saved and restored with the checkpoint, it still knows what it stored.
        let mut back: Ledger = serde_json::from_str(&serde_json::to_string(&l).unwrap()).unwrap();
        assert_eq!(back.admit("a", 7, 1, 1), Admit::Duplicate);
    }
}
