"""Obstacles in the image: discs and simple polygons with a signed distance (px; negative inside).

The IK keeps the whole body ``clearance_px`` away from them (:mod:`origami_arm_vs.model.ik`); any
object with a ``distance(points) -> signed px`` method serves as one.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from origami_arm_vs.errors import ConfigurationError, InvalidInputError


def _as_points(points) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim == 0 or p.shape[-1] != 2:
        raise InvalidInputError(f"points must have shape (n, 2), got {p.shape}")
    return p


def _finite_xy(name: str, xy) -> tuple[float, float]:
    try:
        u, v = (float(x) for x in xy)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a pair of numbers (u, v) in px, got {xy!r}") from None
    if not (math.isfinite(u) and math.isfinite(v)):
        raise InvalidInputError(f"{name} must be finite, got {(u, v)}")
    return u, v


@dataclass(frozen=True)
class CircleObstacle:
    """A disc in the image (px)."""

    centre: tuple[float, float]
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "centre", _finite_xy("circle centre", self.centre))
        if not (isinstance(self.radius, numbers.Real)
                and math.isfinite(self.radius) and self.radius > 0):
            raise InvalidInputError(f"circle radius must be > 0 px, got {self.radius!r}")

    def distance(self, points) -> np.ndarray:
        """Signed distance (px) of each point to the disc; negative inside."""
        p = _as_points(points)
        return np.hypot(p[..., 0] - self.centre[0], p[..., 1] - self.centre[1]) - self.radius


def circles_from_flat(values) -> tuple[CircleObstacle, ...]:
    """Circle obstacles from a flat parameter list ``[u, v, r, u, v, r, ...]`` (px).

    Raises :class:`ConfigurationError` naming the problem (length not a multiple of 3, a radius
    <= 0, non-finite numbers)."""
    vals = [] if values is None else list(values)
    if len(vals) % 3:
        raise ConfigurationError(f"obstacle circles are u, v, r triples (px); got {len(vals)} numbers")
    try:
        return tuple(CircleObstacle((float(vals[i]), float(vals[i + 1])), float(vals[i + 2]))
                     for i in range(0, len(vals), 3))
    except (InvalidInputError, TypeError, ValueError) as exc:
        raise ConfigurationError(f"bad obstacle circle in {vals}: {exc}") from exc


def _segments_cross(a, b, c, d, eps):
    """Closed segments a-b and c-d (arrays (..., 2)) touch or cross."""
    def orient(p, q, r):
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])

    def on_segment(p, q, r):  # r collinear with p-q lies within its bounding box
        return ((np.minimum(p[..., 0], q[..., 0]) - eps <= r[..., 0])
                & (r[..., 0] <= np.maximum(p[..., 0], q[..., 0]) + eps)
                & (np.minimum(p[..., 1], q[..., 1]) - eps <= r[..., 1])
                & (r[..., 1] <= np.maximum(p[..., 1], q[..., 1]) + eps))

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    proper = (((o1 > eps) & (o2 < -eps)) | ((o1 < -eps) & (o2 > eps))) & \
             (((o3 > eps) & (o4 < -eps)) | ((o3 < -eps) & (o4 > eps)))
    touch = ((np.abs(o1) <= eps) & on_segment(a, b, c)) | ((np.abs(o2) <= eps) & on_segment(a, b, d)) | \
            ((np.abs(o3) <= eps) & on_segment(c, d, a)) | ((np.abs(o4) <= eps) & on_segment(c, d, b))
    return proper | touch


@dataclass(frozen=True)
class PolygonObstacle:
    """A simple polygon in the image (px), vertices in either winding order, >= 3 of them."""

    vertices: tuple[tuple[float, float], ...]

    def __post_init__(self):
        try:
            verts = tuple(_finite_xy(f"polygon vertex {i}", xy) for i, xy in enumerate(self.vertices))
        except TypeError:
            raise InvalidInputError(f"polygon vertices must be a sequence of (u, v), got {self.vertices!r}") from None
        object.__setattr__(self, "vertices", verts)
        n = len(verts)
        if n < 3:
            raise InvalidInputError(f"a polygon needs >= 3 vertices, got {n}")
        a = np.array(verts)
        b = np.roll(a, -1, axis=0)
        scale = float(np.max(np.ptp(a, axis=0)))
        area2 = float(np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]))
        if scale <= 0 or abs(area2) <= 1e-12 * scale * scale:
            raise InvalidInputError(f"polygon {verts} has no area")
        edge = b - a
        if np.any(np.hypot(edge[:, 0], edge[:, 1]) <= 1e-12 * scale):
            raise InvalidInputError(f"polygon {verts} repeats a vertex")
        eps = 1e-12 * scale * scale
        # Non-adjacent edges must not meet; adjacent ones must not fold back onto each other.
        i, j = np.triu_indices(n, k=2)
        keep = ~((i == 0) & (j == n - 1))
        i, j = i[keep], j[keep]
        if i.size and np.any(_segments_cross(a[i], b[i], a[j], b[j], eps)):
            raise InvalidInputError(f"polygon {verts} is not simple (its edges cross)")
        nxt = np.roll(edge, -1, axis=0)
        cross = edge[:, 0] * nxt[:, 1] - edge[:, 1] * nxt[:, 0]
        dot = np.sum(edge * nxt, axis=1)
        if np.any((np.abs(cross) <= eps) & (dot < 0)):
            raise InvalidInputError(f"polygon {verts} is not simple (an edge folds back)")

    def distance(self, points) -> np.ndarray:
        """Signed distance (px) of each point to the polygon; negative inside."""
        p = _as_points(points)
        q = p.reshape(-1, 2)
        a = np.array(self.vertices)
        b = np.roll(a, -1, axis=0)
        ab = b - a
        px, py = q[:, None, 0], q[:, None, 1]
        apx, apy = px - a[None, :, 0], py - a[None, :, 1]
        t = np.clip((apx * ab[:, 0] + apy * ab[:, 1]) / np.sum(ab * ab, axis=1), 0.0, 1.0)
        dist = np.sqrt(np.min((apx - t * ab[:, 0]) ** 2 + (apy - t * ab[:, 1]) ** 2, axis=1))
        # Even-odd rule; horizontal edges never straddle, so the division is only used where safe.
        straddle = (a[None, :, 1] > py) != (b[None, :, 1] > py)
        dy = np.where(ab[:, 1] == 0.0, 1.0, ab[:, 1])
        x_cross = a[None, :, 0] + (py - a[None, :, 1]) * ab[:, 0] / dy
        inside = (np.count_nonzero(straddle & (px < x_cross), axis=1) % 2) == 1
        return np.where(inside, -dist, dist).reshape(p.shape[:-1])
