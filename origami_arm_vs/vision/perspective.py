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

Implementation: every frame fits two views of four corners, so the fits are closed forms in plain
floats (2×2 normal equations, the 2-D Procrustes angle, the 2×2 matrix square root) rather than
``lstsq``/``svd``/``solve`` on tiny arrays, whose per-call overhead was a third of the one-process
closed loop's time. They agree with the general solvers to round-off.
"""

from __future__ import annotations

import math

import numpy as np

from origami_arm_vs.model.arc import Pose
from origami_arm_vs.errors import DegenerateGeometryError, InvalidInputError


#: Corner coordinates beyond this (px) belong to no camera image: rejected before they can poison
#: the running sums of :class:`PlaneScale`.
MAX_CORNER_PX = 1e6


def checked_corners(corners) -> np.ndarray:
    q = np.asarray(corners, dtype=float)
    values = q.ravel().tolist()  # eight numbers: checked in Python, below numpy's per-call cost
    if q.shape != (4, 2) or not all(map(math.isfinite, values)):
        raise InvalidInputError("marker corners must be a finite (4, 2) array")
    if max(map(abs, values)) > MAX_CORNER_PX:
        raise InvalidInputError(f"marker corners beyond ±{MAX_CORNER_PX:g} px are not from a camera image")
    return q


def quad_area(corners) -> float:
    """Signed area (px²) of a quad, positive for ArUco corner order in an unmirrored image."""
    return _quad_area_list(np.asarray(corners, dtype=float).tolist())


def _quad_area_list(pts: list) -> float:
    """:func:`quad_area` of four ``[u, v]`` lists."""
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = pts
    # Shoelace, the terms summed from 0.0 in corner order.
    return 0.5 * ((((0.0 + (x0 * y1 - x1 * y0)) + (x1 * y2 - x2 * y1)) + (x2 * y3 - x3 * y2)) + (x3 * y0 - x0 * y3))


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
        # Running sums in plain floats (two a frame): n, Σp (x, y), Σp pᵀ (xx, xy, yy), Σw, Σp w (w: a
        # sample's scale).
        self._n = 0.0
        self._sx = self._sy = 0.0
        self._sxx = self._sxy = self._syy = 0.0
        self._sw = 0.0
        self._sxw = self._syw = 0.0
        self._coef: tuple[float, float, float] | None = None   # (a, bx, by)

    @property
    def samples(self) -> int:
        return int(self._n)

    def sample(self, corners, side_mm: float) -> tuple[np.ndarray, float]:
        """Check one marker observation and return its sample ``(centre px, w)`` without adding it.

        Raises :class:`DegenerateGeometryError` for a quad without area or an outlier."""
        px, py, y = self.sample_checked(checked_corners(corners), side_mm)
        return np.array([px, py]), y

    def sample_checked(self, q, side_mm: float) -> tuple[float, float, float]:
        """:meth:`sample` of corners ``q`` that :func:`checked_corners` already passed, as a (4, 2)
        array or four ``[u, v]`` lists, returned as floats ``(centre u, centre v, w)``: the
        per-frame path, each frame's corners checked and unpacked once."""
        if not isinstance(q, list):
            q = q.tolist()
        area = _quad_area_list(q)
        if not area > 0:
            raise DegenerateGeometryError("marker quad has no positive area")
        y = (area / (side_mm * side_mm)) ** (1.0 / 3.0)
        px, py = _diagonal_centre(q)
        if self._n >= self.min_samples_for_outliers:
            # A mis-detected marker (wrong size, wrong plane) would skew the fit for good: the
            # sums never forget. Real perspective changes w smoothly, so a sample far off the
            # current fit is dropped.
            predicted = self.w_at(px, py)
            if not abs(y - predicted) <= self.outlier_fraction * abs(predicted):
                raise DegenerateGeometryError(
                    f"marker scale sample {y:.4g} is {abs(y / predicted - 1):.0%} off the plane fit: not used")
        return px, py, y

    def add_sample(self, p, y: float) -> None:
        px, py = float(p[0]), float(p[1])
        self._n += 1.0
        self._sx += px
        self._sy += py
        self._sxx += px * px
        self._sxy += px * py
        self._syy += py * py
        self._sw += y
        self._sxw += px * y
        self._syw += py * y
        self._coef = None

    def add(self, corners, side_mm: float) -> None:
        """Add one marker observation (4 corners, px) of a marker of side ``side_mm``."""
        self.add_sample(*self.sample(corners, side_mm))

    def _fit(self) -> tuple[float, float, float]:
        """``(a, bx, by)``, cached until the next sample: the ridged normal equations, solved as 2×2."""
        if self._coef is None:
            n = self._n
            if n == 0:
                self._coef = (1.0, 0.0, 0.0)
            else:
                mx, my, mw = self._sx / n, self._sy / n, self._sw / n
                ridge = n * self.spread_px ** 2
                # The products grouped as numpy's n * outer(mean, mean) groups them.
                s00 = self._sxx - n * (mx * mx) + ridge
                s01 = s10 = self._sxy - n * (mx * my)
                s11 = self._syy - n * (my * my) + ridge
                r0, r1 = self._sxw - n * mx * mw, self._syw - n * my * mw
                det = s00 * s11 - s01 * s10
                if det == 0.0 or not math.isfinite(det):
                    raise DegenerateGeometryError("the plane scale fit is singular (marker samples out of range)")
                bx, by = (r0 * s11 - s01 * r1) / det, (s00 * r1 - s10 * r0) / det
                self._coef = (mw - (bx * mx + by * my), bx, by)
        return self._coef

    def coefficients(self) -> tuple[float, np.ndarray]:
        """``(a, b)`` with ``w(p) = a + b·p`` (arbitrary overall scale); ``(1, 0)`` without samples."""
        a, bx, by = self._fit()
        return a, np.array([bx, by])

    def w_at(self, u: float, v: float) -> float:
        """``w`` at one image point (px)."""
        a, bx, by = self._fit()
        return a + (u * bx + v * by)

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
        self._ref: tuple[float, float] | None = None
        # Forgetting sums in floats (one frame each): A = Σ φ φᵀ (3×3) and B = Σ φ yᵀ (columns
        # g11, g12, g22), φ = [1, p - p_ref], as row-major lists.
        self._A = [0.0] * 9
        self._B = [0.0] * 9
        self._n = 0.0

    @property
    def samples(self) -> float:
        """Effective number of frames in the fit."""
        return self._n

    def add(self, p, G) -> None:
        px, py = np.asarray(p, dtype=float).reshape(2).tolist()
        (g11, g12), (_, g22) = np.asarray(G, dtype=float).tolist()
        self.add_xy(px, py, g11, g12, g22)

    def add_xy(self, px: float, py: float, g11: float, g12: float, g22: float) -> None:
        """:meth:`add` of the shape ``[[g11, g12], [g12, g22]]`` seen at ``(px, py)``, in floats."""
        if self._ref is None:
            self._ref = (px, py)
        phi = (1.0, px - self._ref[0], py - self._ref[1])
        y = (g11, g12, g22)
        f = self.forget
        # Row-major outer products φ φᵀ and φ yᵀ (the products pair the entries as phi[k // 3] and
        # phi[k % 3] / y[k % 3] would), without the index arithmetic.
        outer_phi = [r * c for r in phi for c in phi]
        outer_y = [r * c for r in phi for c in y]
        self._A = [f * a + o for a, o in zip(self._A, outer_phi)]
        self._B = [f * b + o for b, o in zip(self._B, outer_y)]
        self._n = f * self._n + 1.0

    def __call__(self, p) -> np.ndarray:
        g11, g12, g22 = self.at_xy(*np.asarray(p, dtype=float).reshape(2).tolist())
        return np.array([[g11, g12], [g12, g22]])

    def at_xy(self, px: float, py: float) -> tuple[float, float, float]:
        """The fitted shape ``(g11, g12, g22)`` at ``(px, py)``, in floats (see :meth:`__call__`)."""
        if self._ref is None:
            raise DegenerateGeometryError("no marker shape has been seen yet")
        ridge = self._n * self.spread_px ** 2
        A = list(self._A)
        A[4] += ridge
        A[8] += ridge
        # G(p) = φᵀ A⁻¹ B = zᵀ B with A z = φ (A is symmetric): one 3-vector solve, by Cramer's rule
        # in floats (a frame's only 3×3 system; np.linalg.solve's overhead was most of its cost).
        z0, z1, z2 = _solve3((A[0:3], A[3:6], A[6:9]), (1.0, px - self._ref[0], py - self._ref[1]))
        B = self._B
        return tuple(z0 * B[j] + z1 * B[3 + j] + z2 * B[6 + j] for j in range(3))


