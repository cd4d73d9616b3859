"""A ListParameters call over Cyclone DDS from PyPI (the bridge's venv, no ROS client library),
against `apc run`: the request written on the service's request topic, the reply read from its
reply topic, as a Cyclone DDS peer of RustDDS sees them. The whole list is a reply of several
kB, sent in DATA_FRAGs with inline QoS. Prints one JSON object: the names of each reply.
Used by tests/rclpy.rs."""

import argparse
import json
import os
import time
from dataclasses import dataclass, field

from cyclonedds.core import Qos, Policy
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import sequence, uint64
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class ListParametersRequest(IdlStruct, typename="rcl_interfaces::srv::dds_::ListParameters_Request_"):
    """rcl_interfaces/srv/ListParameters.srv, the request"""

    prefixes: sequence[str] = field(default_factory=list)
    depth: uint64 = 0


@dataclass
class ListParametersResult(IdlStruct, typename="rcl_interfaces::msg::dds_::ListParametersResult_"):
    """rcl_interfaces/msg/ListParametersResult.msg"""

    names: sequence[str] = field(default_factory=list)
    prefixes: sequence[str] = field(default_factory=list)


@dataclass
class ListParametersResponse(IdlStruct, typename="rcl_interfaces::srv::dds_::ListParameters_Response_"):
    """rcl_interfaces/srv/ListParameters.srv, the response"""

    result: ListParametersResult = field(default_factory=ListParametersResult)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--node", required=True, help="e.g. /apc")
    p.add_argument("--calls", type=int, default=2)
    p.add_argument("--timeout", type=float, default=20.0)
    args = p.parse_args()
    qos = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)), Policy.History.KeepLast(10))
    dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0")))
    request = Topic(dp, f"rq{args.node}/list_parametersRequest", ListParametersRequest)
    reply = Topic(dp, f"rr{args.node}/list_parametersReply", ListParametersResponse)
    reader = DataReader(dp, reply, qos=qos)
    writer = DataWriter(dp, request, qos=qos)
    deadline = time.monotonic() + args.timeout
    while (not writer.get_matched_subscriptions() or not reader.get_matched_publications()) \
            and time.monotonic() < deadline:
        time.sleep(0.05)
    replies = []
    for _ in range(args.calls):
        writer.write(ListParametersRequest())
        got = None
        until = time.monotonic() + args.timeout / args.calls
        while got is None and time.monotonic() < until:
            for sample in reader.take(N=10):
                got = list(sample.result.names)
            time.sleep(0.02)
        replies.append(got)
    print(json.dumps({"replies": replies}))


if __name__ == "__main__":
    main()
