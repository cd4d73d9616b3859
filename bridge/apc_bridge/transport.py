"""Publishing and subscribing with ROS 2 semantics over one of two transports.

- `CycloneTransport` (the default without a ROS install): Cyclone DDS from PyPI, which bundles
  its C library. ROS 2 names are applied here: topic `/odom` becomes the DDS topic `rt/odom`,
  and the type names come from the IDL mirrors in `msgs`.
- `RclpyTransport` (`--transport rclpy`, or `auto` where a ROS 2 install is sourced, i.e.
  ROS_DISTRO is set, and rclpy imports): rclpy publishers and subscriptions, on Fast DDS with
  Jazzy's default RMW; the bridge's mirror objects are converted field by field to the rclpy
  classes. apc_rl's own messages then need the apc_rl package built: in the sourced workspace
  (colcon), or into the project's venv with rclpy from PyPI (`make ros`, docs/ROS.md). `auto`
  does not pick rclpy merely because the venv holds PyPI's rclpy, so Cyclone DDS stays the
  default without a ROS install.

QoS is built in one place (`Qos`): ROS 2's default is reliable, volatile, keep-last 10; latched
topics such as /track are transient-local. ros2-client and rclcpp agree with both.

Callbacks run on the transport's own threads (Cyclone's listener threads or an rclpy executor
thread); receivers hand messages to their consumers through thread-safe queues.
"""

import dataclasses
import importlib
import logging
import os
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

log = logging.getLogger(__name__)

# How long a closing transport waits, in all, for its reliable readers to acknowledge what it
# wrote, so that the last messages (an episode's final StepFeedback) reach the node before the
# writers go away.
CLOSE_ACK_S = 2.0


def _await_acks(reliable: list[tuple[str, Any]], acked: Callable[[Any, float], bool]) -> None:
    """Waits, CLOSE_ACK_S in all, for each writer's readers to acknowledge what it wrote
    (`acked(writer, seconds)`), and warns naming each topic left unacknowledged."""
    deadline = time.monotonic() + CLOSE_ACK_S
    for name, writer in reliable:
        if not acked(writer, max(0.0, deadline - time.monotonic())):
            log.warning("%s: not every reader acknowledged the last messages", name)


@dataclass
class Publisher:
    """A publisher on either transport."""

    publish: Callable[[Any], None]
    #: how many subscriptions are matched right now (discovery has completed with them)
    subscriber_count: Callable[[], int]


@dataclass(frozen=True)
class Qos:
    """The QoS of one topic, in ROS 2 terms."""

    reliable: bool = True
    transient_local: bool = False
    depth: int = 10


RELIABLE = Qos()
LATCHED = Qos(transient_local=True, depth=1)


def resolve(namespace: str, topic: str) -> str:
    """ROS name resolution for the names this bridge uses: `/odom` in namespace `env0` is
    `/env0/odom`; without a namespace it stays `/odom`."""
    topic = "/" + topic.strip("/")
    ns = namespace.strip("/")
    return f"/{ns}{topic}" if ns else topic


def domain_id() -> int:
    """ROS_DOMAIN_ID as ROS 2 reads it (0 when unset or empty), by the rule the Rust side
    (`apc_rl::ros::domain`) uses: digits only, surrounding whitespace allowed, 0-232; anything
    else is an error naming the value, never a fall-back to domain 0."""
    raw = (os.environ.get("ROS_DOMAIN_ID") or "").strip()
    if not raw:
        return 0
    if not (raw.isascii() and raw.isdigit()):
        raise ValueError(f"ROS_DOMAIN_ID={raw!r} is not an integer (a DDS domain is 0-232)")
    value = int(raw)
    if value > 232:
        raise ValueError(f"ROS_DOMAIN_ID={value} is outside 0-232")
    return value