def _solve3(A: list, r: tuple) -> tuple[float, float, float]:
    """``x`` with ``A x = r`` for a 3×3 ``A`` (nested lists), by Cramer's rule."""
    (a, b, c), (d, e, f), (g, h, i) = A
    c0, c1, c2 = e * i - f * h, f * g - d * i, d * h - e * g   # cofactors of the first row
    det = a * c0 + b * c1 + c * c2
    if det == 0.0 or not math.isfinite(det):
        raise DegenerateGeometryError("the marker shape fit is singular")
    r0, r1, r2 = r
    x0 = (r0 * c0 + b * (f * r2 - r1 * i) + c * (r1 * h - e * r2)) / det
    x1 = (a * (r1 * i - f * r2) + r0 * c1 + c * (d * r2 - r1 * g)) / det
    x2 = (a * (e * r2 - r1 * h) + b * (r1 * g - d * r2) + r0 * c2) / det
    return x0, x1, x2


def _diagonal_centre(q: list) -> tuple[float, float]:
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = q
    d1x, d1y, d2x, d2y = x2 - x0, y2 - y0, x3 - x1, y3 - y1
    den = d1x * d2y - d1y * d2x
    if abs(den) < 1e-12:
        raise DegenerateGeometryError("marker quad diagonals are parallel")
    wx, wy = x1 - x0, y1 - y0
    s = (wx * d2y - wy * d2x) / den
    return x0 + s * d1x, y0 + s * d1y


