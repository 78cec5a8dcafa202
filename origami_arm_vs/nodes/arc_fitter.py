"""arc_fitter — fits one constant-curvature arc per module from the two markers (paper §III-A).

Subscribes
  ``markers``    MarkerPoses (origami_arm_vs_msgs), sensor-data QoS: base and end-effector marker corners.
  ``tip_click``  geometry_msgs/PointStamped, reliable: a module's tip clicked while the arm is
                 fully shrunk (x, y = pixel u, v) — the tip-offset calibration. The clicks set the
                 module boundaries in order from the base out: module 1's tip, then module 2's, ...
                 module N-1's; once all are set, the next click starts over at module 1
                 (:func:`origami_arm_vs.vision.shape.next_tip_module`).
  ``reference``  Reference (origami_arm_vs_msgs), reliable: which module is active and the phase, so the
                 finished module is frozen at the switch (measured at rest, doc/design.md §4).
Publishes
  ``arcs``       ModuleArcs, sensor-data QoS: frozen arcs and the active one, per frame.
  ``features``   Features, sensor-data QoS: [s, kappa] of the active module and the measured
                 end-effector pose, per frame, stamped with the frame's capture time.
  ``tip_offset_status``  TipOffsetStatus, reliable + transient local: the answer to every tip click
                 (accepted with the offset and the 0-based module it is for, or refused with a
                 reason), echoing the click's stamp; a repeat of a click (same non-zero stamp and
                 point) gets the same answer, applied once.
  ``/diagnostics`` DiagnosticArray: status "arc_fitter: markers" — WARN while a marker is not seen,
                 the camera is frozen, its stamps jumped, frames stopped, or messages were malformed
                 (vision/frame_check.py); at once on a change, else every second.
Parameters
  :data:`origami_arm_vs.vision.shape.FITTER_PARAMETERS` (doc/parameters.md).
Frames
  image pixels (u right, v down); marker frames in mm.
"""

from __future__ import annotations

import math
import time
from collections import deque

import numpy as np
from geometry_msgs.msg import PointStamped
from origami_arm_vs_msgs.msg import Features, MarkerPoses, ModuleArcs, Reference, TipOffsetStatus

from origami_arm_vs.vision.tip_offset import load_tip_offsets, save_tip_offsets
from origami_arm_vs.errors import OrigamiArmError
from origami_arm_vs.messages import problem
from origami_arm_vs.control.grow import CoastRule, LostGrowthRule
from origami_arm_vs.control.sequencer import Phase
from origami_arm_vs.diagnostics import WARN, Status
from origami_arm_vs.vision.frame_check import FrameCheck
from origami_arm_vs.vision.shape import FITTER_PARAMETERS, ShapeEstimator
from origami_arm_vs.nodes.common import (GraphNode,
                                         LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS, Diagnostics, declare_parameters,
                                         decode_or_warn, encode, mounts, marker_frame_problem, now_s, spin,
                                         stamp_to_s)

#: A malformed message keeps the status at WARN this long (s), so a burst is seen on /diagnostics.
GARBAGE_SHOWN_S = 2.0


