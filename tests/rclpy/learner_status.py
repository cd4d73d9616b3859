"""A real rclpy subscriber (PyPI's ROS 2 Jazzy, Fast DDS) on what `apc learn` reports: its
TrainingStatus on /apc_learner/status (apc_rl/msg, built into the venv by `make ros`) and its
/diagnostics, as rqt_robot_monitor reads them. Waits until a TrainingStatus counts steps and a
DiagnosticArray names `--robot`, then prints both as JSON. Used by tests/fleet.rs."""

import argparse
import json
import time

import rclpy
from apc_rl.msg import TrainingStatus
from diagnostic_msgs.msg import DiagnosticArray


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--robot", required=True, help="the robot id the learner should report, e.g. /apc")
    p.add_argument("--timeout", type=float, default=60.0)
    args = p.parse_args()
    rclpy.init()
    node = rclpy.create_node("apc_test_learner_status")
    status, diagnostics = [], []

    def take_diagnostics(m) -> None:
        if any(s.name == f"apc_learner: robot {args.robot}" for s in m.status):
            diagnostics.append(m)

    node.create_subscription(
        TrainingStatus, "/apc_learner/status",
        lambda m: status.append(m) if m.steps > 0 else None, 10)
    node.create_subscription(DiagnosticArray, "/diagnostics", take_diagnostics, 10)
    deadline = time.monotonic() + args.timeout
    while not (status and diagnostics) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    if not (status and diagnostics):
        raise SystemExit(f"from apc learn: {len(status)} status, {len(diagnostics)} diagnostics")
    s, d = status[-1], diagnostics[-1]
    print(json.dumps({
        "status": {"steps": s.steps, "actor_names": list(s.actor_names),
                   "updates": list(s.updates)},
        "diagnostics": [
            {"level": int.from_bytes(x.level, "little") if isinstance(x.level, bytes) else int(x.level),
             "name": x.name, "message": x.message, "hardware_id": x.hardware_id,
             "values": {kv.key: kv.value for kv in x.values}}
            for x in d.status
        ],
    }))
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
