"""The lock-step protocol over real Cyclone DDS: the test plays the node, the bridge the robot."""

import queue
import threading
import time

import numpy as np
import pytest

from apc_bridge import msgs
from apc_bridge.envs import make_robot
from apc_bridge.envs.kitchen import ROBOT_JOINTS
from apc_bridge.runner import RobotBridge
from apc_bridge.transport import CycloneTransport

WAIT = 10.0  # seconds before a test gives up on a message that never arrived


class Node:
    """A minimal node: collects observations and feedback, sends stamped commands."""

    def __init__(self, domain: int, namespace: str, robot):
        self.transport = CycloneTransport(domain=domain)
        self.feedback: queue.Queue = queue.Queue()
        self.odom: queue.Queue = queue.Queue()
        ns = f"/{namespace}"
        self.transport.subscribe(f"{ns}/apc/step", msgs.StepFeedback, self.feedback.put)
        for topic in robot.observation_topics():
            sink = self.odom.put if topic.name == "/odom" else (lambda _msg: None)
            self.transport.subscribe(f"{ns}{topic.name}", topic.cls, sink)
        command = robot.command_topic(lockstep=True)
        self.command = self.transport.publisher(f"{ns}{command.name}", command.cls)

    def next_feedback(self) -> msgs.StepFeedback:
        # a command sent before discovery matched our writer with the bridge would be lost
        deadline = time.monotonic() + WAIT
        while self.command.subscriber_count() == 0:
            if time.monotonic() > deadline:
                pytest.fail(f"the bridge never subscribed to our commands within {WAIT} s")
            time.sleep(0.01)
        try:
            return self.feedback.get(timeout=WAIT)
        except queue.Empty:
            pytest.fail(f"no StepFeedback arrived within {WAIT} s")

    def twist(self, stamp: msgs.Time, x: float, y: float = 0.0):
        twist = msgs.Twist(linear=msgs.Vector3(x=x, y=y))
        self.command.publish(msgs.TwistStamped(header=msgs.Header(stamp=stamp), twist=twist))


def start(bridge: RobotBridge) -> threading.Thread:
    thread = threading.Thread(target=bridge.run, daemon=True)
    thread.start()
    return thread


def stop(bridge: RobotBridge, thread: threading.Thread) -> None:
    bridge.stop()
    thread.join(timeout=WAIT)
    assert not thread.is_alive(), "the bridge did not stop"


def test_a_command_for_step_t_moves_the_sim_exactly_once(domain):
    robot = make_robot("pointmaze", goal="top_left", seed=0)
    node = Node(domain, "ls1", robot)
    bridge = RobotBridge(robot, CycloneTransport(domain=domain), namespace="ls1",
                         command_timeout=5.0)
    thread = start(bridge)
    try:
        first = node.next_feedback()
        assert first.step == 0 and first.episode == 0
        stamps = [first.header.stamp.to_ns()]
        for k in range(1, 6):
            node.twist(msgs.Time.from_ns(stamps[-1]), 1.0)
            feedback = node.next_feedback()
            assert feedback.step == k
            assert robot.physics_steps == k, "one command, one simulator step"
            stamps.append(feedback.header.stamp.to_ns())
        # the same command again is late now: reported, not applied to the step awaited
        node.twist(msgs.Time.from_ns(stamps[-2]), 1.0)
        deadline = time.monotonic() + WAIT
        while bridge.counters.late_commands == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert bridge.counters.late_commands == 1
        assert robot.physics_steps == 5
        assert np.all(np.diff(stamps) > 0), "every observation has a stamp of its own"
        # each feedback's stamp is the stamp of the odometry published with it
        odom_stamps = set()
        while not node.odom.empty():
            odom_stamps.add(node.odom.get().header.stamp.to_ns())
        assert set(stamps) <= odom_stamps
    finally:
        stop(bridge, thread)
    assert bridge.counters.timeouts == 0


