"""The IDL mirrors are ROS 2's messages on the wire: same fields, same order, same CDR bytes."""

import dataclasses

import pytest
from rosbags.typesys import Stores, get_typestore

from apc_bridge import msgs
from apc_bridge.bag import typestore

MIRRORS = [
    msgs.Time, msgs.Header, msgs.MultiArrayDimension, msgs.MultiArrayLayout,
    msgs.Float64MultiArray, msgs.Point, msgs.Quaternion, msgs.Vector3, msgs.Pose,
    msgs.PoseWithCovariance, msgs.PoseStamped, msgs.Twist, msgs.TwistStamped,
    msgs.TwistWithCovariance, msgs.JointState, msgs.Odometry, msgs.Path, msgs.Clock,
    msgs.StepFeedback,
]


def sample(cls):
    """An instance with every field set to something other than its default."""
    values = {}
    for i, f in enumerate(dataclasses.fields(cls)):
        default = getattr(cls(), f.name)
        if dataclasses.is_dataclass(default):
            values[f.name] = sample(type(default))
        elif isinstance(default, bool):
            values[f.name] = True
        elif isinstance(default, int):
            values[f.name] = 7 + i
        elif isinstance(default, float):
            values[f.name] = 0.5 + i
        elif isinstance(default, str):
            values[f.name] = f"name_{i}"
        elif isinstance(default, list) and len(default) == 36:
            values[f.name] = [float(k) for k in range(36)]
        elif isinstance(default, list):
            hint = msgs.__dict__[cls.__name__].__annotations__[f.name]
            inner = hint.__metadata__[0].subtype if hasattr(hint, "__metadata__") else None
            if inner is str:
                values[f.name] = ["a", "bc", "def"]
            elif dataclasses.is_dataclass(inner):
                values[f.name] = [sample(inner), sample(inner)]
            else:
                values[f.name] = [1.5, -2.25, 3.0]
    return cls(**values)


@pytest.mark.parametrize("cls", MIRRORS, ids=lambda c: c.__name__)
def test_mirror_fields_match_the_ros2_definition_in_order(cls):
    store = typestore()
    name = msgs.ros_type_name(cls)
    ros_fields = [field_name for field_name, _ in store.fielddefs[name][1]]
    assert [f.name for f in dataclasses.fields(cls)] == ros_fields


@pytest.mark.parametrize("cls", MIRRORS, ids=lambda c: c.__name__)
def test_mirror_serialises_to_the_same_cdr_bytes_as_rosbags(cls):
    store = typestore()
    name = msgs.ros_type_name(cls)
    wire = sample(cls).serialize()
    assert wire[:4] == b"\x00\x01\x00\x00", "CDR little endian, as ROS 2 sends it"
    decoded = store.deserialize_cdr(wire, name)
    assert store.serialize_cdr(decoded, name) == wire


def test_dds_type_names_follow_rosidl():
    assert msgs.JointState.__idl_typename__ == "sensor_msgs::msg::dds_::JointState_"
    assert msgs.Odometry.__idl_typename__ == "nav_msgs::msg::dds_::Odometry_"
    assert msgs.StepFeedback.__idl_typename__ == "apc_rl::msg::dds_::StepFeedback_"
    assert msgs.ros_type_name(msgs.Float64MultiArray) == "std_msgs/msg/Float64MultiArray"


def test_step_feedback_round_trips_with_its_values():
    store = typestore()
    feedback = msgs.StepFeedback(
        header=msgs.Header(stamp=msgs.Time.from_ns(1_500_000_000_123)),
        reward=-0.25, terminated=True, success=True, episode=4, step=17,
    )
    decoded = store.deserialize_cdr(feedback.serialize(), "apc_rl/msg/StepFeedback")
    assert (decoded.reward, decoded.terminated, decoded.truncated) == (-0.25, True, False)
    assert (decoded.episode, decoded.step) == (4, 17)
    assert decoded.header.stamp.sec == 1500 and decoded.header.stamp.nanosec == 123


def test_standard_types_are_jazzys_own():
    # the standard mirrors are checked against the stock Jazzy store, not one we extended
    stock = get_typestore(Stores.ROS2_JAZZY)
    for cls in MIRRORS[:-1]:
        assert msgs.ros_type_name(cls) in stock.fielddefs


def test_ros_domain_id_is_read_by_the_node_s_rule(monkeypatch):
    import pytest

    from apc_bridge.transport import domain_id

    for raw, expected in [(None, 0), ("", 0), (" 7 ", 7), ("232", 232)]:
        if raw is None:
            monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
        else:
            monkeypatch.setenv("ROS_DOMAIN_ID", raw)
        assert domain_id() == expected
    for raw in ["233", "-1", "+4", "4_2", "abc", "4.2"]:
        monkeypatch.setenv("ROS_DOMAIN_ID", raw)
        with pytest.raises(ValueError, match="ROS_DOMAIN_ID"):
            domain_id()
