"""A real rclpy client (PyPI's ROS 2 Jazzy, Fast DDS) calls `apc run`'s services, as
`ros2 service call` would: ~/save_checkpoint (std_srvs/Trigger), ~/set_learning and
~/set_explore (std_srvs/SetBool). Prints one JSON list of the answers. Used by tests/rclpy.rs."""

import argparse
import json
import sys

import rclpy
from std_srvs.srv import SetBool, Trigger


def call(node, client, request, timeout):
    if not client.wait_for_service(timeout_sec=timeout):
        raise SystemExit(f"no service {client.srv_name}")
    for attempt in range(5):
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout / 5)
        if future.result() is not None:
            r = future.result()
            return {"service": client.srv_name, "success": r.success, "message": r.message}
        print(f"{client.srv_name}: no answer on attempt {attempt}", file=sys.stderr)
    raise SystemExit(f"{client.srv_name}: no answer")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--node", required=True, help="e.g. /apc")
    p.add_argument("--timeout", type=float, default=20.0)
    args = p.parse_args()
    rclpy.init()
    node = rclpy.create_node("apc_test_services")
    save = node.create_client(Trigger, f"{args.node}/save_checkpoint")
    learning = node.create_client(SetBool, f"{args.node}/set_learning")
    explore = node.create_client(SetBool, f"{args.node}/set_explore")
    answers = [
        call(node, save, Trigger.Request(), args.timeout),
        call(node, learning, SetBool.Request(data=False), args.timeout),
        call(node, explore, SetBool.Request(data=False), args.timeout),
        call(node, learning, SetBool.Request(data=True), args.timeout),
    ]
    print(json.dumps(answers))
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
