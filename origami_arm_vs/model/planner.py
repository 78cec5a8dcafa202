"""Desired shape for a goal: image-space IK with per-module px limits from the plane's scale.

The rig's limits are in mm (tendon lengths 80–200 mm); the IK works in px. Under a tilted camera
one px/mm for the whole arm misjudges the far module by the tilt's scale change (~10 % at 15°),
so each module's limits use the base marker's px/mm carried along the plane's perspective
(:class:`~origami_arm_vs.vision.perspective.PlaneScale`) to the module's midpoint, iterated with the IK:
first guess the modules evenly along the straight line to the goal, then their midpoints in the
previous solution. ``margins`` (per module, fraction of the tendon range kept free at each end)
absorb what is still unknown (tendon offsets, perspective); a re-plan widens one.

The last module alone (a re-plan from the measured tip of the one before it, doc/design.md §4)
has two shape parameters for a goal of three: its arc is the one from the start pose through the
goal position, and the heading at the goal is what that arc gives (the final tip alignment takes
up the rest).

With obstacles, a plan must be clear while the arm grows as well as at the end: the growth sweep of
:mod:`~origami_arm_vs.model.sweep`, from each module's shrunk image length (measured through the base
marker's homography by the callers that can, else estimated from the plane's scale).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from origami_arm_vs.errors import DegenerateGeometryError, UnreachableGoalError
from origami_arm_vs.model.arc import Arc, Pose, fit_arc
from origami_arm_vs.model.ik import IKResult, IKSolution
from origami_arm_vs.model.ik_chain import solve_ik_chain
from origami_arm_vs.model.limits import ModuleLimits
from origami_arm_vs.model.sweep import sweep_clearance
from origami_arm_vs.vision.perspective import PlaneScale
from origami_arm_vs.model.tendon import TendonGeometry


def plan_shape(start: Pose, goal: Pose, geometry: TendonGeometry, margins: Sequence[float],
               plane: PlaneScale, p_ref, px_per_mm_ref: float, obstacles=(), clearance_px: float = 0.0,
               iterations: int = 2, shrunk_px=None) -> tuple[IKResult, list[float]]:
    """IK for ``len(margins)`` modules from ``start`` to ``goal``; returns the result and the
    px/mm used for each module. ``p_ref`` is where ``px_per_mm_ref`` was measured (px).
    ``shrunk_px``: the image length of each of these modules when shrunk, for the growth sweep
    against obstacles (:meth:`~origami_arm_vs.vision.shape.ShapeEstimator.shrunk_lengths_px` is
    exact); ``None`` estimates them from the plane's scale (:func:`shrunk_lengths_px`).

    Raises :class:`~origami_arm_vs.errors.UnreachableGoalError` with the reason.
    """
    m = len(margins)
    if m == 1:
        return _one_module(start, goal, geometry, margins[0], plane, p_ref, px_per_mm_ref, obstacles, clearance_px)
    shrunk = list(shrunk_px) if shrunk_px is not None else shrunk_lengths_px(start, geometry, plane, p_ref,
                                                                               px_per_mm_ref, m)
    mids = [start.position + (goal.position - start.position) * (2 * k + 1) / (2 * m) for k in range(m)]
    scales = [px_per_mm_ref * plane.relative_scale(p, p_ref) for p in mids]
    ik = None
    for _ in range(iterations + 1):
        limits = [ModuleLimits.from_tendon_geometry(geometry, k, mg) for k, mg in zip(scales, margins)]
        ik = solve_ik_chain(start, goal, limits, obstacles=obstacles, clearance_px=clearance_px,
                            shrunk_px=shrunk)   # N = 2: the closed form (solve_ik) itself
        scales = [px_per_mm_ref * plane.relative_scale(a.point(0.5 * a.s), p_ref) for a in ik.best.arcs]
    return ik, [float(x) for x in scales]


def shrunk_lengths_px(start: Pose, geometry: TendonGeometry, plane: PlaneScale, p_ref, px_per_mm_ref: float,
                      m: int) -> list[float]:
    """Image lengths (px) of ``m`` fully shrunk modules from ``start``, estimated: the tendon
    minimum at the plane's px/mm where each one is while shrunk — straight on along ``start``'s
    heading — not where the plan puts it. It ignores the foreshortening along the arm (up to ~6 %
    long at 20° of tilt, so the sweep errs on the safe side)."""
    heading = np.array([math.cos(start.psi), math.sin(start.psi)])
    out, along = [], 0.0
    for _ in range(m):
        length = geometry.length_min_mm * px_per_mm_ref
        for _ in range(2):   # the scale at the module's midpoint, which depends on its length
            mid = start.position + heading * (along + 0.5 * length)
            length = geometry.length_min_mm * px_per_mm_ref * plane.relative_scale(mid, p_ref)
        out.append(float(length))
        along += length
    return out


def _one_module(start: Pose, goal: Pose, geometry: TendonGeometry, margin: float, plane: PlaneScale, p_ref,
                px_per_mm_ref: float, obstacles, clearance_px: float) -> tuple[IKResult, list[float]]:
    """The arc from ``start`` through the goal position, checked against the module's px limits
    (at the scale of its midpoint) and the obstacles."""
    if not all(math.isfinite(x) for x in (start.u, start.v, start.psi, goal.u, goal.v, goal.psi)):
        raise UnreachableGoalError("invalid_goal", f"start {start} and goal {goal} must be finite")
    try:
        arc = fit_arc(start, goal.position)
    except DegenerateGeometryError as exc:
        raise UnreachableGoalError("too_close", f"the goal cannot be reached by one arc from {start}: {exc}") from exc
    scale = px_per_mm_ref * plane.relative_scale(arc.point(0.5 * arc.s), p_ref)
    limits = ModuleLimits.from_tendon_geometry(geometry, scale, margin)
    if not limits.contains(arc.s, arc.theta):
        reason = "too_far" if arc.s > limits.s_max else "too_close" if arc.s < limits.s_min else "bending_limit"
        raise UnreachableGoalError(reason, f"the last module's arc to the goal (s {arc.s:.1f} px, "
                                           f"theta {arc.theta:.3f} rad) is outside its limits")
    clearance = math.inf
    if obstacles:
        body = arc.points(64)
        clearance = min(float(np.min(ob.distance(body))) for ob in obstacles)
        if clearance < clearance_px:
            raise UnreachableGoalError("blocked_by_obstacle", f"the last module's arc to the goal passes "
                                                             f"{clearance:.1f} px from an obstacle")
        # While it grows from shrunk the module bends only as far as its tendons allow.
        shrunk = shrunk_lengths_px(start, geometry, plane, p_ref, px_per_mm_ref, 1)[0]
        grow, _ = sweep_clearance((arc,), [limits], [shrunk], obstacles)
        if grow < clearance_px:
            raise UnreachableGoalError("blocked_by_obstacle", f"the last module's arc to the goal is clear, but "
                                                             f"while it grows it passes {grow:.1f} px from an obstacle")
        clearance = min(clearance, grow)
    sol = IKSolution(shapes=((float(arc.s), float(arc.kappa)),), arcs=(Arc(arc.base, arc.s, arc.kappa),), cost=0.0,
                     clearance=clearance)
    return IKResult(best=sol, feasible=(sol,)), [float(scale)]
