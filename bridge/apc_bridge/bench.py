"""`python -m apc_bridge bench`: lock-step steps per second over DDS, bridge in its own process.

This process plays a node that answers every observation at once with a zero command (so the
figure is the simulator plus the protocol, not a policy); the bridge runs as
`python -m apc_bridge sim --lockstep` in a child process. It prints figures, asserts nothing.
"""

import os
import queue
import subprocess
import sys
import time

from .envs import make_robot
from .msgs import StepFeedback
from .transport import CycloneTransport, resolve


def bench(task: str, steps: int, options: dict, extra_args: list[str]) -> dict:
    robot = make_robot(task, **options)
    command = robot.command_topic(lockstep=True)
    namespace = f"bench{os.getpid()}"
    node = CycloneTransport()
    feedback: queue.Queue = queue.Queue()
    node.subscribe(resolve(namespace, "/apc/step"), StepFeedback, feedback.put)
    for topic in robot.observation_topics():
        node.subscribe(resolve(namespace, topic.name), topic.cls, lambda _m: None)
    publisher = node.publisher(resolve(namespace, command.name), command.cls)
    child = subprocess.Popen(
        [sys.executable, "-m", "apc_bridge", "--transport", "cyclonedds", "sim", "--task", task,
         "--namespace", namespace, "--lockstep", "--command-timeout", "5", *extra_args],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    latencies = []
    answered = 0
    started = None
    sent = None
    try:
        while answered < steps:
            fb = feedback.get(timeout=60)
            now = time.perf_counter()
            if started is None:
                started = now
            elif sent is not None:
                latencies.append(now - sent)
            sent = None
            if fb.terminated or fb.truncated:
                continue
            publisher.publish(robot.command_from_action(robot.zero_action(), fb.header, True))
            sent = time.perf_counter()
            answered += 1
        elapsed = time.perf_counter() - started
    finally:
        child.terminate()
        child.wait(timeout=10)
    latencies.sort()
    return {
        "task": task,
        "steps": answered,
        "steps_per_second": answered / elapsed,
        "command_to_next_observation_ms_median": 1e3 * latencies[len(latencies) // 2],
        "command_to_next_observation_ms_p99": 1e3 * latencies[int(0.99 * (len(latencies) - 1))],
    }
