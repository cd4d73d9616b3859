"""The bridge as a separate process, over DDS with ROS 2 names: the real command line.

The subscriptions here match the bridge's publications only if topic name (rt/proc/odom) and
type name (nav_msgs::msg::dds_::Odometry_, checked literally in test_msgs) agree on the wire.
"""

import os
import queue
import subprocess
import sys
import time

import pytest

from apc_bridge import msgs
from apc_bridge.transport import CycloneTransport

WAIT = 30.0


def test_sim_process_round_trip_with_ros2_names(domain, tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    latency_csv = tmp_path / "latency.csv"
    node = CycloneTransport(domain=domain)
    feedback: queue.Queue = queue.Queue()
    odoms: dict = {}
    node.subscribe("/proc/apc/step", msgs.StepFeedback, feedback.put)
    node.subscribe("/proc/odom", msgs.Odometry,
                   lambda m: odoms.__setitem__(m.header.stamp.to_ns(), m))
    command = node.publisher("/proc/cmd_vel", msgs.TwistStamped)

    process = subprocess.Popen(
        [sys.executable, "-m", "apc_bridge", "--transport", "cyclonedds", "sim",
         "--task", "pointmaze", "--goal", "bottom_right", "--namespace", "proc",
         "--lockstep", "--episodes", "1", "--max-steps", "20", "--command-timeout", "10",
         "--latency-csv", str(latency_csv)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    try:
        xs = []
        for _ in range(21):
            try:
                fb = feedback.get(timeout=WAIT)
            except queue.Empty:
                pytest.fail(f"no StepFeedback from the bridge process within {WAIT} s")
            deadline = time.monotonic() + WAIT
            while fb.header.stamp.to_ns() not in odoms and time.monotonic() < deadline:
                time.sleep(0.005)
            odom = odoms[fb.header.stamp.to_ns()]
            xs.append(odom.pose.pose.position.x)
            if not fb.truncated:
                twist = msgs.Twist(linear=msgs.Vector3(x=1.0))
                command.publish(msgs.TwistStamped(header=fb.header, twist=twist))
        assert fb.step == 20 and fb.truncated
        assert xs[-1] > xs[0] + 0.3, "pushing +x moved the robot +x"
        output, _ = process.communicate(timeout=WAIT)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, output
    assert "20 steps, 1 episodes, 0 timeouts" in output
    # one latency per command the bridge waited for and got
    rows = latency_csv.read_text().splitlines()
    assert rows[0] == "step,latency_ms"
    assert [int(r.split(",")[0]) for r in rows[1:]] == list(range(20))
    assert all(0.0 < float(r.split(",")[1]) < 1e3 * WAIT for r in rows[1:])


def test_cli_help_explains_the_commands():
    out = subprocess.run([sys.executable, "-m", "apc_bridge", "sim", "--help"],
                         capture_output=True, text=True, check=True).stdout
    assert "--lockstep" in out and "--namespace" in out and "--instances" in out
    out = subprocess.run([sys.executable, "-m", "apc_bridge", "demo", "--help"],
                         capture_output=True, text=True, check=True).stdout
    assert "--episodes" in out and "--out" in out