#: A plane map ``(m00, m01, m10, m11, c0, c1)``: ``w X = M p + m0`` (see module doc), in floats.
PlaneMap = tuple[float, float, float, float, float, float]


def _means(P: list, Y: list) -> tuple[float, float, float, float]:
    """``(p̄x, p̄y, ȳx, ȳy)``: the sums in list order (as ``sum()`` adds them), over ``len(P)``."""
    spx = spy = syx = syy = 0.0
    for (px, py), (yx, yy) in zip(P, Y):
        spx += px
        spy += py
        syx += yx
        syy += yy
    n = len(P)
    return spx / n, spy / n, syx / n, syy / n


def _centred_sums(P: list, Y: list) -> tuple[float, ...]:
    """The means of the points ``P`` and ``Y`` and their centred cross sums, what both corner fits
    are built on: ``(p̄x, p̄y, ȳx, ȳy, Σ dx ex, Σ dx ey, Σ dy ex, Σ dy ey)`` with ``(dx, dy) = P_i - P̄``
    and ``(ex, ey) = Y_i - Ȳ``. Plain loops, no generators: twice a marker, three markers a frame."""
    pmx, pmy, ymx, ymy = _means(P, Y)
    h00 = h01 = h10 = h11 = 0.0
    for (px, py), (yx, yy) in zip(P, Y):
        dx, dy, ex, ey = px - pmx, py - pmy, yx - ymx, yy - ymy
        h00 += dx * ex
        h01 += dx * ey
        h10 += dy * ex
        h11 += dy * ey
    return pmx, pmy, ymx, ymy, h00, h01, h10, h11


