"""Constant-curvature arcs and piecewise-constant-curvature (PCC) chains in the image plane.

Frame: image pixels, ``u`` right, ``v`` down. A heading ``psi`` (rad) is the direction of the
backbone tangent, ``atan2(dv, du)``; with ``v`` down a positive curvature turns the heading towards
+``psi``, i.e. clockwise as seen on screen. Lengths are px, curvature 1/px. The same functions work
in any planar frame (the simulator uses them in mm on the robot plane).

A point at arc length ``sigma`` of an arc with base pose ``(p, psi)`` and curvature ``kappa`` is
(doc/design.md §2)::

    p(sigma) = p + R(psi) [sin(k sigma)/k, (1 - cos(k sigma))/k]

written here as ``sigma * [sinc(t), sin(t/2) sinc(t/2)]`` with ``t = k sigma`` and
``sinc(x) = sin(x)/x``, which is exact and never divides by ``kappa``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from origami_arm_vs.errors import DegenerateGeometryError, InvalidInputError

#: Chords shorter than this (px) have no defined arc.
MIN_CHORD = 1e-9
#: Largest |central angle| an arc may have; at 2*pi the tip returns to the base.
MAX_ABS_THETA = 2.0 * math.pi - 1e-6


def sinc(x):
    """Unnormalised sinc, ``sin(x)/x`` with ``sinc(0) = 1`` (numpy's ``np.sinc`` is ``sin(pi x)/(pi x)``).

    A float (or int) gives a float, an array an array."""
    if isinstance(x, (float, int)) and math.isfinite(x):
        # math, not numpy, for a scalar: the closed loop calls this ~10^5 times per run and np.sinc's
        # per-call overhead was most of the time of every arc evaluation.
        return math.sin(x) / x if x != 0.0 else 1.0
    return np.sinc(np.asarray(x, dtype=float) / math.pi)


def rotation(psi: float) -> np.ndarray:
    """2-D rotation matrix R(psi)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s], [s, c]])


def wrap_angle(a):
    """Wrap an angle (rad) to (-pi, pi]. A float (or int) gives a float, an array an array."""
    if isinstance(a, (float, int)):
        # Python's float % is numpy's mod for one value (floored, sign of the divisor), without the call overhead.
        w = (a + math.pi) % (2.0 * math.pi) - math.pi
        return math.pi if w == -math.pi else w
    w = np.mod(np.asarray(a, dtype=float) + math.pi, 2.0 * math.pi) - math.pi
    w = np.where(w == -math.pi, math.pi, w)
    return float(w) if np.ndim(w) == 0 else w


def _require_finite(name: str, *values: float) -> None:
    for x in values:
        if not math.isfinite(x):
            raise InvalidInputError(f"{name} must be finite, got {x!r}")


@dataclass(frozen=True)
class Pose:
    """A planar pose: position ``(u, v)`` and tangent heading ``psi`` (rad)."""

    u: float
    v: float
    psi: float

    def __post_init__(self):
        # One expression first: poses are made ~10^4 times a run, a failure is rare.
        if not (math.isfinite(self.u) and math.isfinite(self.v) and math.isfinite(self.psi)):
            _require_finite("pose", self.u, self.v, self.psi)

    @property
    def position(self) -> np.ndarray:
        return np.array([self.u, self.v])

    @property
    def tangent(self) -> np.ndarray:
        return np.array([math.cos(self.psi), math.sin(self.psi)])

    def to_world(self, local_xy) -> np.ndarray:
        """Map a point given in this pose's frame (x along the tangent) to the parent frame."""
        return self.position + rotation(self.psi) @ np.asarray(local_xy, dtype=float)

    def to_local(self, xy) -> np.ndarray:
        """Inverse of :meth:`to_world`."""
        return rotation(self.psi).T @ (np.asarray(xy, dtype=float) - self.position)


def _displacement_xy(sigma: float, kappa: float) -> tuple[float, float]:
    """:func:`local_displacement` of one arc length, in plain floats (per-frame scalar path)."""
    t = kappa * sigma
    h = 0.5 * t
    if h != 0.0 and math.isfinite(t):
        # sinc written out (the usual case, ~10^5 times a run): the same quotients as sinc().
        sh = math.sin(h)
        return sigma * (math.sin(t) / t), sigma * sh * (sh / h)
    return sigma * sinc(t), sigma * math.sin(h) * sinc(h)


def local_displacement(sigma, kappa: float) -> np.ndarray:
    """Displacement of the point at arc length ``sigma`` in the base frame, shape (..., 2)."""
    if isinstance(sigma, (float, int)):
        return np.array(_displacement_xy(float(sigma), float(kappa)))
    sigma = np.asarray(sigma, dtype=float)
    t = kappa * sigma
    return np.stack([sigma * sinc(t), sigma * np.sin(0.5 * t) * sinc(0.5 * t)], axis=-1)