def test_no_command_within_the_timeout_applies_zero_and_says_so(domain, caplog):
    robot = make_robot("pointmaze", goal="top_left", seed=0)
    node = Node(domain, "ls2", robot)
    bridge = RobotBridge(robot, CycloneTransport(domain=domain), namespace="ls2",
                         command_timeout=0.3)
    thread = start(bridge)
    try:
        first = node.next_feedback()
        before = robot.observation_vector()
        # a command for a step that was never published is not applied either
        node.twist(msgs.Time.from_ns(first.header.stamp.to_ns() + 12345), 1.0)
        second = node.next_feedback()  # arrives after the timeout, with the zero command
        assert second.step == 1 and robot.physics_steps >= 1
        assert bridge.counters.timeouts >= 1 and bridge.counters.future_commands == 1
        # zero force from rest: the point stays where it was
        np.testing.assert_allclose(before[:2], robot.observation_vector()[:2], atol=1e-9)
    finally:
        stop(bridge, thread)
    assert any("applying zero" in r.getMessage() for r in caplog.records)


def test_malformed_joint_commands_are_rejected_and_counted(domain):
    robot = make_robot("franka_kitchen", task="slide_cabinet", seed=0)
    node = Node(domain, "ls3", robot)
    bridge = RobotBridge(robot, CycloneTransport(domain=domain), namespace="ls3",
                         command_timeout=5.0)
    thread = start(bridge)
    try:
        first = node.next_feedback()
        stamp = first.header
        bad = msgs.JointState(header=stamp, name=list(ROBOT_JOINTS[:8]), velocity=[0.0] * 8)
        node.command.publish(bad)
        nan = msgs.JointState(header=stamp, name=list(ROBOT_JOINTS),
                              velocity=[0.0] * 8 + [float("nan")])
        node.command.publish(nan)
        good = msgs.JointState(header=stamp, name=list(ROBOT_JOINTS), velocity=[0.2] * 9)
        node.command.publish(good)
        feedback = node.next_feedback()
        assert feedback.step == 1
        assert bridge.counters.rejected_commands == 2
        assert robot.physics_steps == 1
    finally:
        stop(bridge, thread)


def test_two_namespaced_environments_are_served_at_once(domain):
    transport = CycloneTransport(domain=domain)
    robots = [make_robot("pointmaze", goal="top_left", seed=i) for i in range(2)]
    nodes = [Node(domain, f"multi{i}", robots[i]) for i in range(2)]
    bridges = [RobotBridge(r, transport, namespace=f"multi{i}", command_timeout=5.0)
               for i, r in enumerate(robots)]
    threads = [start(b) for b in bridges]
    try:
        latest = [n.next_feedback() for n in nodes]
        for _ in range(10):
            # push env0 right and env1 left: each namespace gets only its own commands
            nodes[0].twist(latest[0].header.stamp, 1.0)
            nodes[1].twist(latest[1].header.stamp, -1.0)
            latest = [n.next_feedback() for n in nodes]
        assert [f.step for f in latest] == [10, 10]
        assert robots[0].observation_vector()[2] > 1.0 > -1.0 > robots[1].observation_vector()[2]
    finally:
        for b, t in zip(bridges, threads):
            stop(b, t)


def test_episode_end_resets_and_starts_a_new_episode(domain):
    robot = make_robot("pointmaze", goal="top_left", seed=0, max_episode_steps=3)
    node = Node(domain, "ls5", robot)
    bridge = RobotBridge(robot, CycloneTransport(domain=domain), namespace="ls5",
                         command_timeout=5.0, episodes=2)
    thread = start(bridge)
    seen = []
    try:
        while len(seen) < 8:
            feedback = node.next_feedback()
            seen.append((feedback.episode, feedback.step, feedback.truncated))
            if not (feedback.truncated or feedback.terminated):
                node.twist(feedback.header.stamp, 0.5)
        thread.join(timeout=WAIT)
    finally:
        stop(bridge, thread)
    assert seen == [(0, 0, False), (0, 1, False), (0, 2, False), (0, 3, True),
                    (1, 0, False), (1, 1, False), (1, 2, False), (1, 3, True)]
    assert bridge.counters.episodes == 2 and robot.physics_steps == 6


