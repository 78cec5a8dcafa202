"""converge_watch — the launcher's ``--watch`` helper: exit once the arm holds its final shape.

Run by ``origami_arm_vs_launch --watch`` (a child of ``--until-converged``, or on its own against
a running graph); the launcher imports this module only in that mode. It waits until the arm is
settled — reference phase ``PHASE_HOLDING`` and the servo done aligning the tip — for ``hold_s``
(:class:`~origami_arm_vs.runtime.converge.HoldDetector`, wall clock), then prints one summary line
with the measured tip error and, with a run folder, writes ``summary.json`` and the feature plots
there. Exit 0 when the measured tip is on the goal (:func:`~origami_arm_vs.runtime.converge.tip_verdict`),
1 when the arm settled with its tip off the goal.

Subscribes
  ``reference``         Reference, reliable: the phase (and the summary's s_ref, kappa_ref).
  ``controller_state``  ControllerState, reliable: aligning or not, the measured tip error, the
                        summary's errors and status.
  ``features``          Features, sensor-data: recorded for the run folder's plots.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path
from typing import Mapping, Optional

import rclpy
from rclpy.executors import ExternalShutdownException
from origami_arm_vs_msgs.msg import ControllerState, Features, Reference

from origami_arm_vs.errors import ProtocolError
from origami_arm_vs.nodes.common import GraphNode, RELIABLE_QOS, SENSOR_QOS, decode
from origami_arm_vs.runtime.converge import HOLD_S, HoldDetector, convergence_summary, settled, tip_verdict
from origami_arm_vs.runtime.lifeline import watch_parent


class ConvergeWatcherNode(GraphNode):
    """Feeds the reference phase to a :class:`HoldDetector` and keeps what the summary needs."""

    def __init__(self, hold_s: float = HOLD_S):
        super().__init__("origami_arm_vs_converge_watch")
        self.detector = HoldDetector(hold_s)
        self.last = {"ref": None, "state": None, "bad": 0}
        self.streams: dict[str, list] = {"features": [], "reference": []}
        self.create_subscription(Reference, "reference", self.on_reference, RELIABLE_QOS)
        self.create_subscription(ControllerState, "controller_state", self.on_state, RELIABLE_QOS)
        self.create_subscription(Features, "features", self.on_features, SENSOR_QOS)

    def on_reference(self, msg) -> None:
        try:
            ref = decode("Reference", msg)
        except ProtocolError as exc:  # say so once, keep watching
            if not self.last["bad"]:
                print(f"ignoring an undecodable reference message: {exc}", file=sys.stderr)
            self.last["bad"] += 1
            return
        self.last["ref"] = ref
        self.streams["reference"].append(ref)
        self.detector.update(time.monotonic(), settled(ref, self.last["state"]))

    def on_features(self, msg) -> None:
        try:
            self.streams["features"].append(decode("Features", msg))
        except ProtocolError:
            pass

    def on_state(self, msg) -> None:
        try:
            self.last["state"] = decode("ControllerState", msg)
        except ProtocolError:
            return
        self.detector.update(time.monotonic(), settled(self.last["ref"], self.last["state"]))


def _write_run(run_dir: Path, streams: Mapping, last: Mapping) -> None:
    """summary.json and the per-module feature plots of a converged launch."""
    import json

    run_dir.mkdir(parents=True, exist_ok=True)
    summary = {"reference": last.get("ref"), "controller_state": last.get("state"),
               "features_received": len(streams["features"]), "references_received": len(streams["reference"])}
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    try:
        from origami_arm_vs.evaluation.plots import plot_streams

        paths = plot_streams(streams["features"], streams["reference"], run_dir)
    except ImportError as exc:  # matplotlib missing: the summary is still there
        print(f"no plots ({exc})", flush=True)
        paths = []
    print(f"run folder: {run_dir.resolve()} (summary.json" + "".join(f", {p.name}" for p in paths) + ")",
          flush=True)


def watch_main(timeout_s: Optional[float] = None, hold_s: float = HOLD_S,
               run_dir: Optional[str] = None) -> int:
    """Subscribe to ``reference`` and ``controller_state``; once the arm has been settled for
    ``hold_s`` (wall clock; :func:`settled`) print a one-line summary and exit 0 if the measured
    tip is on the goal, 1 if it is not; 124 after ``timeout_s``, 130 on Ctrl-C. With ``run_dir``,
    also record ``features`` and ``reference`` and write ``summary.json`` and the feature plots there
    (:func:`origami_arm_vs.evaluation.plots.plot_streams`)."""
    t0 = time.monotonic()
    rclpy.init(args=None)
    # A launch killed outright takes this helper with it (SIGTERM: rclpy shuts the context down).
    watch_parent(lambda: os.kill(os.getpid(), signal.SIGTERM))
    node = None
    try:
        node = ConvergeWatcherNode(hold_s)
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
            now = time.monotonic()
            if node.detector.converged(now):
                print(convergence_summary(node.last["ref"], node.last["state"], hold_s, node.detector.since - t0),
                      flush=True)
                if run_dir is not None:
                    _write_run(Path(run_dir), node.streams, node.last)
                return 0 if tip_verdict(node.last["state"])[0] else 1
            if timeout_s is not None and now - t0 >= timeout_s:
                print(f"not converged within {timeout_s:g} s", file=sys.stderr)
                return 124
        return 130
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
