//! The step machine and the assembler without DDS: every transition a step closes, every
//! episode it ends and every answer, in both modes.

use super::*;
use crate::msgs::{Header, Odometry, Time};

fn decision(chosen: usize) -> Decision {
    Decision {
        chosen,
        probabilities: vec![0.5, 0.5],
        q_values: vec![1.0, 2.0],
        latent: vec![0.0],
        warmup: false,
        action_clamped: false,
        blended: false,
    }
}

fn fb(step: u32, reward: f64, terminated: bool, truncated: bool) -> StepFeedback {
    StepFeedback {
        header: Header {
            stamp: Time::from_nanos(i64::from(step) * 1000),
            frame_id: String::new(),
        },
        reward,
        terminated,
        truncated,
        success: terminated,
        episode: 0,
        step,
    }
}

fn bad_obs() -> Result<Vec<f32>, FeatureError> {
    Err(FeatureError::NonFinite {
        topic: "/odom".into(),
        field: "pose.pose.position.x".into(),
        value: f64::NAN,
    })
}

/// Acts on whatever the machine asks to act on with action `[k]` by actor `k % 2`.
fn act(s: &mut Steps, out: &StepOut, k: usize) {
    if let Answer::Act(obs) = &out.answer {
        s.chose(k % 2);
        s.acted(obs.clone(), vec![k as f32], decision(k % 2));
    }
}

#[test]
fn a_lockstep_episode_stores_each_step_once_and_ends_with_its_return() {
    let mut s = Steps::new(2);
    let out = s.lockstep(&fb(0, 0.0, false, false), Ok(vec![0.0]), "/apc/step");
    assert_eq!(out.answer, Answer::Act(vec![0.0]));
    assert!(out.store.is_none() && out.ended.is_none() && out.rejected.is_none());
    act(&mut s, &out, 0);
    let out = s.lockstep(&fb(1, -1.0, false, false), Ok(vec![1.0]), "/apc/step");
    let (t, d) = out.store.clone().expect("step 1 closes step 0");
    assert_eq!(
        t,
        Transition {
            obs: vec![0.0],
            action: vec![0.0],
            reward: -1.0,
            next_obs: vec![1.0],
            terminated: false,
            truncated: false,
        }
    );
    assert_eq!(d.chosen, 0);
    assert_eq!(out.answer, Answer::Act(vec![1.0]));
    act(&mut s, &out, 1);
    assert_eq!(s.episode_len(), 1);
    // The time limit: stored as truncated (bootstrapped), the episode ends, nothing answers it.
    let out = s.lockstep(&fb(2, -0.5, false, true), Ok(vec![2.0]), "/apc/step");
    let (t, d) = out.store.clone().expect("the last step is stored");
    assert!(t.truncated && !t.terminated && t.next_obs == vec![2.0] && t.action == vec![1.0]);
    assert_eq!(d.chosen, 1);
    assert_eq!(out.answer, Answer::Nothing);
    let end = out.ended.expect("the episode ended");
    assert_eq!(end.episode_return, -1.5);
    assert_eq!(end.length, 2);
    assert_eq!(end.chosen, vec![1, 1]);
    assert_eq!(s.episode(), 1);
    // The next episode's reset observation closes nothing.
    let out = s.lockstep(&fb(0, 0.0, false, false), Ok(vec![9.0]), "/apc/step");
    assert!(out.store.is_none());
    assert_eq!(out.answer, Answer::Act(vec![9.0]));
}

#[test]
fn a_reset_in_lockstep_drops_the_step_pending_from_the_episode_before() {
    let mut s = Steps::new(1);
    let out = s.lockstep(&fb(0, 0.0, false, false), Ok(vec![0.0]), "/apc/step");
    act(&mut s, &out, 0);
    let out = s.lockstep(&fb(1, 1.0, false, false), Ok(vec![1.0]), "/apc/step");
    act(&mut s, &out, 0);
    // The simulator reset without a terminal step (restarted): no transition across it.
    let out = s.lockstep(&fb(0, 0.0, false, false), Ok(vec![5.0]), "/apc/step");
    assert!(out.store.is_none() && out.ended.is_none());
    assert_eq!(s.episode_len(), 0);
}

#[test]
fn a_terminal_lockstep_step_is_stored_as_terminated() {
    let mut s = Steps::new(1);
    let out = s.lockstep(&fb(0, 0.0, false, false), Ok(vec![0.0]), "/apc/step");
    act(&mut s, &out, 0);
    let out = s.lockstep(&fb(1, 10.0, true, false), Ok(vec![1.0]), "/apc/step");
    let (t, _) = out.store.expect("stored");
    assert!(t.terminated && !t.truncated && t.reward == 10.0);
    assert!(out.ended.expect("ended").feedback.success);
}

