"""Faults injected into the simulated camera: an occluded marker, dropped frames, a frozen camera,
a jump in the capture stamps (the fault soak, doc/soak.md).

A fault covers a window of *capture* stamps (simulator s, the clock of :class:`~origami_arm_vs.sim.simulator.Frame`),
so what it hides is exact: "the end-effector marker was occluded from 12.3 s to 13.8 s" is a
statement about which frames the downstream nodes must not use, however late those frames arrive.
:class:`CameraFaults` applies the active faults to each frame; the arm itself is not touched.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Optional

from origami_arm_vs.errors import InvalidInputError

OCCLUDE_EE, OCCLUDE_BASE, DROP_FRAMES, FREEZE_CAMERA, STAMP_JUMP = 1, 2, 3, 4, 5
#: Fault kind → name (the KIND_* constants of origami_arm_vs_msgs/SimFault).
KINDS = {OCCLUDE_EE: "occlude_ee", OCCLUDE_BASE: "occlude_base", DROP_FRAMES: "drop_frames",
         FREEZE_CAMERA: "freeze_camera", STAMP_JUMP: "stamp_jump"}
MAX_DURATION_S = 60.0
MAX_JUMP_S = 3600.0


@dataclass(frozen=True)
class Fault:
    """``kind`` (one of :data:`KINDS`) over capture stamps ``[start_s, start_s + duration_s)`` (s);
    ``value`` is the stamp offset (s) of a :data:`STAMP_JUMP`, 0 otherwise."""

    kind: int
    start_s: float
    duration_s: float
    value: float = 0.0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise InvalidInputError(f"unknown fault kind {self.kind}: one of {sorted(KINDS)} ({KINDS})")
        if not all(math.isfinite(x) for x in (self.start_s, self.duration_s, self.value)):
            raise InvalidInputError(f"fault {KINDS[self.kind]}: start, duration and value must be finite")
        if not 0.0 < self.duration_s <= MAX_DURATION_S:
            raise InvalidInputError(f"fault {KINDS[self.kind]}: duration {self.duration_s} s "
                                    f"not in (0, {MAX_DURATION_S:g}]")
        if self.kind == STAMP_JUMP and not 0.0 < abs(self.value) <= MAX_JUMP_S:
            raise InvalidInputError(f"stamp_jump: offset {self.value} s must be non-zero and within ±{MAX_JUMP_S:g} s")
        if self.kind != STAMP_JUMP and self.value != 0.0:
            raise InvalidInputError(f"fault {KINDS[self.kind]} takes no value (got {self.value})")

    @property
    def name(self) -> str:
        return KINDS[self.kind]

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def covers(self, stamp: float) -> bool:
        return self.start_s <= stamp < self.end_s


class CameraFaults:
    """The scheduled faults and what they do to each frame, in capture order."""

    def __init__(self):
        self.faults: list[Fault] = []
        self._last = None      # the newest frame delivered (a frozen camera repeats it)
        self._held = None      # the frame a frozen camera repeats

    def add(self, fault: Fault) -> None:
        self.faults.append(fault)

    def active(self, kind: int, stamp: float) -> Optional[Fault]:
        return next((f for f in self.faults if f.kind == kind and f.covers(stamp)), None)

    def apply(self, frame):
        """``frame`` as the faulty camera delivers it, or ``None`` when it is dropped.

        ``frame`` is anything with ``stamp`` and the marker fields of
        :class:`~origami_arm_vs.sim.simulator.Frame` (``dataclasses.replace`` is used)."""
        stamp = frame.stamp
        self.faults = [f for f in self.faults if f.end_s > stamp - 1.0]
        if self.active(DROP_FRAMES, stamp):
            return None
        out = frame
        if self.active(FREEZE_CAMERA, stamp):
            if self._held is None:
                self._held = self._last if self._last is not None else frame
            out = dataclasses.replace(self._held, stamp=stamp, available_at=frame.available_at)
        else:
            self._held = None
        if self.active(OCCLUDE_EE, stamp):
            out = dataclasses.replace(out, ee=None, ee_corners_px=None)
        if self.active(OCCLUDE_BASE, stamp):
            out = dataclasses.replace(out, base=None, base_corners_px=None)
        jump = self.active(STAMP_JUMP, stamp)
        if self._held is None:
            self._last = out   # a frozen camera repeats what it delivered before the freeze
        if jump is not None:
            out = dataclasses.replace(out, stamp=stamp + jump.value)
        return out
