"""A real rclpy subscriber (PyPI's ROS 2 Jazzy, Fast DDS) on /rosout, as rqt_console reads it:
waits for a Log from logger `--name` whose message contains `--text` (the node's startup logs
are kept for late subscribers: transient-local) and prints it as JSON. Used by tests/rclpy.rs."""

import argparse
import json
import time

import rclpy
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--name", required=True, help="logger name, e.g. robot1.learner")
    p.add_argument("--text", required=True)
    p.add_argument("--timeout", type=float, default=20.0)
    args = p.parse_args()
    rclpy.init()
    node = rclpy.create_node("apc_test_rosout")
    got = []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(
        Log, "/rosout",
        lambda m: got.append(m) if m.name == args.name and args.text in m.msg else None, qos)
    deadline = time.monotonic() + args.timeout
    while not got and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    if not got:
        raise SystemExit(f"no /rosout log from {args.name} with {args.text!r}")
    m = got[0]
    print(json.dumps({"name": m.name, "level": m.level, "msg": m.msg, "function": m.function}))
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