def test_free_running_applies_the_newest_command_and_zero_when_it_goes_stale(domain, caplog):
    robot = make_robot("pointmaze", goal="top_left", seed=0)
    transport = CycloneTransport(domain=domain)
    bridge = RobotBridge(robot, transport, namespace="free", lockstep=False,
                         command_timeout=0.2, rate_hz=200.0)
    node = CycloneTransport(domain=domain)
    feedback: queue.Queue = queue.Queue()
    node.subscribe("/free/apc/step", msgs.StepFeedback, feedback.put)
    command = node.publisher("/free/cmd_vel", msgs.Twist)
    deadline = time.monotonic() + WAIT
    while command.subscriber_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    thread = start(bridge)
    try:
        first = feedback.get(timeout=WAIT)
        assert first.step == 0
        x0 = robot.observation_vector()[0]
        push = msgs.Twist(linear=msgs.Vector3(x=1.0))
        until = time.monotonic() + 0.15
        while time.monotonic() < until:
            command.publish(push)
            time.sleep(0.01)
        moved = robot.observation_vector()[0] - x0
        time.sleep(0.5)  # no commands: stale after 0.2 s, zero force from then on
    finally:
        stop(bridge, thread)
    assert moved > 0.1, "the newest command was applied"
    assert any("applying zero" in r.getMessage() for r in caplog.records)
    stamps = []
    while not feedback.empty():
        stamps.append(feedback.get().header.stamp.to_ns())
    assert len(stamps) > 20 and all(b > a for a, b in zip(stamps, stamps[1:]))


def test_lockstep_with_a_rate_publishes_no_faster_than_it(domain):
    robot = make_robot("pointmaze", goal="top_left", seed=0)
    node = Node(domain, "ls7", robot)
    bridge = RobotBridge(robot, CycloneTransport(domain=domain), namespace="ls7",
                         command_timeout=5.0, rate_hz=50.0)
    thread = start(bridge)
    try:
        feedback = node.next_feedback()
        for k in range(1, 11):
            node.twist(feedback.header.stamp, 0.5)
            feedback = node.next_feedback()
            assert feedback.step == k
        # Observation k goes out no earlier than k periods after observation 0 (a lower bound:
        # sleeping never ends early, however loaded the machine).
        published = bridge.counters.published
        assert len(published) == 11
        for k in range(1, 11):
            assert published[k] - published[0] >= k / 50.0 - 1e-4, k
        assert bridge.counters.timeouts == 0
    finally:
        stop(bridge, thread)


def test_lockstep_publishes_simulated_time_on_clock_with_each_observation(domain):
    robot = make_robot("pointmaze", goal="top_left", seed=0)
    node = Node(domain, "clk", robot)
    clock: queue.Queue = queue.Queue()
    node.transport.subscribe("/clock", msgs.Clock, clock.put)
    bridge = RobotBridge(robot, CycloneTransport(domain=domain), namespace="clk",
                         command_timeout=5.0, publish_clock=True)
    thread = start(bridge)
    try:
        stamps = []
        fb = node.next_feedback()
        for _ in range(3):
            stamps.append(fb.header.stamp.to_ns())
            node.twist(fb.header.stamp, 0.1)
            fb = node.next_feedback()
        ticks = []
        while stamps[-1] not in ticks:
            ticks.append(clock.get(timeout=WAIT).clock.to_ns())
        # /clock carries each observation's simulated time (the first may have gone out before
        # discovery completed), one robot.dt apart
        assert ticks[-2:] == stamps[-2:]
        assert stamps[2] - stamps[1] == round(robot.dt * 1e9)
    finally:
        stop(bridge, thread)
