"""Tests of the image-space IK (origami_arm_vs.model.ik): exactness, limits, failure reasons, obstacles."""
import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from origami_arm_vs.model.arc import Pose, chain_points, wrap_angle
from origami_arm_vs.errors import ConfigurationError, UnreachableGoalError
from origami_arm_vs.model.ik import IKResult, IKSolution, forward, solve_ik
from origami_arm_vs.model.limits import ModuleLimits
from origami_arm_vs.model.obstacles import CircleObstacle, PolygonObstacle
from origami_arm_vs.model.tendon import TendonGeometry

# The rig in px at 1.4 px/mm, no margin: 80-200 mm -> 112-280 px, tendon offset 40 mm -> 56 px.
RIG = ModuleLimits.from_tendon_geometry(TendonGeometry(40.0, 80.0, 200.0), 1.4, margin=0.0)
RIG2 = (RIG, RIG)
BASE = Pose(100.0, 400.0, 0.0)


def _tip_error(base, shapes, goal):
    tip = forward(base, shapes)
    return math.hypot(tip.u - goal.u, tip.v - goal.v), abs(float(wrap_angle(tip.psi - goal.psi)))


def _thetas(sol):
    return [s * k for s, k in sol.shapes]


def _reason(goal, limits=RIG2, **kw):
    with pytest.raises(UnreachableGoalError) as info:
        solve_ik(BASE, goal, limits, **kw)
    return info.value


# ----------------------------------------------------------------------------------------------
# Exactness on reachable goals


@st.composite
def reachable(draw):
    """A goal made by FK from a random feasible shape (boundaries included) and a random base."""
    shapes = []
    for lim in RIG2:
        s = lim.s_min + draw(st.floats(0.0, 1.0)) * (lim.s_max - lim.s_min)
        lo, hi = lim.theta_range(s)
        theta = lo + draw(st.floats(0.0, 1.0)) * (hi - lo)
        shapes.append((s, theta / s))
    base = Pose(draw(st.floats(-2000, 2000)), draw(st.floats(-2000, 2000)),
                draw(st.floats(-4 * math.pi, 4 * math.pi)))
    return base, shapes


