"""Shape estimation of the arm in the image from two marker poses (paper §III-A; doc/design.md §4).

Only the base and end-effector (EE) markers are seen. The active module's arc is fitted from its
base pose and its tip position (:func:`origami_arm_vs.model.arc.fit_arc`):

* module ``i`` is the last one: its tip is the EE backbone point (EE marker + its mount);
* otherwise all later modules are still fully shrunk and held, so module ``i``'s tip sits at a
  constant offset from the EE marker. That offset is measured once — the user clicks the tip in
  the shrunk state, every module boundary in turn from the base out (:func:`next_tip_module`) —
  and stored as a point in the EE marker's own plane frame (mm), mapped to the image through the
  plane's perspective (:mod:`origami_arm_vs.vision.perspective`), so it stays right under a tilted
  camera as the marker moves and turns.

Modules before the active one are frozen at their last fitted arc (the paper does not observe
them again). The active module's base is the tip *pose* of the module before it as it was seen at
the switch — averaged over the last frames — not the tip of the fitted circle: under perspective a
projected arc is not a circle, and the circle's tip tangent is off by up to ~0.1 rad at large bends,
which would tilt the whole next module. While module ``i`` grows, the later modules are shrunk and
straight, so module ``i``'s tip tangent is the EE backbone direction carried to the tip point by
the plane map (:meth:`MarkerView.pose_at`). Module 0's base is the base marker's backbone pose.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from origami_arm_vs.model.arc import Arc, Pose, fit_arc
from origami_arm_vs.errors import CalibrationError, InvalidInputError
from origami_arm_vs.parameters import DIMENSIONLESS, MOUNTS, N_MODULES, NOT_A_NUMBER, Param
from origami_arm_vs.vision.marker import MarkerMount
from origami_arm_vs.vision.perspective import MarkerView, MetricField, PlaneScale, checked_corners
from origami_arm_vs.vision.frame_check import FRAME_CHECK_PARAMETERS


@dataclass(frozen=True)
class TipOffset:
    """Tip of a module as a point in the EE marker's own frame (mm; x along corner 0 → 1)."""

    module: int
    offset_mm: tuple[float, float]

    def __post_init__(self):
        if not all(math.isfinite(x) for x in self.offset_mm):
            raise InvalidInputError(f"tip offset must be finite, got {self.offset_mm}")

    def tip_px(self, ee: MarkerView) -> np.ndarray:
        """Tip position in the image for the current view of the EE marker."""
        return ee.to_image(self.offset_mm)


def calibrate_tip_offset(module: int, ee: MarkerView, click_px) -> TipOffset:
    """Tip offset from a click on module ``module``'s tip (px) while the arm is fully shrunk."""
    click = np.asarray(click_px, dtype=float).reshape(-1)
    if click.shape != (2,) or not np.all(np.isfinite(click)):
        raise InvalidInputError(f"tip click must be a finite pixel (u, v), got {click_px!r}")
    off = ee.to_marker(click)
    if not np.all(np.isfinite(off)):
        raise InvalidInputError(f"tip click {tuple(click)} cannot be mapped into the marker plane")
    return TipOffset(module, (float(off[0]), float(off[1])))


def next_tip_module(n_modules: int, calibrated: Iterable[int]) -> tuple[int, bool]:
    """Which module boundary a tip click on the fully shrunk arm calibrates: ``(module, restart)``.

    The boundaries are module ``i``'s tip for ``i = 0 .. n_modules - 2`` (0-based; the last
    module's tip is the end-effector marker's own point). They are clicked in order from the base
    out, so a click sets the lowest-index one without an offset. Once every one has an offset,
    the click starts a new calibration at module 0 (``restart``: the others are to be dropped and
    clicked again in order) — the user's way to redo a calibration without a separate "clear".
    Indices in ``calibrated`` outside ``0 .. n_modules - 2`` (a file of a longer arm) count for
    nothing. A one-module arm has no boundary: :class:`InvalidInputError`.
    """
    if n_modules < 2:
        raise InvalidInputError(f"a {n_modules}-module arm has no module boundary to click: its only tip is "
                                "the end-effector marker's point")
    have = set(calibrated)
    for i in range(n_modules - 1):
        if i not in have:
            return i, False
    return 0, True


