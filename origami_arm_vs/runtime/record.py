"""Run records: rosbag2 bags in MCAP storage, written and read with ``rosbags`` (no rclpy here).

A record is what ``origami_arm_vs_launch --record DIR`` writes (the recorder child,
:mod:`origami_arm_vs.nodes.recorder`, subscribes to every topic and hands the raw CDR bytes of
each message to :class:`RecordWriter`): a rosbag2 directory (``metadata.yaml`` + one ``.mcap``
file, metadata version 8) that ``ros2 bag play``/``ros2 bag info`` on a Jazzy install and
Foxglove open as they are. Each connection carries its message definition (from rosbags' Jazzy
type store) and the QoS the publishers offered, so a replay uses the same reliability and
durability.

The package's own messages (``origami_arm_vs_msgs/msg/*``) are not in rosbags' Jazzy type store:
the writer adds them from the interface package's installed ``.msg`` files
(``share/origami_arm_vs_msgs/msg/`` of an ament prefix or of the venv), so their connections carry
full definitions like any standard type's. The reader takes every type it does not know from the
definition stored in the record itself, so a record decodes field by field without the package
installed. :func:`package_message` gives one as ``(name, fields)`` after the same checks a node
applies (:mod:`origami_arm_vs.messages`). Records from before the typed messages (the package's
messages as ``std_msgs/msg/Float64MultiArray``) still open, but their package messages are not
decoded (``package_message`` returns ``None`` for them).

Raw camera images are left out unless asked for (``sensor_msgs/msg/Image`` on any topic; then
every ``image_every``-th of each topic is kept), which keeps a 60 s run at a few MB.
"""

from __future__ import annotations

import os
import pathlib
import sys
from dataclasses import dataclass
from typing import Iterator, Mapping, Sequence

from origami_arm_vs.errors import OrigamiArmError, ProtocolError
from origami_arm_vs.messages import as_dict, check

MSGS_PACKAGE = "origami_arm_vs_msgs"
IMAGE_TYPES = frozenset({"sensor_msgs/msg/Image"})
METADATA_VERSION = 8      #: rosbag2 metadata version: read by Iron, Jazzy and later


class RecordError(OrigamiArmError):
    """A record that cannot be written or read (message says why)."""


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def package_msg_dir() -> pathlib.Path | None:
    """``share/origami_arm_vs_msgs/msg`` of the first ament prefix (or the venv) that has it."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + [sys.prefix]
    for prefix in prefixes:
        d = pathlib.Path(prefix) / "share" / MSGS_PACKAGE / "msg"
        if d.is_dir():
            return d
    return None


def _register_package_types(store) -> None:
    """Add the interface package's messages to ``store`` (nothing when it is not installed:
    its topics are then skipped like any type the store does not know)."""
    from rosbags.typesys import get_types_from_msg

    d = package_msg_dir()
    if d is None:
        return
    types: dict = {}
    for path in sorted(d.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"{MSGS_PACKAGE}/msg/{path.stem}"))
    store.register(types)


def _register_from_record(store, connections) -> None:
    """Add the types a record defines but ``store`` does not know (from each connection's stored
    message definition; rosbag2 MCAP keeps the full text with its dependencies)."""
    from rosbags.typesys import get_types_from_msg

    for c in connections:
        if c.msgtype in store.types or not getattr(c.msgdef, "data", ""):
            continue
        try:
            types = get_types_from_msg(c.msgdef.data, c.msgtype)
            store.register({k: v for k, v in types.items() if k not in store.types})
        except Exception as exc:  # rosbags raises its own several error types for a bad definition
            raise RecordError(f"cannot read the definition of {c.msgtype} on {c.topic}: {exc}") from exc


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
        _register_package_types(self._store)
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
        _register_from_record(store, conns)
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


def package_message(msgtype: str, msg) -> tuple[str, dict] | None:
    """``(name, fields)`` of a recorded ``origami_arm_vs_msgs/msg/<name>`` message (fields as
    :func:`origami_arm_vs.messages.as_dict` gives them), ``None`` for another type or a message
    that fails :func:`origami_arm_vs.messages.check`."""
    pkg, _, name = msgtype.partition("/msg/")
    if pkg != MSGS_PACKAGE:
        return None
    try:
        check(msg)
    except ProtocolError:
        return None
    return name, as_dict(msg)
