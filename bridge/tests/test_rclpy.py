"""The bridge on real rclpy (PyPI's ROS 2 Jazzy, rmw_fastrtps_cpp) with apc_rl's interfaces as
rosidl generated them (`make ros` builds them into the venv): the rclpy classes carry the same
fields and the same CDR bytes as the mirrors, rclpy and Cyclone DDS talk to each other, and
`auto` keeps Cyclone DDS as the default where no ROS install is sourced."""

import queue
import time

import pytest
from apc_bridge import msgs, transport
from apc_bridge.transport import RELIABLE, CycloneTransport, RclpyTransport, from_ros, to_ros

from rclpy.serialization import serialize_message  # PyPI's rclpy is in the venv (make venv)
from test_msgs import MIRRORS, sample


@pytest.mark.parametrize("cls", MIRRORS, ids=lambda c: c.__name__)
def test_rclpy_class_round_trips_the_mirror_and_sends_the_same_bytes(cls):
    ros_cls = RclpyTransport._ros_class(cls)
    mirror = sample(cls)
    ros_msg = to_ros(mirror, ros_cls())
    assert from_ros(ros_msg, cls) == mirror
    # rosidl's typesupport (Fast CDR) puts it on the wire as the mirror does: the same length and
    # the same values (the alignment padding is not compared: Fast CDR leaves it uninitialised)
    wire = serialize_message(ros_msg)
    assert len(wire) == len(mirror.serialize())
    assert cls.deserialize(wire) == mirror


def test_apc_rl_interfaces_are_the_rosidl_generated_package():
    from apc_rl.msg import ActorSelection, StepFeedback, TrainingStatus

    assert StepFeedback.__module__.startswith("apc_rl.msg")
    status = TrainingStatus()
    assert "latents_out_of_bound" in status.get_fields_and_field_types()
    assert ActorSelection().get_fields_and_field_types()["q_values"] == "sequence<double>"


def test_auto_stays_on_cyclone_dds_without_a_sourced_ros(monkeypatch, domain):
    monkeypatch.delenv("ROS_DISTRO", raising=False)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    t = transport.make_transport("auto")
    try:
        assert isinstance(t, CycloneTransport)
    finally:
        t.close()


def test_rclpy_transport_reports_its_rmw_and_rejects_a_bad_domain(monkeypatch, domain):
    monkeypatch.setenv("ROS_DOMAIN_ID", "300")
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID=300"):
        transport.make_transport("rclpy")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    t = transport.make_transport("rclpy")
    try:
        assert t.rmw_implementation() == "rmw_fastrtps_cpp"
    finally:
        t.close()


def test_rclpy_and_cyclone_dds_exchange_step_feedback_both_ways(monkeypatch, domain):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    ros, cyclone = RclpyTransport(), CycloneTransport()
    try:
        to_cyclone, to_ros_side = queue.Queue(), queue.Queue()
        cyclone.subscribe("/apc/step", msgs.StepFeedback, to_cyclone.put, RELIABLE)
        ros.subscribe("/apc/back", msgs.StepFeedback, to_ros_side.put, RELIABLE)
        ros_pub = ros.publisher("/apc/step", msgs.StepFeedback, RELIABLE)
        cyc_pub = cyclone.publisher("/apc/back", msgs.StepFeedback, RELIABLE)
        deadline = time.monotonic() + 20
        while (ros_pub.subscriber_count() == 0 or cyc_pub.subscriber_count() == 0) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert ros_pub.subscriber_count() >= 1 and cyc_pub.subscriber_count() >= 1, "no discovery"
        # a writer that sees its reader matched does not mean the reader has matched the writer
        # yet, and a volatile reader that has not drops what came before: publish until it lands
        got = _publish_until_received(ros_pub, msgs.StepFeedback(reward=-0.75, success=True, episode=3, step=12), to_cyclone)
        assert (got.reward, got.success, got.episode, got.step) == (-0.75, True, 3, 12)
        back = _publish_until_received(cyc_pub, msgs.StepFeedback(reward=2.5, truncated=True, episode=1, step=400), to_ros_side)
        assert (back.reward, back.truncated, back.step) == (2.5, True, 400)
    finally:
        ros.close()
        cyclone.close()


def _publish_until_received(pub, msg, received, timeout=20.0):
    """Publishes `msg` every half second until `received` gets something; fails after `timeout`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pub.publish(msg)
        try:
            return received.get(timeout=0.5)
        except queue.Empty:
            continue
    pytest.fail(f"nothing arrived within {timeout} s of publishing {msg}")