class ShapeEstimator:
    """Fits the active module's arc from the two markers' corners; freezes finished modules.

    ``metric_average_frames``: memory (frames) of the fit of the EE marker's map shape over the
    image (:class:`~origami_arm_vs.vision.perspective.MetricField`); each frame then fits only the marker's
    rotation and position (:class:`MarkerView` ``metric``). 0 = a free fit of every frame.

    Every observed frame also refines the plane's perspective (:class:`PlaneScale`), so offsets
    from the markers are mapped through the plane homography, not a similarity.
    """

    def __init__(self, n_modules: int, base_mount: MarkerMount, ee_mount: MarkerMount,
                 marker_side_mm: float, tip_offsets: Sequence[TipOffset] = (),
                 tip_average_frames: int = 30, base_jump_px: float = 5.0, metric_average_frames: int = 100):
        if n_modules < 1:
            raise InvalidInputError(f"need at least one module, got {n_modules}")
        if not (math.isfinite(marker_side_mm) and marker_side_mm > 0):
            raise InvalidInputError(f"marker side must be > 0 mm, got {marker_side_mm}")
        self.n_modules = n_modules
        self.base_mount = base_mount
        self.ee_mount = ee_mount
        self.marker_side_mm = float(marker_side_mm)
        self.plane = PlaneScale()
        self.base_jump_px = float(base_jump_px)
        if not (isinstance(metric_average_frames, int) and metric_average_frames >= 0):
            raise InvalidInputError(f"metric_average_frames must be an int >= 0, got {metric_average_frames!r}")
        self.metric_average_frames = metric_average_frames
        self._metric = MetricField(metric_average_frames) if metric_average_frames else None
        self._base_sum: list[float] | None = None   # base corners summed, row-major (px)
        self._base_n = 0
        self.tip_offsets = {o.module: o for o in tip_offsets}
        self.frozen: list[Arc] = []
        self.frozen_tips: list[Pose] = []
        self._recent_tips: deque = deque(maxlen=tip_average_frames)

    def observe(self, base_corners, ee_corners) -> tuple[MarkerView, MarkerView]:
        """Take one frame's corners (px, ArUco order) of the base and EE markers.

        The base is fixed to the rig, so its corners are averaged over all frames (the base
        heading enters every module's bending angle twice: one frame's heading noise would be
        ~0.02 rad of bending noise). A base that jumps by more than ``base_jump_px`` (the rig was
        bumped) restarts the average.
        """
        # Validate both before any state changes: a bad frame must not poison the averages. Checked
        # once here; the views and samples below take the checked corners as they are.
        base, ee_corners = checked_corners(base_corners), checked_corners(ee_corners)
        base_q, ee_q = base.tolist(), ee_corners.tolist()   # unpacked once for all the fits below
        samples = (self.plane.sample_checked(base_q, self.marker_side_mm),
                   self.plane.sample_checked(ee_q, self.marker_side_mm))
        # The running sum of the base corners in floats (eight numbers a frame).
        corners = [*base_q[0], *base_q[1], *base_q[2], *base_q[3]]
        n = self._base_n
        if self._base_sum is None or max(abs(q - s / n) for q, s in zip(corners, self._base_sum)) > self.base_jump_px:
            self._base_sum, self._base_n = [0.0] * 8, 0
        self._base_sum = [s + q for s, q in zip(self._base_sum, corners)]
        self._base_n += 1
        for px, py, w in samples:
            self.plane.add_sample((px, py), w)
        mean = [s / self._base_n for s in self._base_sum]   # a mean of checked corners is one too
        base_view = MarkerView.of_checked([mean[0:2], mean[2:4], mean[4:6], mean[6:8]], self.marker_side_mm, self.plane)
        free = MarkerView.of_checked(ee_q, self.marker_side_mm, self.plane)
        if self._metric is not None:
            # Noise of the fit is left in every tip as a slowly varying error; on 80 random goals
            # a 100-frame memory gave lower steady-state and overshoot errors than 30 frames or
            # none (test/test_loop.py's set and 60 more).
            self._metric.add_xy(*free.centre_xy(), *free.metric_xy())
        return base_view, self.ee_view(ee_corners, free)

    def ee_view(self, ee_corners, free: MarkerView | None = None) -> MarkerView:
        """The EE marker's view from its corners (px), with the map's shape from the recent frames
        (:class:`MarkerView` ``metric``) once there are a few of them, else a free fit."""
        free = free or MarkerView(ee_corners, self.marker_side_mm, self.plane)
        if self._metric is None or self._metric.samples < min(5.0, self.metric_average_frames):
            return free
        return free.with_metric_xy(*self._metric.at_xy(*free.centre_xy()))

    def set_tip_offset(self, offset: TipOffset) -> None:
        self.tip_offsets[offset.module] = offset

    def calibrate_next_tip(self, ee: MarkerView, click_px) -> tuple[TipOffset, bool]:
        """Set the tip offset of the boundary the click is for (:func:`next_tip_module`) from a
        click (px) on that module's tip, the arm fully shrunk, in the EE view ``ee``; the offset
        and whether it started a new calibration (every other offset dropped). An unusable click
        raises before anything changes: the offsets already set stay."""
        module, restart = next_tip_module(self.n_modules, self.tip_offsets)
        off = calibrate_tip_offset(module, ee, click_px)
        if restart:
            self.tip_offsets.clear()
        self.set_tip_offset(off)
        return off, restart

    def uncalibrated(self, start: int = 0) -> list[int]:
        """Boundaries (0-based module indices from ``start`` to ``n_modules - 2``) without a tip offset."""
        return [i for i in range(start, self.n_modules - 1) if i not in self.tip_offsets]

    def check_calibrated(self) -> None:
        """Raise :class:`CalibrationError` unless every module but the last has a tip offset."""
        missing = self.uncalibrated()
        if missing:
            raise CalibrationError(
                f"no tip offset for module(s) {[i + 1 for i in missing]}: with the arm fully "
                "shrunk, click each module's tip in the image (tip_click), module 1's first, "
                "before growing")

    def reset(self) -> None:
        self.frozen = []
        self.frozen_tips = []
        self._recent_tips.clear()

    def forget_recent_tips(self) -> None:
        """Drop the tip poses collected so far (they were taken while the module still moved)."""
        self._recent_tips.clear()

    def freeze(self, arc: Arc) -> None:
        """Keep ``arc`` as the shape of the active module, now finished, and its tip pose (the mean
        of the last frames' tip poses) as the base of the next one."""
        if self._recent_tips:
            tips = list(self._recent_tips)
            u = float(np.mean([p.u for p in tips]))
            v = float(np.mean([p.v for p in tips]))
            psi = math.atan2(np.mean([math.sin(p.psi) for p in tips]), np.mean([math.cos(p.psi) for p in tips]))
            tip = Pose(u, v, psi)
        else:
            tip = arc.tip()
        self.frozen.append(arc)
        self.frozen_tips.append(tip)
        self._recent_tips.clear()

    def base_pose(self, base: MarkerView) -> Pose:
        return base.pose_at(self.base_mount.offset_mm, self.base_mount.angle_rad)

    def shrunk_lengths_px(self, base: MarkerView, length_mm: float) -> list[float]:
        """Image lengths (px) of the ``n_modules`` modules of the fully shrunk arm, each
        ``length_mm`` long and straight on from the base backbone point along its tangent, mapped
        through the base marker's plane homography: exact under perspective, where one px/mm for
        the whole arm misjudges them by the foreshortening along the arm (~6 % at 20° of tilt)."""
        if not (math.isfinite(length_mm) and length_mm > 0):
            raise InvalidInputError(f"shrunk module length must be > 0 mm, got {length_mm}")
        x0 = np.asarray(self.base_mount.offset_mm, dtype=float)
        d = np.array([math.cos(-self.base_mount.angle_rad), math.sin(-self.base_mount.angle_rad)])
        ends = [base.to_image(x0 + d * (k * length_mm)) for k in range(self.n_modules + 1)]
        return [float(np.hypot(*(b - a))) for a, b in zip(ends[:-1], ends[1:])]

    def active_base(self, base: MarkerView) -> Pose:
        if self.frozen_tips:
            return self.frozen_tips[-1]
        return self.base_pose(base)

    def fit_active(self, base: MarkerView, ee: MarkerView) -> Arc:
        """Arc of the active module (index ``len(frozen)``) from the current marker views."""
        i = len(self.frozen)
        if i >= self.n_modules:
            raise InvalidInputError("every module is frozen; nothing is active")
        if i == self.n_modules - 1:
            tip = self.ee_tip_pose(ee)
        else:
            if i not in self.tip_offsets:
                self.check_calibrated()
            tip = ee.pose_at(self.tip_offsets[i].offset_mm, self.ee_mount.angle_rad)
        arc = fit_arc(self.active_base(base), (tip.u, tip.v))
        self._recent_tips.append(tip)
        return arc

    def ee_tip_pose(self, ee: MarkerView) -> Pose:
        """The end effector's backbone pose (px, rad) in the current view of the EE marker: what
        the user's goal is compared with (the last module's tip, whichever module is active)."""
        return ee.pose_at(self.ee_mount.offset_mm, self.ee_mount.angle_rad)

    def arcs(self, active_arc: Arc) -> tuple[Arc, ...]:
        """Frozen arcs followed by the active one: the whole estimated body so far."""
        return tuple(self.frozen) + (active_arc,)


#: arc_fitter's parameters.
FITTER_PARAMETERS: tuple[Param, ...] = (
    N_MODULES,
    *MOUNTS,
    Param("coast_s", 0.4, "s", "frames captured this soon after a switch stop are not at rest: ignored for "
          "the freeze", low=0.0),
    Param("calibration_frames", 30, DIMENSIONLESS, "frames averaged for the tip-offset click", low=1),
    Param("ee_metric_frames", 100, DIMENSIONLESS, "memory (frames) of the fit of the EE marker's map shape "
          "(scale, shear from the tilt) over the image; each frame fits only its rotation and position "
          "(0 = a free fit per frame, a noisier tip)", low=0),
    Param("tip_offset_file", "", NOT_A_NUMBER, "YAML file the tip-offset calibration is saved to on a click and "
          "reloaded from at start ('' = keep it in memory only; on a rig e.g. "
          "~/.ros/origami_arm_vs/tip_offset.yaml)"),
    *FRAME_CHECK_PARAMETERS,
)
