"""A real rclpy client (PyPI's ROS 2 Jazzy, Fast DDS) drives `apc run` with node.lifecycle
through every transition, as `ros2 lifecycle set` would, and checks each answer against rclpy's
own lifecycle node (rcl_lifecycle) in the same states: the states, the transition graph and the
available transitions must be the same lists, id for id and label for label. It records the
node's ~/transition_event and its /diagnostics software-stop message in each state, and whether the
checkpoint file was written by the time deactivate answered. Prints one JSON object. Used by
tests/rclpy.rs."""

import argparse
import json
import os
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode
from lifecycle_msgs.msg import Transition, TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetAvailableStates, GetAvailableTransitions, GetState
from diagnostic_msgs.msg import DiagnosticArray

from client import call  # tests/rclpy/client.py


def states(r):
    return [(s.id, s.label) for s in r.available_states]


def transitions(r):
    return [(t.transition.id, t.transition.label, t.start_state.id, t.start_state.label,
             t.goal_state.id, t.goal_state.label) for t in r.available_transitions]


class Lifecycle:
    """The lifecycle services of one node."""

    def __init__(self, client_node, name):
        c = client_node.create_client
        self.node = client_node
        self.change = c(ChangeState, f"{name}/change_state")
        self.get = c(GetState, f"{name}/get_state")
        self.states = c(GetAvailableStates, f"{name}/get_available_states")
        self.available = c(GetAvailableTransitions, f"{name}/get_available_transitions")
        self.graph = c(GetAvailableTransitions, f"{name}/get_transition_graph")

    def call(self, client, request, timeout):
        return call(self.node, client, request, timeout)

    def set(self, timeout, label="", id=0):
        r = self.call(self.change, ChangeState.Request(transition=Transition(id=id, label=label)),
                      timeout)
        return r.success

    def state(self, timeout):
        s = self.call(self.get, GetState.Request(), timeout).current_state
        return (s.id, s.label)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--node", required=True, help="e.g. /apc")
    p.add_argument("--checkpoint", help="the checkpoint file deactivate writes")
    p.add_argument("--configure-fails", action="store_true",
                   help="only configure, expected to fail, then shut down")
    p.add_argument("--timeout", type=float, default=30.0)
    args = p.parse_args()
    t = args.timeout
    rclpy.init()
    client = rclpy.create_node("apc_test_lifecycle")
    # the reference: rclpy's lifecycle node, spun on its own executor between calls
    ref_node = LifecycleNode("apc_test_reference")
    ref_exec = SingleThreadedExecutor()
    ref_exec.add_node(ref_node)

    events = []
    client.create_subscription(
        TransitionEvent, f"{args.node}/transition_event",
        lambda m: events.append([m.transition.id, m.transition.label, m.start_state.label,
                                 m.goal_state.label]), 10)
    status = []

    def diagnostics(m):
        for s in m.status:
            if s.hardware_id == args.node and s.name.endswith("software stop"):
                status.append(s.message)

    client.create_subscription(DiagnosticArray, "/diagnostics", diagnostics, 10)

    apc = Lifecycle(client, args.node)
    ref = Lifecycle(client, "/apc_test_reference")

    import threading
    stop = threading.Event()
    spinner = threading.Thread(daemon=True, target=lambda: [
        ref_exec.spin_once(timeout_sec=0.02) for _ in iter(stop.is_set, True)])
    spinner.start()

    def stop_now():
        """The software stop's message of a report published after this call (None if none)."""
        status.clear()
        deadline = time.monotonic() + 5.0
        while len(status) < 2 and time.monotonic() < deadline:
            rclpy.spin_once(client, timeout_sec=0.05)
        return status[-1] if status else None

    def compare(what):
        """Our available transitions against the reference's, in the same state."""
        ours = transitions(apc.call(apc.available, GetAvailableTransitions.Request(), t))
        theirs = transitions(ref.call(ref.available, GetAvailableTransitions.Request(), t))
        out["available"][what] = {"ours": ours, "same": ours == theirs}

    out = {"available": {}}
    out["initial"] = apc.state(t)
    # the subscription to the event topic matched before the first transition
    deadline = time.monotonic() + 5.0
    while client.count_publishers(f"{args.node}/transition_event") == 0 \
            and time.monotonic() < deadline:
        rclpy.spin_once(client, timeout_sec=0.05)
    ours = states(apc.call(apc.states, GetAvailableStates.Request(), t))
    out["states_same"] = ours == states(ref.call(ref.states, GetAvailableStates.Request(), t))
    out["states"] = ours
    ours = transitions(apc.call(apc.graph, GetAvailableTransitions.Request(), t))
    out["graph_same"] = ours == transitions(ref.call(ref.graph, GetAvailableTransitions.Request(), t))
    out["graph_len"] = len(ours)
    compare("unconfigured")

    if args.configure_fails:
        out["configure"] = apc.set(t, label="configure")
        out["after_configure"] = apc.state(t)
        out["shutdown"] = apc.set(t, label="shutdown")
    else:
        out["activate_unconfigured"] = apc.set(t, id=Transition.TRANSITION_ACTIVATE)
        out["configure"] = apc.set(t, id=Transition.TRANSITION_CONFIGURE)
        ref.set(t, id=Transition.TRANSITION_CONFIGURE)
        out["inactive"] = apc.state(t)
        out["enabled_inactive"] = stop_now()
        compare("inactive")
        out["activate"] = apc.set(t, label="activate")
        ref.set(t, label="activate")
        out["active"] = apc.state(t)
        out["enabled_active"] = stop_now()
        compare("active")
        if args.checkpoint and os.path.exists(args.checkpoint):
            os.remove(args.checkpoint)
        out["deactivate"] = apc.set(t, label="deactivate")
        out["checkpoint_at_deactivate"] = bool(args.checkpoint) and os.path.exists(args.checkpoint)
        out["after_deactivate"] = apc.state(t)
        out["enabled_deactivated"] = stop_now()
        out["cleanup"] = apc.set(t, label="cleanup")
        out["after_cleanup"] = apc.state(t)
        out["configure_again"] = apc.set(t, label="configure")
        out["activate_again"] = apc.set(t, label="activate")
        out["cleanup_active"] = apc.set(t, label="cleanup")
        out["shutdown"] = apc.set(t, label="shutdown")
    # the last events
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        rclpy.spin_once(client, timeout_sec=0.05)
    out["events"] = events
    stop.set()
    spinner.join()
    print(json.dumps(out))
    ref_node.destroy_node()
    client.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
