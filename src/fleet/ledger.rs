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
    /// Whether step `seq` of `robot` is to be stored; counts it. A robot numbers its steps 1,
    /// 2, ... and sends them in order, so one at or below the highest stored is a duplicate.
    pub fn admit(&mut self, robot: &str, seq: u64) -> Admit {
        let r = self.robots.entry(robot.to_string()).or_default();
        r.received += 1;
        if seq <= r.stored_seq {
            r.duplicates += 1;
            return Admit::Duplicate;
        }
        r.missing += seq - r.stored_seq - 1;
        Admit::Store
    }

    /// Step `seq` of `robot` was stored (after [`Ledger::admit`] said so and the agent took it).
    pub fn stored(&mut self, robot: &str, seq: u64) {
        let r = self.robots.entry(robot.to_string()).or_default();
        r.stored += 1;
        r.stored_seq = r.stored_seq.max(seq);
    }

    /// A checkpoint now holds every step stored so far.
    pub fn saved(&mut self) {
        self.robots.values_mut().for_each(|r| r.saved_seq = r.stored_seq);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_step_is_stored_once_and_gaps_and_repeats_are_counted() {
        let mut l = Ledger::default();
        for seq in [1, 2, 3] {
            assert_eq!(l.admit("a", seq), Admit::Store);
            l.stored("a", seq);
        }
        // Sent again after a lost link: 2 and 3 are stored already, 4 is new.
        for (seq, want) in [(2, Admit::Duplicate), (3, Admit::Duplicate), (4, Admit::Store)] {
            assert_eq!(l.admit("a", seq), want);
            if want == Admit::Store {
                l.stored("a", seq);
            }
        }
        // The robot dropped 5 and 6 from its full buffer.
        assert_eq!(l.admit("a", 7), Admit::Store);
        l.stored("a", 7);
        // Another robot counts on its own.
        assert_eq!(l.admit("b", 1), Admit::Store);
        let a = &l.robots["a"];
        assert_eq!(
            (a.received, a.stored, a.duplicates, a.missing, a.stored_seq),
            (7, 5, 2, 2, 7)
        );
        assert_eq!(
            l.acks(),
            (vec!["a".to_string(), "b".into()], vec![7, 0], vec![0, 0])
        );
        l.saved();
        assert_eq!(l.acks().2, vec![7, 0]);
        // Saved and restored with the checkpoint, it still knows what it stored.
        let mut back: Ledger = serde_json::from_str(&serde_json::to_string(&l).unwrap()).unwrap();
        assert_eq!(back.admit("a", 7), Admit::Duplicate);
    }
}
