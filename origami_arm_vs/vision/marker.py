"""Square fiducial markers as the vision pipeline sees them (numpy only; the ArUco tracker reuses this).

Frames and units
----------------
* A marker's own frame: origin at the marker centre, ``x`` = corner 0 → corner 1, ``y`` = corner 0 →
  corner 3. Corners are in ArUco order: top-left, top-right, bottom-right, bottom-left *in that
  frame*. In the image (``v`` down) an unmirrored marker's corners therefore run clockwise on screen.
* Image poses are in pixels with heading ``psi = atan2(dv, du)`` (rad), as in :mod:`arc`.
* :func:`marker_corners` works in any planar frame and unit (the simulator uses world mm).

A :class:`MarkerMount` links a marker to the backbone point it stands for: ``offset_mm`` is that
backbone point in the marker frame (mm) and ``angle_rad`` the marker x-axis heading minus the
backbone tangent heading (doc/design.md §5; defaults: marker centred on the backbone, x along the tangent).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from origami_arm_vs.model.arc import Pose, rotation, wrap_angle
from origami_arm_vs.errors import DegenerateGeometryError, InvalidInputError

#: Quads whose diagonals are closer to parallel than this (sine of their angle) are degenerate.
MIN_DIAGONAL_SINE = 1e-6
#: The diagonals must cross strictly inside both, by at least this fraction of their length.
MIN_DIAGONAL_FRACTION = 1e-9

# Marker-frame corners of a unit square, ArUco order.
_UNIT_CORNERS = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
_UNIT_CORNERS_LIST = _UNIT_CORNERS.tolist()


@dataclass(frozen=True)
class MarkerPose:
    """A detected marker in the image: centre ``(u, v)`` px, heading ``psi`` of its x-axis (rad),
    and its mean scale ``px_per_mm`` (mean side length in px / side in mm)."""

    u: float
    v: float
    psi: float
    px_per_mm: float

    def __post_init__(self):
        vals = (self.u, self.v, self.psi, self.px_per_mm)
        if not all(map(math.isfinite, vals)):
            raise InvalidInputError(f"marker pose must be finite, got {vals}")
        if self.px_per_mm <= 0:
            raise InvalidInputError(f"marker scale must be > 0 px/mm, got {self.px_per_mm}")

    @property
    def position(self) -> np.ndarray:
        return np.array([self.u, self.v])


def marker_corners(centre_xy, heading: float, side: float) -> np.ndarray:
    """The 4 corners (4, 2) of a square marker, ArUco order, with its x-axis at ``heading``."""
    c = np.asarray(centre_xy, dtype=float).reshape(-1)
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise InvalidInputError(f"marker centre must be a finite 2-vector, got {centre_xy!r}")
    if not (math.isfinite(heading) and math.isfinite(side)) or side <= 0:
        raise InvalidInputError(f"need a finite heading and side > 0, got {heading}, {side}")
    cx, cy = c.tolist()
    return np.array(marker_corners_xy(cx, cy, heading, side))


def marker_corners_xy(cx: float, cy: float, heading: float, side: float) -> list[tuple[float, float]]:
    """:func:`marker_corners` in floats, unchecked: four ``(x, y)`` in ArUco order.

    Floats, not a 4x2 matmul: the simulator places a marker at every frame."""
    co, si = math.cos(heading), math.sin(heading)
    return [(cx + (side * x * co - side * y * si), cy + (side * x * si + side * y * co)) for x, y in _UNIT_CORNERS_LIST]


def pose_from_corners(corners_px, side_mm: float) -> MarkerPose:
    """Marker pose from its 4 image corners (ArUco order) and its printed side length (mm).

    * Centre: intersection of the diagonals. A projective view maps the square's centre to that
      intersection exactly, unlike the mean of the corners, which drifts towards the near side.
    * Heading: of the mean of the two x-edges (0→1 and 3→2). Perspective turns them by about equal
      and opposite amounts, so the mean is the direction through the centre to first order, and
      averaging two edges lowers the corner noise in the angle.
    * Scale: mean of the four side lengths / ``side_mm``.

    Raises :class:`InvalidInputError` on non-finite input or a non-positive side, on a quad that is
    self-intersecting or concave (corners out of order or badly mis-detected) or mirrored (seen from
    behind / listed counter-clockwise), and :class:`DegenerateGeometryError` on a collapsed quad.
    """
    q = np.asarray(corners_px, dtype=float)
    if q.shape != (4, 2):
        raise InvalidInputError(f"marker corners must have shape (4, 2), got {np.shape(corners_px)}")
    return pose_from_corner_list(q.tolist(), side_mm)


def pose_from_corner_list(corners: list, side_mm: float) -> MarkerPose:
    """:func:`pose_from_corners` of the corners as four ``[u, v]`` lists of floats (px): the
    simulator's per-frame path, which has them so already."""
    # Plain floats: four points are far below numpy's per-call overhead (this runs per frame).
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = corners
    if not all(map(math.isfinite, (x0, y0, x1, y1, x2, y2, x3, y3))):
        raise InvalidInputError("marker corners must be finite")
    if not (math.isfinite(side_mm) and side_mm > 0):
        raise InvalidInputError(f"marker side must be finite and > 0 mm, got {side_mm}")
    d1x, d1y, d2x, d2y = x2 - x0, y2 - y0, x3 - x1, y3 - y1
    n1, n2 = math.hypot(d1x, d1y), math.hypot(d2x, d2y)
    den = d1x * d2y - d1y * d2x
    if n1 == 0.0 or n2 == 0.0 or abs(den) <= MIN_DIAGONAL_SINE * n1 * n2:
        raise DegenerateGeometryError(f"marker corners {corners} form a degenerate quad (collapsed diagonals)")
    wx, wy = x1 - x0, y1 - y0
    s = (wx * d2y - wy * d2x) / den  # q0 + s d1 = q1 + r d2
    r = (wx * d1y - wy * d1x) / den
    lo, hi = MIN_DIAGONAL_FRACTION, 1.0 - MIN_DIAGONAL_FRACTION
    if not (lo < s < hi and lo < r < hi):
        raise InvalidInputError(
            f"marker corners {corners} form a self-intersecting or concave quad (corners out of order?)")
    if den < 0:
        raise InvalidInputError(
            f"marker corners {corners} are mirrored (counter-clockwise on screen): not an ArUco corner order")
    psi = math.atan2((y1 - y0) + (y2 - y3), (x1 - x0) + (x2 - x3))
    mean_side = 0.25 * (math.hypot(x1 - x0, y1 - y0) + math.hypot(x2 - x1, y2 - y1)
                        + math.hypot(x3 - x2, y3 - y2) + math.hypot(x0 - x3, y0 - y3))
    return MarkerPose(x0 + s * d1x, y0 + s * d1y, psi, mean_side / side_mm)