def _free_fit(q: list, Y: list) -> PlaneMap:
    """``(M, m0)`` of ``Y_i = M p_i + m0`` by least squares over the four corners (8 equations, 6
    unknowns): the two rows of ``M`` share the design ``[p, 1]``, so they are the 2×2 centred normal
    equations ``M = (Σ Yc pcᵀ)(Σ pc pcᵀ)⁻¹``, ``m0 = Ȳ - M p̄``.

    The cross sums with ``Y`` and of ``q`` with itself in one pass: the same terms in the same order
    as two :func:`_centred_sums` calls."""
    px, py, yx, yy = _means(q, Y)
    ax = bx = ay = by = sxx = sxy = syy = 0.0   # Σ Ycx pc = (ax, ay), Σ Ycy pc = (bx, by), Σ pc pcᵀ
    for (qx, qy), (wx, wy) in zip(q, Y):
        dx, dy, ex, ey = qx - px, qy - py, wx - yx, wy - yy
        ax += dx * ex
        bx += dx * ey
        ay += dy * ex
        by += dy * ey
        sxx += dx * dx
        sxy += dx * dy
        syy += dy * dy
    det = sxx * syy - sxy * sxy
    if not det > 1e-12 * (sxx + syy) ** 2:
        raise DegenerateGeometryError("marker corners do not define a plane map")
    m00, m01 = (ax * syy - ay * sxy) / det, (ay * sxx - ax * sxy) / det
    m10, m11 = (bx * syy - by * sxy) / det, (by * sxx - bx * sxy) / det
    return m00, m01, m10, m11, yx - (m00 * px + m01 * py), yy - (m10 * px + m11 * py)


def _checked_metric(metric) -> tuple[float, float, float, float]:
    G = np.asarray(metric, dtype=float)
    if G.shape != (2, 2):
        raise InvalidInputError("marker metric must be a finite, symmetric, positive definite 2x2 array")
    (g00, g01), (g10, g11) = G.tolist()
    return _checked_metric_values(g00, g01, g10, g11)


def _checked_metric_values(g00: float, g01: float, g10: float, g11: float) -> tuple[float, float, float, float]:
    if not all(map(math.isfinite, (g00, g01, g10, g11))):
        raise InvalidInputError("marker metric must be a finite, symmetric, positive definite 2x2 array")
    # np.allclose(G, G.T)'s test (rtol 1e-5, atol 1e-8), both ways round.
    symmetric = abs(g01 - g10) <= 1e-8 + 1e-5 * abs(g10) and abs(g10 - g01) <= 1e-8 + 1e-5 * abs(g01)
    if not symmetric or not g00 * g11 - g01 * g10 > 0:
        raise InvalidInputError("marker metric must be a finite, symmetric, positive definite 2x2 array")
    return g00, g01, g10, g11


def _rigid_fit(q: list, Y: list, metric: tuple[float, float, float, float], handed: float) -> PlaneMap:
    """``(M, m0)`` with ``M = R G`` for the given metric ``G``: only ``R`` (orthogonal, ``det R =
    handed``) and ``m0`` are fitted — a Procrustes problem from ``G p_i`` to ``Y_i``.

    In 2-D its optimum has a closed form: with ``H = Σ (G p_i - mean)(Y_i - mean)ᵀ``, a rotation by
    ``atan2(H01 - H10, H00 + H11)`` or, mirrored, the reflection ``[[c, s], [s, -c]]`` at
    ``atan2(H01 + H10, H00 - H11)`` maximises ``tr(R H)`` (what the SVD solution does).
    ``metric``: ``(g00, g01, g10, g11)`` that passed :func:`_checked_metric_values`."""
    g00, g01, g10, g11 = metric
    P = [(g00 * x + g01 * y, g10 * x + g11 * y) for x, y in q]
    pmx, pmy, ymx, ymy, h00, h01, h10, h11 = _centred_sums(P, Y)
    if handed > 0:
        th = math.atan2(h01 - h10, h00 + h11)
        c, s = math.cos(th), math.sin(th)
        r00, r01, r10, r11 = c, -s, s, c
    else:
        th = math.atan2(h01 + h10, h00 - h11)
        c, s = math.cos(th), math.sin(th)
        r00, r01, r10, r11 = c, s, s, -c
    m00, m01 = r00 * g00 + r01 * g10, r00 * g01 + r01 * g11
    m10, m11 = r10 * g00 + r11 * g10, r10 * g01 + r11 * g11
    return m00, m01, m10, m11, ymx - (r00 * pmx + r01 * pmy), ymy - (r10 * pmx + r11 * pmy)


