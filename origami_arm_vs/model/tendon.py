"""Tendon model of one planar module (doc/design.md §2) — for the simulator and for limits only.

The controller is model-free and never calls this. Planar coupling as on the rig: tendon 1 alone
on one side of the backbone, tendons 2 and 3 coupled on the other, both at offset ``d`` (mm). With
arc length ``s`` (mm) and signed curvature ``kappa`` (1/mm), positive towards tendon 1::

    l1  = s (1 - kappa d)          l23 = s (1 + kappa d / 2)
    s   = (l1 + 2 l23) / 3         kappa = 2 (l23 - l1) / (3 d s)

so the central angle is ``theta = kappa s = 2 (l23 - l1) / (3 d)``. Channels per module are
``[l1, l23]``; a positive tendon velocity lengthens the tendon.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.parameters import param


@dataclass(frozen=True)
class TendonGeometry:
    """Geometry and hard limits of one module's tendons (mm). Rig defaults: d = 40, 80–200 mm."""

    offset_mm: float = param(40.0, "mm", "nominal tendon offset d from the backbone", gt=0.0,
                             name="tendon_offset_mm")
    length_min_mm: float = param(80.0, "mm", "shortest tendon the IK plans for", low=0.0, name="tendon_min_mm")
    length_max_mm: float = param(200.0, "mm", "longest tendon the IK plans for", low=0.0, name="tendon_max_mm")

    def __post_init__(self):
        vals = (self.offset_mm, self.length_min_mm, self.length_max_mm)
        if not all(math.isfinite(x) for x in vals):
            raise ConfigurationError(f"tendon geometry must be finite, got {vals}")
        if self.offset_mm <= 0:
            raise ConfigurationError(f"tendon offset must be > 0 mm, got {self.offset_mm}")
        if not 0 < self.length_min_mm < self.length_max_mm:
            raise ConfigurationError(
                f"need 0 < length_min_mm < length_max_mm, got {self.length_min_mm}, {self.length_max_mm}")

    def theta_range(self, s_mm: float) -> tuple[float, float]:
        """Feasible central angles (rad) at arc length ``s_mm`` with every tendon inside its limits.

        Empty range (lo > hi) when ``s_mm`` itself is outside the limits.
        """
        d, lo, hi = self.offset_mm, self.length_min_mm, self.length_max_mm
        # l1 = s - theta d in [lo, hi]; l23 = s + theta d / 2 in [lo, hi].
        t_max = min((s_mm - lo) / d, 2.0 * (hi - s_mm) / d)
        t_min = max((s_mm - hi) / d, 2.0 * (lo - s_mm) / d)
        return t_min, t_max

    def contains(self, lengths, tol_mm: float = 1e-9) -> bool:
        """True when every tendon length (mm) lies within the limits."""
        a = np.asarray(lengths, dtype=float)
        return bool(np.all((a >= self.length_min_mm - tol_mm) & (a <= self.length_max_mm + tol_mm)))


def lengths_from_shape(s_mm: float, kappa_per_mm: float, offset_mm: float) -> np.ndarray:
    """Tendon lengths ``[l1, l23]`` (mm) of a module with arc length ``s`` and curvature ``kappa``."""
    if not (math.isfinite(s_mm) and math.isfinite(kappa_per_mm)) or s_mm <= 0:
        raise InvalidInputError(f"need finite s > 0 and finite kappa, got s={s_mm}, kappa={kappa_per_mm}")
    return np.array([s_mm * (1.0 - kappa_per_mm * offset_mm), s_mm * (1.0 + 0.5 * kappa_per_mm * offset_mm)])


def shape_from_lengths(l1_mm: float, l23_mm: float, offset_mm: float) -> tuple[float, float]:
    """Arc length ``s`` (mm) and curvature ``kappa`` (1/mm) from tendon lengths (inverse of the above)."""
    if not (math.isfinite(l1_mm) and math.isfinite(l23_mm)):
        raise InvalidInputError(f"tendon lengths must be finite, got {l1_mm}, {l23_mm}")
    s = (l1_mm + 2.0 * l23_mm) / 3.0
    if s <= 0:
        raise InvalidInputError(f"tendon lengths {l1_mm}, {l23_mm} give a non-positive arc length")
    kappa = 2.0 * (l23_mm - l1_mm) / (3.0 * offset_mm * s)
    return s, kappa


def nominal_jacobian(px_per_mm: float, offset_mm: float, s_mm: float, kappa_per_mm: float = 0.0) -> np.ndarray:
    """An intuitive initial guess of the combined Jacobian (paper §V-A) from nominal geometry.

    Rows ``[ds/dt (px/s), dkappa/dt (1/px/s)]`` per mm/s of ``[l1, l23]``, for a module of length
    ``s_mm`` and curvature ``kappa_per_mm`` seen at ``px_per_mm``. From ``s = (l1 + 2 l23)/3`` and
    ``kappa = 2 (l23 - l1) / (3 d s)``::

        dkappa/dl1  = -2/(3 d s) - kappa/(3 s)      dkappa/dl23 = 2/(3 d s) - 2 kappa/(3 s)

    The ``kappa/s`` terms are the coupling a growing reference at constant curvature exercises:
    lengthening both tendons alike straightens a bent module. The adaptive servo corrects the
    guess online; it only has to have the right signs and rough size.
    """
    if not all(math.isfinite(x) and x > 0 for x in (px_per_mm, offset_mm, s_mm)) or not math.isfinite(kappa_per_mm):
        raise InvalidInputError(
            f"need finite px_per_mm, offset_mm, s_mm > 0 and a finite kappa, got "
            f"{px_per_mm}, {offset_mm}, {s_mm}, {kappa_per_mm}")
    dk = 2.0 / (3.0 * offset_mm * s_mm)
    c = kappa_per_mm / (3.0 * s_mm)
    return np.array([[px_per_mm / 3.0, 2.0 * px_per_mm / 3.0],
                     [(-dk - c) / px_per_mm, (dk - 2.0 * c) / px_per_mm]])