class CycloneTransport:
    """ROS 2 topics over Cyclone DDS (PyPI `cyclonedds`), no ROS install needed."""

    name = "cyclonedds"

    def __init__(self, domain: int | None = None):
        from cyclonedds.domain import DomainParticipant

        self._participant = DomainParticipant(domain_id() if domain is None else domain)
        self._topics: dict[str, Any] = {}
        self._entities: list[Any] = []
        self._reliable: list[tuple[str, Any]] = []

    def _qos(self, qos: Qos):
        from cyclonedds.core import Policy
        from cyclonedds.core import Qos as DdsQos
        from cyclonedds.util import duration

        reliability = (
            Policy.Reliability.Reliable(duration(milliseconds=100))
            if qos.reliable
            else Policy.Reliability.BestEffort
        )
        durability = (
            Policy.Durability.TransientLocal if qos.transient_local else Policy.Durability.Volatile
        )
        return DdsQos(reliability, durability, Policy.History.KeepLast(qos.depth))

    def _topic(self, name: str, cls: type, qos: Qos):
        from cyclonedds.topic import Topic

        dds_name = "rt" + name
        topic = self._topics.get(dds_name)
        if topic is None:
            topic = Topic(self._participant, dds_name, cls, qos=self._qos(qos))
            self._topics[dds_name] = topic
        return topic

    def publisher(self, name: str, cls: type, qos: Qos = RELIABLE) -> Publisher:
        from cyclonedds.pub import DataWriter

        writer = DataWriter(self._participant, self._topic(name, cls, qos), qos=self._qos(qos))
        self._entities.append(writer)
        if qos.reliable:
            self._reliable.append((name, writer))
        return Publisher(writer.write, lambda: len(writer.get_matched_subscriptions()))

    def subscribe(
        self, name: str, cls: type, callback: Callable[[Any], None], qos: Qos = RELIABLE
    ) -> Any:
        """Calls `callback` with each sample of `name`; returns the DataReader."""
        from cyclonedds.core import Listener
        from cyclonedds.sub import DataReader

        def on_data_available(reader):
            # Cyclone may call a listener while its reader is being deleted (the transport's
            # close): the entity is then gone (None), and there is nothing left to take.
            if reader is None:
                return
            for sample in reader.take(N=64):
                # A writer that goes away (unregister / dispose) arrives as an InvalidSample
                # with no data: that is a lifecycle event, not a message.
                if not isinstance(sample, cls):
                    continue
                try:
                    callback(sample)
                except Exception:  # a consumer's bug must not kill Cyclone's thread
                    log.exception("callback for %s failed", name)

        reader = DataReader(
            self._participant,
            self._topic(name, cls, qos),
            qos=self._qos(qos),
            listener=Listener(on_data_available=on_data_available),
        )
        self._entities.append(reader)
        return reader

    def close(self) -> None:
        from cyclonedds.util import duration

        _await_acks(self._reliable, lambda w, s: w.wait_for_acks(duration(seconds=s)))
        self._reliable.clear()
        self._entities.clear()
        self._topics.clear()


class RclpyTransport:
    """ROS 2 topics through rclpy, for machines with ROS 2 Jazzy sourced."""

    name = "rclpy"

    def __init__(self, node_name: str = "apc_bridge"):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        if not rclpy.ok():
            rclpy.init()
        self._node = rclpy.create_node(node_name)
        # One executor thread: the callbacks only hand messages to queues, so nothing is gained
        # by running them in parallel, and rclpy's MultiThreadedExecutor made every lock-step
        # answer arrive 4-46 ms late at the median, up to 0.5 s (docs/ROS.md); this one 0.4 ms.
        self._reliable: list[tuple[str, Any]] = []
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self._node)
        self._thread = threading.Thread(target=self._executor.spin, daemon=True)
        self._thread.start()

    @staticmethod
    def _ros_class(cls: type):
        pkg, _msg, _dds, name = cls.__idl_typename__.split("::")
        try:
            module = importlib.import_module(f"{pkg}.msg")
        except ImportError as err:
            raise RuntimeError(
                f"rclpy cannot import {pkg}.msg: build the {pkg} package (make ros builds "
                f"apc_rl's into the venv; colcon in a ROS workspace) or run with --transport "
                f"cyclonedds"
            ) from err
        return getattr(module, name.rstrip("_"))

    def _profile(self, qos: Qos):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=qos.depth,
            reliability=ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL
            if qos.transient_local
            else DurabilityPolicy.VOLATILE,
        )

    def publisher(self, name: str, cls: type, qos: Qos = RELIABLE) -> Publisher:
        ros_cls = self._ros_class(cls)
        pub = self._node.create_publisher(ros_cls, name, self._profile(qos))
        if qos.reliable:
            self._reliable.append((name, pub))
        return Publisher(lambda msg: pub.publish(to_ros(msg, ros_cls())), pub.get_subscription_count)

    def subscribe(
        self, name: str, cls: type, callback: Callable[[Any], None], qos: Qos = RELIABLE
    ) -> None:
        ros_cls = self._ros_class(cls)
        self._node.create_subscription(
            ros_cls, name, lambda m: callback(from_ros(m, cls)), self._profile(qos)
        )

    def rmw_implementation(self) -> str:
        return self._rclpy.get_rmw_implementation_identifier()

    def close(self) -> None:
        from rclpy.duration import Duration

        # The last messages acknowledged first (a matched reliable reader), then the executor
        # stopped, its spin thread joined, the node and the context torn down: a spin thread
        # still running at interpreter exit aborts inside rcl ("terminate called").
        _await_acks(self._reliable, lambda p, s: p.wait_for_all_acked(Duration(seconds=s)))
        self._executor.shutdown(timeout_sec=2.0)
        self._thread.join(timeout=2.0)
        self._node.destroy_node()
        self._rclpy.try_shutdown()


