"""Image-space inverse kinematics of an arm of N modules in series (doc/design.md §4, "N modules in series").

Same frame, units and results as :mod:`origami_arm_vs.model.ik` (image px, rad; ``u`` right, ``v``
down, positive curvature turns towards +psi). For N = 2 :func:`solve_ik_chain` *is* the closed form
of :func:`~origami_arm_vs.model.ik.solve_ik`; this module is the method for N >= 3 (tested for
N = 3..5).

The most natural shape
----------------------
The 2N unknowns ``(s_i, theta_i)`` meet 3 goal equations, so N >= 3 leaves a (2N - 3)-dimensional
set of exact solutions. Among those inside every module's :class:`ModuleLimits` and clear of the
obstacles, the *most natural* is the one of least::

    cost = sum_i theta_i**2 + balance_weight * CV**2,   CV**2 = N sum_i s_i**2 / (sum_i s_i)**2 - 1

``CV`` is the coefficient of variation of the module lengths (their standard deviation over their
mean). Least total bending keeps every module away from its tendon limits and spreads a turn over
all modules (for a given total turn ``sum theta_i`` it is least when all are equal); the balance
term breaks the tie of the straight family in favour of equal modules. For N = 2, ``CV**2`` is
exactly ``((s1 - s2) / (s1 + s2))**2``: this is the 2-module cost, unchanged.

Method (why it is exact, and why its cost is linear in N)
--------------------------------------------------------
Every candidate is an *exact* solution by construction — FK(IK(goal)) is the goal to rounding — so
the search only decides which one; it never trades accuracy for speed. Two parts, and a third when
they find nothing feasible:

1. **Grouped scan (global).** Split the chain after module ``n1`` into two groups; the modules of a
   group lie on one circle (a common curvature), so each group is one arc and the pair is the
   2-module closed form (:func:`~origami_arm_vs.model.ik_scan.biarc`, the chord share ``rho`` of
   doc/design.md §4). A group's arc of length ``S`` and curvature ``kappa`` is shared among its
   modules as equally as their limits at ``kappa`` allow ("water filling": ``s_i = clip(t, a_i,
   b_i)`` with ``sum s_i = S``, where ``[a_i, b_i]`` is the set of lengths at which module ``i``
   can have curvature ``kappa`` — an interval, since the length, bending and tendon limits are
   linear in ``(s, theta)``). Any split of a circle keeps the tip, so the sample stays exact; equal
   shares minimise both ``sum theta_i**2 = kappa**2 sum s_i**2`` and ``CV`` for the group. The
   scan covers the two balanced splits ``n1`` = N//2 and (N+1)//2 (for N = 2 it is the 2-module
   scan), ``GROUP_SAMPLES`` chord shares, and the total bendings ``Phi = dpsi + 2 pi k`` the
   modules can make together in order of ``|Phi|``: since ``sum theta_i**2 >= Phi**2 / N``, a
   branch whose bound exceeds the best feasible cost so far is skipped (exact pruning; it is how
   the loops a 5-module arm could make are not paid for).
2. **Local search (refinement and rescue).** Two-circle shapes have at most one inflection, and
   the least-bending shape often has more. From the best grouped sample a compass search moves the
   first N - 2 modules' shapes (length and angle, kept inside their limits by projection) and
   completes each trial in closed form by the last two modules from the tip of module N - 2
   (``TAIL_SAMPLES`` chord shares per total bending, the best one kept). A sweep evaluates all
   4(N - 2) trials (each coordinate up and down by its step) in one vectorised pass and moves to
   the best if it improves; otherwise the steps shrink by 3, over ``SEARCH_LEVELS`` sizes from a
   quarter of each range. It minimises the constraint violation first and the cost once
   feasible, so it also *rescues* goals with no feasible two-circle shape (narrow feasible sets,
   e.g. modules near shrunk that cannot bend): then it starts from the least-violating grouped
   samples, each polished on its chord share (dense rescans: a feasible set narrower than a
   grid step, though not one of measure zero: part 3), and from the best of ``RESCUE_SAMPLES`` prefixes
   spread over the limits (a Halton sequence: deterministic), ``RESCUE_STARTS`` starts in all.
   Last, the last two modules' chord share is zoomed in on (two dense rescans of its bracket).
3. **Snap onto active limits (rescue of measure-zero feasible sets).** The limits are linear in
   ``(s, theta)``, so a chain's feasible shapes form a polytope, and some goals are reachable only
   on its boundary: e.g. a module exactly at ``s_min`` (with tendons it must then be straight, a
   vertex of its limits) next to one on a tendon limit. No rho grid or compass step lands there
   exactly, so when parts 1 and 2 end infeasible, the least-violating result is snapped: the
   limits it violates become equalities, it is projected onto them, and Gauss-Newton on the 3
   goal equations (least-norm steps along the remaining free coordinates; least-squares when
   fewer than 3 are free, consistent only at an exact solution) restores the tip to rounding;
   limits it then violates join the equalities (``SNAP_ROUNDS`` rounds). Only a result with the
   tip on the goal (``SNAP_TOL``) and every limit held is kept; the local search then continues
   from it. It costs nothing for goals with a feasible sample, and little otherwise (a few
   Gauss-Newton steps on 2N unknowns).

Work per solve: the scan is (branches: at most 1 + 2 floor(sum theta_max / 2 pi), which grows with
N only for arms that can curl into several loops, and usually 1 after pruning) x 2 splits x
``GROUP_SAMPLES`` samples of O(N log N) (the water filling sorts a group's bounds); the search is at
most ``SEARCH_LEVELS`` x 3 sweeps (x ``RESCUE_STARTS`` when rescuing) of 4(N - 2) trials, each
O(N) for its prefix plus O(``TAIL_SAMPLES``) for its completions. So the number of iterations is
bounded independently of N and a solve costs O(N (N + m)) with m ~ 120 tail samples per trial
(the snap, when it runs, adds one more search and at most ``SNAP_ROUNDS`` x ``SNAP_NEWTON``
Gauss-Newton steps of O(N^2), with an SVD of the active limits per round, O(N^3) but tiny here):
linear in N while N << m, i.e. over any arm this package is for; ``python -m
origami_arm_vs.evaluation.ik_bench`` prints the measured times. The search is local in the
(2N - 3)-dimensional solution set: the result is the least-cost shape *found*, not provably the
least cost, but always an exact solution inside the limits.

Obstacles and the growth sweep
------------------------------
As for N = 2: the whole body (points every <= ``BODY_SPACING`` px along every module) keeps
``clearance_px`` from each obstacle, in the scan and in the search. With ``shrunk_px``, the chosen
shape's growth sweep (:mod:`origami_arm_vs.model.sweep`, which is defined for any number of modules:
modules i+1..N shrunk and carried straight at module i's tip) must keep the clearance too; the
optimum is tried first, then up to ``SWEEP_CANDIDATES`` feasible grouped-scan samples in order of
cost (the search's intermediate shapes are not retried).

Failures raise :class:`~origami_arm_vs.errors.UnreachableGoalError` with the 2-module reasons,
found the same way, by solving again with constraints relaxed: feasible without obstacles ->
``blocked_by_obstacle``; feasible with the maximum lengths lifted -> ``too_far``, with the minimum
lengths lowered to 0 -> ``too_close`` (both: the smaller relative length excess of the shape each
relaxed solve found decides; neither: both relaxed at once, the larger excess names it); none ->
``bending_limit``. (For N = 2 the excess is minimised over the scan; here it is that of the
relaxed solve's least-cost shape, so in a goal needing one module too long and another too short
the reason can differ from the 2-module rule.)
"""
from __future__ import annotations

