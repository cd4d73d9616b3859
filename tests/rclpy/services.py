"""A real rclpy client (PyPI's ROS 2 Jazzy, Fast DDS) calls `apc run`'s services, as
`ros2 service call` would: ~/save_checkpoint (std_srvs/Trigger), ~/set_learning and
~/set_explore (std_srvs/SetBool). Prints one JSON list of the answers. Used by tests/rclpy.rs."""

import argparse
import json

import rclpy
from std_srvs.srv import SetBool, Trigger

from client import call  # tests/rclpy/client.py


def answer(node, client, request, timeout):
    r = call(node, client, request, timeout)
    return {"service": client.srv_name, "success": r.success, "message": r.message}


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
        answer(node, save, Trigger.Request(), args.timeout),
        answer(node, learning, SetBool.Request(data=False), args.timeout),
        answer(node, explore, SetBool.Request(data=False), args.timeout),
        answer(node, learning, SetBool.Request(data=True), args.timeout),
    ]
    print(json.dumps(answers))
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