#[test]
fn a_bad_reward_or_observation_is_rejected_answered_with_zero_and_not_learnt_across() {
    let mut s = Steps::new(1);
    let out = s.lockstep(&fb(0, 0.0, false, false), Ok(vec![0.0]), "/apc/step");
    act(&mut s, &out, 0);
    let out = s.lockstep(
        &fb(1, f64::NAN, false, false),
        Ok(vec![1.0]),
        "/env0/apc/step",
    );
    assert_eq!(out.answer, Answer::Zero);
    assert!(out.store.is_none());
    let r = out.rejected.expect("rejected");
    assert_eq!(r.kind, "non_finite");
    assert!(r.message.contains("/env0/apc/step"), "{}", r.message);
    // The step after it has no pending step to close: nothing stored.
    let out = s.lockstep(&fb(2, 1.0, false, false), Ok(vec![2.0]), "/apc/step");
    assert!(out.store.is_none());
    act(&mut s, &out, 0);
    // A bad observation: its kind and topic, the zero command, the pending step dropped.
    let out = s.lockstep(&fb(3, 1.0, false, false), bad_obs(), "/apc/step");
    assert_eq!(out.answer, Answer::Zero);
    assert!(out.store.is_none());
    let r = out.rejected.expect("rejected");
    assert_eq!(
        r.kind,
        FeatureError::NonFinite {
            topic: String::new(),
            field: String::new(),
            value: 0.0
        }
        .kind()
    );
    assert!(r.message.contains("/odom") && r.message.contains("position.x"));
    let out = s.lockstep(&fb(4, 1.0, false, false), Ok(vec![4.0]), "/apc/step");
    assert!(out.store.is_none());
    // A bad last observation still ends the episode, with the rewards that were good.
    let out = s.lockstep(&fb(5, 1.0, false, true), bad_obs(), "/apc/step");
    assert_eq!(out.answer, Answer::Nothing);
    let end = out.ended.expect("ended");
    assert_eq!(end.length, 4);
    assert_eq!(end.episode_return, 4.0);
}

#[test]
fn under_the_software_stop_nothing_is_learnt_and_the_episode_still_ends() {
    let mut s = Steps::new(1);
    let out = s.lockstep(&fb(0, 0.0, false, false), Ok(vec![0.0]), "/apc/step");
    act(&mut s, &out, 0);
    let out = s.lockstep_stopped(&fb(1, 1.0, false, false));
    assert_eq!(out.answer, Answer::Zero);
    assert!(out.store.is_none());
    // Enabled again: the step before the stop is not closed by the one after it.
    let out = s.lockstep(&fb(2, 1.0, false, false), Ok(vec![2.0]), "/apc/step");
    assert!(out.store.is_none());
    let out = s.lockstep_stopped(&fb(3, 1.0, true, false));
    assert_eq!(out.answer, Answer::Nothing);
    assert!(out.ended.is_some() && out.store.is_none());
}

#[test]
fn a_free_running_tick_closes_its_step_with_the_feedback_since_the_last() {
    let mut s = Steps::new(2);
    // No pending step yet: act only.
    let out = s.tick(&[fb(0, 0.0, false, false)], Ok(vec![0.0]));
    assert!(out.store.is_none());
    assert_eq!(out.answer, Answer::Act(vec![0.0]));
    act(&mut s, &out, 0);
    // Two simulator steps since: one transition with their summed reward, bootstrapped.
    let out = s.tick(
        &[fb(1, -1.0, false, false), fb(2, -0.5, false, false)],
        Ok(vec![1.0]),
    );
    let (t, _) = out.store.clone().expect("stored");
    assert_eq!((t.reward, t.next_obs.clone()), (-1.5, vec![1.0]));
    assert!(!t.terminated && !t.truncated);
    assert_eq!(s.episode_len(), 2);
    act(&mut s, &out, 1);
    assert!(!out.superseded);
    // A tick with no feedback since: the pending step cannot be closed and is dropped, counted
    // as superseded.
    let out = s.tick(&[], Ok(vec![2.0]));
    assert!(out.store.is_none() && out.superseded);
    act(&mut s, &out, 2);
    let out = s.tick(&[fb(3, 1.0, false, false)], Ok(vec![3.0]));
    assert!(out.store.is_some() && !out.superseded);
    act(&mut s, &out, 3);
    // A terminal step: stored terminated (its next observation is never used), episode ends.
    let out = s.tick(&[fb(4, 5.0, true, false)], Ok(vec![4.0]));
    let (t, _) = out.store.clone().expect("stored");
    assert!(t.terminated && t.next_obs == t.obs && t.reward == 5.0);
    let end = out.ended.clone().expect("ended");
    assert_eq!((end.length, end.episode_return), (4, 4.5));
    assert_eq!(end.chosen, vec![2, 2]);
    assert_eq!(out.answer, Answer::Act(vec![4.0]));
}