import math
import numbers
from dataclasses import replace
from typing import NamedTuple, Sequence

import numpy as np

from origami_arm_vs.errors import ConfigurationError, UnreachableGoalError
from origami_arm_vs.model.arc import MIN_CHORD, Pose, chain, sinc, wrap_angle
from origami_arm_vs.model.ik import IKResult, IKSolution, _check_pose, checked_obstacles, solve_ik
from origami_arm_vs.model.ik_scan import BODY_SPACING, Bounds, biarc, nearest_obstacle
from origami_arm_vs.model.limits import LIMIT_TOL, ModuleLimits, limit_violation
from origami_arm_vs.model.sweep import sweep_clearance

#: Chord shares per (split, total bending) of the grouped scan.
GROUP_SAMPLES = 241
#: Chord shares of the last two modules' family per evaluation of the local search.
TAIL_SAMPLES = 61
#: Step sizes of the compass search (each a third of the one before, from a quarter of the range).
SEARCH_LEVELS = 7
#: Starts of the search when no grouped sample is feasible: half of them the least-violating
#: grouped samples, half the best of ``RESCUE_SAMPLES`` prefixes spread over the limits.
RESCUE_STARTS = 4
RESCUE_SAMPLES = 256
#: Dense rescans of a rescue start's chord-share bracket (resolution 64x finer each).
POLISH_LEVELS = 6
#: Grouped-scan samples tried, in order of cost, when the optimum's growth sweep is blocked.
SWEEP_CANDIDATES = 48
#: Feasible grouped-scan samples returned in ``IKResult.feasible`` (spread over the scan order).
FEASIBLE_KEPT = 24
#: Rounds of the snap onto active limits per module (each round makes active at most one more
#: limit per module, the one its last solution violated most).
SNAP_ROUNDS = 3
#: Gauss-Newton iterations per round of the snap, and the goal residual it must reach (px).
SNAP_NEWTON = 12
SNAP_TOL = 1e-9
#: Bound on the points handled at once in the obstacle check (memory, not speed).
_CHUNK_POINTS = 250_000


# --------------------------------------------------------------------------------------------
# The problem and its candidates


class _Chain(NamedTuple):
    base: Pose
    goal: Pose
    bounds: tuple[Bounds, ...]
    obstacles: tuple
    clearance: float   # px
    balance: float


class _Cand(NamedTuple):
    """One exact solution: lengths (px) and central angles (rad) per module, and its scores."""

    s: np.ndarray
    th: np.ndarray
    violation: float   # largest excess over a limit (px or rad) or under the clearance (px); 0 if feasible
    cost: float
    clearance: float   # px, +inf without obstacles

    @property
    def feasible(self) -> bool:
        return self.violation <= LIMIT_TOL

    def key(self) -> tuple[float, float]:
        """Order of the search: less violation first, then less cost."""
        return (self.violation, self.cost) if not self.feasible else (0.0, self.cost)


def _branches(dpsi: float, total: float) -> list[float]:
    """Total bendings ``dpsi + 2 pi k`` (rad) within ``+-total``."""
    k_lo = math.ceil((-total - dpsi) / (2.0 * math.pi))
    k_hi = math.floor((total - dpsi) / (2.0 * math.pi))
    return [dpsi + 2.0 * math.pi * k for k in range(k_lo, k_hi + 1)]


def _cost(s: np.ndarray, th: np.ndarray, balance: float) -> np.ndarray:
    """``sum theta**2 + balance CV**2`` over the last axis (module docstring)."""
    n = s.shape[-1]
    with np.errstate(invalid="ignore", divide="ignore"):
        cv2 = np.maximum(n * np.sum(s * s, axis=-1) / np.sum(s, axis=-1) ** 2 - 1.0, 0.0)
    return np.sum(th * th, axis=-1) + balance * cv2


def _violation(s: np.ndarray, th: np.ndarray, bounds: Sequence[Bounds]) -> np.ndarray:
    v = np.zeros(s.shape[:-1])
    for j, b in enumerate(bounds):
        v = np.maximum(v, limit_violation(s[..., j], th[..., j], *b))
    return v


def _bodies(u0, v0, psi0, s: np.ndarray, th: np.ndarray) -> np.ndarray:
    """Image points every <= BODY_SPACING px along each sample's chain, shape (m, k, 2).

    ``s``, ``th`` are (m, n); the chains start at ``(u0, v0, psi0)`` (floats or (m,) arrays)."""
    m, n = s.shape
    u, v, psi = (np.broadcast_to(np.asarray(x, dtype=float), (m,)) for x in (u0, v0, psi0))
    parts = []
    for j in range(n):
        k = max(2, int(math.ceil(float(np.max(s[:, j])) / BODY_SPACING)) + 1)
        t = np.linspace(0.0, 1.0, k)
        a = th[:, j, None] * t
        sig = s[:, j, None] * t
        x, y = sig * sinc(a), sig * np.sin(0.5 * a) * sinc(0.5 * a)
        c, sn = np.cos(psi)[:, None], np.sin(psi)[:, None]
        pu, pv = u[:, None] + c * x - sn * y, v[:, None] + sn * x + c * y
        parts.append(np.stack([pu, pv], axis=-1))
        u, v, psi = pu[:, -1], pv[:, -1], psi + th[:, j]
    return np.concatenate(parts, axis=1)