@dataclass(frozen=True)
class Arc:
    """One constant-curvature module: base pose, arc length ``s`` (>= 0) and curvature ``kappa``."""

    base: Pose
    s: float
    kappa: float

    def __post_init__(self):
        if not (math.isfinite(self.s) and math.isfinite(self.kappa)):
            _require_finite("arc", self.s, self.kappa)
        if self.s < 0:
            raise InvalidInputError(f"arc length must be >= 0, got {self.s}")

    @property
    def theta(self) -> float:
        """Central angle (rad), ``kappa * s``."""
        return self.kappa * self.s

    def point_xy(self, sigma: float) -> tuple[float, float]:
        """The point at one arc length ``sigma`` as two floats: :meth:`point` without numpy."""
        dx, dy = _displacement_xy(float(sigma), self.kappa)
        c, s = math.cos(self.base.psi), math.sin(self.base.psi)
        return self.base.u + (dx * c - dy * s), self.base.v + (dx * s + dy * c)

    def point(self, sigma) -> np.ndarray:
        """Point(s) at arc length ``sigma`` (scalar or array), shape (..., 2)."""
        if isinstance(sigma, (float, int)):
            return np.array(self.point_xy(sigma))
        d = local_displacement(sigma, self.kappa)
        return self.base.position + d @ rotation(self.base.psi).T

    def points(self, n: int = 32) -> np.ndarray:
        """``n`` points from base to tip, shape (n, 2)."""
        return self.point(np.linspace(0.0, self.s, max(int(n), 2)))

    def tip(self) -> Pose:
        """Tip pose: the base pose of the next module in a chain."""
        u, v = self.point_xy(self.s)
        return Pose(u, v, self.base.psi + self.theta)

    def features(self) -> np.ndarray:
        """The servo features ``f = [s, kappa]`` (paper §III-B)."""
        return np.array([self.s, self.kappa])


def fit_arc(base: Pose, tip_xy) -> Arc:
    """Arc through ``base`` (position and tangent) ending at ``tip_xy`` (paper §II-B, eqs. 1-2).

    Robust tangent–chord form (doc/design.md §2): ``alpha`` is the signed angle from the base tangent to
    the chord, ``theta = 2 alpha``, ``kappa = 2 sin(alpha)/l1``, ``s = l1/sinc(alpha)``. This equals
    eqs. (1)-(2) for |theta| <= pi and extends them to |theta| < 2 pi.

    Raises :class:`DegenerateGeometryError` when the tip coincides with the base or lies straight
    behind it (a full circle), :class:`InvalidInputError` on non-finite input.
    """
    if type(tip_xy) is tuple and len(tip_xy) == 2:
        tu, tv = float(tip_xy[0]), float(tip_xy[1])   # the per-frame callers' (u, v)
    else:
        tip = np.asarray(tip_xy, dtype=float).reshape(-1)
        if tip.shape != (2,):
            raise InvalidInputError(f"tip must be a 2-vector (u, v), got shape {tip.shape}")
        # Plain floats from here: this runs on every frame, on 2-vectors.
        tu, tv = tip.tolist()
    _require_finite("tip", tu, tv)
    cu, cv = tu - base.u, tv - base.v
    l1 = math.hypot(cu, cv)
    if l1 < MIN_CHORD:
        raise DegenerateGeometryError(
            f"arc tip {(tu, tv)} coincides with its base {(base.u, base.v)}: "
            "no arc is defined (is a marker pose stale or the tip offset zero?)")
    t0, t1 = math.cos(base.psi), math.sin(base.psi)
    alpha = math.atan2(t0 * cv - t1 * cu, t0 * cu + t1 * cv)
    if abs(2.0 * alpha) > MAX_ABS_THETA:
        raise DegenerateGeometryError(
            "arc tip lies straight behind the base tangent: the arc would be a full circle")
    kappa = 2.0 * math.sin(alpha) / l1
    s = l1 / sinc(alpha)
    return Arc(base, s, kappa)


def chain(base: Pose, shapes: Iterable[Sequence[float]]) -> tuple[Arc, ...]:
    """PCC chain: module ``i+1`` starts at the tip pose of module ``i``. ``shapes`` = [(s, kappa), ...]."""
    arcs = []
    pose = base
    for s, kappa in shapes:
        arc = Arc(pose, float(s), float(kappa))
        arcs.append(arc)
        pose = arc.tip()
    return tuple(arcs)


