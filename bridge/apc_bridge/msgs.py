"""IDL mirrors of the ROS 2 messages the bridge speaks, with ROS 2's DDS names.

A ROS 2 message `pkg/msg/Type` travels over DDS as the IDL struct `pkg::msg::dds_::Type_`
(rosidl's naming), serialised as plain CDR (XCDR1, little endian). These dataclasses are that
struct for Cyclone DDS from PyPI, field for field and in the upstream order, so that a bridge
without a ROS install is indistinguishable on the wire from an rclpy node. The same classes are
the bridge's in-memory messages on the rclpy transport too (converted field by field there).

Each class names the upstream .msg it mirrors; `tests/test_msgs.py` checks every one against
rosbags' own copy of the Jazzy definitions, byte for byte.
"""


from dataclasses import dataclass, field
import pathlib

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32

# --- builtin_interfaces / std_msgs ------------------------------------------------------------


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    """builtin_interfaces/msg/Time.msg"""

    sec: int32 = 0
    nanosec: uint32 = 0

    @staticmethod
    def from_ns(ns: int) -> "Time":
        return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))

    def to_ns(self) -> int:
        return int(self.sec) * 1_000_000_000 + int(self.nanosec)


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    """std_msgs/msg/Header.msg"""

    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class MultiArrayDimension(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"):
    """std_msgs/msg/MultiArrayDimension.msg"""

    label: str = ""
    size: uint32 = 0
    stride: uint32 = 0


@dataclass
class MultiArrayLayout(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    """std_msgs/msg/MultiArrayLayout.msg"""

    dim: sequence[MultiArrayDimension] = field(default_factory=list)
    data_offset: uint32 = 0


@dataclass
class UInt8MultiArray(IdlStruct, typename="std_msgs::msg::dds_::UInt8MultiArray_"):
    """std_msgs/msg/UInt8MultiArray.msg"""

    layout: MultiArrayLayout = field(default_factory=MultiArrayLayout)
    data: sequence[uint8] = field(default_factory=list)


@dataclass
class Float64MultiArray(IdlStruct, typename="std_msgs::msg::dds_::Float64MultiArray_"):
    """std_msgs/msg/Float64MultiArray.msg"""

    layout: MultiArrayLayout = field(default_factory=MultiArrayLayout)
    data: sequence[float64] = field(default_factory=list)


# --- geometry_msgs ----------------------------------------------------------------------------


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    """geometry_msgs/msg/Point.msg"""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    """geometry_msgs/msg/Quaternion.msg (w defaults to 1, as upstream)"""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    """geometry_msgs/msg/Vector3.msg"""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    """geometry_msgs/msg/Pose.msg"""

    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    """geometry_msgs/msg/PoseWithCovariance.msg"""

    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    """geometry_msgs/msg/PoseStamped.msg"""

    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    """geometry_msgs/msg/Twist.msg"""

    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
    """geometry_msgs/msg/TwistStamped.msg"""

    header: Header = field(default_factory=Header)
    twist: Twist = field(default_factory=Twist)


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    """geometry_msgs/msg/TwistWithCovariance.msg"""

    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


# --- sensor_msgs / nav_msgs -------------------------------------------------------------------


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    """sensor_msgs/msg/JointState.msg"""

    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    effort: sequence[float64] = field(default_factory=list)


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    """nav_msgs/msg/Odometry.msg"""

    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class Path(IdlStruct, typename="nav_msgs::msg::dds_::Path_"):
    """nav_msgs/msg/Path.msg"""

    header: Header = field(default_factory=Header)
    poses: sequence[PoseStamped] = field(default_factory=list)


@dataclass
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    """rosgraph_msgs/msg/Clock.msg: simulated time on /clock."""

    clock: Time = field(default_factory=Time)


# --- apc_rl's own (msg/*.msg in the repository root) ------------------------------------------


@dataclass
class StepFeedback(IdlStruct, typename="apc_rl::msg::dds_::StepFeedback_"):
    """apc_rl/msg/StepFeedback.msg: the outcome of one environment step."""

    header: Header = field(default_factory=Header)
    reward: float64 = 0.0
    terminated: bool = False
    truncated: bool = False
    success: bool = False
    episode: uint32 = 0
    step: uint32 = 0


def ros_type_name(cls: type) -> str:
    """`pkg/msg/Type`, the name ROS 2 tools (and rosbag2) use for a mirror class."""
    typename = cls.__idl_typename__  # e.g. nav_msgs::msg::dds_::Odometry_
    pkg, _msg, _dds, name = typename.split("::")
    return f"{pkg}/msg/{name.rstrip('_')}"


#: msg/ of the repository: the rosidl sources of apc_rl's own messages.
MSG_DIR = pathlib.Path(__file__).resolve().parents[2] / "msg"

#: apc_rl's own message types, by ROS name, that the bridge publishes.
OWN_TYPES = {"apc_rl/msg/StepFeedback": StepFeedback}
