"""The launcher's recorder child (``--record DIR``): every topic of the graph into a rosbag2 (MCAP).

    python -m origami_arm_vs.nodes.recorder --out DIR [--image-every N]

A generic recorder like ``ros2 bag record -a`` (which the pip wheels do not have): it looks at the
graph every ``--poll-s`` seconds, subscribes to each new topic that has a publisher with rclpy's
raw subscriptions (``raw=True``: the callback gets the serialized CDR bytes, nothing is
deserialized) using the QoS its publishers offer (reliable only when all of them are; transient
local likewise, so a latched ``desired_shape`` is caught late), and hands every message to
:class:`origami_arm_vs.runtime.record.RecordWriter`. Raw images (``sensor_msgs/msg/Image``) only with
``--image-every N`` (every N-th frame per topic).

On SIGINT/SIGTERM it keeps receiving for ``--drain-s`` (messages already on the way when the
graph is stopped), closes the bag and prints the counts per topic.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from origami_arm_vs.runtime.lifeline import watch_parent
from origami_arm_vs.runtime.record import RecordError, RecordWriter


def _message_class(msgtype: str):
    pkg, _, name = msgtype.partition("/msg/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class RecorderNode(Node):
    """Subscribes (raw CDR) to each topic that has a publisher, every ``poll_s`` s, with the QoS its
    publishers offer, and hands every message to ``writer``."""

    def __init__(self, writer: RecordWriter, poll_s: float):
        super().__init__("origami_arm_vs_recorder")
        self.writer = writer
        self.clock = self.get_clock()
        self.subs: dict = {}
        self.create_timer(poll_s, self.discover)
        self.discover()

    def discover(self) -> None:
        writer, subs = self.writer, self.subs
        for name, types in self.get_topic_names_and_types():
            if name in subs or not types:
                continue
            infos = self.get_publishers_info_by_topic(name)
            if not infos:
                continue                      # subscribers only so far: wait for a publisher
            msgtype = types[0]
            profiles = [{"reliability": int(i.qos_profile.reliability), "durability": int(i.qos_profile.durability),
                         "history": int(i.qos_profile.history), "depth": int(i.qos_profile.depth),
                         "liveliness": int(i.qos_profile.liveliness)} for i in infos]
            if not writer.add_topic(name, msgtype, profiles):
                subs[name] = None             # images (not asked for) or a type rosbags does not know
                continue
            reliable = all(p["reliability"] == int(ReliabilityPolicy.RELIABLE) for p in profiles)
            latched = all(p["durability"] == int(DurabilityPolicy.TRANSIENT_LOCAL) for p in profiles)
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                             reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
            try:
                cls = _message_class(msgtype)
            except (ImportError, AttributeError):
                subs[name] = None
                continue
            subs[name] = self.create_subscription(
                cls, name, lambda data, n=name: writer.write(n, self.clock.now().nanoseconds, data), qos, raw=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m origami_arm_vs.nodes.recorder", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="rosbag2 directory to create (must not exist)")
    ap.add_argument("--image-every", type=int, default=0,
                    help="also record every N-th raw image per topic (default 0: no images)")
    ap.add_argument("--poll-s", type=float, default=0.25, help="graph discovery period (s)")
    ap.add_argument("--drain-s", type=float, default=1.0, help="keep receiving this long after a stop signal (s)")
    args, _ros = ap.parse_known_args(argv)

    try:
        writer = RecordWriter(args.out, include_images=args.image_every > 0, image_every=max(1, args.image_every))
    except RecordError as exc:
        print(f"recorder: {exc}", file=sys.stderr)
        return 2
    stop = {"at": None}

    def on_signal(signum=None, frame=None):
        if stop["at"] is None:
            stop["at"] = time.monotonic()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, on_signal)
    watch_parent(on_signal)   # a launch killed outright still closes its bag

    rclpy.init(args=None, signal_handler_options=SignalHandlerOptions.NO)
    node = RecorderNode(writer, args.poll_s)
    print(f"recording into {args.out} (images: {'every %d' % args.image_every if args.image_every > 0 else 'no'})",
          flush=True)
    try:
        while stop["at"] is None or time.monotonic() - stop["at"] < args.drain_s:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        writer.close()
        node.destroy_node()
        rclpy.try_shutdown()
    total = sum(writer.counts.values())
    print(f"recorded {total} messages on {len(writer.counts)} topics into {args.out}: "
          + ", ".join(f"{t} {c}" for t, c in sorted(writer.counts.items())), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