def _symmetric_metric(m: PlaneMap) -> tuple[float, float, float]:
    """``G`` of the polar decomposition ``M = R G`` (``R`` orthogonal, ``G`` symmetric positive) as
    ``(g00, g01, g11)``: ``G = sqrt(MᵀM)``, for 2×2 in closed form
    ``(MᵀM + |det M| I) / sqrt(tr MᵀM + 2 |det M|)``."""
    m00, m01, m10, m11 = m[:4]
    a00, a01, a11 = m00 * m00 + m10 * m10, m00 * m01 + m10 * m11, m01 * m01 + m11 * m11
    d = abs(m00 * m11 - m01 * m10)
    k = 1.0 / math.sqrt(a00 + a11 + 2.0 * d)
    return (a00 + d) * k, a01 * k, (a11 + d) * k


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
        self._fit_corners(checked_corners(corners).tolist(), side_mm, scale)
        if metric is not None:
            self._map = self._rigid(_checked_metric(metric))

    @classmethod
    def of_checked(cls, q, side_mm: float, scale: PlaneScale | None = None) -> "MarkerView":
        """``MarkerView(q, side_mm, scale)`` of corners ``q`` that :func:`checked_corners` already
        passed, as a (4, 2) array or four ``[u, v]`` lists (the per-frame path: each frame's
        corners checked once, not at every use)."""
        view = object.__new__(cls)
        view._fit_corners(q if isinstance(q, list) else q.tolist(), side_mm, scale)
        return view

    @property
    def corners(self) -> np.ndarray:
        """The four corners (4, 2) px, ArUco order."""
        return np.array(self._q)

    def _fit_corners(self, q: list, side_mm: float, scale: PlaneScale | None) -> None:
        if not (math.isfinite(side_mm) and side_mm > 0):
            raise InvalidInputError(f"marker side must be > 0 mm, got {side_mm}")
        self.side_mm = float(side_mm)
        self._a, self._bx, self._by = scale._fit() if scale is not None else (1.0, 0.0, 0.0)
        self._q = q
        # The marker's own corners (mm, ArUco order: x = corner 0 → 1, y = corner 0 → 3), each
        # scaled by w at its image corner (written out: three markers a frame; -h w is (-h) w exactly).
        h = 0.5 * self.side_mm
        a, bx, by = self._a, self._bx, self._by
        (u0, v0), (u1, v1), (u2, v2), (u3, v3) = self._q
        w0, w1 = a + (u0 * bx + v0 * by), a + (u1 * bx + v1 * by)
        w2, w3 = a + (u2 * bx + v2 * by), a + (u3 * bx + v3 * by)
        self._Y = [(-h * w0, -h * w0), (h * w1, -h * w1), (h * w2, h * w2), (-h * w3, h * w3)]
        self._map = _free_fit(self._q, self._Y)
        m00, m01, m10, m11 = self._map[:4]
        if abs(m00 * m11 - m01 * m10) < 1e-12 * max(1.0, abs(m00), abs(m01), abs(m10), abs(m11)) ** 2:
            raise DegenerateGeometryError("marker corners do not define a plane map")

    def _rigid(self, metric: tuple[float, float, float, float]) -> PlaneMap:
        m00, m01, m10, m11 = self._map[:4]
        handed = 1.0 if m00 * m11 - m01 * m10 > 0 else -1.0  # a mirrored image stays mirrored
        return _rigid_fit(self._q, self._Y, metric, handed)

    def with_metric(self, metric) -> "MarkerView":
        """This view with the map's shape ``metric``: only rotation and position refitted to the
        corners, without a second free fit (what ``MarkerView(..., metric=metric)`` gives)."""
        return self._with_metric_values(_checked_metric(metric))

    def with_metric_xy(self, g11: float, g12: float, g22: float) -> "MarkerView":
        """:meth:`with_metric` of ``[[g11, g12], [g12, g22]]`` given as floats
        (:meth:`MetricField.at_xy`)."""
        return self._with_metric_values(_checked_metric_values(g11, g12, g12, g22))

    def _with_metric_values(self, metric: tuple[float, float, float, float]) -> "MarkerView":
        view = object.__new__(MarkerView)   # a shallow copy, without copy.copy's generic machinery
        view.__dict__.update(self.__dict__)
        view._map = self._rigid(metric)
        return view

    @property
    def centre_px(self) -> np.ndarray:
        """Mean of the four corners (px)."""
        return np.array(self.centre_xy())

    def centre_xy(self) -> tuple[float, float]:
        """:attr:`centre_px` as two floats."""
        q = self._q
        return ((((q[0][0] + q[1][0]) + q[2][0]) + q[3][0]) / 4.0,
                (((q[0][1] + q[1][1]) + q[2][1]) + q[3][1]) / 4.0)

    @property
    def metric(self) -> np.ndarray:
        """The local shape of the map: ``G`` of ``M = R G`` (symmetric positive; units of ``w``·mm/px)."""
        g00, g01, g11 = _symmetric_metric(self._map)
        return np.array([[g00, g01], [g01, g11]])

    def metric_xy(self) -> tuple[float, float, float]:
        """:attr:`metric` as floats ``(g00, g01, g11)``."""
        return _symmetric_metric(self._map)

    def to_marker(self, p) -> np.ndarray:
        """Image point (px) → marker frame (mm)."""
        u, v = np.asarray(p, dtype=float).reshape(2).tolist()
        m00, m01, m10, m11, c0, c1 = self._map
        w = self._a + (self._bx * u + self._by * v)
        return np.array([(m00 * u + m01 * v + c0) / w, (m10 * u + m11 * v + c1) / w])

    def _to_image_xy(self, X0: float, X1: float) -> tuple[float, float]:
        # (X bᵀ - M) p = m0 - X a: a 2×2 system, by Cramer's rule.
        m00, m01, m10, m11, c0, c1 = self._map
        a00, a01 = X0 * self._bx - m00, X0 * self._by - m01
        a10, a11 = X1 * self._bx - m10, X1 * self._by - m11
        r0, r1 = c0 - X0 * self._a, c1 - X1 * self._a
        det = a00 * a11 - a01 * a10
        if det == 0.0:
            raise DegenerateGeometryError(f"marker-frame point {(X0, X1)} maps to infinity")
        return (r0 * a11 - a01 * r1) / det, (a00 * r1 - a10 * r0) / det

    def to_image(self, X) -> np.ndarray:
        """Marker-frame point (mm) → image (px)."""
        X0, X1 = np.asarray(X, dtype=float).reshape(2).tolist()
        return np.array(self._to_image_xy(X0, X1))

    def pose_at(self, offset_mm, angle_rad: float = 0.0) -> Pose:
        """Image pose of the marker-frame point ``offset_mm`` with a tangent at ``-angle_rad`` from
        the marker x-axis (the :class:`~origami_arm_vs.vision.marker.MarkerMount` convention)."""
        if type(offset_mm) is tuple and len(offset_mm) == 2:
            X0, X1 = float(offset_mm[0]), float(offset_mm[1])   # a mount's offset, three times a frame
        else:
            X0, X1 = np.asarray(offset_mm, dtype=float).reshape(2).tolist()
        dx, dy = math.cos(-angle_rad), math.sin(-angle_rad)
        u0, v0 = self._to_image_xy(X0, X1)
        u1, v1 = self._to_image_xy(X0 + dx, X1 + dy)
        return Pose(u0, v0, math.atan2(v1 - v0, u1 - u0))
