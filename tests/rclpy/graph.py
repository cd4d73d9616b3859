"""What a real rclpy node (PyPI's ROS 2 Jazzy, Fast DDS) sees of the ROS graph: the nodes with
their namespaces, the topics with their types, and `--node`'s own publishers, subscriptions
and services with their types (as `ros2 node info` lists them), once `--node` has appeared (or
after `--timeout` seconds); and for each of the node's topics the type hash of its endpoint (as
`ros2 topic info -v` shows it) beside the hash rclpy gives its own publisher of that type.
Prints one JSON object. Used by tests/rclpy.rs."""

import argparse
import json
import time

import rclpy


def hashes(node, name, ns, by_node):
    """{topic: {"type", "ours": the node's endpoints' hashes, "rclpy": an rclpy publisher's}}."""
    import importlib

    def get_message(ty):
        pkg, _, name = ty.split("/")
        return getattr(importlib.import_module(f"{pkg}.msg"), name)

    out = {}
    own = {}
    for kind, info in (("publishers", node.get_publishers_info_by_topic),
                       ("subscriptions", node.get_subscriptions_info_by_topic)):
        for topic, types in by_node[kind].items():
            ty = types[0]
            if ty not in own:
                own[ty] = node.create_publisher(get_message(ty), f"/apc_test_hash_{len(own)}", 1)
            ours = [str(e.topic_type_hash) for e in info(topic)
                    if e.node_name == name and e.node_namespace == ns]
            out.setdefault(topic, {"type": ty, "ours": []})["ours"] += ours
    time.sleep(0.2)
    for _ in range(5):
        rclpy.spin_once(node, timeout_sec=0.1)
    for i, (ty, pub) in enumerate(own.items()):
        theirs = [str(e.topic_type_hash)
                  for e in node.get_publishers_info_by_topic(f"/apc_test_hash_{i}")]
        for v in out.values():
            if v["type"] == ty:
                v["rclpy"] = theirs[0] if theirs else None
    return out


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--node", required=True, help="fully qualified name to wait for, e.g. /robot1/apc")
    p.add_argument("--topic", action="append", default=[], help="topics to wait for as well")
    p.add_argument("--timeout", type=float, default=30.0)
    args = p.parse_args()
    rclpy.init()
    node = rclpy.create_node("apc_test_graph")
    deadline = time.monotonic() + args.timeout
    nodes, topics = [], {}
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
        nodes = [ns.rstrip("/") + "/" + name for name, ns in node.get_node_names_and_namespaces()]
        topics = dict(node.get_topic_names_and_types())
        if args.node in nodes and all(t in topics for t in args.topic):
            break
    ns, _, name = args.node.rpartition("/")
    ns = ns or "/"
    by_node = {}
    if args.node in nodes:
        # the node's endpoints arrive with discovery: give them a moment once the node is seen
        for _ in range(20):
            rclpy.spin_once(node, timeout_sec=0.1)
        by_node = {
            "publishers": dict(node.get_publisher_names_and_types_by_node(name, ns)),
            "subscriptions": dict(node.get_subscriber_names_and_types_by_node(name, ns)),
            "services": dict(node.get_service_names_and_types_by_node(name, ns)),
        }
        by_node["hashes"] = hashes(node, name, ns, by_node)
    print(json.dumps({"nodes": sorted(nodes), "topics": {k: v for k, v in sorted(topics.items())},
                      "node": by_node}))
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
