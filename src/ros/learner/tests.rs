//! The learner thread's tests: its replies, update order, checkpoints and failures.

use super::*;
use crate::config::node::UpdatePriority;

/// A small lock-step learner on PointMaze's shapes, and the channel its replies arrive on.
fn learner() -> (Learner, std::sync::mpsc::Receiver<Reply>) {
    learner_with(|_| {})
}

/// [`learner`] with `edit` applied to its config.
fn learner_with(edit: impl FnOnce(&mut Config)) -> (Learner, std::sync::mpsc::Receiver<Reply>) {
    let mut c = Config::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/pointmaze.yaml"
    ))
    .unwrap();
    c.sac.actor_hidden = vec![16, 16];
    c.sac.critic_hidden = vec![16, 16];
    c.sac.batch_size = 8;
    c.apc.learning_starts = 8;
    c.node.update_priority = UpdatePriority::Normal;
    edit(&mut c);
    let (tx, rx) = std::sync::mpsc::channel();
    let l = Learner::start(c, None, None, None, None, None, move |r| {
        let _ = tx.send(r);
    })
    .unwrap();
    (l, rx)
}

/// Sends the act request of step `i` and waits for its reply: the observation, the action and
/// its decision.
fn act(
    l: &Learner,
    rx: &std::sync::mpsc::Receiver<Reply>,
    i: usize,
) -> (Vec<f32>, Vec<f32>, Decision) {
    let obs = vec![0.1 * i as f32, 0.2, 0.0, 0.0];
    l.requests
        .send(Request::Act {
            env: 0,
            stamp: i as i64,
            obs: obs.clone(),
            sent: std::time::Instant::now(),
        })
        .unwrap();
    let Reply::Acted { result, .. } = rx.recv().unwrap() else {
        panic!("expected an action");
    };
    let (action, decision) = result.unwrap();
    (obs, action, decision)
}

/// Stores the step that [`act`] answered.
fn observe(l: &Learner, (obs, action, decision): (Vec<f32>, Vec<f32>, Decision)) {
    l.requests
        .send(Request::Observe {
            transition: Transition {
                next_obs: obs.iter().map(|x| x + 0.01).collect(),
                obs,
                action,
                reward: -1.0,
                terminated: false,
                truncated: false,
            },
            decision,
        })
        .unwrap();
}

/// Acts and stores `n` steps; returns their decisions.
fn steps(l: &Learner, rx: &std::sync::mpsc::Receiver<Reply>, n: usize) -> Vec<Decision> {
    (0..n)
        .map(|i| {
            let step = act(l, rx, i);
            let decision = step.2.clone();
            observe(l, step);
            decision
        })
        .collect()
}

fn rounds(l: &Learner, rx: &std::sync::mpsc::Receiver<Reply>) -> u64 {
    // a checkpoint request is answered after everything sent before it
    let dir = tempfile::tempdir().unwrap();
    l.requests
        .send(Request::Checkpoint(dir.path().join("a.ckpt")))
        .unwrap();
    let _ = rx.recv().unwrap();
    lock(&l.stats).update_rounds
}

#[test]
fn set_learning_pauses_and_resumes_the_update_rounds_and_steps_are_still_stored() {
    let (l, rx) = learner();
    steps(&l, &rx, 12);
    let before = rounds(&l, &rx);
    assert!(before > 0, "learning should have started");
    l.requests.send(Request::SetLearning(false)).unwrap();
    steps(&l, &rx, 10);
    assert_eq!(rounds(&l, &rx), before, "an update ran while paused");
    assert_eq!(lock(&l.stats).steps, 22, "paused steps are still stored");
    l.requests.send(Request::SetLearning(true)).unwrap();
    steps(&l, &rx, 5);
    assert_eq!(rounds(&l, &rx), before + 5);
}

#[test]
fn set_explore_false_acts_deterministically_and_true_explores_again() {
    let (l, rx) = learner();
    steps(&l, &rx, 10); // past the warm-up
    l.requests.send(Request::SetExplore(false)).unwrap();
    let d = steps(&l, &rx, 6);
    for x in &d {
        assert!(!x.warmup);
        // the most probable actor is the chosen one
        let best = (0..x.probabilities.len())
            .max_by(|&a, &b| x.probabilities[a].total_cmp(&x.probabilities[b]))
            .unwrap();
        assert_eq!(x.chosen, best);
    }
    // deterministic: the same observation gives the same latent (learning paused, so the
    // networks stay as they are)
    l.requests.send(Request::SetLearning(false)).unwrap();
    let same = |d: &[Decision]| d[0].latent.clone();
    let a = steps(&l, &rx, 1);
    let b = steps(&l, &rx, 1);
    assert_eq!(same(&a), same(&b));
    l.requests.send(Request::SetExplore(true)).unwrap();
    let c = steps(&l, &rx, 1);
    let e = steps(&l, &rx, 1);
    assert_ne!(same(&c), same(&e), "exploring samples its latents");
}