@given(reachable())
def test_ik_of_fk_is_exact_and_within_limits(case):
    base, shapes = case
    goal = forward(base, shapes)
    result = solve_ik(base, goal, RIG2)
    assert isinstance(result, IKResult) and isinstance(result.best, IKSolution)
    pos_err, head_err = _tip_error(base, result.best.shapes, goal)
    assert pos_err < 1e-6
    assert head_err < 1e-9
    assert result.best.clearance == math.inf
    assert result.feasible[-1] is result.best
    for sol in result.feasible:
        for (s, kappa), lim in zip(sol.shapes, RIG2):
            assert lim.contains(s, s * kappa), (s, s * kappa)
    # The refined best is no worse than any scan sample.
    assert result.best.cost <= min(sol.cost for sol in result.feasible) + 1e-12
    # Every sample is an exact solution too (checked on a subset: FK is the slow part).
    for sol in result.feasible[::max(1, len(result.feasible) // 8)]:
        pos_err, head_err = _tip_error(base, sol.shapes, goal)
        assert pos_err < 1e-6 and head_err < 1e-9
        assert sol.arcs[1].tip().position == pytest.approx(goal.position, abs=1e-6)


@given(u=st.floats(-700, 900), v=st.floats(-300, 1100), psi=st.floats(-math.pi, math.pi))
def test_any_goal_solves_exactly_or_raises_a_reason(u, v, psi):
    goal = Pose(u, v, psi)
    try:
        result = solve_ik(BASE, goal, RIG2)
    except UnreachableGoalError as err:
        assert err.reason in ("too_far", "too_close", "bending_limit")
        assert any(ch.isdigit() for ch in str(err))
        return
    pos_err, head_err = _tip_error(BASE, result.best.shapes, goal)
    assert pos_err < 1e-6 and head_err < 1e-9


def test_straight_goal_gives_equal_straight_modules():
    # Heading change 0 makes the textbook 2x2 system singular for every theta1; the balance term
    # picks the equal split of the straight family.
    result = solve_ik(BASE, Pose(500.0, 400.0, 0.0), RIG2)
    (s1, k1), (s2, k2) = result.best.shapes
    assert s1 == pytest.approx(200.0, abs=1e-6) and s2 == pytest.approx(200.0, abs=1e-6)
    assert abs(k1) < 1e-12 and abs(k2) < 1e-12
    assert result.best.cost == pytest.approx(0.0, abs=1e-12)


def test_full_reach_single_solution_is_found():
    # Both modules fully extended and straight: the feasible set is one point between scan samples.
    result = solve_ik(BASE, Pose(100.0 + 560.0, 400.0, 0.0), RIG2, samples=720)
    (s1, _), (s2, _) = result.best.shapes
    assert s1 == pytest.approx(280.0, abs=1e-6) and s2 == pytest.approx(280.0, abs=1e-6)


def test_refinement_beats_the_scan_grid():
    goal = Pose(450.0, 300.0, -1.0)
    coarse = solve_ik(BASE, goal, RIG2, samples=41)
    dense = solve_ik(BASE, goal, RIG2, samples=100_001)
    grid_best = min(sol.cost for sol in coarse.feasible[:-1])
    assert coarse.best.cost < grid_best
    assert coarse.best.cost == pytest.approx(min(sol.cost for sol in dense.feasible), abs=1e-9)


def test_forward_matches_hand_numbers():
    # Quarter circle of radius 100 px: tip at (100, 100) from the base, heading +pi/2.
    tip = forward(Pose(0.0, 0.0, 0.0), [(50.0 * math.pi, 0.01)])
    assert (tip.u, tip.v, tip.psi) == pytest.approx((100.0, 100.0, math.pi / 2), abs=1e-9)
    tip = forward(Pose(10.0, 20.0, math.pi / 2), [(30.0, 0.0), (40.0, 0.0)])
    assert (tip.u, tip.v, tip.psi) == pytest.approx((10.0, 90.0, math.pi / 2), abs=1e-12)


# ----------------------------------------------------------------------------------------------
# Unreachable goals


def test_too_far_beyond_reach():
    err = _reason(Pose(1100.0, 400.0, 0.0))
    assert err.reason == "too_far"
    assert "1000.0 px" in str(err) and "560.0 px" in str(err)


def test_too_far_because_the_bend_shortens_the_reach():
    # 540 px < 560 px straight reach, but turning 1.5 rad on the way needs longer modules.
    err = _reason(Pose(640.0, 400.0, 1.5))
    assert err.reason == "too_far"
    assert "540.0 px" in str(err) and "280.0 px" in str(err)


@pytest.mark.parametrize("goal", [Pose(100.0, 400.0, 0.0), Pose(150.0, 400.0, 0.0), Pose(250.0, 420.0, 0.3)])
def test_too_close(goal):
    err = _reason(goal)
    assert err.reason == "too_close"
    assert "112.0 px" in str(err) or "224.0 px" in str(err)


@pytest.mark.parametrize("shapes, reason, need", [
    # Both modules at +2 rad (the only shape for a 4 rad turn). Module 1 at 275 px has
    # l23 = 275 + 56 = 331 px > 280 (+18 %), module 2 at 220 px has l1 = 220 - 112 = 108 < 112 (-4 %).
    ([(275.0, 2.0 / 275.0), (220.0, 2.0 / 220.0)], "too_far", "331.0 px"),
    # Module 2 at 150 px: l1 = 150 - 112 = 38 px (-66 %) outweighs module 1's l23 = 316 px (+13 %).
    ([(260.0, 2.0 / 260.0), (150.0, 2.0 / 150.0)], "too_close", "38.0 px"),
])
def test_mixed_length_violation_reports_the_larger_one(shapes, reason, need):
    err = _reason(forward(BASE, shapes))
    assert err.reason == reason
    assert need in str(err)


def test_bending_limit_u_turn():
    # 300 px straight ahead but pointing back at the base: needs a loop, no lengths help.
    err = _reason(Pose(400.0, 400.0, math.pi))
    assert err.reason == "bending_limit"
    assert "2.00" in str(err) and "180.0 deg" in str(err)


def test_bending_limit_total_turn():
    stiff = (ModuleLimits(100.0, 300.0, 1.0), ModuleLimits(100.0, 300.0, 1.0))
    err = _reason(Pose(300.0, 600.0, 2.5), limits=stiff)
    assert err.reason == "bending_limit"
    assert "2.50 rad" in str(err) and "2.00 rad" in str(err)


def test_blocked_by_obstacle_covering_the_goal():
    goal = Pose(450.0, 450.0, 0.5)
    solve_ik(BASE, goal, RIG2)  # reachable without the obstacle
    err = _reason(goal, obstacles=[CircleObstacle((450.0, 450.0), 40.0)], clearance_px=2.0)
    assert err.reason == "blocked_by_obstacle"
    assert "2.0 px" in str(err)


@pytest.mark.parametrize("goal", [(400.0, 400.0, 0.0), "goal", None])
def test_invalid_goal_type(goal):
    assert _reason(goal).reason == "invalid_goal"


def test_non_finite_goal_and_base():
    bad = object.__new__(Pose)
    for name, value in (("u", float("nan")), ("v", 1.0), ("psi", 0.0)):
        object.__setattr__(bad, name, value)
    assert _reason(bad).reason == "invalid_goal"
    with pytest.raises(UnreachableGoalError) as info:
        solve_ik(bad, Pose(400.0, 400.0, 0.0), RIG2)
    assert info.value.reason == "invalid_goal"


@pytest.mark.parametrize("limits", [(RIG,), (RIG, RIG, RIG), (), (RIG, "x")])
def test_wrong_number_of_limits_is_a_configuration_error(limits):
    with pytest.raises(ConfigurationError):
        solve_ik(BASE, Pose(400.0, 400.0, 0.0), limits)


# ----------------------------------------------------------------------------------------------
# Obstacles

# Uncoupled limits so the S-curves bend visibly.
LOOSE = (ModuleLimits(112.0, 280.0, 1.5), ModuleLimits(112.0, 280.0, 1.5))
BETA, DIST = 0.35, 420.0
DIR = np.array([math.cos(BETA), math.sin(BETA)])
# Goal offset sideways with the base heading: S-curves (theta1 = -theta2 = 2 BETA) whose
# inflection point (module 1's tip) slides along the base->goal line.
S_GOAL = Pose(BASE.u + DIST * DIR[0], BASE.v + DIST * DIR[1], 0.0)


def _along(sol):
    return float((sol.arcs[1].base.position - BASE.position) @ DIR)


def _side(sol, point):
    """+1 / -1: which side of the body (left/right of the local tangent) ``point`` lies on."""
    pts = chain_points(sol.arcs, 0.05)
    i = int(np.argmin(np.hypot(*(pts - point).T)))
    tangent = pts[min(i + 1, len(pts) - 1)] - pts[max(i - 1, 0)]
    rel = np.asarray(point) - pts[i]
    return int(np.sign(tangent[0] * rel[1] - tangent[1] * rel[0]))


@pytest.mark.parametrize("shape", ["circle", "polygon"])
@pytest.mark.parametrize("frac", [0.53, 0.47])
def test_obstacle_on_the_preferred_shape_is_passed_on_the_cheaper_side(shape, frac):
    free = solve_ik(BASE, S_GOAL, LOOSE)
    centre = BASE.position + frac * DIST * DIR
    radius, clearance = 8.0, 3.0
    if shape == "circle":
        obstacle = CircleObstacle(tuple(centre), radius)
        # Between body samples <= 2 px apart a circle can come closer by at most 1^2 / (2 (r + c)).
        sampling_gap = 1.0 / (2.0 * (radius + clearance))
    else:
        obstacle = PolygonObstacle(tuple(map(tuple, centre + radius * np.array([[1, 0], [0, 1], [-1, 0], [0, -1]]))))
        sampling_gap = 1.0 / (2.0 * clearance)  # a vertex acts as a circle of radius 0
    # Without the obstacle the preferred (balanced) shape goes straight through it.
    assert obstacle.distance(chain_points(free.best.arcs, 0.25)).min() < -1.0
    assert _along(free.best) == pytest.approx(DIST / 2, abs=1e-3)

    result = solve_ik(BASE, S_GOAL, LOOSE, obstacles=[obstacle], clearance_px=clearance)
    pos_err, head_err = _tip_error(BASE, result.best.shapes, S_GOAL)
    assert pos_err < 1e-6 and head_err < 1e-9
    dense = obstacle.distance(chain_points(result.best.arcs, 0.05)).min()
    assert dense >= clearance - sampling_gap
    assert result.best.clearance >= clearance - 1e-9
    assert result.best.clearance == pytest.approx(dense, abs=sampling_gap + 1e-9)

    # Two ways around: inflection before the obstacle (module 2 passes it) or after (module 1).
    before = [sol for sol in result.feasible if _along(sol) < frac * DIST]
    after = [sol for sol in result.feasible if _along(sol) > frac * DIST]
    assert before and after
    assert {_side(before[0], centre), _side(after[0], centre)} == {-1, 1}
    for sol in result.feasible:
        assert sol.clearance >= clearance - 1e-9
    # The nearer way round is cheaper (less length imbalance), and the solver takes it.
    if frac > 0.5:
        assert _along(result.best) < frac * DIST
        assert min(s.cost for s in before) < min(s.cost for s in after)
    else:
        assert _along(result.best) > frac * DIST
        assert min(s.cost for s in after) < min(s.cost for s in before)
    assert result.best.cost <= min(sol.cost for sol in result.feasible) + 1e-12
    assert result.best.cost > free.best.cost
