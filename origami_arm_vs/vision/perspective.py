"""Planar perspective from the markers alone: points at an offset from a marker, exactly.

Why: the tip of module 1 is estimated as a fixed offset (~100 mm) from the end-effector marker
(paper §III-A). Treating that offset as a similarity (marker centre + heading + mean px/mm) ignores
foreshortening; with a camera tilted 15° the estimate then drifts by 5–8 px as the marker turns,
i.e. 2–5 % of the module length — more than the whole steady-state error budget.

How, without a camera model: the markers and the arm lie in one plane, so the map from any
marker's own frame (mm) to the image is a plane homography ``p = H X``. Write its inverse as
``X = (M p + m0) / w(p)``. Two facts make it cheap and low-noise to estimate:

* ``w(p)`` is the same affine function of the image point ``p`` for every marker in the plane
  (marker frames differ by rigid motions, which leave it alone), and the local area scale of the
  homography is ``det(dp/dX) ∝ w(p)^3``. So the cube root of a marker's area scale
  (quad area / side²) samples ``w`` at its centre: :class:`PlaneScale` fits ``w = a + b·p`` to all
  markers seen so far (the static base marker every frame, the moving end effector wherever it
  goes). This replaces the poorly determined projective row one 30 mm marker would give (its
  extrapolation 100 mm out has σ ≈ 8 px at 0.5 px corner noise) by a quantity averaged over many
  frames and a long baseline.
* Given ``w``, ``X_i w(p_i) = M p_i + m0`` is linear in ``(M, m0)``: four corners give eight
  equations for six unknowns (:class:`MarkerView`). A marker-frame point then maps to the image by
  one 2×2 solve.

For a pinhole camera without lens distortion this is exact up to two small approximations — a
marker's area samples ``w`` over its square, not at its centre, and the fit of ``w`` is ridged —
which together stay below ~0.1 px for points up to 170 mm from a 30 mm marker (test_perspective). With
lens distortion, undistort the corners first.
Until ``w`` has samples with spread in some direction its gradient there is taken as zero (the
ridge term), which is the locally-affine model — never worse than the similarity one.

Units: image px; marker frames mm, origin at the marker centre, x = corner 0 → corner 1,
y = corner 0 → corner 3 (:mod:`origami_arm_vs.vision.marker`).
"""

from __future__ import annotations

import copy
import math

import numpy as np

from origami_arm_vs.model.arc import Pose
from origami_arm_vs.errors import DegenerateGeometryError, InvalidInputError
from origami_arm_vs.vision.marker import marker_corners


#: Corner coordinates beyond this (px) belong to no camera image: rejected before they can poison
#: the running sums of :class:`PlaneScale`.
MAX_CORNER_PX = 1e6


def checked_corners(corners) -> np.ndarray:
    q = np.asarray(corners, dtype=float)
    if q.shape != (4, 2) or not np.all(np.isfinite(q)):
        raise InvalidInputError("marker corners must be a finite (4, 2) array")
    if np.max(np.abs(q)) > MAX_CORNER_PX:
        raise InvalidInputError(f"marker corners beyond ±{MAX_CORNER_PX:g} px are not from a camera image")
    return q


