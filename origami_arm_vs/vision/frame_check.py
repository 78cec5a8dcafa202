"""Is a marker frame a measurement? The checks arc_fitter makes before it fits, and what it reports.

A camera can fail in ways that still deliver frames: its clock jumps (stamps from the future, or
stamps going back), its driver repeats the last buffer (a frozen image: the same corners to the
last bit, which sensor noise never gives twice in a row), or a marker is hidden. A frame that
fails a check is not a measurement: nothing is fitted from it, so the servo sees no fresh data
and stops (doc/design.md §3, safety), and the reason is the node's diagnostic status.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from origami_arm_vs.diagnostics import OK, WARN, Status
from origami_arm_vs.parameters import DIMENSIONLESS, Param

FRAME_CHECK_PARAMETERS = (
    Param("max_future_stamp_s", 0.2, "s", "a frame stamped further ahead of this node's clock is refused "
          "(the camera clock jumped)", low=0.0),
    # An exact repeat is never a new measurement: sensor noise never repeats 16 sub-pixel corners
    # to the bit, a frozen driver or one that re-sends a frame under a new stamp does, and a servo
    # that took the repeats would learn "the tendons moved, the shape did not" (the soak saw a
    # Jacobian update from the 4 repeats that 5 let through). Off by default only because the
    # simulator's noise-free rendered camera repeats frames exactly while the arm rests: set 2 on a
    # rig (config/params.yaml says so) and in the soak.
    Param("frozen_frames", 0, DIMENSIONLESS, "this many consecutive frames with bit-identical marker corners "
          "= a frozen camera: refused (0 = off; 2 on a real camera: any exact repeat)", low=0),
    Param("frame_timeout_s", 0.3, "s", "no marker frame for this long is reported", gt=0.0),
)


@dataclass
class FrameCheck:
    """Judges each decoded MarkerPoses (:func:`judge`) and the silence between them (:func:`silence`)."""

    max_future_stamp_s: float = 0.2
    frozen_frames: int = 0
    frame_timeout_s: float = 0.3

    def __post_init__(self):
        self.last_stamp = -math.inf      # newest stamp of a frame whose stamp was accepted
        self.last_corners = None
        self.repeats = 0
        self.last_frame_at = None        # this node's clock (s) when a frame last arrived
        self.status = Status(OK, "waiting for marker frames")

    def judge(self, m: dict, now: float) -> str | None:
        """Why frame ``m`` (MarkerPoses fields) is not a measurement, or ``None``; ``now`` is this
        node's clock (s). Updates :attr:`status`."""
        self.last_frame_at = now
        stamp = m["stamp"]
        if stamp > now + self.max_future_stamp_s:
            return self._bad(f"frame stamped {stamp - now:.2f} s in the future: the camera clock jumped")
        if stamp <= self.last_stamp:
            return self._bad(f"frame stamp went back {self.last_stamp - stamp:.3f} s (or repeated): "
                             "the camera clock jumped")
        self.last_stamp = stamp
        corners = tuple(m["base_corners"]) + tuple(m["ee_corners"])
        self.repeats = self.repeats + 1 if corners == self.last_corners else 0
        self.last_corners = corners
        if self.frozen_frames and self.repeats + 1 >= self.frozen_frames and (m["base_detected"] or m["ee_detected"]):
            return self._bad(f"camera frozen: {self.repeats + 1} frames with identical marker corners")
        missing = [name for key, name in (("base_detected", "base"), ("ee_detected", "end-effector"))
                   if not m[key]]
        if missing:
            return self._bad(f"{' and '.join(missing)} marker not seen (occluded or out of view)")
        self.status = Status(OK, "markers tracked")
        return None

    def silence(self, now: float) -> None:
        """Call periodically: a frame stream that stopped is reported."""
        if self.last_frame_at is not None and now - self.last_frame_at > self.frame_timeout_s:
            self.status = Status(WARN, f"no marker frame for {now - self.last_frame_at:.1f} s")

    def _bad(self, why: str) -> str:
        self.status = Status(WARN, why)
        return why
