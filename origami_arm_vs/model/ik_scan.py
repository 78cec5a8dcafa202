"""The scan of the IK: the one-parameter family of exact two-module solutions and its 1-D searches.

:mod:`origami_arm_vs.model.ik` states the method (the chord share ``rho`` parametrising the family,
the cost, the refinement and the rescue of narrow feasible sets) and is the public entry point;
this module evaluates the family on a grid of ``rho`` per total bending ``Phi`` and refines the
best sample. Image pixels and radians throughout.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import numpy as np

from origami_arm_vs.model.arc import Pose, sinc, wrap_angle
from origami_arm_vs.model.limits import LIMIT_TOL, ModuleLimits, limit_violation

#: Largest spacing (px) between body points checked against obstacles.
BODY_SPACING = 2.0
#: Samples below this |w(rho)| are the singular full-loop configuration and are skipped.
_MIN_W = 1e-9
#: Bound on the points handled at once in the obstacle check (memory, not speed).
_CHUNK_POINTS = 250_000
_INV_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
#: How many near-feasible samples are polished when the scan found no feasible one.
_RESCUE_TRIES = 6


class Bounds(NamedTuple):
    """Limits of one module as used by the solver; relaxations use 0 or inf ends."""

    s_lo: float
    s_hi: float
    theta_max: float
    offset: float | None

    @classmethod
    def of(cls, lim: ModuleLimits) -> "Bounds":
        return cls(lim.s_min, lim.s_max, lim.theta_max, lim.tendon_offset)


class Problem(NamedTuple):
    base: Pose
    dist: float      # |G - B| (px)
    beta: float      # direction of G - B in the base frame (rad)
    dpsi: float      # wrapped heading change (rad)
    bounds: tuple[Bounds, Bounds]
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


def biarc(dist, beta, phi, rho: np.ndarray):
    """Closed-form solution of the 2x2 system (doc/design.md §4) for total bending ``phi`` (rad) at
    chord shares ``rho``: two arcs from the origin, heading 0, to the point at distance ``dist``
    (px) in direction ``beta`` (rad). Returns ``s1, s2, th1, th2, ok``; ``ok`` is False where the
    sample is singular (no arc pair, or a chord pointing backwards). ``dist``, ``beta`` and ``phi``
    may also be arrays that broadcast with ``rho`` (many problems at once).

    The N-module IK (:mod:`origami_arm_vs.model.ik_chain`) uses it for two groups of modules and
    for the last two modules after a fixed prefix."""
    gamma = wrap_angle(0.5 * phi)
    if isinstance(gamma, float):
        cg, sg = math.cos(gamma), math.sin(gamma)
    else:
        cg, sg = np.cos(gamma), np.sin(gamma)
    wx = rho + (1.0 - rho) * cg
    wy = (1.0 - rho) * sg
    w = np.hypot(wx, wy)
    ok = w > _MIN_W
    total = dist / np.where(ok, w, 1.0)
    th1 = np.atleast_1d(2.0 * wrap_angle(beta - np.arctan2(wy, wx)))
    th2 = phi - th1
    c1, c2 = sinc(0.5 * th1), sinc(0.5 * th2)
    # sinc(theta/2) <= 0 means |theta| >= 2 pi: the chord would point backwards.
    ok = ok & (c1 > 1e-12) & (c2 > 1e-12) & (np.abs(th2) < 2.0 * math.pi)
    s1 = rho * total / np.where(ok, c1, 1.0)
    s2 = (1.0 - rho) * total / np.where(ok, c2, 1.0)
    return s1, s2, th1, th2, ok


def _family(prob: Problem, phi: float, rho: np.ndarray):
    """:func:`biarc` for this problem's goal."""
    return biarc(prob.dist, prob.beta, phi, rho)


def _body_points(prob: Problem, s1, th1, s2, th2, n1: int, n2: int) -> np.ndarray:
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


def _body_clearance(prob: Problem, s1, th1, s2, th2):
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
        nearest_obstacle(pts, prob.obstacles, clear, nearest, sl)
    return clear, nearest


def nearest_obstacle(pts: np.ndarray, obstacles, clear: np.ndarray, nearest: np.ndarray, rows: slice) -> None:
    """Lower ``clear[rows]`` (px) to each body's smallest signed distance to ``obstacles`` and set
    ``nearest[rows]`` to that obstacle's index; ``pts`` (bodies, points, 2) px are the bodies of
    those rows. In place: the callers fill their arrays chunk by chunk."""
    flat = pts.reshape(-1, 2)
    for i, obs in enumerate(obstacles):
        d = np.asarray(obs.distance(flat), dtype=float).reshape(pts.shape[:2]).min(axis=1)
        d = np.where(np.isnan(d), -np.inf, d)  # an obstacle that cannot tell is not clear
        closer = d < clear[rows]
        clear[rows] = np.where(closer, d, clear[rows])
        nearest[rows] = np.where(closer, i, nearest[rows])


def _evaluate(prob: Problem, phi: float, rho, all_obstacles: bool = False) -> _Eval:
    """Shapes, constraint violation and cost at chord shares ``rho``.

    The obstacle check is the expensive part, so by default it only runs on samples that are
    already inside the limits (the others are infeasible anyway).
    """
    rho = np.atleast_1d(np.asarray(rho, dtype=float))
    s1, s2, th1, th2, ok = _family(prob, phi, rho)
    b1, b2 = prob.bounds
    viol = np.maximum(limit_violation(s1, th1, *b1), limit_violation(s2, th2, *b2))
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


def _scalar_eval(prob: Problem, phi: float, rho: float, all_obstacles: bool = False):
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
    viol = max(limit_violation(s1, th1, *b1, max), limit_violation(s2, th2, *b2, max))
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


class Found(NamedTuple):
    scans: list[tuple[float, _Eval]]   # (phi, evaluation of the whole grid) per branch
    best: tuple[float, _Eval] | None   # refined optimum: (phi, one-sample evaluation)


def _refine(prob: Problem, phi: float, grid: np.ndarray, j: int, seed: float) -> _Eval:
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


def scan(prob: Problem, grid: np.ndarray, refine: bool = True) -> Found:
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
        return Found(scans, (phi, best))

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
        return Found(scans, (phi, e))
    return Found(scans, None)


def feasible_samples(found: Found):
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