class ArcFitterNode(GraphNode):
    def __init__(self):
        super().__init__("arc_fitter")
        prm = declare_parameters(self, FITTER_PARAMETERS)
        self.n = prm["n_modules"]
        try:
            self.base_mount, self.ee_mount = mounts(prm)
        except OrigamiArmError as exc:
            self.get_logger().fatal(f"bad arc_fitter parameters: {exc}")
            raise SystemExit(2)
        self.coast_s = prm["coast_s"]
        self.coast = CoastRule(self.coast_s)
        self.calib_frames = prm["calibration_frames"]
        self.metric_frames = prm["ee_metric_frames"]
        self.calib_file = prm["tip_offset_file"]
        self.estimator: ShapeEstimator | None = None
        self.recent_ee: deque = deque(maxlen=self.calib_frames)
        self.ref_active, self.ref_phase = None, Phase.IDLE   # None: no reference seen yet by this process
        # Started (respawned) while module k > 0 grew: modules 1..k were measured and frozen by an
        # earlier run and are lost here, so no arc of module k+1 can be fitted. Set to k until the
        # arm is back to shrunk (reference IDLE, module 1): the goal must be sent again.
        self.lost_growth: int | None = None
        self.switch_seen_at: float | None = None
        self.last_arc = None
        self.arcs_pub = self.create_publisher(ModuleArcs, "arcs", SENSOR_QOS)
        self.features_pub = self.create_publisher(Features, "features", SENSOR_QOS)
        self.tip_status_pub = self.create_publisher(TipOffsetStatus, "tip_offset_status", LATCHED_QOS)
        self.tip_answered = None  # (click key, the TipOffsetStatus sent): a re-sent click is answered alike
        self.check = FrameCheck(prm["max_future_stamp_s"], prm["frozen_frames"], prm["frame_timeout_s"])
        self.garbage_at = -1e9    # when a malformed message last arrived (monotonic s)
        self.diag = Diagnostics(self, "markers", tick=self.on_health)
        self.create_subscription(MarkerPoses, "markers", self.on_markers, SENSOR_QOS)
        self.create_subscription(PointStamped, "tip_click", self.on_click, RELIABLE_QOS)
        self.create_subscription(Reference, "reference", self.on_reference, RELIABLE_QOS)

    def _estimator(self, side_mm: float) -> ShapeEstimator:
        if self.estimator is None:
            self.estimator = ShapeEstimator(self.n, self.base_mount, self.ee_mount, side_mm,
                                            metric_average_frames=max(0, self.metric_frames))
            if self.calib_file:
                try:
                    for off in load_tip_offsets(self.calib_file, side_mm):
                        self.estimator.set_tip_offset(off)
                    self.get_logger().info(f"tip offset reloaded from {self.calib_file}")
                except OrigamiArmError as exc:
                    self.get_logger().warn(str(exc))
        return self.estimator

    def on_health(self) -> None:
        self.check.silence(now_s(self))
        self._report()

    def _report(self) -> None:
        if self.lost_growth is not None:
            self.diag.update(Status(WARN, f"started while module {self.lost_growth + 1} grew: the arcs of the "
                                          "modules before it are lost; send the goal again (the arm shrinks first)"))
        elif time.monotonic() - self.garbage_at < GARBAGE_SHOWN_S:
            self.diag.update(Status(WARN, f"malformed messages ignored (within {GARBAGE_SHOWN_S:g} s)"))
        else:
            self.diag.update(self.check.status)

    def _garbage(self) -> None:
        self.garbage_at = time.monotonic()
        self._report()

    def on_markers(self, msg: MarkerPoses) -> None:
        m = decode_or_warn(self, "MarkerPoses", msg, "markers")
        problem = marker_frame_problem(m) if m is not None else "malformed"
        if problem:
            if m is not None:
                self.get_logger().warn(f"ignored a frame: {problem}", throttle_duration_sec=2.0)
            self._garbage()
            return
        refused = self.check.judge(m, now_s(self))
        self._report()
        if self.lost_growth is not None:
            return
        if refused:
            # A lost marker, a frozen image or a jumped clock is a missing measurement: publish
            # nothing rather than guess (the servo stops on stale data).
            self.get_logger().warn(f"frame not used: {refused}", throttle_duration_sec=2.0)
            return
        est = self._estimator(m["marker_side_mm"])
        base_c = np.reshape(m["base_corners"], (4, 2))
        ee_c = np.reshape(m["ee_corners"], (4, 2))
        try:
            views = est.observe(base_c, ee_c)
        except OrigamiArmError as exc:
            self.get_logger().warn(f"ignored a frame: {exc}", throttle_duration_sec=2.0)
            return
        self.recent_ee.append(ee_c)
        # Every boundary from the active module's on needs its offset before a feature goes out:
        # growth started with a later one missing would stall at that module's switch.
        missing = est.uncalibrated(len(est.frozen))
        if missing:
            self.get_logger().info(f"waiting for the tip-offset click (tip_click) on module {missing[0] + 1}'s tip "
                                   f"({self.n - 1 - len(est.uncalibrated())} of {self.n - 1} tips set)",
                                   throttle_duration_sec=5.0)
            return
        if self.coast.coasting(self.switch_seen_at if self.ref_active == len(est.frozen) else None, m["stamp"]):
            est.forget_recent_tips()  # the module still coasts: not the pose to freeze
        try:
            arc = est.fit_active(*views)
        except OrigamiArmError as exc:
            self.get_logger().warn(f"no arc from this frame: {exc}", throttle_duration_sec=2.0)
            return
        self.last_arc = arc
        arcs = est.arcs(arc)
        active = len(est.frozen)
        ee = est.ee_tip_pose(views[1])
        self.features_pub.publish(encode("Features", {
            "stamp": m["stamp"], "frame_id": m["frame_id"], "active": active, "s": arc.s, "kappa": arc.kappa,
            "frames": 1, "ee_valid": True, "ee_u": ee.u, "ee_v": ee.v, "ee_psi": ee.psi}))
        self.arcs_pub.publish(encode("ModuleArcs", {
            "stamp": m["stamp"], "frame_id": m["frame_id"], "n_modules": len(arcs), "active": active,
            "base_u": tuple(a.base.u for a in arcs), "base_v": tuple(a.base.v for a in arcs),
            "base_psi": tuple(a.base.psi for a in arcs), "s": tuple(a.s for a in arcs),
            "kappa": tuple(a.kappa for a in arcs), "frozen": tuple(k < active for k in range(len(arcs)))}))

    def on_click(self, msg: PointStamped) -> None:
        """Judge a tip click once and answer it on ``tip_offset_status``; a repeat is answered again."""
        stamp = msg.header.stamp
        key = (stamp.sec, stamp.nanosec, msg.point.x, msg.point.y)
        if self.tip_answered is not None and self.tip_answered[0] == key and key[:2] != (0, 0):
            # The sender re-sends until it hears an answer: this one crossed ours. Applying it again
            # would re-measure with newer frames (or refuse it once the arm grew): answer alike.
            self.tip_status_pub.publish(self.tip_answered[1])
            self.get_logger().info("repeated tip click (same stamp): answered again, not applied twice")
            return
        bad_header = problem(msg)  # nanoseconds >= 1e9, a huge frame_id: the answer could not echo them
        values = {"stamp": now_s(self), "frame_id": msg.header.frame_id[:256],
                  "click_stamp": 0.0 if bad_header else stamp_to_s(stamp),
                  "click_u": msg.point.x if math.isfinite(msg.point.x) else 0.0,
                  "click_v": msg.point.y if math.isfinite(msg.point.y) else 0.0,
                  "accepted": False, "module": 0, "offset_x_mm": 0.0, "offset_y_mm": 0.0, "saved": False}
        reason = "REASON_INVALID_CLICK" if bad_header else self._apply_click(msg, values)
        if bad_header:
            self.get_logger().error(f"tip click rejected: {bad_header}", throttle_duration_sec=1.0)
        answer = encode("TipOffsetStatus", {**values, "reason": getattr(TipOffsetStatus, reason)})
        if not bad_header:
            answer.click_stamp.sec, answer.click_stamp.nanosec = stamp.sec, stamp.nanosec  # exact, for pairing
        self.tip_status_pub.publish(answer)
        self.tip_answered = (key, answer)

    def _apply_click(self, msg: PointStamped, values: dict) -> str:
        """Set (and save) the tip offset of the next boundary in order (module 1's, 2's, ... N-1's;
        after the last, module 1's again, dropping the others) from ``msg``, filling ``values``;
        the reason constant."""
        if not self.recent_ee or self.estimator is None:
            self.get_logger().warn("tip click ignored: no end-effector marker seen yet", throttle_duration_sec=1.0)
            return "REASON_NO_EE_MARKER"
        if self.estimator.frozen:
            self.get_logger().warn("tip click ignored: module 1 has already grown (click while fully shrunk)",
                                   throttle_duration_sec=1.0)
            return "REASON_ALREADY_GROWN"
        ee = self.estimator.ee_view(np.mean(list(self.recent_ee), axis=0))
        try:
            off, restart = self.estimator.calibrate_next_tip(ee, (msg.point.x, msg.point.y))
        except OrigamiArmError as exc:
            self.get_logger().error(f"tip click rejected: {exc}", throttle_duration_sec=1.0)
            return "REASON_INVALID_CLICK"
        values.update(accepted=True, module=off.module, offset_x_mm=off.offset_mm[0], offset_y_mm=off.offset_mm[1])
        k, tips = off.module + 1, self.n - 1
        if restart and tips > 1:
            dropped = "module 2's offset is" if tips == 2 else f"the offsets of modules 2..{tips} are"
            self.get_logger().info(f"all {tips} tips were set: this click starts a new calibration; {dropped} "
                                   "dropped, click those tips again in order")
        left = self.estimator.uncalibrated()
        then = f"now click module {left[0] + 1}'s tip" if left else f"all {tips} tip(s) set"
        self.get_logger().info(f"tip offset of module {k} (tip {k} of {tips}): {off.offset_mm[0]:.1f}, "
                               f"{off.offset_mm[1]:.1f} mm in the end-effector marker frame; {then}")
        if self.calib_file:
            try:
                saved = save_tip_offsets(self.calib_file, list(self.estimator.tip_offsets.values()),
                                         self.estimator.marker_side_mm)
                values["saved"] = True
                self.get_logger().info(f"tip-offset calibration saved to {saved}")
            except OSError as exc:
                self.get_logger().error(f"could not save the tip-offset calibration to {self.calib_file}: {exc}")
        return "REASON_NONE"

    def on_reference(self, msg: Reference) -> None:
        r = decode_or_warn(self, "Reference", msg, "reference")
        if r is None:
            self._garbage()
            return
        phase, active = Phase.of(r["phase"]), int(r["active"])
        est = self.estimator
        if LostGrowthRule.lost_at_start(self.ref_active is None, phase, active):
            self.lost_growth = active
            self.get_logger().error(f"started while module {active + 1} grows: the arcs of modules 1..{active} were "
                                    "measured by an earlier run and are lost; nothing is fitted until the arm is "
                                    "shrunk for a new goal (send the goal again)")
        if self.lost_growth is not None:
            if LostGrowthRule.cleared(phase, active):
                self.lost_growth = None
                if est is not None:
                    est.reset()
                self.get_logger().info("the arm is shrunk: fitting again from module 1")
            self.ref_active, self.ref_phase = active, phase
            self._report()
            return
        if phase == Phase.SWITCHING and self.switch_seen_at is None and est is not None and active == len(est.frozen):
            self.switch_seen_at = r["stamp"]
        if phase == Phase.IDLE and est is not None and est.frozen and active <= 0:
            est.reset()  # a reset of the growth: module 1 is active again
            self.switch_seen_at = None
        if est is not None and self.coast.freeze_due(len(est.frozen), active) and self.last_arc is not None:
            est.freeze(self.last_arc)
            self.get_logger().info(f"module {active} frozen: s = {self.last_arc.s:.1f} px, "
                                   f"kappa = {self.last_arc.kappa:.5f} /px; module {active + 1} is active")
            self.switch_seen_at = None
        self.ref_active, self.ref_phase = active, phase


def main(args=None) -> int:
    return spin(ArcFitterNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
