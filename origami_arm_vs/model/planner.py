"""Desired shape for a goal: image-space IK with per-module px limits from the plane's scale.

The rig's limits are in mm (tendon lengths 80–200 mm); the IK works in px. Under a tilted camera
one px/mm for the whole arm misjudges the far module by the tilt's scale change (~10 % at 15°),
so each module's limits use the base marker's px/mm carried along the plane's perspective
(:class:`~origami_arm_vs.vision.perspective.PlaneScale`) to the module's midpoint, iterated with the IK:
first guess the modules evenly along the straight line to the goal, then their midpoints in the
previous solution. ``margins`` (per module, fraction of the tendon range kept free at each end)
absorb what is still unknown (tendon offsets, perspective); a re-plan widens one.
"""

from __future__ import annotations

from typing import Sequence

from origami_arm_vs.model.arc import Pose
from origami_arm_vs.model.ik import IKResult, solve_ik
from origami_arm_vs.model.limits import ModuleLimits
from origami_arm_vs.vision.perspective import PlaneScale
from origami_arm_vs.model.tendon import TendonGeometry


def plan_shape(start: Pose, goal: Pose, geometry: TendonGeometry, margins: Sequence[float],
               plane: PlaneScale, p_ref, px_per_mm_ref: float, obstacles=(), clearance_px: float = 0.0,
               iterations: int = 2) -> tuple[IKResult, list[float]]:
    """IK for ``len(margins)`` modules from ``start`` to ``goal``; returns the result and the
    px/mm used for each module. ``p_ref`` is where ``px_per_mm_ref`` was measured (px).

    Raises :class:`~origami_arm_vs.errors.UnreachableGoalError` with the reason.
    """
    m = len(margins)
    mids = [start.position + (goal.position - start.position) * (2 * k + 1) / (2 * m) for k in range(m)]
    scales = [px_per_mm_ref * plane.relative_scale(p, p_ref) for p in mids]
    ik = None
    for _ in range(iterations + 1):
        limits = [ModuleLimits.from_tendon_geometry(geometry, k, mg) for k, mg in zip(scales, margins)]
        ik = solve_ik(start, goal, limits, obstacles=obstacles, clearance_px=clearance_px)
        scales = [px_per_mm_ref * plane.relative_scale(a.point(0.5 * a.s), p_ref) for a in ik.best.arcs]
    return ik, [float(x) for x in scales]
