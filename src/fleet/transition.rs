//! A step as `apc_rl/msg/Transition` ([`crate::msgs::Transition`]) and back: the executed step
//! ([`crate::replay::Transition`]) and the decision behind it ([`crate::apc::Decision`]),
//! which the learner stores exactly as a local learner would.

use crate::apc::Decision;
use crate::msgs::{Header, Transition as Msg};
use crate::replay::Transition;

/// The message of `robot_id`'s step `seq` (for no learner in particular until its
/// `learner_id` is set) (`first_seq`: its run's first; `oldest_seq`: the
/// oldest it still holds).
#[allow(clippy::too_many_arguments)]
pub fn to_msg(
    header: Header,
    robot_id: &str,
    seq: u64,
    first_seq: u64,
    oldest_seq: u64,
    spec_hash: &str,
    t: &Transition,
    d: &Decision,
) -> Msg {
    Msg {
        header,
        robot_id: robot_id.to_string(),
        learner_id: String::new(),
        seq,
        first_seq,
        oldest_seq,
        spec_hash: spec_hash.to_string(),
        obs: t.obs.clone(),
        action: t.action.clone(),
        reward: t.reward,
        next_obs: t.next_obs.clone(),
        terminated: t.terminated,
        truncated: t.truncated,
        chosen: d.chosen as u32,
        latent: d.latent.clone(),
        blended: d.blended,
        probabilities: d.probabilities.clone(),
        q_values: d.q_values.clone(),
        warmup: d.warmup,
        action_clamped: d.action_clamped,
    }
}

/// The step and decision a message carries.
pub fn from_msg(m: Msg) -> (Transition, Decision) {
    (
        Transition {
            obs: m.obs,
            action: m.action,
            reward: m.reward,
            next_obs: m.next_obs,
            terminated: m.terminated,
            truncated: m.truncated,
        },
        Decision {
            chosen: m.chosen as usize,
            probabilities: m.probabilities,
            q_values: m.q_values,
            latent: m.latent,
            warmup: m.warmup,
            action_clamped: m.action_clamped,
            blended: m.blended,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_survives_the_message_and_its_cdr_bytes() {
        let t = Transition {
            obs: vec![0.1, -0.2],
            action: vec![0.5],
            reward: -1.5,
            next_obs: vec![0.2, -0.1],
            terminated: false,
            truncated: true,
        };
        let d = Decision {
            chosen: 1,
            probabilities: vec![0.25, 0.75],
            q_values: vec![-3.0, -2.0],
            latent: vec![0.4],
            warmup: false,
            action_clamped: true,
            blended: false,
        };
        let m = to_msg(Header::default(), "r1", 7, 2, 3, "abc", &t, &d);
        let bytes = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&m).unwrap();
        let (back, _): (Msg, _) =
            cdr_encoding::from_bytes::<_, byteorder::LittleEndian>(&bytes).unwrap();
        assert_eq!(
            (back.robot_id.as_str(), back.seq, back.oldest_seq),
            ("r1", 7, 3)
        );
        assert_eq!(from_msg(back), (t, d));
    }
}