def to_ros(mirror: Any, ros_msg: Any) -> Any:
    """Copy a mirror dataclass into an rclpy message of the same type, recursively."""
    for f in dataclasses.fields(mirror):
        value = getattr(mirror, f.name)
        if dataclasses.is_dataclass(value):
            to_ros(value, getattr(ros_msg, f.name))
        elif isinstance(value, list) and value and dataclasses.is_dataclass(value[0]):
            item_cls = _ros_item_class(ros_msg, f.name)
            setattr(ros_msg, f.name, [to_ros(item, item_cls()) for item in value])
        else:
            setattr(ros_msg, f.name, value)
    return ros_msg


def _ros_item_class(ros_msg: Any, field_name: str):
    # rosidl's Python classes describe sequence element types in SLOT_TYPES.
    slot = dict(zip(ros_msg.__slots__, ros_msg.SLOT_TYPES))["_" + field_name]
    value_type = slot.value_type
    module = importlib.import_module(".".join(value_type.namespaces))
    return getattr(module, value_type.name)


def from_ros(ros_msg: Any, cls: type) -> Any:
    """Build a mirror dataclass from an rclpy message, recursively."""
    template = cls()
    kwargs = {}
    for f in dataclasses.fields(cls):
        value = getattr(ros_msg, f.name)
        default = getattr(template, f.name)
        if dataclasses.is_dataclass(default):
            kwargs[f.name] = from_ros(value, type(default))
        elif isinstance(value, (list, tuple)) and value and hasattr(value[0], "__slots__"):
            item_cls = _mirror_item_class(cls, f.name)
            kwargs[f.name] = [from_ros(v, item_cls) for v in value]
        elif hasattr(value, "tolist"):  # array.array (sequences) and numpy arrays (float64[36])
            kwargs[f.name] = value.tolist()
        elif isinstance(value, tuple):
            kwargs[f.name] = list(value)
        else:
            kwargs[f.name] = value
    return cls(**kwargs)


def _mirror_item_class(cls: type, field_name: str):
    from typing import get_type_hints

    hint = get_type_hints(cls, include_extras=True)[field_name]
    # cyclonedds' sequence[T] is Annotated[list[T], ...]
    inner = hint.__origin__ if hasattr(hint, "__metadata__") else hint
    return inner.__args__[0]


def make_transport(kind: str = "auto"):
    """`auto`: rclpy where ROS 2 is sourced (ROS_DISTRO set) and rclpy imports, else Cyclone DDS."""
    if kind not in ("auto", "rclpy", "cyclonedds"):
        raise ValueError(f"transport {kind!r}: expected auto, rclpy or cyclonedds")
    domain = domain_id()  # the strict ROS_DOMAIN_ID rule, for both transports
    if kind == "rclpy" or (kind == "auto" and os.environ.get("ROS_DISTRO")):
        try:
            transport = RclpyTransport()
            log.info("transport: rclpy, %s (domain %d)",
                     transport.rmw_implementation(), domain)
            return transport
        except ImportError as err:
            if kind == "rclpy":
                raise RuntimeError(
                    f"--transport rclpy: rclpy does not import ({err}); source ROS 2, or install "
                    "rclpy from PyPI into this venv (make ros)"
                ) from err
    log.info("transport: Cyclone DDS (domain %d)", domain)
    return CycloneTransport()