#[test]
fn a_free_running_step_across_a_time_limit_or_a_reset_is_not_stored() {
    let mut s = Steps::new(1);
    // No pending step to drop: nothing superseded.
    let out = s.tick(&[], Ok(vec![0.0]));
    assert!(!out.superseded);
    act(&mut s, &out, 0);
    let out = s.tick(&[fb(7, 1.0, false, true)], Ok(vec![1.0]));
    assert!(out.store.is_none());
    assert!(out.ended.is_some());
    act(&mut s, &out, 0);
    let out = s.tick(&[fb(0, 0.0, false, false)], Ok(vec![2.0]));
    assert!(out.store.is_none() && out.ended.is_none());
    act(&mut s, &out, 0);
    // A non-finite reward: rejected, nothing stored, and the tick still acts.
    let out = s.tick(&[fb(1, f64::INFINITY, false, false)], Ok(vec![3.0]));
    assert!(out.store.is_none());
    assert_eq!(out.rejected.expect("rejected").kind, "non_finite");
    assert_eq!(out.answer, Answer::Act(vec![3.0]));
    // A bad observation: the zero command.
    act(&mut s, &StepOut::answer(Answer::Act(vec![3.0])), 0);
    let out = s.tick(&[fb(2, 1.0, false, false)], bad_obs());
    assert_eq!(out.answer, Answer::Zero);
    assert!(out.store.is_none() && out.rejected.is_some());
    let out = s.tick(&[fb(3, 1.0, false, false)], Ok(vec![4.0]));
    assert!(
        out.store.is_none(),
        "the step before the bad observation was dropped"
    );
}

fn odom_at(stamp: i64) -> Input {
    let mut o = Odometry::default();
    o.header.stamp = Time::from_nanos(stamp);
    Input::Odometry(o)
}

fn step_at(stamp: i64) -> Input {
    let mut f = fb(1, 0.0, false, false);
    f.header.stamp = Time::from_nanos(stamp);
    Input::Step(f)
}

const ODOM: Role = Role::Input(0);
const NEEDS: [Role; 2] = [ODOM, Role::Step];

#[test]
fn the_assembler_completes_a_stamp_from_its_parts_in_any_order() {
    let mut a = Assembler::new();
    let t = Instant::now();
    assert!(matches!(
        a.offer(20, Role::Step, step_at(20), t, &NEEDS),
        Offer::Waiting
    ));
    assert!(matches!(
        a.offer(10, ODOM, odom_at(10), t, &NEEDS),
        Offer::Waiting
    ));
    // Stamp 20 completes first: stamp 10 can never complete now and is dropped.
    let Offer::Complete(p) = a.offer(20, ODOM, odom_at(20), t, &NEEDS) else {
        panic!("stamp 20 is complete");
    };
    assert!(p.has(ODOM) && p.has(Role::Step));
    assert_eq!(stamp_of(p.input(0).expect("odom")), Some(20));
    assert_eq!(a.newest(), 20);
    assert!(matches!(
        a.offer(10, Role::Step, step_at(10), t, &NEEDS),
        Offer::Old
    ));
    assert!(matches!(
        a.offer(20, Role::Step, step_at(20), t, &NEEDS),
        Offer::Old
    ));
    // A later stamp still assembles.
    assert!(matches!(
        a.offer(30, ODOM, odom_at(30), t, &NEEDS),
        Offer::Waiting
    ));
    assert!(matches!(
        a.offer(30, Role::Step, step_at(30), t, &NEEDS),
        Offer::Complete(_)
    ));
}

#[test]
fn the_assembler_holds_a_bounded_number_of_stamps_and_restarts_its_order() {
    let mut a = Assembler::new();
    let t = Instant::now();
    for s in 1..=40 {
        assert!(matches!(
            a.offer(s, ODOM, odom_at(s), t, &NEEDS),
            Offer::Waiting
        ));
    }
    // Only the newest stamps are still held: the oldest lost its odometry.
    assert!(matches!(
        a.offer(1, Role::Step, step_at(1), t, &NEEDS),
        Offer::Waiting
    ));
    assert!(matches!(
        a.offer(40, Role::Step, step_at(40), t, &NEEDS),
        Offer::Complete(_)
    ));
    // A simulator started again counts from its own clock: older stamps are served again.
    a.restart();
    assert_eq!(a.newest(), i64::MIN);
    assert!(matches!(
        a.offer(5, ODOM, odom_at(5), t, &NEEDS),
        Offer::Waiting
    ));
    assert!(matches!(
        a.offer(5, Role::Step, step_at(5), t, &NEEDS),
        Offer::Complete(_)
    ));
}

#[test]
fn parts_keep_each_input_in_its_role() {
    let mut p = Parts::default();
    let t = Instant::now();
    assert!(!p.has(Role::Input(2)) && !p.has(Role::Step));
    p.put(odom_at(1), Role::Input(2), t);
    assert!(p.has(Role::Input(2)) && !p.has(Role::Input(0)));
    assert_eq!(p.arrived(Role::Input(2)), Some(t));
    // Feedback is only ever the step's, and the step role takes only feedback.
    p.put(step_at(1), Role::Input(0), t);
    p.put(odom_at(1), Role::Step, t);
    assert!(!p.has(Role::Input(0)) && !p.has(Role::Step));
    p.put(step_at(1), Role::Step, t);
    assert!(p.has(Role::Step));
}
