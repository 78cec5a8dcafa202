"""Back to fully shrunk before a new goal: the last module first (issue 12 item 5; doc/design.md §4).

A new goal (or a reset) that arrives while the arm is grown cannot be grown from where the arm is:
module 1's tip is measured through the tip offset, which holds only while every later module is
fully shrunk and straight, so growing module 1 again from a grown state would servo on a tip it
cannot see (the run in issue 12 read s = 312 px for a module 212 px long). So the arm first goes
back to the state the calibration and the growth start from: each module's tendons retract to
the shrunk length, the last module first, then the one before it.

The motion is in tendon space, from the tendon lengths the driver (or the simulator) reports —
the one measurement that says "shrunk" without any model: a module whose channels are all at the
lower limit is shrunk and straight. Within a module both channels are retracted in proportion to
how far each is from the shrunk length, so they arrive together and the module straightens as it
shortens, retracing the way it grew (a growing module bends as it lengthens); the speed slows down
over the last millimetres and never carries a channel past the shrunk length in one period.

Units: mm, mm/s, s. Channel order per module: [tendon 1, tendons 2+3].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.parameters import param


@dataclass(frozen=True)
class ShrinkRule:
    """Which module retracts now, and how fast. ``shrunk_mm`` is the length a shrunk channel
    sits at: the servo's lower tendon limit plus its margin (set by the caller)."""

    shrunk_mm: float = 80.5
    tol_mm: float = param(1.5, "mm", "a tendon channel within this of the lower tendon limit counts as shrunk "
                          "(a new goal while the arm is grown first shrinks it back)", gt=0.0,
                          name="shrink_tol_mm")
    v_max_mm_s: float = param(8.0, "mm/s", "tendon speed while shrinking the arm back before a new goal", gt=0.0,
                              name="shrink_v_max_mm_s")
    gain: float = 1.0   #: 1/s: the speed is gain x the largest remaining length (mm), up to v_max

    def __post_init__(self):
        if not (np.isfinite(self.shrunk_mm) and self.tol_mm > 0 and self.v_max_mm_s > 0 and self.gain > 0):
            raise ConfigurationError(f"shrink parameters out of range: {self}")

    @staticmethod
    def _lengths(lengths_mm) -> np.ndarray:
        L = np.asarray(lengths_mm, dtype=float)
        if L.ndim != 2 or L.shape[1] != 2 or not np.all(np.isfinite(L)):
            raise InvalidInputError(f"tendon lengths must be a finite (N, 2) array in mm, got {lengths_mm!r}")
        return L

    def module_to_shrink(self, lengths_mm) -> int | None:
        """The module to retract now — the last one not yet shrunk — or None when all are."""
        L = self._lengths(lengths_mm)
        grown = [i for i in range(L.shape[0]) if np.any(L[i] - self.shrunk_mm > self.tol_mm)]
        return grown[-1] if grown else None

    def command(self, lengths_mm, module: int, dt_s: float) -> np.ndarray:
        """(2N,) tendon velocities (mm/s) retracting ``module`` only, both channels in proportion."""
        L = self._lengths(lengths_mm)
        if not 0 <= module < L.shape[0]:
            raise InvalidInputError(f"no module {module + 1} to shrink in an arm of {L.shape[0]}")
        if not dt_s > 0:
            raise InvalidInputError(f"control period must be > 0 s, got {dt_s}")
        v = np.zeros(L.size)
        excess = np.maximum(L[module] - self.shrunk_mm, 0.0)
        peak = float(excess.max())
        if peak <= 0.0:
            return v
        speed = min(self.v_max_mm_s, self.gain * peak)
        # Never past the shrunk length within one period.
        v[2 * module:2 * module + 2] = -np.minimum(speed * excess / peak, excess / dt_s)
        return v
