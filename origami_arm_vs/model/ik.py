"""Image-space inverse kinematics of the two-module arm (doc/design.md §4, paper §III-E).

The paper generates the desired whole-body shape with the AMoRPH solver [25]; this closed form is
our own. Everything is in image pixels, in the frame of :mod:`origami_arm_vs.model.arc` (``u`` right,
``v`` down, heading ``psi`` of the backbone tangent, positive curvature turns towards +psi).

Method
------
With base pose ``(B, psi0)``, goal pose ``(G, psiG)``, ``dpsi = wrap(psiG - psi0)`` and the total
bending ``Phi = theta1 + theta2 = dpsi + 2 pi k`` (every integer ``k`` with
``|Phi| <= theta_max1 + theta_max2`` is tried), doc/design.md §4 writes, in the base frame,

    d = R(-psi0) (G - B) = s1 u(theta1) + s2 R(theta1) u(theta2),
    u(theta) = [sin theta / theta, (1 - cos theta) / theta] = sinc(theta/2) e(theta/2),

with ``e(a) = [cos a, sin a]``. So ``d = l1 e(theta1/2) + l2 e(theta1/2 + Phi/2)`` with the chord
lengths ``l_i = s_i sinc(theta_i/2)``: for fixed ``theta1`` it is linear in ``(s1, s2)``. Its
determinant is ``sinc(theta1/2) sinc(theta2/2) sin(Phi/2)`` — independent of ``theta1``. Hence a
plain uniform scan of ``theta1`` breaks down exactly in the commonest case, a goal heading close to
the base heading (``Phi ~ 0``): the ``theta1`` interval with positive chords then shrinks to a point
(width ``|Phi|``) that the scan steps over, and inside it ``(s1, s2)`` blow up. We therefore scan the
same one-parameter family by the chord share ``rho = l1 / (l1 + l2)`` in [0, 1] and solve the 2x2
system in closed form (law of sines)::

    w(rho) = rho e(0) + (1 - rho) e(gamma),   gamma = wrap(Phi/2)     (chord directions relative
    l1 + l2 = |d| / |w(rho)|                                            to chord 1)
    theta1 = 2 wrap(beta - arg w(rho)),  beta = arg d;  theta2 = Phi - theta1
    s_i = l_i / sinc(theta_i/2)

``theta1`` is monotonic in ``rho`` and sweeps exactly the interval where the 2x2 solve gives
positive chords, and ``|w| >= |cos(gamma/2)|`` stays away from 0 unless ``|Phi|`` is near 2 pi (a
full loop, which the rig's bending limits exclude); such singular samples are skipped. Every sample
is an exact solution — FK(IK(goal)) equals the goal to rounding — so only the choice among them
is approximate.

Each sample is kept when both modules are inside their :class:`ModuleLimits` (lengths, bending,
optionally the tendon model of doc/design.md §2) and, with obstacles, the whole body (points every
<= ``BODY_SPACING`` px along both arcs) has signed distance >= ``clearance_px`` to every obstacle.
Between two checked points the body can come at most ``BODY_SPACING / 2`` px closer than checked;
pad ``clearance_px`` by that if a hard guarantee is needed.

Cost (smaller is better), among the kept, collision-free solutions::

    cost = theta1**2 + theta2**2 + balance_weight * ((s1 - s2) / (s1 + s2))**2

Least total bending keeps the arm away from its tendon limits and makes the growing reference
gentle; the balance term breaks the tie of the straight family (any ``s1 + s2`` split reaches a
straight-ahead goal) in favour of equal modules. The best sample is refined by a golden-section
search over ``rho`` on the bracket of its two neighbouring samples, cut by bisection to the part of
the bracket that stays feasible, so the answer is not quantised to the scan. When no sample is
feasible, the smallest local minima of the constraint violation are polished the same way before
giving up, so narrow feasible sets (goals at the edge of the workspace) are not missed.

Failures raise :class:`~origami_arm_vs.errors.UnreachableGoalError`; the reason is found by
re-solving with constraints relaxed: feasible without obstacles -> ``blocked_by_obstacle``;
feasible with the maximum lengths lifted -> ``too_far``; with the minimum lengths lowered to 0 ->
``too_close``; otherwise (no lengths would help) ``bending_limit``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Callable, NamedTuple, Sequence

import numpy as np

from origami_arm_vs.model.arc import MAX_ABS_THETA, MIN_CHORD, Arc, Pose, chain, sinc, wrap_angle
from origami_arm_vs.errors import ConfigurationError, InvalidInputError, UnreachableGoalError
from origami_arm_vs.model.tendon import TendonGeometry

#: Tolerance of every limit check: px for lengths, rad for angles (as :meth:`ModuleLimits.contains`).
LIMIT_TOL = 1e-9
#: Largest spacing (px) between body points checked against obstacles.
BODY_SPACING = 2.0
#: Samples below this |w(rho)| are the singular full-loop configuration and are skipped.
_MIN_W = 1e-9
#: Bound on the points handled at once in the obstacle check (memory, not speed).
_CHUNK_POINTS = 250_000
_INV_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
#: How many near-feasible samples are polished when the scan found no feasible one.
_RESCUE_TRIES = 6


# --------------------------------------------------------------------------------------------
# Limits and obstacles


def _limit_violation(s, theta, s_lo, s_hi, theta_max, offset, maximum=np.maximum):
    """Largest excess (px or rad, >= 0) of a module over its limits.

    Works on arrays (``maximum=np.maximum``) and on plain floats (``maximum=max``), so the scan and
    the scalar search share one formula.
    """
    v = maximum(maximum(s_lo - s, s - s_hi), abs(theta) - theta_max)
    if offset is not None:
        l1 = s - theta * offset
        l23 = s + 0.5 * theta * offset
        v = maximum(v, maximum(maximum(s_lo - l1, l1 - s_hi), maximum(s_lo - l23, l23 - s_hi)))
    return maximum(v, 0.0)


@dataclass(frozen=True)
class ModuleLimits:
    """Feasible shapes of one module in the image: arc length (px) and central angle (rad).

    With ``tendon_offset`` (px) both tendon lengths of the doc/design.md §2 model, ``l1 = s - theta d`` and
    ``l23 = s + theta d / 2``, must also lie in ``[s_min, s_max]``; this couples bending to length
    (a fully shrunk or fully extended module cannot bend).
    """

    s_min: float
    s_max: float
    theta_max: float
    tendon_offset: float | None = None

    def __post_init__(self):
        vals = (self.s_min, self.s_max, self.theta_max)
        if not all(isinstance(x, numbers.Real) and math.isfinite(x) for x in vals):
            raise ConfigurationError(f"module limits must be finite numbers, got {vals}")
        if not 0 < self.s_min < self.s_max:
            raise ConfigurationError(
                f"need 0 < s_min < s_max (px), got s_min={self.s_min}, s_max={self.s_max}")
        if not 0 < self.theta_max <= MAX_ABS_THETA:
            raise ConfigurationError(
                f"theta_max must be in (0, {MAX_ABS_THETA:.6f}] rad (a module cannot close a full "
                f"circle), got {self.theta_max}")
        if self.tendon_offset is not None and not (
                math.isfinite(self.tendon_offset) and self.tendon_offset > 0):
            raise ConfigurationError(f"tendon_offset must be > 0 px or None, got {self.tendon_offset}")

    @classmethod
    def from_tendon_geometry(cls, geom: TendonGeometry, px_per_mm: float,
                             margin: float = 0.05) -> "ModuleLimits":
        """Pixel limits from a module's mm limits and the image scale.

        The tendon-length interval ``[length_min_mm, length_max_mm]`` is shrunk by ``margin`` times
        its width at both ends: px/mm is only an estimate under perspective (doc/design.md §3, last
        bullet), so the IK keeps away from the hard limits. ``theta_max`` is the largest |theta| the
        tendon model allows at any length, ``2 (hi - lo) / (3 d)`` (reached at ``s = (lo + 2 hi)/3``
        for one sign and ``(2 lo + hi)/3`` for the other), capped below a full circle.
        """
        if not isinstance(geom, TendonGeometry):
            raise ConfigurationError(f"geom must be a TendonGeometry, got {type(geom).__name__}")
        if not (math.isfinite(px_per_mm) and px_per_mm > 0):
            raise ConfigurationError(f"px_per_mm must be > 0, got {px_per_mm}")
        if not (math.isfinite(margin) and 0 <= margin < 0.5):
            raise ConfigurationError(f"margin must be in [0, 0.5), got {margin}")
        width = geom.length_max_mm - geom.length_min_mm
        lo = (geom.length_min_mm + margin * width) * px_per_mm
        hi = (geom.length_max_mm - margin * width) * px_per_mm
        d = geom.offset_mm * px_per_mm
        theta_max = min(2.0 * (hi - lo) / (3.0 * d), MAX_ABS_THETA)
        return cls(s_min=lo, s_max=hi, theta_max=theta_max, tendon_offset=d)

    def theta_range(self, s):
        """Feasible central angles ``(lo, hi)`` (rad) at arc length ``s`` (px; scalar or array).

        Empty (``lo > hi``) when ``s`` is outside ``[s_min, s_max]``.
        """
        s_arr = np.asarray(s, dtype=float)
        lo = np.full(s_arr.shape, -self.theta_max)
        hi = np.full(s_arr.shape, self.theta_max)
        d = self.tendon_offset
        if d is not None:
            # l1 = s - theta d and l23 = s + theta d / 2 both in [s_min, s_max].
            lo = np.maximum.reduce([lo, (s_arr - self.s_max) / d, 2.0 * (self.s_min - s_arr) / d])
            hi = np.minimum.reduce([hi, (s_arr - self.s_min) / d, 2.0 * (self.s_max - s_arr) / d])
        outside = (s_arr < self.s_min) | (s_arr > self.s_max)
        lo = np.where(outside, self.theta_max, lo)
        hi = np.where(outside, -self.theta_max, hi)
        if s_arr.ndim == 0:
            return float(lo), float(hi)
        return lo, hi

    def contains(self, s, theta, tol: float = LIMIT_TOL) -> bool:
        """True when a shape is feasible; ``tol`` is px for lengths and rad for the angle."""
        if not (math.isfinite(s) and math.isfinite(theta)):
            return False
        return bool(self._violation(s, theta) <= tol)

    def _violation(self, s, theta):
        return _limit_violation(float(s), float(theta), self.s_min, self.s_max, self.theta_max,
                                self.tendon_offset, max)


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
        return ((np.minimum(p[..., 0], q[..., 0]) - eps <= r[..., 0]) & (r[..., 0] <= np.maximum(p[..., 0], q[..., 0]) + eps)
                & (np.minimum(p[..., 1], q[..., 1]) - eps <= r[..., 1]) & (r[..., 1] <= np.maximum(p[..., 1], q[..., 1]) + eps))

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


# --------------------------------------------------------------------------------------------
# Results


@dataclass(frozen=True)
class IKSolution:
    """One whole-body shape reaching the goal: ``shapes = ((s1, kappa1), (s2, kappa2))`` in px, 1/px.

    ``clearance`` is the smallest signed distance (px) from the sampled body to any obstacle,
    ``+inf`` without obstacles.
    """

    shapes: tuple[tuple[float, float], ...]
    arcs: tuple[Arc, ...]
    cost: float
    clearance: float


@dataclass(frozen=True)
class IKResult:
    """``best`` (the refined optimum) and ``feasible``: one solution per feasible scan sample, in
    scan order (by ``k`` then along the family), followed by ``best`` — a sampled picture of the
    whole feasible set, e.g. for drawing or for picking an alternative."""

    best: IKSolution
    feasible: tuple[IKSolution, ...]


def forward(base: Pose, shapes) -> Pose:
    """Tip pose of the PCC chain ``shapes = [(s, kappa), ...]`` starting at ``base``."""
    arcs = chain(base, shapes)
    return arcs[-1].tip() if arcs else base


# --------------------------------------------------------------------------------------------
# The scan


class _Bounds(NamedTuple):
    """Limits of one module as used by the solver; relaxations use 0 or inf ends."""

    s_lo: float
    s_hi: float
    theta_max: float
    offset: float | None

    @classmethod
    def of(cls, lim: ModuleLimits) -> "_Bounds":
        return cls(lim.s_min, lim.s_max, lim.theta_max, lim.tendon_offset)


class _Problem(NamedTuple):
    base: Pose
    dist: float      # |G - B| (px)
    beta: float      # direction of G - B in the base frame (rad)
    dpsi: float      # wrapped heading change (rad)
    bounds: tuple[_Bounds, _Bounds]
    obstacles: tuple
    clearance: float
    balance: float

    def phis(self) -> list[float]:
        total = self.bounds[0].theta_max + self.bounds[1].theta_max
        k_lo = math.ceil((-total - self.dpsi) / (2.0 * math.pi))
        k_hi = math.floor((total - self.dpsi) / (2.0 * math.pi))
        return [self.dpsi + 2.0 * math.pi * k for k in range(k_lo, k_hi + 1)]


class _Eval(NamedTuple):
    rho: np.ndarray
    s1: np.ndarray
    s2: np.ndarray
    th1: np.ndarray
    th2: np.ndarray
    violation: np.ndarray   # max over limits and obstacle clearance (px or rad); inf where singular
    limits_ok: np.ndarray
    clearance: np.ndarray   # +inf without obstacles or where not checked
    nearest: np.ndarray     # index of the closest obstacle (-1 if none)
    cost: np.ndarray

    @property
    def feasible(self) -> np.ndarray:
        return self.violation <= LIMIT_TOL


def _family(prob: _Problem, phi: float, rho: np.ndarray):
    """Closed-form solution of the 2x2 system for total bending ``phi`` at chord shares ``rho``."""
    gamma = float(wrap_angle(0.5 * phi))
    wx = rho + (1.0 - rho) * math.cos(gamma)
    wy = (1.0 - rho) * math.sin(gamma)
    w = np.hypot(wx, wy)
    ok = w > _MIN_W
    total = prob.dist / np.where(ok, w, 1.0)
    th1 = np.atleast_1d(2.0 * wrap_angle(prob.beta - np.arctan2(wy, wx)))
    th2 = phi - th1
    c1, c2 = sinc(0.5 * th1), sinc(0.5 * th2)
    # sinc(theta/2) <= 0 means |theta| >= 2 pi: the chord would point backwards.
    ok &= (c1 > 1e-12) & (c2 > 1e-12) & (np.abs(th2) < 2.0 * math.pi)
    s1 = rho * total / np.where(ok, c1, 1.0)
    s2 = (1.0 - rho) * total / np.where(ok, c2, 1.0)
    return s1, s2, th1, th2, ok


def _body_points(prob: _Problem, s1, th1, s2, th2, n1: int, n2: int) -> np.ndarray:
    """Image points along both modules for each sample, shape (m, n1 + n2, 2)."""
    def local(s, th, n):
        t = np.linspace(0.0, 1.0, n)
        a = th[:, None] * t
        sig = s[:, None] * t
        return sig * sinc(a), sig * np.sin(0.5 * a) * sinc(0.5 * a)

    x1, y1 = local(s1, th1, n1)
    x2l, y2l = local(s2, th2, n2)
    c, s = np.cos(th1)[:, None], np.sin(th1)[:, None]
    x2 = x1[:, -1:] + c * x2l - s * y2l
    y2 = y1[:, -1:] + s * x2l + c * y2l
    x = np.concatenate([x1, x2], axis=1)
    y = np.concatenate([y1, y2], axis=1)
    cp, sp = math.cos(prob.base.psi), math.sin(prob.base.psi)
    return np.stack([prob.base.u + cp * x - sp * y, prob.base.v + sp * x + cp * y], axis=-1)


def _body_clearance(prob: _Problem, s1, th1, s2, th2):
    """Smallest signed distance of each sampled body to the obstacles, and which obstacle."""
    m = s1.shape[0]
    clear = np.full(m, np.inf)
    nearest = np.full(m, -1)
    # One point count per chunk (vectorised), set by the chunk's longest module so that no module
    # is sampled more than BODY_SPACING apart.
    n_max = int(math.ceil(max(float(np.max(s1)), float(np.max(s2))) / BODY_SPACING)) + 1
    rows = max(1, _CHUNK_POINTS // (2 * n_max))
    for start in range(0, m, rows):
        sl = slice(start, start + rows)
        n1 = max(2, int(math.ceil(float(np.max(s1[sl])) / BODY_SPACING)) + 1)
        n2 = max(2, int(math.ceil(float(np.max(s2[sl])) / BODY_SPACING)) + 1)
        pts = _body_points(prob, s1[sl], th1[sl], s2[sl], th2[sl], n1, n2)
        flat = pts.reshape(-1, 2)
        for i, obs in enumerate(prob.obstacles):
            d = np.asarray(obs.distance(flat), dtype=float).reshape(pts.shape[:2]).min(axis=1)
            d = np.where(np.isnan(d), -np.inf, d)  # an obstacle that cannot tell is not clear
            closer = d < clear[sl]
            clear[sl] = np.where(closer, d, clear[sl])
            nearest[sl] = np.where(closer, i, nearest[sl])
    return clear, nearest


def _evaluate(prob: _Problem, phi: float, rho, all_obstacles: bool = False) -> _Eval:
    """Shapes, constraint violation and cost at chord shares ``rho``.

    The obstacle check is the expensive part, so by default it only runs on samples that are
    already inside the limits (the others are infeasible anyway).
    """
    rho = np.atleast_1d(np.asarray(rho, dtype=float))
    s1, s2, th1, th2, ok = _family(prob, phi, rho)
    b1, b2 = prob.bounds
    viol = np.maximum(_limit_violation(s1, th1, *b1), _limit_violation(s2, th2, *b2))
    viol = np.where(ok, viol, np.inf)
    limits_ok = viol <= LIMIT_TOL
    clear = np.full(rho.shape, np.inf)
    nearest = np.full(rho.shape, -1)
    if prob.obstacles:
        check = ok if all_obstacles else limits_ok
        if np.any(check):
            c, n = _body_clearance(prob, s1[check], th1[check], s2[check], th2[check])
            clear[check], nearest[check] = c, n
            viol = np.where(check, np.maximum(viol, prob.clearance - clear), viol)
    with np.errstate(invalid="ignore", divide="ignore"):
        cost = th1 ** 2 + th2 ** 2 + prob.balance * ((s1 - s2) / (s1 + s2)) ** 2
    cost = np.where(ok, cost, np.inf)
    return _Eval(rho, s1, s2, th1, th2, viol, limits_ok, clear, nearest, cost)


def _sinc1(x: float) -> float:
    return math.sin(x) / x if x != 0.0 else 1.0


def _wrap1(a: float) -> float:
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


def _scalar_eval(prob: _Problem, phi: float, rho: float, all_obstacles: bool = False):
    """Pure-float twin of :func:`_evaluate` for one sample: ``(violation, cost)``.

    The 1-D searches call this ~80 times per solve; numpy's per-call overhead on 1-element arrays
    would otherwise be most of the solve time. Only the search uses it: the point finally returned
    is re-evaluated by :func:`_evaluate`, so a rounding difference can cost optimality, not
    correctness.
    """
    gamma = _wrap1(0.5 * phi)
    wx = rho + (1.0 - rho) * math.cos(gamma)
    wy = (1.0 - rho) * math.sin(gamma)
    w = math.hypot(wx, wy)
    if w <= _MIN_W:
        return math.inf, math.inf
    total = prob.dist / w
    th1 = 2.0 * _wrap1(prob.beta - math.atan2(wy, wx))
    th2 = phi - th1
    c1, c2 = _sinc1(0.5 * th1), _sinc1(0.5 * th2)
    if c1 <= 1e-12 or c2 <= 1e-12 or abs(th2) >= 2.0 * math.pi:
        return math.inf, math.inf
    s1, s2 = rho * total / c1, (1.0 - rho) * total / c2
    b1, b2 = prob.bounds
    viol = max(_limit_violation(s1, th1, *b1, max), _limit_violation(s2, th2, *b2, max))
    if prob.obstacles and (all_obstacles or viol <= LIMIT_TOL):
        clear, _ = _body_clearance(prob, np.array([s1]), np.array([th1]), np.array([s2]), np.array([th2]))
        viol = max(viol, prob.clearance - float(clear[0]))
    cost = th1 * th1 + th2 * th2 + prob.balance * ((s1 - s2) / (s1 + s2)) ** 2
    return viol, cost


def _golden_section(f: Callable[[float], float], lo: float, hi: float, xtol: float = 1e-12):
    """Minimise a unimodal ``f`` on ``[lo, hi]``; returns ``(x, f(x))``."""
    a, b = lo, hi
    c = b - _INV_GOLDEN * (b - a)
    d = a + _INV_GOLDEN * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(200):
        if b - a <= xtol:
            break
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - _INV_GOLDEN * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + _INV_GOLDEN * (b - a)
            fd = f(d)
    return (c, fc) if fc <= fd else (d, fd)


def _feasible_edge(feasible: Callable[[float], bool], inside: float, outside: float) -> float:
    """Bisect to the last feasible point from ``inside`` towards ``outside``."""
    for _ in range(80):
        if abs(outside - inside) <= 1e-14:
            break
        mid = 0.5 * (inside + outside)
        if feasible(mid):
            inside = mid
        else:
            outside = mid
    return inside


class _Found(NamedTuple):
    scans: list[tuple[float, _Eval]]   # (phi, evaluation of the whole grid) per branch
    best: tuple[float, _Eval] | None   # refined optimum: (phi, one-sample evaluation)


def _refine(prob: _Problem, phi: float, grid: np.ndarray, j: int, seed: float) -> _Eval:
    """Golden-section refinement of the cost around the feasible point ``seed`` (near sample j).

    The bracket is the two neighbouring samples, cut by bisection to the part that is feasible, so
    a minimum sitting on a limit (common: the cheapest shape wants a module longer than allowed)
    is found exactly instead of at the last feasible sample.
    """
    def feasible(x):
        return _scalar_eval(prob, phi, x)[0] <= LIMIT_TOL

    lo = float(grid[max(j - 1, 0)])
    hi = float(grid[min(j + 1, grid.size - 1)])
    if not feasible(lo):
        lo = _feasible_edge(feasible, seed, lo)
    if not feasible(hi):
        hi = _feasible_edge(feasible, seed, hi)
    start = _evaluate(prob, phi, seed)
    if hi - lo <= 1e-14:
        return start

    def cost(x):
        v, c = _scalar_eval(prob, phi, x)
        return c if v <= LIMIT_TOL else math.inf

    x, _ = _golden_section(cost, lo, hi)
    e = _evaluate(prob, phi, x)
    # The feasible part of the bracket need not be one interval; never return worse than the seed.
    if e.feasible[0] and e.cost[0] <= start.cost[0]:
        return e
    return start


def _solve(prob: _Problem, grid: np.ndarray, refine: bool = True) -> _Found:
    scans = [(phi, _evaluate(prob, phi, grid)) for phi in prob.phis()]
    best_key = None
    for b, (phi, e) in enumerate(scans):
        feas = e.feasible
        if np.any(feas):
            j = int(np.argmin(np.where(feas, e.cost, np.inf)))
            if best_key is None or e.cost[j] < best_key[0]:
                best_key = (float(e.cost[j]), b, j)
    if best_key is not None:
        _, b, j = best_key
        phi, e = scans[b]
        seed = float(grid[j])
        best = _refine(prob, phi, grid, j, seed) if refine else _evaluate(prob, phi, seed)
        return _Found(scans, (phi, best))

    # Nothing feasible on the grid: the feasible set, if any, is narrower than a grid step.
    # Polish the smallest local minima of the violation and keep those that become feasible.
    candidates = []
    for b, (phi, e) in enumerate(scans):
        v = e.violation
        left = np.concatenate([[np.inf], v[:-1]])
        right = np.concatenate([v[1:], [np.inf]])
        for j in np.flatnonzero(np.isfinite(v) & (v <= left) & (v <= right)):
            candidates.append((float(v[j]), b, int(j)))
    candidates.sort()
    found = []
    for _, b, j in candidates[:_RESCUE_TRIES]:
        phi = scans[b][0]
        lo, hi = float(grid[max(j - 1, 0)]), float(grid[min(j + 1, grid.size - 1)])
        x, vx = _golden_section(lambda r: _scalar_eval(prob, phi, r, all_obstacles=True)[0], lo, hi)
        if vx <= LIMIT_TOL and _evaluate(prob, phi, x).feasible[0]:
            e = _refine(prob, phi, grid, j, x) if refine else _evaluate(prob, phi, x)
            found.append((float(e.cost[0]), phi, e))
    if found:
        _, phi, e = min(found, key=lambda t: t[0])
        return _Found(scans, (phi, e))
    return _Found(scans, None)


def _feasible_samples(found: _Found):
    """All feasible grid samples as flat arrays: phi, s1, s2, th1, th2, cost, clearance."""
    parts = []
    for phi, e in found.scans:
        m = e.feasible
        if np.any(m):
            parts.append(np.stack([np.full(np.count_nonzero(m), phi), e.s1[m], e.s2[m], e.th1[m],
                                   e.th2[m], e.cost[m], e.clearance[m]], axis=1))
    if found.best is not None:
        phi, e = found.best
        parts.append(np.array([[phi, e.s1[0], e.s2[0], e.th1[0], e.th2[0], e.cost[0], e.clearance[0]]]))
    return np.concatenate(parts, axis=0) if parts else np.zeros((0, 7))


# --------------------------------------------------------------------------------------------
# Public entry point


def _check_pose(name: str, pose) -> Pose:
    if not isinstance(pose, Pose):
        raise UnreachableGoalError(
            "invalid_goal", f"{name} must be an origami_arm_vs.model.arc.Pose (u, v px, psi rad), "
                            f"got {type(pose).__name__}: {pose!r}")
    vals = (pose.u, pose.v, pose.psi)
    if not all(isinstance(x, numbers.Real) and math.isfinite(x) for x in vals):
        raise UnreachableGoalError("invalid_goal", f"{name} pose must be finite, got {vals}")
    return pose


def _solution(base: Pose, row) -> IKSolution:
    _, s1, s2, th1, th2, cost, clear = (float(x) for x in row)
    shapes = ((s1, th1 / s1), (s2, th2 / s2))
    return IKSolution(shapes=shapes, arcs=chain(base, shapes), cost=cost, clearance=clear)


def _fast_solutions(base: Pose, rows: np.ndarray) -> list[IKSolution]:
    """IKSolutions for many samples; the module-1 tips are computed in one vectorised step."""
    if rows.shape[0] == 0:
        return []
    s1, th1 = rows[:, 1], rows[:, 3]
    lx, ly = s1 * sinc(th1), s1 * np.sin(0.5 * th1) * sinc(0.5 * th1)
    cp, sp = math.cos(base.psi), math.sin(base.psi)
    tu, tv = base.u + cp * lx - sp * ly, base.v + sp * lx + cp * ly
    out = []
    for (_, s1_, s2_, th1_, th2_, cost, clear), u, v in zip(rows.tolist(), tu.tolist(), tv.tolist()):
        k1, k2 = th1_ / s1_, th2_ / s2_
        arcs = (Arc(base, s1_, k1), Arc(Pose(u, v, base.psi + th1_), s2_, k2))
        out.append(IKSolution(((s1_, k1), (s2_, k2)), arcs, cost, clear))
    return out


def solve_ik(base: Pose, goal: Pose, limits: Sequence[ModuleLimits], obstacles: Sequence = (),
             clearance_px: float = 0.0, samples: int = 721, balance_weight: float = 0.1) -> IKResult:
    """Two-module shapes ``((s1, kappa1), (s2, kappa2))`` whose tip reaches ``goal`` from ``base``.

    Among the feasible (inside ``limits``, collision-free) shapes it returns the one of least
    ``theta1**2 + theta2**2 + balance_weight * ((s1 - s2) / (s1 + s2))**2`` (module docstring:
    method and why this cost). ``obstacles`` are objects with a
    ``distance(points) -> signed px`` method (:class:`CircleObstacle`, :class:`PolygonObstacle`);
    the body keeps ``clearance_px`` from each. ``samples`` is the scan resolution along the
    solution family (the result is refined between samples).

    Raises :class:`UnreachableGoalError` (``reason`` in ``invalid_goal``, ``too_far``,
    ``too_close``, ``bending_limit``, ``blocked_by_obstacle``) and :class:`ConfigurationError` for
    unusable limits or parameters.
    """
    base = _check_pose("base", base)
    goal = _check_pose("goal", goal)
    try:
        lims = tuple(limits)
    except TypeError:
        raise ConfigurationError(f"limits must be a sequence of 2 ModuleLimits, got {limits!r}") from None
    if len(lims) != 2 or not all(isinstance(x, ModuleLimits) for x in lims):
        raise ConfigurationError(
            f"the IK solves for exactly 2 modules: limits must be 2 ModuleLimits, got {len(lims)} "
            f"item(s) of type {[type(x).__name__ for x in lims]}")
    try:
        obs = tuple(obstacles)
    except TypeError:
        raise ConfigurationError(f"obstacles must be a sequence, got {obstacles!r}") from None
    for i, o in enumerate(obs):
        if not callable(getattr(o, "distance", None)):
            raise ConfigurationError(
                f"obstacle {i} ({type(o).__name__}) has no distance(points) method; use "
                "CircleObstacle or PolygonObstacle")
    if not (isinstance(clearance_px, numbers.Real) and math.isfinite(clearance_px) and clearance_px >= 0):
        raise ConfigurationError(f"clearance_px must be >= 0 px, got {clearance_px!r}")
    if isinstance(samples, bool) or not isinstance(samples, numbers.Integral) or samples < 3:
        raise ConfigurationError(f"samples must be an integer >= 3, got {samples!r}")
    if not (isinstance(balance_weight, numbers.Real) and math.isfinite(balance_weight) and balance_weight >= 0):
        raise ConfigurationError(f"balance_weight must be >= 0, got {balance_weight!r}")

    offset = goal.position - base.position
    dist = math.hypot(offset[0], offset[1])
    local = base.to_local(goal.position)
    beta = math.atan2(local[1], local[0])
    dpsi = float(wrap_angle(goal.psi - base.psi))
    reach = lims[0].s_max + lims[1].s_max
    # Rounding in the caller's forward kinematics must not turn a goal at full reach unreachable.
    if dist > reach + LIMIT_TOL:
        raise UnreachableGoalError(
            "too_far",
            f"goal ({goal.u:.1f}, {goal.v:.1f}) is {dist:.1f} px from the base but the arm reaches at "
            f"most {reach:.1f} px (modules {lims[0].s_max:.1f} + {lims[1].s_max:.1f} px, straight); "
            f"click within {reach:.0f} px of the base (or check the px/mm scale)")
    if dist < MIN_CHORD:
        raise UnreachableGoalError(
            "too_close",
            f"goal ({goal.u:.1f}, {goal.v:.1f}) coincides with the base: even fully shrunk the arm is "
            f"{lims[0].s_min + lims[1].s_min:.1f} px long; click farther from the base")

    grid = np.linspace(0.0, 1.0, int(samples))
    prob = _Problem(base, dist, beta, dpsi, (_Bounds.of(lims[0]), _Bounds.of(lims[1])), obs,
                    float(clearance_px), float(balance_weight))
    found = _solve(prob, grid)
    if found.best is None:
        raise _classify(prob, lims, grid, found, goal)
    rows = _feasible_samples(found)
    feasible = _fast_solutions(base, rows[:-1])
    best = _solution(base, rows[-1])
    return IKResult(best=best, feasible=tuple(feasible) + (best,))


# --------------------------------------------------------------------------------------------
# Why it failed


def _length_excess(rows, lims, upper: bool):
    """Per sample: worst relative excess above s_max (upper) or below s_min of s or a tendon."""
    worst = np.zeros(rows.shape[0])
    need = np.zeros(rows.shape[0])
    for i, lim in enumerate(lims):
        s, th = rows[:, 1 + i], rows[:, 3 + i]
        lengths = [s]
        if lim.tendon_offset is not None:
            lengths += [s - th * lim.tendon_offset, s + 0.5 * th * lim.tendon_offset]
        for ln in lengths:
            r = (ln - lim.s_max) / lim.s_max if upper else (lim.s_min - ln) / lim.s_min
            bigger = r > worst
            need = np.where(bigger, ln, need)
            worst = np.maximum(worst, r)
    return worst, need


def _classify(prob: _Problem, lims, grid, found: _Found, goal: Pose) -> UnreachableGoalError:
    where = (f"goal ({goal.u:.1f}, {goal.v:.1f}) is {prob.dist:.1f} px from the base with a heading "
             f"change of {math.degrees(prob.dpsi):.1f} deg")
    if prob.obstacles:
        free = _solve(prob._replace(obstacles=()), grid, refine=False)
        if free.best is not None:
            best_clear, which = -np.inf, -1
            for _, e in found.scans:
                m = e.limits_ok & np.isfinite(e.clearance)
                if np.any(m):
                    j = int(np.argmax(np.where(m, e.clearance, -np.inf)))
                    if e.clearance[j] > best_clear:
                        best_clear, which = float(e.clearance[j]), int(e.nearest[j])
            detail = (f"the best shape keeps only {best_clear:.1f} px from obstacle {which}"
                      if which >= 0 else "no sampled shape could be checked")
            return UnreachableGoalError(
                "blocked_by_obstacle",
                f"{where}: shapes within the limits exist, but every one passes closer than the "
                f"required clearance of {prob.clearance:.1f} px to an obstacle ({detail}); move the "
                "goal away from the obstacle, approach it from another heading, or reduce clearance_px")

    b1, b2 = prob.bounds
    inf = math.inf
    far = _solve(prob._replace(obstacles=(), bounds=(b1._replace(s_hi=inf), b2._replace(s_hi=inf))),
                 grid, refine=False)
    close = _solve(prob._replace(obstacles=(), bounds=(b1._replace(s_lo=0.0), b2._replace(s_lo=0.0))),
                   grid, refine=False)
    far_rows, close_rows = _feasible_samples(far), _feasible_samples(close)
    if far.best is None and close.best is None:
        both = _solve(prob._replace(obstacles=(), bounds=(b1._replace(s_lo=0.0, s_hi=inf),
                                                          b2._replace(s_lo=0.0, s_hi=inf))),
                      grid, refine=False)
        if both.best is not None:
            rows = _feasible_samples(both)
            up, _ = _length_excess(rows, lims, True)
            down, _ = _length_excess(rows, lims, False)
            j = int(np.argmin(np.maximum(up, down)))
            far_rows, close_rows = (rows[j:j + 1], rows[:0]) if up[j] >= down[j] else (rows[:0], rows[j:j + 1])
    if far_rows.shape[0] or close_rows.shape[0]:
        up, up_need = _length_excess(far_rows, lims, True)
        down, down_need = _length_excess(close_rows, lims, False)
        j_up = int(np.argmin(up)) if up.size else -1
        j_down = int(np.argmin(down)) if down.size else -1
        if j_down < 0 or (j_up >= 0 and up[j_up] <= down[j_down]):
            s_max = max(lim.s_max for lim in lims)
            return UnreachableGoalError(
                "too_far",
                f"{where}: within the bending limits the least-stretched shape needs a module or "
                f"tendon length of {up_need[j_up]:.1f} px (s1={far_rows[j_up, 1]:.1f}, "
                f"s2={far_rows[j_up, 2]:.1f} px) but modules extend to at most {s_max:.1f} px; "
                f"move the goal closer to the base (straight reach {lims[0].s_max + lims[1].s_max:.1f} "
                "px, less when bent) or choose a heading closer to the base heading")
        s_min = min(lim.s_min for lim in lims)
        return UnreachableGoalError(
            "too_close",
            f"{where}: within the bending limits the least-shrunk shape needs a module or tendon "
            f"length of {down_need[j_down]:.1f} px (s1={close_rows[j_down, 1]:.1f}, "
            f"s2={close_rows[j_down, 2]:.1f} px) but modules shrink to no less than {s_min:.1f} px; "
            f"move the goal farther from the base (the fully shrunk straight arm reaches "
            f"{lims[0].s_min + lims[1].s_min:.1f} px)")

    limit_txt = (f"|theta| <= {lims[0].theta_max:.2f} and {lims[1].theta_max:.2f} rad"
                 + (" (less when a module is short or long: tendon limits)"
                    if any(lim.tendon_offset is not None for lim in lims) else ""))
    total = lims[0].theta_max + lims[1].theta_max
    if not prob.phis():
        return UnreachableGoalError(
            "bending_limit",
            f"{where}: turning by {abs(prob.dpsi):.2f} rad needs more than the {total:.2f} rad the "
            f"two modules can bend together ({limit_txt}); choose a goal heading closer to the base "
            f"heading ({math.degrees(prob.base.psi):.1f} deg)")
    # Lengths are not the obstacle; report how much bending the lengths-feasible shapes need.
    free_bend = tuple(b._replace(theta_max=MAX_ABS_THETA, offset=None) for b in prob.bounds)
    bend = _feasible_samples(_solve(prob._replace(obstacles=(), bounds=free_bend), grid, refine=False))
    if bend.shape[0]:
        need = np.maximum(np.abs(bend[:, 3]), np.abs(bend[:, 4]))
        j = int(np.argmin(need))
        detail = (f"the least-bent shape with lengths in range needs theta1={bend[j, 3]:.2f}, "
                  f"theta2={bend[j, 4]:.2f} rad")
    else:
        detail = "no shape with lengths in range reaches it at any bending"
    return UnreachableGoalError(
        "bending_limit",
        f"{where}: no module lengths reach it within the bending limits ({limit_txt}); {detail}; "
        "choose a goal heading closer to the direction from the base to the goal, or move the goal")
