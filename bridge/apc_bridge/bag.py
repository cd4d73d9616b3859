"""Recording demonstrations as rosbag2 directories with the `rosbags` library.

The bags are what `ros2 bag record` would have written: a directory with metadata.yaml and one
.mcap file (profile ros2, `ros2msg` schemas, CDR messages), the offered QoS of every topic, and
the messages' exact wire bytes (the IDL mirrors serialise to the same CDR as rclcpp; the tests
check this against rosbags' own definitions). Two choices keep them readable everywhere:
- metadata version 8: read by Humble, Iron, Jazzy and rosbags alike (9 is Jazzy-only);
- MCAP chunks compressed with zstd inside the file (rosbag2's storage-level compression), so the
  metadata says no compression and every reader that reads MCAP reads them.
apc_rl's own message definitions (msg/*.msg) are registered with the typestore, so each
StepFeedback connection carries its full definition in the bag.
"""

import pathlib

from rosbags.interfaces import Qos as BagQos
from rosbags.interfaces import (
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from .msgs import MSG_DIR, OWN_TYPES, ros_type_name
from .transport import Qos

BAG_VERSION = 8


def typestore():
    """ROS 2 Jazzy's message types plus apc_rl's own (from msg/)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    for name in OWN_TYPES:
        path = MSG_DIR / f"{name.rsplit('/', 1)[-1]}.msg"
        if not path.exists():
            raise FileNotFoundError(f"message definition {path} is missing (needed for {name})")
        store.register(get_types_from_msg(path.read_text(), name))
    return store


def bag_qos(qos: Qos) -> BagQos:
    never = QosTime(0x7FFFFFFF, 0xFFFFFFFF)  # rclcpp's "infinite", as ros2 bag records it
    return BagQos(
        history=QosHistory.KEEP_LAST,
        depth=qos.depth,
        reliability=QosReliability.RELIABLE if qos.reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if qos.transient_local else QosDurability.VOLATILE,
        deadline=never,
        lifespan=never,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=never,
        avoid_ros_namespace_conventions=False,
    )


class BagRecorder:
    """Writes mirror messages to a new rosbag2 directory (it must not exist yet)."""

    def __init__(self, path: pathlib.Path | str, topics: list[tuple[str, type, Qos]]):
        self.path = pathlib.Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists; rosbag2 output must be a new directory")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._store = typestore()
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.open()
        self._connections = {}
        self.counts: dict[str, int] = {}
        for name, cls, qos in topics:
            self._connections[name] = self._writer.add_connection(
                name,
                ros_type_name(cls),
                typestore=self._store,
                offered_qos_profiles=[bag_qos(qos)],
            )
            self.counts[name] = 0

    def set_custom_data(self, key: str, value: str) -> None:
        self._writer.set_custom_data(key, value)

    def write(self, topic: str, msg, stamp_ns: int) -> None:
        self._writer.write(self._connections[topic], stamp_ns, msg.serialize())
        self.counts[topic] += 1

    def close(self) -> None:
        self._writer.close()

    def abort(self) -> None:
        """Leave no half-written bag behind (an interrupted recording)."""
        import shutil

        try:
            self._writer.close()
        finally:
            shutil.rmtree(self.path, ignore_errors=True)