def _clearance(obstacles, u0, v0, psi0, s: np.ndarray, th: np.ndarray):
    """Smallest signed distance (px) of each sample's body to the obstacles, and which obstacle."""
    m, n = s.shape
    clear = np.full(m, np.inf)
    nearest = np.full(m, -1)
    if m == 0 or not obstacles:
        return clear, nearest
    per_row = n * (int(math.ceil(float(np.max(s)) / BODY_SPACING)) + 1)
    rows = max(1, _CHUNK_POINTS // per_row)
    u0, v0, psi0 = (np.broadcast_to(np.asarray(x, dtype=float), (m,)) for x in (u0, v0, psi0))
    for start in range(0, m, rows):
        sl = slice(start, start + rows)
        nearest_obstacle(_bodies(u0[sl], v0[sl], psi0[sl], s[sl], th[sl]), obstacles, clear, nearest, sl)
    return clear, nearest


def _score(prob: _Chain, s: np.ndarray, th: np.ndarray, ok: np.ndarray):
    """Violation (limits, then clearance where the limits hold), cost and clearance of samples."""
    viol = np.where(ok, _violation(s, th, prob.bounds), np.inf)
    clear = np.full(viol.shape, np.inf)
    if prob.obstacles:
        check = viol <= LIMIT_TOL
        if np.any(check):
            c, _ = _clearance(prob.obstacles, prob.base.u, prob.base.v, prob.base.psi, s[check], th[check])
            clear[check] = c
            viol = np.where(check, np.maximum(viol, prob.clearance - clear), viol)
    cost = np.where(ok, _cost(s, th, prob.balance), np.inf)
    return viol, cost, clear


# --------------------------------------------------------------------------------------------
# 1. The grouped scan


def _length_interval(kappa: np.ndarray, bounds: Sequence[Bounds]):
    """Lengths ``[lo, hi]`` (px), shape (m, n), at which each of the n modules ``bounds`` can have
    the curvature ``kappa`` (1/px, shape (m,)).

    Length, bending and tendon limits are linear in ``(s, theta = kappa s)``: each bounds ``s``.
    A module without a tendon model counts as tendon offset 0 (its tendons are its length)."""
    s_lo = np.array([b.s_lo for b in bounds])
    s_hi = np.array([b.s_hi for b in bounds])
    t_max = np.array([b.theta_max for b in bounds])
    off = np.array([b.offset if b.offset is not None else 0.0 for b in bounds])
    k = kappa[:, None]
    ak = np.abs(k)
    lo = np.broadcast_to(s_lo, (kappa.size, len(bounds)))
    hi = np.minimum(s_hi, np.where(ak > 0, t_max / np.where(ak > 0, ak, 1.0), np.inf))
    # l1 = s (1 - kappa d), l23 = s (1 + kappa d / 2) in [s_lo, s_hi] (doc/design.md §2).
    for f in (1.0 - k * off, 1.0 + 0.5 * k * off):
        pos = f > 0
        fs = np.where(pos, f, 1.0)
        lo = np.where(pos, np.maximum(lo, s_lo / fs), np.inf)
        hi = np.where(pos, np.minimum(hi, s_hi / fs), -np.inf)
    return lo, hi


def _share(total: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Lengths (m, n) summing to ``total`` (m,), each in ``[lo, hi]``, as equal as possible.

    Water filling: ``s_i = clip(t, lo_i, hi_i)``. ``g(t) = sum_i clip(t, lo_i, hi_i)`` is piecewise
    linear, its slope rising by 1 at each ``lo_i`` and falling by 1 at each ``hi_i``; sorting these
    2n events gives ``g`` at each by a running sum (O(n log n), no iteration), and ``t`` exactly on
    the segment where ``g`` reaches ``total``. Where no such lengths exist the share is equal (an
    exact but infeasible sample; its violation ranks it for the rescue)."""
    m, n = lo.shape
    with np.errstate(invalid="ignore"):
        ok = (np.all(lo <= hi, axis=1) & (np.sum(lo, axis=1) <= total) & (total <= np.sum(hi, axis=1)))
        lo_ok = np.where(ok[:, None], lo, 0.0)
        # t never needs to exceed total (a free module alone would then be longer than the group).
        hi_ok = np.where(ok[:, None], np.minimum(hi, total[:, None]), 1.0)
        pos = np.concatenate([lo_ok, hi_ok], axis=1)
        step = np.concatenate([np.ones((m, n)), -np.ones((m, n))], axis=1)
        order = np.argsort(pos, axis=1, kind="stable")
        p = np.take_along_axis(pos, order, axis=1)
        slope = np.cumsum(np.take_along_axis(step, order, axis=1), axis=1)        # slope after each event
        g = np.sum(lo_ok, axis=1)[:, None] + np.concatenate(
            [np.zeros((m, 1)), np.cumsum(slope[:, :-1] * np.diff(p, axis=1), axis=1)], axis=1)
        k = np.argmax(g >= total[:, None] - 1e-12 * np.maximum(total[:, None], 1.0), axis=1)
        rows = np.arange(m)
        km = np.maximum(k - 1, 0)
        sl = slope[rows, km]
        t = np.where((k > 0) & (sl > 0), p[rows, km] + (total - g[rows, km]) / np.where(sl > 0, sl, 1.0),
                     p[rows, k])
        s = np.clip(t[:, None], lo_ok, hi_ok)
        # Exactly from the modules t leaves free, so that the lengths sum to total.
        free = (lo_ok < t[:, None]) & (t[:, None] < hi_ok)
        nfree = np.sum(free, axis=1)
        fixed = np.sum(np.where(free, 0.0, s), axis=1)
        t_exact = np.where(nfree > 0, (total - fixed) / np.maximum(nfree, 1), t)
        s = np.where(free, t_exact[:, None], s)
    return np.where(ok[:, None], s, total[:, None] / n)


def _splits(n: int) -> list[int]:
    return sorted({n // 2, (n + 1) // 2} - {0, n})


class _Scan(NamedTuple):
    s: np.ndarray          # (m, N) px
    th: np.ndarray         # (m, N) rad
    violation: np.ndarray  # (m,)
    cost: np.ndarray
    clearance: np.ndarray
    row: np.ndarray        # (m,) index of the (split, branch) the sample belongs to
    split: np.ndarray      # (m,) modules in the first group
    phi: np.ndarray        # (m,) total bending (rad)
    rho: np.ndarray        # (m,) chord share


def _grouped(prob: _Chain, split: int, phi: float, rho: np.ndarray):
    """Shapes ``(s, th, ok)`` (m, N) of the two-group family at chord shares ``rho`` (module docstring)."""
    n = len(prob.bounds)
    local = prob.base.to_local(prob.goal.position)
    dist, beta = math.hypot(local[0], local[1]), math.atan2(local[1], local[0])
    s1, s2, th1, th2, ok = biarc(dist, beta, phi, rho)
    s = np.empty((rho.size, n))
    th = np.empty((rho.size, n))
    for (i0, i1), sg, tg in (((0, split), s1, th1), ((split, n), s2, th2)):
        good = ok & (sg > 0)
        kappa = np.where(good, tg / np.where(good, sg, 1.0), 0.0)
        lo, hi = _length_interval(kappa, prob.bounds[i0:i1])
        share = _share(np.where(good, sg, 0.0), lo, hi)
        s[:, i0:i1], th[:, i0:i1] = share, kappa[:, None] * share
        ok = good
    return s, th, ok


def _grouped_scan(prob: _Chain, samples: int = GROUP_SAMPLES) -> _Scan:
    n = len(prob.bounds)
    dpsi = float(wrap_angle(prob.goal.psi - prob.base.psi))
    rho = np.linspace(0.0, 1.0, int(samples))
    parts = []
    best = math.inf
    # Branches in order of |Phi|: sum theta_i**2 >= Phi**2 / N (Cauchy-Schwarz) bounds a branch's
    # cost from below, so once a feasible sample is cheaper the remaining branches (loops, mostly)
    # cannot hold the optimum and are not scanned.
    for phi in sorted(_branches(dpsi, sum(b.theta_max for b in prob.bounds)), key=abs):
        if phi * phi / n >= best:
            break
        for split in _splits(n):
            s, th, ok = _grouped(prob, split, phi, rho)
            viol, cost, clear = _score(prob, s, th, ok)
            m = rho.size
            parts.append(_Scan(s, th, viol, cost, clear, np.full(m, len(parts)), np.full(m, split),
                               np.full(m, phi), rho))
            feas = viol <= LIMIT_TOL
            if np.any(feas):
                best = min(best, float(np.min(cost[feas])))
    if not parts:
        empty, none = np.zeros((0, n)), np.zeros(0)
        return _Scan(empty, empty, none, none, none, none.astype(int), none.astype(int), none, none)
    return _Scan(*(np.concatenate(x) for x in zip(*parts)))


def _polish(prob: _Chain, scan: _Scan, j: int) -> _Cand:
    """The least-violating (then cheapest) chord share near grouped sample ``j``: ``POLISH_LEVELS``
    dense rescans, each of the bracket around the best of the one before (vectorised; the
    bracket shrinks 64-fold per level). A feasible set narrower than the grid step is found this
    way, though not one of measure zero (modules exactly at a limit: :func:`_snap`)."""
    split, phi = int(scan.split[j]), float(scan.phi[j])
    best = _cand(scan, j)
    r, step = float(scan.rho[j]), 1.0 / (GROUP_SAMPLES - 1)
    for _ in range(POLISH_LEVELS):
        rho = np.linspace(max(0.0, r - step), min(1.0, r + step), 129)
        s, th, ok = _grouped(prob, split, phi, rho)
        viol, cost, clear = _score(prob, s, th, ok)
        feas = viol <= LIMIT_TOL
        k = int(np.argmin(np.where(feas, cost, np.inf))) if np.any(feas) else int(np.argmin(viol))
        got = _Cand(s[k], th[k], float(viol[k]), float(cost[k]), float(clear[k]))
        if got.key() < best.key():
            best = got
        if best.feasible:
            break
        r, step = float(rho[k]), float(rho[1] - rho[0])
    return best


def _cand(scan: _Scan, j: int) -> _Cand:
    return _Cand(scan.s[j].copy(), scan.th[j].copy(), float(scan.violation[j]), float(scan.cost[j]),
                 float(scan.clearance[j]))


# --------------------------------------------------------------------------------------------
# 2. The local search: prefix moved, last two modules in closed form


class _Tail(NamedTuple):
    cand: _Cand
    phi: float     # total bending of the last two modules (rad)
    rho: float     # their chord share
    step: float    # grid step of rho around it


def _prefix_tips(base: Pose, s: np.ndarray, th: np.ndarray):
    """Tip poses ``(u, v, psi)`` (arrays (T,)) of T prefixes ``s``, ``th`` (T, n) from ``base``."""
    t_count = s.shape[0]
    u, v, psi = np.full(t_count, base.u), np.full(t_count, base.v), np.full(t_count, base.psi)
    for j in range(s.shape[1]):
        x, y = s[:, j] * sinc(th[:, j]), s[:, j] * np.sin(0.5 * th[:, j]) * sinc(0.5 * th[:, j])
        c, sn = np.cos(psi), np.sin(psi)
        u, v, psi = u + c * x - sn * y, v + sn * x + c * y, psi + th[:, j]
    return u, v, psi


def _tails(prob: _Chain, s_p: np.ndarray, th_p: np.ndarray, rho: np.ndarray,
           phi_only: float | None = None, per_trial: bool = False) -> list[_Tail]:
    """The best exact completion, by the last two modules, of the T prefixes ``s_p``, ``th_p``
    (T, N - 2), all evaluated in one vectorised pass (the search's trial points).

    Returns the best trial's completion (a list of one), or with ``per_trial`` each trial's best,
    best first; empty if no trial has one."""
    b1, b2 = prob.bounds[-2:]
    u, v, psi = _prefix_tips(prob.base, s_p, th_p)
    du, dv = prob.goal.u - u, prob.goal.v - v
    c, sn = np.cos(psi), np.sin(psi)
    lx, ly = c * du + sn * dv, -sn * du + c * dv
    dist, beta = np.hypot(lx, ly), np.arctan2(ly, lx)
    dpsi = wrap_angle(prob.goal.psi - psi)
    if phi_only is not None:
        phi = np.full((s_p.shape[0], 1), float(phi_only))
    else:
        total = b1.theta_max + b2.theta_max
        k_lo = math.ceil((-total - float(np.max(dpsi))) / (2.0 * math.pi))
        k_hi = math.floor((total - float(np.min(dpsi))) / (2.0 * math.pi))
        if k_hi < k_lo:
            return []
        phi = dpsi[:, None] + 2.0 * math.pi * np.arange(k_lo, k_hi + 1)[None, :]      # (T, K)
    # (T, K, m): trial, branch of the total bending, chord share.
    s1, s2, th1, th2, ok = biarc(dist[:, None, None], beta[:, None, None], phi[:, :, None], rho)
    ok = ok & (np.abs(phi) <= b1.theta_max + b2.theta_max + LIMIT_TOL)[:, :, None] & (dist > MIN_CHORD)[:, None, None]
    # The prefix is inside its limits (projected by the caller): only the last two can violate theirs.
    viol = np.where(ok, np.maximum(limit_violation(s1, th1, *b1), limit_violation(s2, th2, *b2)), np.inf)
    clear = np.full(viol.shape, np.inf)
    if prob.obstacles:
        # A prefix body is the same for all its samples: check it once, then only the last two modules.
        pre, _ = _clearance(prob.obstacles, prob.base.u, prob.base.v, prob.base.psi, s_p, th_p)
        check = viol <= LIMIT_TOL
        if np.any(check):
            tr = np.broadcast_to(np.arange(s_p.shape[0])[:, None, None], viol.shape)[check]
            tl, _ = _clearance(prob.obstacles, u[tr], v[tr], psi[tr], np.stack([s1[check], s2[check]], axis=1),
                               np.stack([th1[check], th2[check]], axis=1))
            clear[check] = np.minimum(tl, pre[tr])
        viol = np.where(check, np.maximum(viol, prob.clearance - clear), viol)
    # The cost from each prefix's sums (module docstring), so a sample costs O(1).
    n = s_p.shape[1] + 2
    sp_sum = np.sum(s_p, axis=1)[:, None, None]
    sp_sq = np.sum(s_p * s_p, axis=1)[:, None, None]
    thp_sq = np.sum(th_p * th_p, axis=1)[:, None, None]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        length = sp_sum + s1 + s2
        cv2 = np.maximum(n * (sp_sq + s1 * s1 + s2 * s2) / (length * length) - 1.0, 0.0)
        cost = np.where(ok, thp_sq + th1 * th1 + th2 * th2 + prob.balance * cv2, np.inf)
    # Per trial the best sample (least cost if any is feasible, else least violation), then the best trial.
    t_count = viol.shape[0]
    viol, cost = viol.reshape(t_count, -1), cost.reshape(t_count, -1)
    feas = viol <= LIMIT_TOL
    has = np.any(feas, axis=1)
    j = np.where(has, np.argmin(np.where(feas, cost, np.inf), axis=1), np.argmin(viol, axis=1))
    rows = np.arange(t_count)
    v_t, c_t = np.where(has, 0.0, viol[rows, j]), cost[rows, j]
    order = np.lexsort((c_t, v_t))
    order = order[np.isfinite(v_t[order])]
    if order.size == 0:
        return []
    step = float(rho[1] - rho[0]) if rho.size > 1 else 0.0
    out = []
    for ti in (order if per_trial else order[:1]).tolist():
        ki, ri = np.unravel_index(int(j[ti]), s1.shape[1:])
        cand = _Cand(np.concatenate([s_p[ti], [s1[ti, ki, ri], s2[ti, ki, ri]]]),
                     np.concatenate([th_p[ti], [th1[ti, ki, ri], th2[ti, ki, ri]]]),
                     float(viol[ti, j[ti]]), float(cost[ti, j[ti]]), float(clear.reshape(t_count, -1)[ti, j[ti]]))
        out.append(_Tail(cand, float(phi[ti, ki]), float(rho[ri]), step))
    return out


def _theta_range(b: Bounds, s: np.ndarray):
    """Central angles ``(lo, hi)`` (rad) a module allows at lengths ``s`` inside ``[s_lo, s_hi]``."""
    lo, hi = np.full(s.shape, -b.theta_max), np.full(s.shape, b.theta_max)
    if b.offset is not None:
        # Both tendon lengths in [s_lo, s_hi] (doc/design.md §2); never empty for s in range.
        lo = np.maximum(lo, np.maximum((s - b.s_hi) / b.offset, 2.0 * (b.s_lo - s) / b.offset))
        hi = np.minimum(hi, np.minimum((s - b.s_lo) / b.offset, 2.0 * (b.s_hi - s) / b.offset))
    return lo, hi


def _project(bounds: Sequence[Bounds], s: np.ndarray, th: np.ndarray):
    """Prefixes (T, n) moved inside the limits: length clipped, then the angle to its range there."""
    s_out, th_out = np.empty_like(s), np.empty_like(th)
    for j, b in enumerate(bounds):
        sj = np.clip(s[:, j], max(b.s_lo, 1e-6), b.s_hi)
        lo, hi = _theta_range(b, sj)
        s_out[:, j], th_out[:, j] = sj, np.clip(th[:, j], lo, hi)
    return s_out, th_out


def _halton(count: int, dims: int) -> np.ndarray:
    """The first ``count`` points of the Halton sequence in [0, 1)^dims (deterministic, well spread)."""
    primes = []
    k = 2
    while len(primes) < dims:
        if all(k % p for p in primes):
            primes.append(k)
        k += 1
    out = np.zeros((count, dims))
    for d, p in enumerate(primes):
        i = np.arange(1, count + 1)
        f = 1.0
        while np.any(i > 0):
            f /= p
            out[:, d] += f * (i % p)
            i //= p
    return out


def _sampled_prefixes(bounds: Sequence[Bounds], scale_s: np.ndarray, count: int):
    """``count`` prefixes spread over the limits: lengths uniform in range, angles uniform in the
    range the tendons allow at that length (a relaxed maximum length samples up to ``scale_s``)."""
    h = _halton(count, 2 * len(bounds))
    s, th = np.empty((count, len(bounds))), np.empty((count, len(bounds)))
    for j, b in enumerate(bounds):
        hi_s = b.s_hi if math.isfinite(b.s_hi) else b.s_lo + scale_s[j]
        s[:, j] = max(b.s_lo, 1e-6) + h[:, j] * (hi_s - max(b.s_lo, 1e-6))
        lo, hi = _theta_range(b, s[:, j])
        th[:, j] = lo + h[:, len(bounds) + j] * (hi - lo)
    return s, th


def _search(prob: _Chain, start: _Cand, scale: np.ndarray) -> tuple[_Cand, _Tail | None]:
    """Compass search over the first N - 2 modules' shapes from ``start`` (module docstring, step 2).

    Each sweep evaluates all 2 x 2(N - 2) trial points (one coordinate up or down by its step) in
    one vectorised pass and moves to the best if it improves; the steps shrink when none does."""
    npre = len(prob.bounds) - 2
    pre_bounds = prob.bounds[:npre]
    rho = np.linspace(0.0, 1.0, TAIL_SAMPLES)
    s, th = _project(pre_bounds, start.s[None, :npre], start.th[None, :npre])
    tail = next(iter(_tails(prob, s, th, rho)), None)
    if start.feasible and (tail is None or not tail.cand.key() < start.key()):
        best, tail = start, None
    elif tail is not None:
        # An infeasible start is only a seed: the search descends from its projected prefix.
        best = tail.cand
    else:
        return start, None
    x = np.concatenate([s[0], th[0]])
    moves = np.concatenate([np.diag(scale), -np.diag(scale)]) * 0.25     # (2 dim, dim)
    for _ in range(SEARCH_LEVELS):
        for _sweep in range(3):
            trial = x[None, :] + moves
            ts, tt = _project(pre_bounds, trial[:, :npre], trial[:, npre:])
            got = next(iter(_tails(prob, ts, tt, rho)), None)
            if got is None or not got.cand.key() < best.key():
                break
            best, tail = got.cand, got
            x = np.concatenate([got.cand.s[:npre], got.cand.th[:npre]])
        moves = moves / 3.0
    return best, tail


def _zoom(prob: _Chain, best: _Cand, tail: _Tail) -> _Cand:
    """Two dense rescans of the last two modules' chord share around ``tail`` (never worse)."""
    npre = len(prob.bounds) - 2
    s_p, th_p = best.s[None, :npre], best.th[None, :npre]
    for _ in range(2):
        lo, hi = max(0.0, tail.rho - tail.step), min(1.0, tail.rho + tail.step)
        got = next(iter(_tails(prob, s_p, th_p, np.linspace(lo, hi, 129), phi_only=tail.phi)), None)
        if got is None or not got.cand.key() < best.key():
            break
        best, tail = got.cand, got
    return best


# --------------------------------------------------------------------------------------------
# 3. The snap onto active limits (feasible sets of measure zero in the samplers)


def _limit_rows(bounds: Sequence[Bounds]):
    """The limits as linear inequalities ``A x <= b`` on ``x = (s_1..s_N, theta_1..theta_N)``, and
    the module of each row.

    Rows in px for the lengths (module and both tendons, doc/design.md §2) and in rad for the
    bending, as :func:`~origami_arm_vs.model.limits.limit_violation`; infinite (relaxed) ends are
    left out."""
    n = len(bounds)
    rows, rhs, module = [], [], []

    def add(j, cs, ct, b):
        if math.isfinite(b):
            r = np.zeros(2 * n)
            r[j], r[n + j] = cs, ct
            rows.append(r)
            rhs.append(b)
            module.append(j)

    for j, b in enumerate(bounds):
        # A relaxed minimum of 0 still keeps the module a (short) arc, as _project does.
        add(j, -1.0, 0.0, -max(b.s_lo, 1e-6))
        add(j, 1.0, 0.0, b.s_hi)
        add(j, 0.0, 1.0, b.theta_max)
        add(j, 0.0, -1.0, b.theta_max)
        if b.offset is not None:
            d = b.offset
            add(j, -1.0, d, -b.s_lo)            # l1 = s - theta d >= s_lo
            add(j, 1.0, -d, b.s_hi)             # l1 <= s_hi
            add(j, -1.0, -0.5 * d, -b.s_lo)     # l23 = s + theta d / 2 >= s_lo
            add(j, 1.0, 0.5 * d, b.s_hi)        # l23 <= s_hi
    return np.array(rows), np.array(rhs), np.array(module)


def _goal_residual(prob: _Chain, x: np.ndarray, length: float) -> np.ndarray:
    """Tip minus goal of the chains ``x`` (T, 2N): (T, 3) in px, the heading scaled by ``length`` (px)."""
    n = x.shape[1] // 2
    u, v, psi = _prefix_tips(prob.base, x[:, :n], x[:, n:])
    g = prob.goal
    return np.stack([u - g.u, v - g.v, length * wrap_angle(psi - g.psi)], axis=1)


def _newton(prob: _Chain, x: np.ndarray, null: np.ndarray, w: np.ndarray, length: float) -> np.ndarray | None:
    """Gauss-Newton on the goal equations, moving ``x`` (2N,) only along the columns of ``null``
    (scaled coordinates ``x / w``); None unless the tip reaches the goal to rounding.

    The step is the least-norm one (a face of dimension > 3 keeps the point nearest ``x``) or the
    least-squares one (a face of dimension < 3 is consistent only at the goal's exact solution)."""
    k = null.shape[1]
    r = _goal_residual(prob, x[None, :], length)[0]
    # Until the residual stops falling (rounding), not just below SNAP_TOL: the result is exact.
    for _ in range(SNAP_NEWTON if k else 0):
        # Central differences along the face: 2k chains in one call (k <= 2N, cheap and exact enough
        # for Newton, whose accuracy is that of the residual, not of the Jacobian).
        h = 1e-6
        xs = x[None, :] + h * np.concatenate([null.T, -null.T]) * w[None, :]
        rr = _goal_residual(prob, xs, length)
        jac = ((rr[:k] - rr[k:]) / (2.0 * h)).T                              # (3, k)
        dz = np.linalg.lstsq(jac, -r, rcond=None)[0]
        # Halve a step that does not reduce the residual (far from a solution, or none on this face).
        for _half in range(4):
            x_new = x + (null @ dz) * w
            r_new = _goal_residual(prob, x_new[None, :], length)[0]
            if np.max(np.abs(r_new)) < np.max(np.abs(r)):
                break
            dz = 0.5 * dz
        else:
            break
        x, r = x_new, r_new
    return x if np.max(np.abs(r)) <= SNAP_TOL else None


def _most_violated(excess: np.ndarray, module: np.ndarray) -> np.ndarray:
    """Mask of each module's most violated limit row (``excess`` > LIMIT_TOL, px or rad as
    :func:`_limit_rows`; ``module``: each row's module).

    One row per module and round, not all violated ones: a module slightly past both its tendon
    and its bending limit usually belongs on one of them, and making both active would pin it to
    their corner (then the goal is often not reachable on what is left free)."""
    out = np.zeros(excess.shape, dtype=bool)
    for j in np.unique(module):
        idx = np.flatnonzero(module == j)
        k = idx[int(np.argmax(excess[idx]))]
        out[k] = excess[k] > LIMIT_TOL
    return out


def _snap(prob: _Chain, cand: _Cand) -> _Cand | None:
    """A feasible exact solution near the infeasible exact solution ``cand``, or None.

    The limits are linear in ``(s, theta)``, so the feasible shapes of the chain are a polytope; a
    goal whose solutions lie only on its boundary (a module exactly at s_min, hence straight when
    its tendons are modelled) is missed by every grid. The limits ``cand`` violates are made
    active (equalities), ``cand`` is projected onto them and Gauss-Newton restores the goal along
    them; limits the result violates join the active set, for up to ``SNAP_ROUNDS`` rounds.
    Returns only a solution with the tip on the goal to rounding and every limit (and the
    clearance) held."""
    a_all, b_all, module = _limit_rows(prob.bounds)
    n = len(prob.bounds)
    x = np.concatenate([cand.s, cand.th])
    length = float(np.mean(cand.s))
    # Scaled coordinates (lengths by the mean length): the least-norm steps weigh px and rad alike.
    w = np.concatenate([np.full(n, length), np.ones(n)])
    active = _most_violated(a_all @ x - b_all, module)
    if not np.any(active):
        return None     # only the clearance is violated: no limit to snap onto
    for _ in range(SNAP_ROUNDS * n):
        a = a_all[active] * w[None, :]
        # Onto the active faces (least change in scaled coordinates), then the free directions.
        y = x / w - np.linalg.lstsq(a, a @ (x / w) - b_all[active], rcond=None)[0]
        _, sv, vt = np.linalg.svd(a)
        rank = int(np.sum(sv > 1e-10 * sv[0])) if sv.size else 0
        x = _newton(prob, y * w, vt[rank:].T, w, length)
        if x is None:
            return None
        over = _most_violated(np.where(active, -np.inf, a_all @ x - b_all), module)
        if not np.any(over):
            break
        active |= over
    else:
        return None
    s, th = x[None, :n], x[None, n:]
    viol, cost, clear = _score(prob, s, th, np.ones(1, dtype=bool))
    got = _Cand(x[:n].copy(), x[n:].copy(), float(viol[0]), float(cost[0]), float(clear[0]))
    return got if got.feasible else None


# --------------------------------------------------------------------------------------------
# The solve


def _solve(prob: _Chain, ranges: Sequence[Bounds] | None = None) -> tuple[_Cand | None, _Scan]:
    """The best feasible candidate (or None) and the grouped scan it started from.

    ``ranges``: the limits whose length ranges set the search's steps (default ``prob.bounds``;
    the relaxed re-solves of a refusal pass the real limits, as a relaxed range may be 0 to inf)."""
    scan = _grouped_scan(prob)
    n = len(prob.bounds)
    feas = scan.violation <= LIMIT_TOL
    if n == 2:
        # Nothing to move: the grouped scan is the 2-module scan.
        if not np.any(feas):
            return None, scan
        return _cand(scan, int(np.argmin(np.where(feas, scan.cost, np.inf)))), scan
    # Step scale per coordinate: the module's length range and its bending limit.
    pre = prob.bounds[:n - 2]
    real = (ranges if ranges is not None else prob.bounds)[:n - 2]
    scale = np.array([b.s_hi - b.s_lo for b in real] + [b.theta_max for b in pre])
    if np.any(feas):
        starts = [_cand(scan, int(np.argmin(np.where(feas, scan.cost, np.inf))))]
    else:
        # No two-circle shape fits: start from the least-violating ones and from the best of
        # prefixes spread over the limits (all completed by the last two modules in one pass).
        starts = [_polish(prob, scan, j) for j in _least_violating(scan, RESCUE_STARTS // 2)]
        s, th = _sampled_prefixes(pre, scale[:n - 2], RESCUE_SAMPLES)
        tails = _tails(prob, s, th, np.linspace(0.0, 1.0, TAIL_SAMPLES), per_trial=True)
        starts += [tl.cand for tl in tails[:RESCUE_STARTS - len(starts)]]
        if not starts:
            return None, scan
    found, missed = [], []
    for start in starts:
        best, tail = _search(prob, start, scale)
        if tail is not None:
            best = _zoom(prob, best, tail)
        (found if best.feasible else missed).append(best)
    if not found:
        # A feasible set of measure zero (modules exactly at a limit) is missed by every sampler:
        # snap the least-violating results onto the limits they cross, then search from there.
        for miss in sorted(missed, key=_Cand.key):
            snapped = _snap(prob, miss)
            if snapped is not None:
                best, tail = _search(prob, snapped, scale)
                found.append(_zoom(prob, best, tail) if tail is not None else best)
                break
    return (min(found, key=_Cand.key) if found else None), scan


def _least_violating(scan: _Scan, k: int) -> list[int]:
    """Indices of the ``k`` smallest local minima of the violation along the scan's rows."""
    v = scan.violation
    same_left = np.concatenate([[False], scan.row[1:] == scan.row[:-1]])
    same_right = np.concatenate([scan.row[:-1] == scan.row[1:], [False]])
    left = np.where(same_left, np.concatenate([[np.inf], v[:-1]]), np.inf)
    right = np.where(same_right, np.concatenate([v[1:], [np.inf]]), np.inf)
    idx = np.flatnonzero(np.isfinite(v) & (v <= left) & (v <= right))
    return [int(j) for j in idx[np.argsort(v[idx], kind="stable")][:k]]


def _solution(base: Pose, cand: _Cand) -> IKSolution:
    shapes = tuple((float(s), float(t) / float(s)) for s, t in zip(cand.s, cand.th))
    return IKSolution(shapes=shapes, arcs=chain(base, shapes), cost=float(cand.cost), clearance=float(cand.clearance))


def _check_inputs(limits, obstacles, clearance_px, balance_weight):
    try:
        lims = tuple(limits)
    except TypeError:
        raise ConfigurationError(f"limits must be a sequence of ModuleLimits, got {limits!r}") from None
    if len(lims) < 2 or not all(isinstance(x, ModuleLimits) for x in lims):
        raise ConfigurationError(
            f"the chain IK needs at least 2 modules: limits must be >= 2 ModuleLimits, got {len(lims)} "
            f"item(s) of type {[type(x).__name__ for x in lims]}")
    obs = checked_obstacles(obstacles, clearance_px)
    if not (isinstance(balance_weight, numbers.Real) and math.isfinite(balance_weight) and balance_weight >= 0):
        raise ConfigurationError(f"balance_weight must be >= 0, got {balance_weight!r}")
    return lims, obs


def solve_ik_chain(base: Pose, goal: Pose, limits: Sequence[ModuleLimits], obstacles: Sequence = (),
                   clearance_px: float = 0.0, balance_weight: float = 0.1,
                   shrunk_px: Sequence[float] | None = None) -> IKResult:
    """Shapes ``((s1, kappa1), ..., (sN, kappaN))`` (px, 1/px) whose tip reaches ``goal`` from ``base``.

    One :class:`ModuleLimits` per module, N = ``len(limits)`` >= 2; N = 2 is
    :func:`~origami_arm_vs.model.ik.solve_ik` (the closed form) with the same arguments. For N >= 3
    it returns the feasible shape of least ``sum theta_i**2 + balance_weight * CV**2`` it finds
    (module docstring: the method and why this cost); ``obstacles`` and ``clearance_px`` (px) as
    for :func:`~origami_arm_vs.model.ik.solve_ik`, and with ``shrunk_px`` (each module's shrunk
    length, px) the growth sweep keeps the clearance too. ``IKResult.feasible`` holds up to
    ``FEASIBLE_KEPT`` feasible grouped-scan samples and then ``best``.

    Raises :class:`UnreachableGoalError` (``reason`` in ``invalid_goal``, ``too_far``,
    ``too_close``, ``bending_limit``, ``blocked_by_obstacle``) and :class:`ConfigurationError` for
    unusable limits or parameters.
    """
    base = _check_pose("base", base)
    goal = _check_pose("goal", goal)
    lims, obs = _check_inputs(limits, obstacles, clearance_px, balance_weight)
    if len(lims) == 2:
        return solve_ik(base, goal, lims, obstacles=obs, clearance_px=clearance_px,
                        balance_weight=balance_weight, shrunk_px=shrunk_px)
    if shrunk_px is not None and len(shrunk_px) != len(lims):
        raise ConfigurationError(f"shrunk_px needs one length per module ({len(lims)}), got {len(shrunk_px)}")
    prob = _Chain(base, goal, tuple(Bounds.of(lim) for lim in lims), obs, float(clearance_px),
                  float(balance_weight))
    _reject_obvious(prob, lims)
    best, scan = _solve(prob)
    if best is None:
        raise _classify(prob, lims)
    feas = np.flatnonzero(scan.violation <= LIMIT_TOL)
    kept = feas[np.unique(np.linspace(0, feas.size - 1, min(feas.size, FEASIBLE_KEPT)).astype(int))] \
        if feas.size else feas
    feasible = [_solution(base, _cand(scan, int(j))) for j in kept]
    sol = _solution(base, best)
    if obs and shrunk_px is not None:
        sol = _clear_while_growing(prob, lims, shrunk_px, sol, scan)
    return IKResult(best=sol, feasible=tuple(feasible) + (sol,))


def _clear_while_growing(prob: _Chain, lims, shrunk_px, best: IKSolution, scan: _Scan) -> IKSolution:
    """``best`` if its growth sweep keeps the clearance, else the cheapest grouped sample whose does."""
    shrunk = [float(x) for x in shrunk_px]
    feas = np.flatnonzero(scan.violation <= LIMIT_TOL)
    order = feas[np.argsort(scan.cost[feas], kind="stable")]
    if order.size > SWEEP_CANDIDATES:
        order = order[np.linspace(0, order.size - 1, SWEEP_CANDIDATES).astype(int)]
    least = (-math.inf, -1)
    for sol in [best] + [_solution(prob.base, _cand(scan, int(j))) for j in order]:
        clear, which = sweep_clearance(sol.arcs, lims, shrunk, prob.obstacles)
        if clear >= prob.clearance:
            return replace(sol, clearance=min(sol.clearance, clear))
        if clear > least[0]:
            least = (clear, which)
    g = prob.goal
    raise UnreachableGoalError(
        "blocked_by_obstacle",
        f"goal ({g.u:.1f}, {g.v:.1f}): the final shapes clear the obstacles, but while the arm grows, the "
        f"modules still shrunk ({', '.join(f'{x:.0f}' for x in shrunk[1:])} px) are carried straight at the "
        f"growing module's tip and the best shape tried passes {least[0]:.1f} px from obstacle {least[1]} "
        f"(needs {prob.clearance:.1f} px); move the goal or the obstacle, or reduce clearance_px")


# --------------------------------------------------------------------------------------------
# Why it failed


def _where(prob: _Chain) -> str:
    g, b = prob.goal, prob.base
    dist = math.hypot(g.u - b.u, g.v - b.v)
    return (f"goal ({g.u:.1f}, {g.v:.1f}) is {dist:.1f} px from the base with a heading change of "
            f"{math.degrees(float(wrap_angle(g.psi - b.psi))):.1f} deg")


def _reject_obvious(prob: _Chain, lims) -> None:
    """The refusals that need no search: beyond the straight reach, on the base, too much turn."""
    g, b = prob.goal, prob.base
    dist = math.hypot(g.u - b.u, g.v - b.v)
    reach = sum(lim.s_max for lim in lims)
    n = len(lims)
    if dist > reach + LIMIT_TOL:
        raise UnreachableGoalError(
            "too_far",
            f"goal ({g.u:.1f}, {g.v:.1f}) is {dist:.1f} px from the base but the {n} modules reach at most "
            f"{reach:.1f} px (straight, all extended); click within {reach:.0f} px of the base (or check the "
            "px/mm scale)")
    if dist < MIN_CHORD:
        raise UnreachableGoalError(
            "too_close",
            f"goal ({g.u:.1f}, {g.v:.1f}) coincides with the base: even fully shrunk the {n} modules are "
            f"{sum(lim.s_min for lim in lims):.1f} px long; click farther from the base")
    total = sum(lim.theta_max for lim in lims)
    if not _branches(float(wrap_angle(g.psi - b.psi)), total):
        raise UnreachableGoalError(
            "bending_limit",
            f"{_where(prob)}: turning by {abs(float(wrap_angle(g.psi - b.psi))):.2f} rad needs more than the "
            f"{total:.2f} rad the {n} modules can bend together; choose a goal heading closer to the base "
            f"heading ({math.degrees(b.psi):.1f} deg)")


def _excess(s: np.ndarray, th: np.ndarray, lims, upper: bool) -> float:
    """Worst relative excess above s_max (upper) or below s_min of a module or tendon length."""
    worst = 0.0
    for j, lim in enumerate(lims):
        lengths = [float(s[j])]
        if lim.tendon_offset is not None:
            lengths += [float(s[j] - th[j] * lim.tendon_offset), float(s[j] + 0.5 * th[j] * lim.tendon_offset)]
        for ln in lengths:
            worst = max(worst, (ln - lim.s_max) / lim.s_max if upper else (lim.s_min - ln) / lim.s_min)
    return worst


def _lengths(cand: _Cand) -> str:
    return ", ".join(f"{x:.1f}" for x in cand.s)


def _classify(prob: _Chain, lims) -> UnreachableGoalError:
    where = _where(prob)
    free = prob._replace(obstacles=())
    if prob.obstacles and _solve(free)[0] is not None:
        return UnreachableGoalError(
            "blocked_by_obstacle",
            f"{where}: shapes within the limits exist, but every one found passes closer than the required "
            f"clearance of {prob.clearance:.1f} px to an obstacle; move the goal away from the obstacle, "
            "approach it from another heading, or reduce clearance_px")
    inf = math.inf
    far, _ = _solve(free._replace(bounds=tuple(b._replace(s_hi=inf) for b in prob.bounds)), ranges=prob.bounds)
    close, _ = _solve(free._replace(bounds=tuple(b._replace(s_lo=0.0) for b in prob.bounds)), ranges=prob.bounds)
    up = _excess(far.s, far.th, lims, True) if far is not None else inf
    down = _excess(close.s, close.th, lims, False) if close is not None else inf
    if far is None and close is None:
        # Perhaps one module must be longer than allowed and another shorter: the larger excess decides.
        both, _ = _solve(free._replace(bounds=tuple(b._replace(s_lo=0.0, s_hi=inf) for b in prob.bounds)),
                         ranges=prob.bounds)
        if both is not None:
            up_b, down_b = _excess(both.s, both.th, lims, True), _excess(both.s, both.th, lims, False)
            if up_b >= down_b:
                far, up = both, up_b
            else:
                close, down = both, down_b
    if far is not None and up <= down:
        return UnreachableGoalError(
            "too_far",
            f"{where}: no shape within the bending limits fits the module lengths; the one found with the maximum "
            f"length lifted has modules of {_lengths(far)} px, a module or tendon {100 * up:.0f} % longer than "
            f"the longest allowed ({max(lim.s_max for lim in lims):.1f} px); move the goal closer to the base "
            f"(straight reach {sum(lim.s_max for lim in lims):.1f} px, less when bent) or choose a heading "
            "closer to the base heading")
    if close is not None:
        return UnreachableGoalError(
            "too_close",
            f"{where}: no shape within the bending limits fits the module lengths; the one found with the minimum "
            f"length lowered has modules of {_lengths(close)} px, a module or tendon {100 * down:.0f} % shorter "
            f"than the shortest allowed ({min(lim.s_min for lim in lims):.1f} px); move the goal farther from the "
            f"base (the fully shrunk straight arm reaches {sum(lim.s_min for lim in lims):.1f} px)")
    limit_txt = ", ".join(f"{lim.theta_max:.2f}" for lim in lims)
    return UnreachableGoalError(
        "bending_limit",
        f"{where}: no module lengths reach it within the bending limits (|theta| <= {limit_txt} rad"
        + (", less when a module is short or long: tendon limits" if any(lim.tendon_offset for lim in lims) else "")
        + "); choose a goal heading closer to the direction from the base to the goal, or move the goal")
