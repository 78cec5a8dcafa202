"""Run records: rosbag2 bags in MCAP storage, written and read with ``rosbags`` (no rclpy here).

A record is what ``origami_arm_vs_launch --record DIR`` writes (the recorder child,
:mod:`origami_arm_vs.nodes.recorder`, subscribes to every topic and hands the raw CDR bytes of
each message to :class:`RecordWriter`): a rosbag2 directory (``metadata.yaml`` + one ``.mcap``
file, metadata version 8) that ``ros2 bag play``/``ros2 bag info`` on a Jazzy install and
Foxglove open as they are. Each connection carries its message definition (from rosbags' Jazzy
type store) and the QoS the publishers offered, so a replay uses the same reliability and
durability.

The package's own messages are ``std_msgs/msg/Float64MultiArray`` on the wire and are recorded
as such; the first layout label (``origami_arm_vs/<Name>``) says which ``msg_defs`` type one is,
and :func:`package_message` decodes it with :mod:`origami_arm_vs.codec`.

Raw camera images are left out unless asked for (``sensor_msgs/msg/Image`` on any topic; then
every ``image_every``-th of each topic is kept), which keeps a 60 s run at a few MB.
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass
from typing import Iterator, Mapping, Sequence

from origami_arm_vs.codec import codec_for
from origami_arm_vs.errors import OrigamiArmError

PACKAGE_LABEL = "origami_arm_vs/"
IMAGE_TYPES = frozenset({"sensor_msgs/msg/Image"})
METADATA_VERSION = 8      #: rosbag2 metadata version: read by Iron, Jazzy and later


class RecordError(OrigamiArmError):
    """A record that cannot be written or read (message says why)."""


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _qos(profile: Mapping):
    """A rosbags ``Qos`` from a plain mapping (the rmw enum numbers, as rclpy's policies have them)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    zero = QosTime(sec=0, nsec=0)
    return Qos(history=QosHistory(int(profile.get("history", 1))), depth=int(profile.get("depth", 10)),
               reliability=QosReliability(int(profile.get("reliability", 1))),
               durability=QosDurability(int(profile.get("durability", 2))),
               deadline=zero, lifespan=zero, liveliness=QosLiveliness(int(profile.get("liveliness", 1))),
               liveliness_lease_duration=zero, avoid_ros_namespace_conventions=False)


class RecordWriter:
    """One rosbag2 (MCAP) directory being written; topics are added as they are discovered."""

    def __init__(self, path, include_images: bool = False, image_every: int = 1):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = pathlib.Path(path)
        if self.path.exists():
            raise RecordError(f"record directory {self.path} exists already: give a new one")
        if int(image_every) < 1:
            raise RecordError(f"image_every must be >= 1, got {image_every}")
        self.include_images = bool(include_images)
        self.image_every = int(image_every)
        self._store = _typestore()
        self._writer = Writer(self.path, version=METADATA_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections: dict = {}
        self._seen: dict[str, int] = {}
        self.counts: dict[str, int] = {}

    def wants(self, msgtype: str) -> bool:
        """Whether topics of this type are recorded (raw images only when asked for)."""
        if msgtype in IMAGE_TYPES and not self.include_images:
            return False
        return msgtype in self._store.types

    def add_topic(self, topic: str, msgtype: str, qos_profiles: Sequence[Mapping] = ()) -> bool:
        """Start recording ``topic`` (absolute name) of ``msgtype`` (``pkg/msg/Name``); False if
        the type is not recorded or unknown to the type store."""
        if topic in self._connections:
            return True
        if not self.wants(msgtype):
            return False
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self._store, offered_qos_profiles=[_qos(q) for q in qos_profiles])
        self.counts[topic] = 0
        self._seen[topic] = 0
        return True

    def write(self, topic: str, stamp_ns: int, data: bytes) -> bool:
        """Append one message (its serialized CDR bytes) received at ``stamp_ns``; False if it was
        decimated away (images) or the topic is not recorded."""
        conn = self._connections.get(topic)
        if conn is None:
            return False
        self._seen[topic] += 1
        if conn.msgtype in IMAGE_TYPES and (self._seen[topic] - 1) % self.image_every:
            return False
        self._writer.write(conn, int(stamp_ns), bytes(data))
        self.counts[topic] += 1
        return True

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


@dataclass(frozen=True)
class RecordedMessage:
    topic: str
    msgtype: str
    stamp_ns: int        #: receive time at the recorder (ns, ROS time)
    raw: bytes           #: serialized CDR
    msg: object          #: deserialized by rosbags (attribute access as in rclpy)


def read_record(path, topics: Sequence[str] | None = None) -> Iterator[RecordedMessage]:
    """Every message of a record in time order (optionally only ``topics``)."""
    from rosbags.rosbag2 import Reader

    path = pathlib.Path(path)
    if not (path / "metadata.yaml").is_file():
        raise RecordError(f"{path} is not a rosbag2 directory (no metadata.yaml)")
    store = _typestore()
    with Reader(path) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, stamp, raw in reader.messages(connections=conns):
            yield RecordedMessage(conn.topic, conn.msgtype, int(stamp), bytes(raw),
                                  store.deserialize_cdr(raw, conn.msgtype))


def topic_counts(path) -> dict[str, int]:
    """Messages per topic as the record's index says (rosbags reader)."""
    from rosbags.rosbag2 import Reader

    path = pathlib.Path(path)
    if not (path / "metadata.yaml").is_file():
        raise RecordError(f"{path} is not a rosbag2 directory (no metadata.yaml)")
    with Reader(path) as reader:
        counts: dict[str, int] = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        return counts


def package_message(msg) -> tuple[str, dict] | None:
    """``(name, fields)`` of a recorded Float64MultiArray that carries a package message (its
    first layout label is ``origami_arm_vs/<Name>``), else ``None`` (e.g. tendons/command)."""
    dims = getattr(getattr(msg, "layout", None), "dim", None)
    if not dims or not str(dims[0].label).startswith(PACKAGE_LABEL):
        return None
    name = str(dims[0].label)[len(PACKAGE_LABEL):]
    try:
        fields = codec_for(name).decode([(d.label, int(d.size), int(d.stride)) for d in dims],
                                        [float(x) for x in msg.data], data_offset=int(msg.layout.data_offset))
    except (OrigamiArmError, KeyError):
        return None
    return name, fields
