"""A service call from an rclpy test helper: waits for the service, then retries a call that got
no answer (a reply can be lost while discovery completes), up to five times."""

import sys

import rclpy


def call(node, client, request, timeout):
    if not client.wait_for_service(timeout_sec=timeout):
        raise SystemExit(f"no service {client.srv_name}")
    for attempt in range(5):
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout / 5)
        if future.result() is not None:
            return future.result()
        print(f"{client.srv_name}: no answer on attempt {attempt}", file=sys.stderr)
    raise SystemExit(f"{client.srv_name}: no answer")