def quad_area(corners) -> float:
    """Signed area (px²) of a quad, positive for ArUco corner order in an unmirrored image."""
    q = np.asarray(corners, dtype=float)
    x, y = q[:, 0], q[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


class PlaneScale:
    """Running least-squares fit of ``w(p) = a + b·p`` from marker area scales (see module doc).

    ``spread_px``: the ridge on ``b`` acts like a spread of this many px in every direction, so a
    gradient is only believed along directions in which the samples actually spread.
    """

    #: Samples before outliers are rejected, and how far off (fraction of w) counts as one.
    min_samples_for_outliers = 20
    outlier_fraction = 0.25

    def __init__(self, spread_px: float = 5.0):
        if not (math.isfinite(spread_px) and spread_px > 0):
            raise InvalidInputError(f"spread_px must be > 0, got {spread_px}")
        self.spread_px = spread_px
        self._n = 0.0
        self._sp = np.zeros(2)
        self._spp = np.zeros((2, 2))
        self._sy = 0.0
        self._spy = np.zeros(2)
        self._coef: tuple[float, np.ndarray] | None = None

    @property
    def samples(self) -> int:
        return int(self._n)

    def sample(self, corners, side_mm: float) -> tuple[np.ndarray, float]:
        """Check one marker observation and return its sample ``(centre px, w)`` without adding it.

        Raises :class:`DegenerateGeometryError` for a quad without area or an outlier."""
        q = checked_corners(corners)
        area = quad_area(q)
        if not area > 0:
            raise DegenerateGeometryError("marker quad has no positive area")
        y = (area / (side_mm * side_mm)) ** (1.0 / 3.0)
        p = _diagonal_centre(q)
        if self._n >= self.min_samples_for_outliers:
            # A mis-detected marker (wrong size, wrong plane) would skew the fit for good: the
            # sums never forget. Real perspective changes w smoothly, so a sample far off the
            # current fit is dropped.
            predicted = float(self(p))
            if not abs(y - predicted) <= self.outlier_fraction * abs(predicted):
                raise DegenerateGeometryError(
                    f"marker scale sample {y:.4g} is {abs(y / predicted - 1):.0%} off the plane fit: not used")
        return p, y

    def add_sample(self, p: np.ndarray, y: float) -> None:
        self._n += 1.0
        self._sp += p
        self._spp += np.outer(p, p)
        self._sy += y
        self._spy += p * y
        self._coef = None

    def add(self, corners, side_mm: float) -> None:
        """Add one marker observation (4 corners, px) of a marker of side ``side_mm``."""
        self.add_sample(*self.sample(corners, side_mm))

    def coefficients(self) -> tuple[float, np.ndarray]:
        """``(a, b)`` with ``w(p) = a + b·p`` (arbitrary overall scale); ``(1, 0)`` without samples."""
        if self._coef is None:
            if self._n == 0:
                self._coef = (1.0, np.zeros(2))
            else:
                mp, my = self._sp / self._n, self._sy / self._n
                S = self._spp - self._n * np.outer(mp, mp) + self._n * self.spread_px ** 2 * np.eye(2)
                try:
                    b = np.linalg.solve(S, self._spy - self._n * mp * my)
                except np.linalg.LinAlgError:
                    raise DegenerateGeometryError("the plane scale fit is singular "
                                                  "(marker samples out of range)") from None
                self._coef = (float(my - b @ mp), b)
        return self._coef

    def __call__(self, p) -> np.ndarray:
        a, b = self.coefficients()
        return a + np.asarray(p, dtype=float) @ b

    def relative_scale(self, p, p_ref) -> float:
        """Linear image scale (px/mm) at ``p`` relative to that at ``p_ref``: ``(w(p)/w(p_ref))^1.5``,
        since the area scale goes as ``w^3``."""
        ratio = float(self(p)) / float(self(p_ref))
        if not ratio > 0:
            raise DegenerateGeometryError("the plane scale is not positive there: point beyond the horizon")
        return ratio ** 1.5


class MetricField:
    """Running fit of a marker's map shape ``G`` (:attr:`MarkerView.metric`) as an affine function
    of its image position: ``G(p) = G0 + (p - p_ref) · dG``, by exponentially forgetting least squares.

    Why: the shape depends only on where the marker is in the plane (not on its heading), and one
    frame's estimate is noisy; a plain running mean lags a moving marker (a 100-frame mean was
    0.7 px off at module 1's tip after a 9 px/s move). The gradient term removes that lag, so the
    memory can be long. ``memory_frames``: 1/e forgetting time in frames; ``spread_px``: ridge on
    the gradient, as in :class:`PlaneScale` — a gradient is only believed where the marker moved.
    """

    def __init__(self, memory_frames: float = 100.0, spread_px: float = 5.0):
        if not (math.isfinite(memory_frames) and memory_frames >= 1.0):
            raise InvalidInputError(f"memory_frames must be >= 1, got {memory_frames}")
        if not (math.isfinite(spread_px) and spread_px > 0):
            raise InvalidInputError(f"spread_px must be > 0, got {spread_px}")
        self.forget = 1.0 - 1.0 / memory_frames
        self.spread_px = float(spread_px)
        self._ref: np.ndarray | None = None
        self._A = np.zeros((3, 3))
        self._B = np.zeros((3, 3))   # columns: g11, g12, g22
        self._n = 0.0

    @property
    def samples(self) -> float:
        """Effective number of frames in the fit."""
        return self._n

    def add(self, p, G) -> None:
        p = np.asarray(p, dtype=float).reshape(2)
        if self._ref is None:
            self._ref = p.copy()
        phi = np.array([1.0, *(p - self._ref)])
        y = np.array([G[0, 0], G[0, 1], G[1, 1]])
        self._A = self.forget * self._A + np.outer(phi, phi)
        self._B = self.forget * self._B + np.outer(phi, y)
        self._n = self.forget * self._n + 1.0

    def __call__(self, p) -> np.ndarray:
        if self._ref is None:
            raise DegenerateGeometryError("no marker shape has been seen yet")
        p = np.asarray(p, dtype=float).reshape(2)
        A = self._A + self._n * self.spread_px ** 2 * np.diag([0.0, 1.0, 1.0])
        coef = np.linalg.solve(A, self._B)
        g11, g12, g22 = np.array([1.0, *(p - self._ref)]) @ coef
        return np.array([[g11, g12], [g12, g22]])


def _diagonal_centre(q: np.ndarray) -> np.ndarray:
    d1, d2 = q[2] - q[0], q[3] - q[1]
    den = d1[0] * d2[1] - d1[1] * d2[0]
    if abs(den) < 1e-12:
        raise DegenerateGeometryError("marker quad diagonals are parallel")
    w = q[1] - q[0]
    s = (w[0] * d2[1] - w[1] * d2[0]) / den
    return q[0] + s * d1


def _free_fit(q: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(M, m0)`` of ``Y_i = M p_i + m0`` by least squares over the corners (8 equations, 6 unknowns)."""
    A = np.zeros((8, 6))
    A[0::2, 0:2] = q
    A[0::2, 4] = 1.0
    A[1::2, 2:4] = q
    A[1::2, 5] = 1.0
    try:
        sol, *_ = np.linalg.lstsq(A, Y.reshape(-1), rcond=None)
    except np.linalg.LinAlgError:
        raise DegenerateGeometryError("marker corners do not define a plane map") from None
    return sol[:4].reshape(2, 2), sol[4:]


def _rigid_fit(q: np.ndarray, Y: np.ndarray, metric, handed: float) -> tuple[np.ndarray, np.ndarray]:
    """``(M, m0)`` with ``M = R G`` for the given metric ``G``: only ``R`` (orthogonal, ``det R =
    handed``) and ``m0`` are fitted — a Procrustes problem from ``G p_i`` to ``Y_i``."""
    G = np.asarray(metric, dtype=float)
    if G.shape != (2, 2) or not np.all(np.isfinite(G)) or not np.allclose(G, G.T) or np.linalg.det(G) <= 0:
        raise InvalidInputError("marker metric must be a finite, symmetric, positive definite 2x2 array")
    P = q @ G.T
    pm, ym = P.mean(axis=0), Y.mean(axis=0)
    U, _, Vt = np.linalg.svd((P - pm).T @ (Y - ym))
    d = handed * np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, d]) @ U.T
    return R @ G, ym - R @ pm


def _symmetric_metric(M: np.ndarray) -> np.ndarray:
    """``G`` of the polar decomposition ``M = R G`` (``R`` orthogonal, ``G`` symmetric positive)."""
    _, sv, Vt = np.linalg.svd(M)
    return (Vt.T * sv) @ Vt


class MarkerView:
    """One detected marker, as a map between its own plane frame (mm) and the image (px).

    ``metric``: if given, the local shape of the map (the symmetric ``G`` of ``M = R G``, see
    :attr:`metric`) is taken from it and only the marker's rotation and position are fitted to the
    corners. Why: four corners of a 30 mm marker carry ~0.5 px of noise each; a free fit of all six
    parameters lets that noise shear and scale the map, and a point 100 mm out (module 1's tip)
    then scatters by ~1.6 px in every direction. The shape of the map depends only on where the
    marker is in the plane, which changes slowly, so an average over recent frames
    (:class:`~origami_arm_vs.vision.shape.ShapeEstimator`) is far less noisy; with it the scatter is
    ~1.1 px across the lever (the rotation noise of four corners, the least possible) and ~0.4 px
    along it (15° tilt, 40 px marker, 0.5 px corner noise).
    """

    def __init__(self, corners, side_mm: float, scale: PlaneScale | None = None, metric=None):
        q = checked_corners(corners)
        if not (math.isfinite(side_mm) and side_mm > 0):
            raise InvalidInputError(f"marker side must be > 0 mm, got {side_mm}")
        self.corners = q
        self.side_mm = float(side_mm)
        self._a, self._b = (scale or PlaneScale()).coefficients()
        X = marker_corners((0.0, 0.0), 0.0, self.side_mm)
        w = self._a + q @ self._b
        self._Y = X * w[:, None]
        self._M, self._m0 = _free_fit(q, self._Y)
        if abs(np.linalg.det(self._M)) < 1e-12 * max(1.0, float(np.max(np.abs(self._M)))) ** 2:
            raise DegenerateGeometryError("marker corners do not define a plane map")
        if metric is not None:
            self._M, self._m0 = self._rigid(metric)

    def _rigid(self, metric) -> tuple[np.ndarray, np.ndarray]:
        handed = 1.0 if np.linalg.det(self._M) > 0 else -1.0  # a mirrored image stays mirrored
        return _rigid_fit(self.corners, self._Y, metric, handed)

    def with_metric(self, metric) -> "MarkerView":
        """This view with the map's shape ``metric``: only rotation and position refitted to the
        corners, without a second free fit (what ``MarkerView(..., metric=metric)`` gives)."""
        view = copy.copy(self)
        view._M, view._m0 = self._rigid(metric)
        return view

    @property
    def metric(self) -> np.ndarray:
        """The local shape of the map: ``G`` of ``M = R G`` (symmetric positive; units of ``w``·mm/px)."""
        return _symmetric_metric(self._M)

    def to_marker(self, p) -> np.ndarray:
        """Image point (px) → marker frame (mm)."""
        p = np.asarray(p, dtype=float)
        return (self._M @ p + self._m0) / (self._a + self._b @ p)

    def to_image(self, X) -> np.ndarray:
        """Marker-frame point (mm) → image (px)."""
        X = np.asarray(X, dtype=float).reshape(2)
        A = np.outer(X, self._b) - self._M
        try:
            return np.linalg.solve(A, self._m0 - X * self._a)
        except np.linalg.LinAlgError:
            raise DegenerateGeometryError(f"marker-frame point {X} maps to infinity") from None

    def pose_at(self, offset_mm, angle_rad: float = 0.0) -> Pose:
        """Image pose of the marker-frame point ``offset_mm`` with a tangent at ``-angle_rad`` from
        the marker x-axis (the :class:`~origami_arm_vs.vision.marker.MarkerMount` convention)."""
        X = np.asarray(offset_mm, dtype=float).reshape(2)
        d = np.array([math.cos(-angle_rad), math.sin(-angle_rad)])
        p0 = self.to_image(X)
        p1 = self.to_image(X + d)
        t = p1 - p0
        return Pose(float(p0[0]), float(p0[1]), math.atan2(t[1], t[0]))