def chain_tip(base: Pose, shapes: Iterable[Sequence[float]]) -> tuple[float, float, float]:
    """Tip pose ``(u, v, psi)`` of the last arc of :func:`chain` ``(base, shapes)``, in floats and
    without building the arcs: the same operations as :meth:`Arc.tip`, so the same bits.

    Why: the simulator places the end-effector marker at every camera frame (30 Hz), but needs the
    arcs themselves only for the ground truth (10 Hz)."""
    u, v, psi = base.u, base.v, base.psi
    for s, kappa in shapes:
        s, kappa = float(s), float(kappa)
        if not (math.isfinite(s) and math.isfinite(kappa) and s >= 0):
            Arc(Pose(u, v, psi), s, kappa)   # raises what chain() would
        dx, dy = _displacement_xy(s, kappa)
        c, sn = math.cos(psi), math.sin(psi)
        u, v, psi = u + (dx * c - dy * sn), v + (dx * sn + dy * c), psi + kappa * s
        if not (math.isfinite(u) and math.isfinite(v) and math.isfinite(psi)):
            Pose(u, v, psi)
    return u, v, psi


def chain_points(arcs: Sequence[Arc], spacing: float = 2.0) -> np.ndarray:
    """Points along a chain, about ``spacing`` apart (same unit as the arcs), shape (n, 2)."""
    if spacing <= 0 or not math.isfinite(spacing):
        raise InvalidInputError(f"spacing must be > 0, got {spacing}")
    parts = []
    for arc in arcs:
        n = max(2, int(math.ceil(arc.s / spacing)) + 1)
        parts.append(arc.points(n))
    if not parts:
        return np.zeros((0, 2))
    return np.vstack(parts)


def arcs_points(arcs: Sequence[Arc], n: int = 32) -> np.ndarray:
    """:meth:`Arc.points` ``(n)`` of many arcs at once, shape (len(arcs), n, 2).

    Why: the closed loop records the grown body's distance to the desired shape at every control
    cycle; evaluating all cycles' arcs in one go costs a few numpy calls instead of a dozen per arc.
    The same formulas, elementwise, as :meth:`Arc.points`."""
    n = max(int(n), 2)
    if not arcs:
        return np.zeros((0, n, 2))
    u, v, psi, s, kappa = (np.array(col, dtype=float)[:, None] for col in
                           zip(*((a.base.u, a.base.v, a.base.psi, a.s, a.kappa) for a in arcs)))
    sigma = np.linspace(0.0, s[:, 0], n, axis=1)   # (k, n), each row that arc's linspace
    t = kappa * sigma
    dx, dy = sigma * sinc(t), sigma * np.sin(0.5 * t) * sinc(0.5 * t)
    c, sn = np.cos(psi), np.sin(psi)
    return np.stack([u + (dx * c - dy * sn), v + (dx * sn + dy * c)], axis=-1)


def distance_to_arc(points, arc: Arc) -> np.ndarray:
    """Exact Euclidean distance from each point (shape (n, 2)) to the arc (a curve, not a disc)."""
    q = np.atleast_2d(np.asarray(points, dtype=float))
    local = (q - arc.base.position) @ rotation(arc.base.psi)  # rows: points in the base frame
    if abs(arc.theta) < 1e-5 or arc.s == 0.0:
        # Nearly straight: the circle's centre is too far away to subtract accurately; the chord is
        # within s * theta / 8 (< 1.3e-6 s) of the arc.
        x = np.clip(local[:, 0], 0.0, arc.s)
        return np.hypot(local[:, 0] - x, local[:, 1])
    r = 1.0 / arc.kappa
    centre = np.array([0.0, r])
    rel = local - centre
    # Angle swept from the base around the centre, in the arc's direction of travel.
    phi = np.arctan2(rel[:, 0], -math.copysign(1.0, r) * rel[:, 1])
    phi = np.mod(phi, 2.0 * math.pi)
    sweep = abs(arc.theta)
    on_arc = phi <= sweep
    d_circle = np.abs(np.hypot(rel[:, 0], rel[:, 1]) - abs(r))
    # The tip back in the base frame (the base end is the origin), in floats: this runs per cycle.
    tu, tv = arc.point_xy(arc.s)
    du, dv = tu - arc.base.u, tv - arc.base.v
    c, s = math.cos(arc.base.psi), math.sin(arc.base.psi)
    ex, ey = du * c + dv * s, dv * c - du * s
    d_end = np.minimum(np.hypot(local[:, 0], local[:, 1]), np.hypot(local[:, 0] - ex, local[:, 1] - ey))
    return np.where(on_arc, np.minimum(d_circle, d_end), d_end)


def distance_to_chain(points, arcs: Sequence[Arc]) -> np.ndarray:
    """Distance from each point to the nearest arc of a chain, shape (n,)."""
    if not arcs:
        raise InvalidInputError("distance to an empty chain is undefined")
    q = np.atleast_2d(np.asarray(points, dtype=float))
    return functools.reduce(np.minimum, (distance_to_arc(q, a) for a in arcs))
