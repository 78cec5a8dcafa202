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
pad ``clearance_px`` by that if a hard guarantee is needed. Given the modules' shrunk lengths, the
chosen shape's growth sweep (:mod:`origami_arm_vs.model.sweep`: the bodies of the growth, module 2
carried shrunk at module 1's tip) must keep the clearance too (doc/design.md §4).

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
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from origami_arm_vs.model.arc import MAX_ABS_THETA, MIN_CHORD, Arc, Pose, chain, sinc, wrap_angle
from origami_arm_vs.errors import ConfigurationError, UnreachableGoalError
from origami_arm_vs.model.ik_scan import Bounds, Found, Problem, feasible_samples, scan
from origami_arm_vs.model.limits import LIMIT_TOL, ModuleLimits
from origami_arm_vs.model.sweep import sweep_clearance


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


def checked_obstacles(obstacles, clearance_px) -> tuple:
    """``obstacles`` as a tuple, each with a ``distance(points)`` method, and ``clearance_px`` >= 0
    px; raises :class:`ConfigurationError` otherwise (both IKs take them alike)."""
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
    return obs


def solve_ik(base: Pose, goal: Pose, limits: Sequence[ModuleLimits], obstacles: Sequence = (),
             clearance_px: float = 0.0, samples: int = 721, balance_weight: float = 0.1,
             shrunk_px: Sequence[float] | None = None) -> IKResult:
    """Two-module shapes ``((s1, kappa1), (s2, kappa2))`` whose tip reaches ``goal`` from ``base``.

    Among the feasible (inside ``limits``, collision-free) shapes it returns the one of least
    ``theta1**2 + theta2**2 + balance_weight * ((s1 - s2) / (s1 + s2))**2`` (module docstring:
    method and why this cost). ``obstacles`` are objects with a
    ``distance(points) -> signed px`` method (:mod:`origami_arm_vs.model.obstacles`);
    the body keeps ``clearance_px`` from each. ``samples`` is the scan resolution along the
    solution family (the result is refined between samples).

    With ``shrunk_px`` (each module's length when fully shrunk, px) and obstacles, the *growth
    sweep* must keep ``clearance_px`` as well: every body the arm passes through while it grows
    one module at a time, later modules shrunk and carried straight at the tip
    (:mod:`origami_arm_vs.model.sweep`). The cheapest shape whose sweep is clear is returned
    (checked in order of cost, the optimum first, then up to ``SWEEP_CANDIDATES`` samples).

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
            f"item(s) of type {[type(x).__name__ for x in lims]} (N modules: model.ik_chain.solve_ik_chain)")
    obs = checked_obstacles(obstacles, clearance_px)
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
    prob = Problem(base, dist, beta, dpsi, (Bounds.of(lims[0]), Bounds.of(lims[1])), obs,
                    float(clearance_px), float(balance_weight))
    found = scan(prob, grid)
    if found.best is None:
        raise _classify(prob, lims, grid, found, goal)
    rows = feasible_samples(found)
    feasible = _fast_solutions(base, rows[:-1])
    best = _solution(base, rows[-1])
    if obs and shrunk_px is not None:
        best = _clear_while_growing(best, feasible, lims, shrunk_px, prob, goal)
    return IKResult(best=best, feasible=tuple(feasible) + (best,))


#: How many feasible samples (spread over the cost order) are tried when the optimum's growth sweep
#: is blocked; bounds the cost of a refusal to about this many sweeps.
SWEEP_CANDIDATES = 48


def _clear_while_growing(best: IKSolution, feasible: list[IKSolution], lims, shrunk_px, prob: Problem,
                         goal: Pose) -> IKSolution:
    """The cheapest of ``best`` and ``feasible`` whose growth sweep keeps the clearance."""
    shrunk = [float(x) for x in shrunk_px]   # checked by the sweep (one per module, > 0 px)
    order = sorted(feasible, key=lambda sol: sol.cost)
    if len(order) > SWEEP_CANDIDATES:
        order = [order[int(k)] for k in np.linspace(0, len(order) - 1, SWEEP_CANDIDATES)]
    least = (-math.inf, -1)
    for sol in [best] + order:
        clear, which = sweep_clearance(sol.arcs, lims, shrunk, prob.obstacles)
        if clear >= prob.clearance:
            return replace(sol, clearance=min(sol.clearance, clear))
        if clear > least[0]:
            least = (clear, which)
    raise UnreachableGoalError(
        "blocked_by_obstacle",
        f"goal ({goal.u:.1f}, {goal.v:.1f}): the final shapes clear the obstacles, but while the arm grows "
        f"module 2, still shrunk ({shrunk[1]:.0f} px), is carried straight at module 1's tip and the best "
        f"shape tried passes {least[0]:.1f} px from obstacle {least[1]} (needs {prob.clearance:.1f} px); "
        "move the goal or the obstacle, or reduce clearance_px")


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


def _classify(prob: Problem, lims, grid, found: Found, goal: Pose) -> UnreachableGoalError:
    where = (f"goal ({goal.u:.1f}, {goal.v:.1f}) is {prob.dist:.1f} px from the base with a heading "
             f"change of {math.degrees(prob.dpsi):.1f} deg")
    if prob.obstacles:
        free = scan(prob._replace(obstacles=()), grid, refine=False)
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
    far = scan(prob._replace(obstacles=(), bounds=(b1._replace(s_hi=inf), b2._replace(s_hi=inf))),
                 grid, refine=False)
    close = scan(prob._replace(obstacles=(), bounds=(b1._replace(s_lo=0.0), b2._replace(s_lo=0.0))),
                   grid, refine=False)
    far_rows, close_rows = feasible_samples(far), feasible_samples(close)
    if far.best is None and close.best is None:
        both = scan(prob._replace(obstacles=(), bounds=(b1._replace(s_lo=0.0, s_hi=inf),
                                                          b2._replace(s_lo=0.0, s_hi=inf))),
                      grid, refine=False)
        if both.best is not None:
            rows = feasible_samples(both)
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
    bend = feasible_samples(scan(prob._replace(obstacles=(), bounds=free_bend), grid, refine=False))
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
