"""The reader of `apc bench dds-sizes` on Cyclone DDS or rclpy (Fast DDS): for each sample size
in turn, take the samples of `std_msgs/msg/UInt8MultiArray` from `/apc_sizes/b{size}`, check
each one's index (its first 8 bytes, little-endian) and content (the index's low byte
repeated), and print one JSON line: how many arrived whole, whether in order, the wall-clock
times of the first and the last. A size is reported once every sample came or `idle_s` passed
without one; the writer moves on to the next size when it reads the line.

Each transport's own message objects are read as they arrive (rclpy's `array('B')`, Cyclone's
sequence), so the figure is what a user of that client gets."""

import json
import queue
import sys
import time

from .msgs import UInt8MultiArray


def check(data, size: int) -> int:
    """The sample's index; ValueError naming what is wrong with it."""
    data = bytes(data)
    if len(data) != size:
        raise ValueError(f"{len(data)} bytes, expected {size}")
    n = min(8, size)
    index = int.from_bytes(data[:n], "little")
    fill = index & 0xFF
    if data[n:] != bytes([fill]) * (size - n):
        raise ValueError(f"sample {index}: its content is damaged")
    return index


def run(transport: str, sizes: list[int], samples: int, best_effort: bool, idle_s: float) -> int:
    arrivals: dict[int, queue.Queue] = {s: queue.Queue() for s in sizes}
    keep = []
    if transport == "rclpy":
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import UInt8MultiArray as RosUInt8MultiArray
        import threading

        rclpy.init()
        node = rclpy.create_node("apc_sizes_reader")
        profile = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=max(samples, 1),
            reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        for size in sizes:
            q = arrivals[size]
            keep.append(node.create_subscription(
                RosUInt8MultiArray, f"/apc_sizes/b{size}",
                lambda m, q=q: q.put((time.time_ns(), m.data)), profile))
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        threading.Thread(target=executor.spin, daemon=True).start()

        def matched():
            return all(sub.get_publisher_count() > 0 for sub in keep)
    else:
        from .transport import CycloneTransport, Qos

        t = CycloneTransport()
        qos = Qos(reliable=not best_effort, depth=max(samples, 1))
        readers = []
        for size in sizes:
            q = arrivals[size]
            readers.append(t.subscribe(f"/apc_sizes/b{size}", UInt8MultiArray,
                                       lambda m, q=q: q.put((time.time_ns(), m.data)), qos))
        keep.append(t)

        def matched():
            return all(len(r.get_matched_publications()) > 0 for r in readers)
    # Every subscription matched its writer before the writer sends (a volatile reader that
    # matches late would start at the writer's newest sample).
    deadline = time.monotonic() + 60
    while not matched():
        if time.monotonic() > deadline:
            raise SystemExit("the writer of every size never matched")
        time.sleep(0.05)
    print(json.dumps({"ready": True}, separators=(",", ":")), flush=True)
    for size in sizes:
        report = {"size": size, "expected": samples, "received": 0, "in_order": True,
                  "first_ns": 0, "last_ns": 0, "error": None}
        seen, nxt = set(), 0
        timeout = idle_s * 4
        while report["received"] < samples:
            try:
                now, data = arrivals[size].get(timeout=timeout)
            except queue.Empty:
                break
            timeout = idle_s
            try:
                i = check(data, size)
            except ValueError as err:
                report["error"] = report["error"] or str(err)
                continue
            if i in seen or i >= samples:
                report["error"] = report["error"] or f"sample {i} twice or out of range"
                continue
            seen.add(i)
            report["in_order"] = report["in_order"] and i >= nxt
            nxt = i + 1
            report["received"] += 1
            report["first_ns"] = report["first_ns"] or now
            report["last_ns"] = now
        print(json.dumps(report), flush=True)
    sys.stdout.flush()
    return 0
