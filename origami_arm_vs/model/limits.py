"""Feasible shapes of one module in the image: arc length, bending and tendon-length limits (px, rad).

The IK (:mod:`origami_arm_vs.model.ik`) keeps each module inside its :class:`ModuleLimits`; the
tendon model they couple through is that of doc/design.md §2.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from origami_arm_vs.model.arc import MAX_ABS_THETA
from origami_arm_vs.errors import ConfigurationError
from origami_arm_vs.model.tendon import TendonGeometry

#: Tolerance of every limit check: px for lengths, rad for angles (as :meth:`ModuleLimits.contains`).
LIMIT_TOL = 1e-9


def limit_violation(s, theta, s_lo, s_hi, theta_max, offset, maximum=np.maximum):
    """Largest excess (px or rad, >= 0) of a module over its limits.

    Works on arrays (``maximum=np.maximum``) and on plain floats (``maximum=max``), so the scan and
    the scalar search share one formula.
    """
    v = maximum(maximum(s_lo - s, s - s_hi), abs(theta) - theta_max)
    if offset is not None:
        l1 = s - theta * offset
        l23 = s + 0.5 * theta * offset
        v = maximum(v, maximum(maximum(s_lo - l1, l1 - s_hi), maximum(s_lo - l23, l23 - s_hi)))
    return maximum(v, 0.0)


@dataclass(frozen=True)
class ModuleLimits:
    """Feasible shapes of one module in the image: arc length (px) and central angle (rad).

    With ``tendon_offset`` (px) both tendon lengths of the doc/design.md §2 model, ``l1 = s - theta d`` and
    ``l23 = s + theta d / 2``, must also lie in ``[s_min, s_max]``; this couples bending to length
    (a fully shrunk or fully extended module cannot bend).
    """

    s_min: float
    s_max: float
    theta_max: float
    tendon_offset: float | None = None

    def __post_init__(self):
        vals = (self.s_min, self.s_max, self.theta_max)
        if not all(isinstance(x, numbers.Real) and math.isfinite(x) for x in vals):
            raise ConfigurationError(f"module limits must be finite numbers, got {vals}")
        if not 0 < self.s_min < self.s_max:
            raise ConfigurationError(
                f"need 0 < s_min < s_max (px), got s_min={self.s_min}, s_max={self.s_max}")
        if not 0 < self.theta_max <= MAX_ABS_THETA:
            raise ConfigurationError(
                f"theta_max must be in (0, {MAX_ABS_THETA:.6f}] rad (a module cannot close a full "
                f"circle), got {self.theta_max}")
        if self.tendon_offset is not None and not (
                math.isfinite(self.tendon_offset) and self.tendon_offset > 0):
            raise ConfigurationError(f"tendon_offset must be > 0 px or None, got {self.tendon_offset}")

    @classmethod
    def from_tendon_geometry(cls, geom: TendonGeometry, px_per_mm: float,
                             margin: float = 0.05) -> "ModuleLimits":
        """Pixel limits from a module's mm limits and the image scale.

        The tendon-length interval ``[length_min_mm, length_max_mm]`` is shrunk by ``margin`` times
        its width at both ends: px/mm is only an estimate under perspective (doc/design.md §3, last
        bullet), so the IK keeps away from the hard limits. ``theta_max`` is the largest |theta| the
        tendon model allows at any length, ``2 (hi - lo) / (3 d)`` (reached at ``s = (lo + 2 hi)/3``
        for one sign and ``(2 lo + hi)/3`` for the other), capped below a full circle.
        """
        if not isinstance(geom, TendonGeometry):
            raise ConfigurationError(f"geom must be a TendonGeometry, got {type(geom).__name__}")
        if not (math.isfinite(px_per_mm) and px_per_mm > 0):
            raise ConfigurationError(f"px_per_mm must be > 0, got {px_per_mm}")
        if not (math.isfinite(margin) and 0 <= margin < 0.5):
            raise ConfigurationError(f"margin must be in [0, 0.5), got {margin}")
        width = geom.length_max_mm - geom.length_min_mm
        lo = (geom.length_min_mm + margin * width) * px_per_mm
        hi = (geom.length_max_mm - margin * width) * px_per_mm
        d = geom.offset_mm * px_per_mm
        theta_max = min(2.0 * (hi - lo) / (3.0 * d), MAX_ABS_THETA)
        return cls(s_min=lo, s_max=hi, theta_max=theta_max, tendon_offset=d)

    def theta_range(self, s):
        """Feasible central angles ``(lo, hi)`` (rad) at arc length ``s`` (px; scalar or array).

        Empty (``lo > hi``) when ``s`` is outside ``[s_min, s_max]``.
        """
        s_arr = np.asarray(s, dtype=float)
        lo = np.full(s_arr.shape, -self.theta_max)
        hi = np.full(s_arr.shape, self.theta_max)
        d = self.tendon_offset
        if d is not None:
            # l1 = s - theta d and l23 = s + theta d / 2 both in [s_min, s_max].
            lo = np.maximum.reduce([lo, (s_arr - self.s_max) / d, 2.0 * (self.s_min - s_arr) / d])
            hi = np.minimum.reduce([hi, (s_arr - self.s_min) / d, 2.0 * (self.s_max - s_arr) / d])
        outside = (s_arr < self.s_min) | (s_arr > self.s_max)
        lo = np.where(outside, self.theta_max, lo)
        hi = np.where(outside, -self.theta_max, hi)
        if s_arr.ndim == 0:
            return float(lo), float(hi)
        return lo, hi

    def contains(self, s, theta, tol: float = LIMIT_TOL) -> bool:
        """True when a shape is feasible; ``tol`` is px for lengths and rad for the angle."""
        if not (math.isfinite(s) and math.isfinite(theta)):
            return False
        return bool(self._violation(s, theta) <= tol)

    def _violation(self, s, theta):
        return limit_violation(float(s), float(theta), self.s_min, self.s_max, self.theta_max,
                                self.tendon_offset, max)
