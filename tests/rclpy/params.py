"""A real rclpy parameter client (PyPI's ROS 2 Jazzy, Fast DDS) against `apc run`: lists, gets
and sets the node's parameters through its parameter services, as `ros2 param` does. Prints one
JSON object with what each call answered. Used by tests/rclpy.rs."""

import argparse
import json

import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters

from client import call  # tests/rclpy/client.py


def value(v: ParameterValue):
    return {
        ParameterType.PARAMETER_NOT_SET: None,
        ParameterType.PARAMETER_BOOL: v.bool_value,
        ParameterType.PARAMETER_INTEGER: v.integer_value,
        ParameterType.PARAMETER_DOUBLE: v.double_value,
        ParameterType.PARAMETER_STRING: v.string_value,
        ParameterType.PARAMETER_INTEGER_ARRAY: list(v.integer_array_value),
    }.get(v.type, "?")


def double(name, x):
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=x))


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--node", required=True, help="e.g. /robot1/learner")
    p.add_argument("--timeout", type=float, default=20.0)
    args = p.parse_args()
    rclpy.init()
    node = rclpy.create_node("apc_test_params")
    get = node.create_client(GetParameters, f"{args.node}/get_parameters")
    set_ = node.create_client(SetParameters, f"{args.node}/set_parameters")
    lst = node.create_client(ListParameters, f"{args.node}/list_parameters")
    describe = node.create_client(DescribeParameters, f"{args.node}/describe_parameters")
    # The whole list (about 90 names, a 4.4 kB reply sent in DATA_FRAGs with inline QoS), twice
    # from the same client, then a prefixed one.
    whole = [list(call(node, lst, ListParameters.Request(), args.timeout).result.names)
             for _ in range(2)]
    names = list(call(node, lst, ListParameters.Request(prefixes=["node.checkpoint"]),
                      args.timeout).result.names)
    keys = ["apc.eta", "node.watchdog_timeout_ms", "sac.actor_hidden", "node.name"]
    before = call(node, get, GetParameters.Request(names=keys), args.timeout).values
    results = call(node, set_, SetParameters.Request(parameters=[
        double("apc.eta", 0.25),
        double("apc.eta", -1.0),
        double("sac.gamma", 0.9),
        Parameter(name="node.watchdog_timeout_ms",
                  value=ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=250)),
    ]), args.timeout).results
    after = call(node, get, GetParameters.Request(names=keys), args.timeout).values
    # What `ros2 param describe` shows.
    described = call(node, describe, DescribeParameters.Request(
        names=["apc.eta", "node.remote.chunk_kib"]), args.timeout).descriptors
    print(json.dumps({
        "whole": whole,
        "names": names,
        "before": dict(zip(keys, map(value, before))),
        "set": [{"ok": r.successful, "reason": r.reason} for r in results],
        "after": dict(zip(keys, map(value, after))),
        "described": [{
            "name": d.name,
            "type": d.type,
            "description": d.description,
            "constraints": d.additional_constraints,
            "read_only": d.read_only,
            "integer_range": [[r.from_value, r.to_value] for r in d.integer_range],
        } for d in described],
    }))
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
