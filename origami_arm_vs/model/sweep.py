"""The growth sweep: every body the arm passes through while it grows one module at a time along a
planned shape (doc/design.md §4, "obstacles and the growth sweep"). Image px and rad.

A plan is checked against obstacles as the final shape, but the arm is not only its final shape.
While module ``i`` grows, modules ``i+1..N`` are still shrunk: straight, at their shortest, and
carried at module ``i``'s tip along its tangent. A shrunk module of a real rig is not short (about
100 px of 170 on the nominal rig), so on the outside of a bend it sweeps far beyond the final
curve: ``kappa L^2 / 2`` ≈ 28 px for ``kappa`` = 1/180 px⁻¹ and L = 100 px.

The ideal growth of module ``i`` at length ``sigma`` is the *followable* arc: the desired arc's
prefix of length ``sigma`` with its central angle ``kappa* sigma`` clipped to what the tendons
allow at that length (a shrunk module is straight; a short one bends only as far as its tendon
limits let it). A controller that tracks its reference perfectly traces exactly these bodies.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Sequence

import numpy as np

from origami_arm_vs.errors import ConfigurationError
from origami_arm_vs.model.arc import Arc
from origami_arm_vs.model.limits import ModuleLimits

#: Default step (px) of the growing module's length between two bodies of the sweep.
SWEEP_STEP_PX = 4.0
#: Default spacing (px) of the points along each body.
SWEEP_SPACING_PX = 2.0


def followable_arc(desired: Arc, s_px: float, theta_range_rad: tuple[float, float]) -> Arc:
    """The part of the desired arc a module of image length ``s_px`` can be, given the central
    angles ``(lo, hi)`` (rad) its tendons allow at that length: the prefix of ``desired`` capped
    at its length, its central angle clipped to the range (straight when the range is empty,
    i.e. the length is outside the tendon limits, which happens only by rounding)."""
    s = min(max(float(s_px), 0.0), desired.s)
    lo, hi = theta_range_rad
    theta = float(np.clip(desired.kappa * s, lo, hi)) if lo <= hi else 0.0
    return Arc(desired.base, s, theta / s if s > 0 else 0.0)


def _points(arc: Arc, spacing_px: float) -> np.ndarray:
    return arc.points(max(2, int(math.ceil(arc.s / spacing_px)) + 1))


def growth_bodies(desired: Sequence[Arc], limits: Sequence[ModuleLimits], shrunk_px: Sequence[float],
                  step_px: float = SWEEP_STEP_PX):
    """Yield ``(module, arcs)``: each body of the ideal growth along ``desired``, in order.

    Module ``i`` (0-based) grows from ``shrunk_px[i]`` to ``desired[i].s`` in steps of at most
    ``step_px``; each body is modules ``0..i-1`` at their desired arcs, module ``i`` followable
    at its current length (angle range from ``limits[i].theta_range``), then modules ``i+1..`` straight
    at ``shrunk_px`` along the tangent at the tip before them. A module whose desired length is
    not longer than its shrunk length is passed at its desired arc. The growth is physical: a
    module bends as far as its tendons allow from its shrunk length on, even where ``limits``
    keep a margin above it (the IK's ``s_min``).
    """
    n = len(desired)
    if not (len(limits) == n and len(shrunk_px) == n):
        raise ConfigurationError(f"need one limit and one shrunk length per module ({n}), got "
                                 f"{len(limits)} and {len(shrunk_px)}")
    if not all(math.isfinite(x) and x > 0 for x in shrunk_px):
        raise ConfigurationError(f"shrunk lengths must be > 0 px, got {list(shrunk_px)}")
    if not (math.isfinite(step_px) and step_px > 0):
        raise ConfigurationError(f"step_px must be > 0, got {step_px}")
    limits = [replace(lim, s_min=min(lim.s_min, float(x))) for lim, x in zip(limits, shrunk_px)]
    for i in range(n):
        lo, hi = float(shrunk_px[i]), float(desired[i].s)
        k = max(1, int(math.ceil((hi - lo) / step_px))) if hi > lo else 1
        for sigma in np.linspace(min(lo, hi), hi, k + 1):
            grown = followable_arc(desired[i], sigma, limits[i].theta_range(sigma))
            arcs = list(desired[:i]) + [grown]
            tip = grown.tip()
            for j in range(i + 1, n):
                carried = Arc(tip, float(shrunk_px[j]), 0.0)
                arcs.append(carried)
                tip = carried.tip()
            yield i, tuple(arcs)


def sweep_points(desired: Sequence[Arc], limits: Sequence[ModuleLimits], shrunk_px: Sequence[float],
                 step_px: float = SWEEP_STEP_PX, spacing_px: float = SWEEP_SPACING_PX) -> np.ndarray:
    """All backbone points (k, 2) px of :func:`growth_bodies`, every ``spacing_px`` along each body;
    the least distance of an obstacle to them is its clearance over the whole growth."""
    if not (math.isfinite(spacing_px) and spacing_px > 0):
        raise ConfigurationError(f"spacing_px must be > 0, got {spacing_px}")
    pts = [_points(a, spacing_px) for _, arcs in growth_bodies(desired, limits, shrunk_px, step_px)
           for a in arcs if a.s > 0]
    return np.vstack(pts)


def sweep_clearance(desired: Sequence[Arc], limits: Sequence[ModuleLimits], shrunk_px: Sequence[float],
                    obstacles: Sequence, step_px: float = SWEEP_STEP_PX) -> tuple[float, int]:
    """``(least signed distance px, index of that obstacle)`` of the growth sweep to ``obstacles``
    (``(inf, -1)`` without obstacles; a NaN distance counts as contact, ``-inf``)."""
    if not obstacles:
        return math.inf, -1
    pts = sweep_points(desired, limits, shrunk_px, step_px)
    best, which = math.inf, -1
    for j, ob in enumerate(obstacles):
        d = np.asarray(ob.distance(pts), dtype=float)
        d = float(np.min(np.where(np.isnan(d), -np.inf, d)))
        if d < best:
            best, which = d, j
    return best, which
