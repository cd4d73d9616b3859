"""A real rclpy subscriber (PyPI's ROS 2 Jazzy, Fast DDS) on /diagnostics, as
rqt_robot_monitor reads it: prints the first DiagnosticArray from `--node` as JSON. Used by
tests/rclpy.rs."""

import argparse
import json
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--node", required=True, help="hardware_id to wait for, e.g. /apc")
    p.add_argument("--timeout", type=float, default=20.0)
    args = p.parse_args()
    rclpy.init()
    node = rclpy.create_node("apc_test_diagnostics")
    got = []
    node.create_subscription(
        DiagnosticArray, "/diagnostics",
        lambda m: got.append(m) if any(s.hardware_id == args.node for s in m.status) else None, 10)
    deadline = time.monotonic() + args.timeout
    while not got and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    if not got:
        raise SystemExit("no /diagnostics from " + args.node)
    print(json.dumps([
        {"level": int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level),
         "name": s.name, "message": s.message,
         "values": {kv.key: kv.value for kv in s.values}}
        for s in got[0].status
    ]))
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
