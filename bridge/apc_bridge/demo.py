"""Recording scripted demonstrations: expert and simulator in one process, messages into a bag.

The demonstrator answers each observation exactly as the node would in lock-step: its command
message carries the observation's stamp and goes on the node's command topic (TwistStamped on
/cmd_vel, JointState on /joint_command). The action the simulator executes is decoded from that
message, so the bag's commands are precisely what moved the robot. Bag log times are the
messages' stamps (simulated time from the start of the recording); a command is logged 1 us
after the observation it answers. With `publish`, every recorded message also goes out on DDS,
for `ros2 bag record`, `ros2 topic echo` or a live node.
"""

import json
import logging
import time

import numpy as np

from .bag import BagRecorder
from .experts import make_expert
from .msgs import Header, StepFeedback, Time
from .transport import LATCHED, RELIABLE, resolve

log = logging.getLogger(__name__)

COMMAND_DELAY_NS = 1_000


def record(robot, out, episodes: int, seed: int = 0, transport=None, namespace: str = "") -> dict:
    """Run `episodes` expert episodes on `robot`, write them to the bag `out`, return a summary."""
    expert = make_expert(robot, np.random.default_rng(seed))
    command = robot.command_topic(lockstep=True)
    topics = [
        (resolve(namespace, t.name), t.cls, LATCHED if t.latched else RELIABLE)
        for t in robot.observation_topics()
    ]
    topics += [
        (resolve(namespace, command.name), command.cls, RELIABLE),
        (resolve(namespace, "/apc/step"), StepFeedback, RELIABLE),
    ]
    recorder = BagRecorder(out, topics)
    publishers = {}
    if transport is not None:
        publishers = {name: transport.publisher(name, cls, qos) for name, cls, qos in topics}

    def emit(topic: str, msg, stamp_ns: int) -> None:
        name = resolve(namespace, topic)
        recorder.write(name, msg, stamp_ns)
        if name in publishers:
            publishers[name].publish(msg)

    start_ns = time.time_ns()
    tick = 0
    returns, successes, lengths = [], [], []

    def observe(episode: int, outcome=None) -> tuple[Header, int]:
        stamp_ns = start_ns + round(tick * robot.dt * 1e9)
        header = Header(stamp=Time.from_ns(stamp_ns))
        for topic, msg in robot.observation_messages(header).items():
            emit(topic, msg, stamp_ns)
        feedback = StepFeedback(header=header, episode=episode, step=robot.steps)
        if outcome is not None:
            feedback.reward, feedback.success = outcome.reward, outcome.success
            feedback.terminated, feedback.truncated = outcome.terminated, outcome.truncated
        emit("/apc/step", feedback, stamp_ns)
        return header, stamp_ns

    wall = time.monotonic()
    try:
        for episode in range(episodes):
            robot.reset()
            expert.reset()
            if episode == 0:
                header = Header(stamp=Time.from_ns(start_ns))
                for topic, msg in robot.latched_messages(header).items():
                    emit(topic, msg, start_ns)
            header, stamp_ns = observe(episode)
            episode_return = 0.0
            while True:
                message = robot.command_from_action(expert.action(), header, lockstep=True)
                emit(command.name, message, stamp_ns + COMMAND_DELAY_NS)
                outcome = robot.step(robot.action_from_command(message))
                episode_return += outcome.reward
                tick += 1
                header, stamp_ns = observe(episode, outcome)
                if outcome.terminated or outcome.truncated:
                    break
            tick += 1  # the next episode's first observation gets a stamp of its own
            returns.append(episode_return)
            successes.append(bool(outcome.success))
            lengths.append(robot.steps)
            if (episode + 1) % 10 == 0 or episode + 1 == episodes:
                log.info(
                    "%s: %d/%d episodes, mean return %.1f, success %.0f%%",
                    out, episode + 1, episodes, np.mean(returns), 100 * np.mean(successes),
                )
    except BaseException:
        recorder.abort()
        raise
    summary = {
        "task": robot.family,
        "episodes": episodes,
        "steps": int(sum(lengths)),
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "success_rate": float(np.mean(successes)),
        "mean_length": float(np.mean(lengths)),
        "messages": dict(recorder.counts),
        "sim_steps_per_second": float(sum(lengths) / max(time.monotonic() - wall, 1e-9)),
    }
    recorder.set_custom_data("apc_rl.demonstration", json.dumps(summary, sort_keys=True))
    recorder.close()
    return summary