#[test]
fn keeping_the_acting_copy_warm_changes_no_decision() {
    // Past the warm-up with learning paused, the learner waits between the steps with a pass
    // every 100 us (before_act with its rounds, the steps before, do not warm: an update comes
    // first); the decisions, drawn from the acting stream, are those of a learner that never
    // warms.
    let run = |keep_warm_us| {
        let (l, rx) = learner_with(|c| c.node.keep_warm_us = keep_warm_us);
        let mut decisions = steps(&l, &rx, 12);
        assert!(rounds(&l, &rx) > 0, "learning ran");
        l.requests.send(Request::SetLearning(false)).unwrap();
        for _ in 0..8 {
            std::thread::sleep(Duration::from_millis(3));
            decisions.extend(steps(&l, &rx, 1));
        }
        decisions
    };
    let (warm, cold) = (run(100), run(0));
    assert!(warm[12..].iter().all(|d| !d.warmup));
    assert_eq!(warm, cold);
}

/// Steps as the node sends them: each observation's Observe (closing the step before) and Act
/// together, then the reply; `pause` after each.
fn node_steps(l: &Learner, rx: &std::sync::mpsc::Receiver<Reply>, n: usize, pause: Duration) {
    let mut last = act(l, rx, 0);
    for i in 1..=n {
        observe(l, last);
        last = act(l, rx, i);
        std::thread::sleep(pause);
    }
}

#[test]
fn after_act_rounds_wait_for_the_delay_and_later_steps_do_not_put_them_off() {
    let (l, rx) = learner_with(|c| {
        c.node.update_timing = UpdateTiming::AfterAct;
        c.node.after_act_delay_us = 300_000;
    });
    let done = |l: &Learner| lock(&l.stats).update_rounds;
    // Past the warm-up (8 steps): the acts that follow the stored steps release their rounds,
    // 300 ms after the first of them.
    node_steps(&l, &rx, 10, Duration::ZERO);
    std::thread::sleep(Duration::from_millis(100));
    let early = done(&l);
    std::thread::sleep(Duration::from_millis(600));
    let late = done(&l);
    assert_eq!(early, 0, "a round ran before the delay was over");
    assert!(late >= 2, "the owed rounds ran once it was over: {late}");
    // Steps every 50 ms, each of whose acts would start a new 300 ms delay if one reset it (and
    // no round would then run before the stream's end): rounds run all the same, within the
    // stream (a few at least, however loaded the machine is).
    node_steps(&l, &rx, 20, Duration::from_millis(50));
    assert!(
        done(&l) >= late + 2,
        "rounds were put off by later steps: {late} -> {}",
        done(&l)
    );
}

/// The update rounds once they have stopped changing (free-running runs owed rounds between
/// requests, after the replies): every step sent before is stored first (a checkpoint request is
/// answered after them), then the count has to hold for a second.
fn settled_rounds(l: &Learner, rx: &std::sync::mpsc::Receiver<Reply>) -> u64 {
    let mut last = (rounds(l, rx), 0);
    for _ in 0..200 {
        std::thread::sleep(Duration::from_millis(100));
        let now = lock(&l.stats).update_rounds;
        last = if now == last.0 {
            (now, last.1 + 1)
        } else {
            (now, 0)
        };
        if last.1 >= 10 {
            break;
        }
    }
    last.0
}

#[test]
fn free_running_per_step_runs_the_rounds_its_steps_owe_and_when_idle_runs_more() {
    let free_running = |updates| {
        learner_with(move |c| {
            c.node.mode = ControlMode::FreeRunning;
            c.node.free_running_updates = updates;
            c.node.updates_per_step = 2;
        })
    };
    let (l, rx) = free_running(FreeRunningUpdates::PerStep);
    steps(&l, &rx, 20);
    let first = settled_rounds(&l, &rx);
    assert!(first > 0 && first.is_multiple_of(2), "{first} rounds");
    assert!(first <= 2 * 20, "{first} rounds for 20 steps at 2 a step");
    steps(&l, &rx, 5);
    assert_eq!(
        settled_rounds(&l, &rx),
        first + 10,
        "5 more steps owe 10 rounds"
    );
    // Paused, stored steps owe nothing.
    l.requests.send(Request::SetLearning(false)).unwrap();
    steps(&l, &rx, 5);
    l.requests.send(Request::SetLearning(true)).unwrap();
    assert_eq!(settled_rounds(&l, &rx), first + 10);

    let (idle, rx) = free_running(FreeRunningUpdates::WhenIdle);
    steps(&idle, &rx, 20);
    std::thread::sleep(Duration::from_millis(300));
    let rounds = lock(&idle.stats).update_rounds;
    assert!(
        rounds > first,
        "when idle: {rounds} rounds, per step {first}"
    );
}