@dataclass(frozen=True)
class MarkerMount:
    """Transform from a marker to the backbone point it stands for (see the module docstring)."""

    offset_mm: tuple[float, float] = (0.0, 0.0)
    angle_rad: float = 0.0

    def __post_init__(self):
        off = tuple(float(x) for x in self.offset_mm)
        if len(off) != 2 or not all(math.isfinite(x) for x in off + (self.angle_rad,)):
            raise InvalidInputError(f"marker mount must be a finite 2-D offset and angle, got {self!r}")
        object.__setattr__(self, "offset_mm", off)

    def backbone_pose(self, m: MarkerPose) -> Pose:
        """Image pose of the backbone point: ``centre + R(psi) offset px_per_mm``, heading ``psi - angle``.

        The offset is scaled by the marker's own px/mm, i.e. treated as locally similar — under a
        tilted camera that is an approximation that grows with the offset length (doc/design.md §3).
        """
        p = m.position + rotation(m.psi) @ (np.asarray(self.offset_mm) * m.px_per_mm)
        return Pose(float(p[0]), float(p[1]), wrap_angle(m.psi - self.angle_rad))

    def marker_pose_world(self, backbone: Pose) -> MarkerPose:
        """Inverse of :meth:`backbone_pose` in the robot plane: where the marker sits for a backbone pose.

        Input and output in world mm, so the returned scale is 1 (mm per mm). The simulator places
        the marker's corners with ``marker_corners(m.position, m.psi, side_mm)``.
        """
        return MarkerPose(*self.marker_xy_world(backbone.u, backbone.v, backbone.psi), 1.0)

    def marker_xy_world(self, u: float, v: float, psi: float) -> tuple[float, float, float]:
        """:meth:`marker_pose_world` of the backbone pose ``(u, v, psi)`` as floats ``(x, y, heading)``,
        unchecked (the simulator's per-frame path)."""
        psi = psi + self.angle_rad
        co, si = math.cos(psi), math.sin(psi)
        ox, oy = self.offset_mm
        return u - (co * ox - si * oy), v - (si * ox + co * oy), wrap_angle(psi)
