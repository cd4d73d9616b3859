"""A real rclpy subscriber (PyPI's ROS 2 Jazzy, Fast DDS) on /diagnostics, as
rqt_robot_monitor reads it: prints the first DiagnosticArray from `--node` as JSON (its stamp
too). With `--clock SECONDS` it also publishes rosgraph_msgs/Clock at that time on /clock, as a
simulator does, and waits for a report stamped in it. Used by tests/rclpy.rs."""

import argparse
import json
import time

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--node", required=True, help="hardware_id to wait for, e.g. /apc")
    p.add_argument("--timeout", type=float, default=20.0)
    p.add_argument("--clock", type=float, help="publish this simulated time on /clock")
    args = p.parse_args()
    rclpy.init()
    node = rclpy.create_node("apc_test_diagnostics")
    got = []

    def wanted(m) -> bool:
        ours = any(s.hardware_id == args.node for s in m.status)
        return ours and (args.clock is None or m.header.stamp.sec >= int(args.clock))

    node.create_subscription(
        DiagnosticArray, "/diagnostics", lambda m: got.append(m) if wanted(m) else None, 10)
    clock = node.create_publisher(Clock, "/clock", 10) if args.clock is not None else None
    deadline = time.monotonic() + args.timeout
    while not got and time.monotonic() < deadline:
        if clock is not None:
            sec = int(args.clock)
            clock.publish(Clock(clock=Time(sec=sec, nanosec=int((args.clock - sec) * 1e9))))
        rclpy.spin_once(node, timeout_sec=0.05)
    if not got:
        raise SystemExit("no /diagnostics from " + args.node)
    stamp = got[0].header.stamp
    print(json.dumps({"stamp": stamp.sec + stamp.nanosec * 1e-9, "status": [
        {"level": int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level),
         "name": s.name, "message": s.message,
         "values": {kv.key: kv.value for kv in s.values}}
        for s in got[0].status
    ]}))
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
