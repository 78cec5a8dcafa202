"""IK preview of a clicked goal, before it is committed (the click tool's "what would it do").

The reference generator plans a goal from the markers it has seen (base pose averaged over the
frames, the plane's perspective, the base marker's px/mm) with :func:`~origami_arm_vs.model.planner.plan_shape`.
:class:`GoalPreview` keeps the same estimate from the same ``markers`` stream and runs the same
planner with the same limits, so the shape and the infeasibility reason shown before the commit
are the ones the generator will find (it judges the committed goal again and answers on
``goal_status``; the tool shows that answer too). Obstacles, when given, go into the IK as polygons.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Sequence

import numpy as np

from origami_arm_vs.model.arc import Pose
from origami_arm_vs.errors import CalibrationError, InvalidInputError, OrigamiArmError
from origami_arm_vs.model.ik import IKResult
from origami_arm_vs.model.obstacles import PolygonObstacle
from origami_arm_vs.vision.marker import MarkerMount
from origami_arm_vs.model.planner import plan_shape
from origami_arm_vs.vision.shape import ShapeEstimator
from origami_arm_vs.model.tendon import TendonGeometry

#: Frames of the base marker's px/mm averaged (as the reference generator does).
SCALE_FRAMES = 300


def rectangle(u0: float, v0: float, u1: float, v1: float) -> PolygonObstacle:
    """Axis-aligned rectangle obstacle between two corners (image px)."""
    lo_u, hi_u = sorted((float(u0), float(u1)))
    lo_v, hi_v = sorted((float(v0), float(v1)))
    return PolygonObstacle(((lo_u, lo_v), (hi_u, lo_v), (hi_u, hi_v), (lo_u, hi_v)))


class GoalPreview:
    """Base pose and image scale from the ``markers`` stream; IK of a goal on demand (thread-safe)."""

    def __init__(self, n_modules: int, base_mount: MarkerMount, ee_mount: MarkerMount,
                 geometry: TendonGeometry, margin: float, clearance_px: float = 0.0):
        self.n = int(n_modules)
        self.base_mount, self.ee_mount = base_mount, ee_mount
        self.geometry = geometry
        self.margin = float(margin)
        self.clearance_px = float(clearance_px)
        self._lock = threading.Lock()
        self._estimator: ShapeEstimator | None = None
        self._base_view = None
        self._scales: deque = deque(maxlen=SCALE_FRAMES)

    def observe(self, m: dict) -> bool:
        """Take one decoded MarkerPoses; False (nothing changed) when it cannot be used."""
        if not (m["base_detected"] and m["ee_detected"]) or not m["base_px_per_mm"] > 0:
            return False
        with self._lock:
            if self._estimator is None:
                self._estimator = ShapeEstimator(self.n, self.base_mount, self.ee_mount, m["marker_side_mm"])
            try:
                self._base_view, _ = self._estimator.observe(np.reshape(m["base_corners"], (4, 2)),
                                                             np.reshape(m["ee_corners"], (4, 2)))
            except OrigamiArmError:
                return False
            self._scales.append(float(m["base_px_per_mm"]))
        return True

    @property
    def ready(self) -> bool:
        return self._base_view is not None

    def plan(self, goal: Pose, obstacles: Sequence = ()) -> IKResult:
        """The desired shape for ``goal``; raises UnreachableGoalError (with its reason) or
        CalibrationError when no marker frame has been seen yet."""
        if not isinstance(goal, Pose):
            raise InvalidInputError(f"goal must be a Pose, got {goal!r}")
        with self._lock:
            if self._base_view is None:
                raise CalibrationError("no frame with both markers yet: the preview needs the base pose")
            est, view = self._estimator, self._base_view
            start = est.base_pose(view)
            p_ref = view.pose_at((0.0, 0.0)).position
            scale = float(np.mean(self._scales))
            plane = est.plane
            ik, _ = plan_shape(start, goal, self.geometry, [self.margin] * self.n, plane, p_ref, scale,
                               obstacles=tuple(obstacles), clearance_px=self.clearance_px,
                               shrunk_px=est.shrunk_lengths_px(view, self.geometry.length_min_mm))
        return ik
