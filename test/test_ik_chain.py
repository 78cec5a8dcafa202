"""Tests of the N-module IK (origami_arm_vs.model.ik_chain): round trips for N = 2..5, the natural
choice, failure reasons, obstacles and the growth sweep."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from origami_arm_vs.errors import ConfigurationError, UnreachableGoalError
from origami_arm_vs.evaluation.ik_bench import bench_ik, table
from origami_arm_vs.model import ik_chain
from origami_arm_vs.model.arc import Pose, chain, chain_points, wrap_angle
from origami_arm_vs.model.ik import forward, solve_ik
from origami_arm_vs.model.ik_chain import solve_ik_chain
from origami_arm_vs.model.ik_scan import Bounds
from origami_arm_vs.model.limits import ModuleLimits
from origami_arm_vs.model.obstacles import CircleObstacle
from origami_arm_vs.model.sweep import growth_bodies, sweep_clearance
from origami_arm_vs.model.tendon import TendonGeometry

GEOM = TendonGeometry(40.0, 80.0, 200.0)
# The rig in px at 1.4 px/mm, no margin: 80-200 mm -> 112-280 px, tendon offset 40 mm -> 56 px.
RIG = ModuleLimits.from_tendon_geometry(GEOM, 1.4, margin=0.0)
BASE = Pose(100.0, 400.0, 0.0)
MODULES = [2, 3, 4, 5]
# The acceptance tolerance of issue 16 (the method itself is exact to rounding, checked below too).
TIP_PX, TIP_DEG = 0.5, 0.2


def _tip_error(base, shapes, goal):
    tip = forward(base, shapes)
    return math.hypot(tip.u - goal.u, tip.v - goal.v), math.degrees(abs(float(wrap_angle(tip.psi - goal.psi))))


def _reason(goal, limits, **kw):
    with pytest.raises(UnreachableGoalError) as info:
        solve_ik_chain(BASE, goal, limits, **kw)
    return info.value


def _natural_cost(shapes, balance=0.1):
    s = np.array([x for x, _ in shapes])
    th = np.array([x * k for x, k in shapes])
    return float(np.sum(th ** 2) + balance * (len(s) * np.sum(s ** 2) / np.sum(s) ** 2 - 1.0))


def _assert_solution(result, base, goal, limits):
    sol = result.best
    assert len(sol.shapes) == len(limits) == len(sol.arcs)
    pos, deg = _tip_error(base, sol.shapes, goal)
    assert pos < TIP_PX and deg < TIP_DEG
    assert pos < 1e-6 and deg < 1e-7          # exact by construction (module docstring)
    for (s, kappa), lim in zip(sol.shapes, limits):
        assert lim.contains(s, s * kappa), (s, s * kappa, lim)
    # The arcs are the chain of the shapes from the base.
    for a, b in zip(sol.arcs, chain(base, sol.shapes)):
        assert (a.s, a.kappa, a.base.u, a.base.v) == pytest.approx((b.s, b.kappa, b.base.u, b.base.v))
    assert sol.cost == pytest.approx(_natural_cost(sol.shapes), abs=1e-9)
    assert result.feasible[-1] is sol


# ----------------------------------------------------------------------------------------------
# Round trips from random feasible shapes


@st.composite
def feasible_chain(draw, n, mixed=False):
    """A base pose, per-module limits and a random shape inside them (boundaries included)."""
    if mixed:
        # Modules at different image scales and margins, as under perspective (planner.py).
        limits = [ModuleLimits.from_tendon_geometry(GEOM, draw(st.floats(0.9, 1.8)), draw(st.floats(0.0, 0.15)))
                  for _ in range(n)]
    else:
        limits = [RIG] * n
    shapes = []
    for lim in limits:
        s = lim.s_min + draw(st.floats(0.0, 1.0)) * (lim.s_max - lim.s_min)
        lo, hi = lim.theta_range(s)
        shapes.append((s, (lo + draw(st.floats(0.0, 1.0)) * (hi - lo)) / s))
    base = Pose(draw(st.floats(-2000, 2000)), draw(st.floats(-2000, 2000)), draw(st.floats(-4 * math.pi, 4 * math.pi)))
    return base, limits, shapes


@pytest.mark.parametrize("n", MODULES)
@settings(max_examples=60)
@given(data=st.data())
def test_round_trip_from_a_random_feasible_shape(n, data):
    base, limits, shapes = data.draw(feasible_chain(n))
    goal = forward(base, shapes)
    result = solve_ik_chain(base, goal, limits)
    _assert_solution(result, base, goal, limits)


@pytest.mark.parametrize("n", [3, 5])
@settings(max_examples=40)
@given(data=st.data())
def test_round_trip_with_different_limits_per_module(n, data):
    base, limits, shapes = data.draw(feasible_chain(n, mixed=True))
    goal = forward(base, shapes)
    _assert_solution(solve_ik_chain(base, goal, limits), base, goal, limits)


def test_a_chain_with_modules_at_their_minimum_length_round_trips():
    # Found by hypothesis (test_round_trip_with_different_limits_per_module, n=3, in another test
    # order): modules 1 and 3 exactly at s_min, so straight (tendons), module 2 on its tendon limit
    # l23 = s_min. Its only solutions are on the limits, which no grid sample hits: the snap does.
    lim = ModuleLimits(s_min=80.0, s_max=200.0, theta_max=2.0, tendon_offset=40.0)
    base, shapes = Pose(0.0, 0.0, 0.0), [(80.0, 0.0), (110.0, -0.013636363636363636), (80.0, 0.0)]
    goal = forward(base, shapes)
    _assert_solution(solve_ik_chain(base, goal, [lim] * 3), base, goal, [lim] * 3)


def test_mixed_limits_with_modules_on_tendon_and_length_limits_round_trip():
    # Found by hypothesis (explore run of test_round_trip_with_different_limits_per_module, n=3):
    # module 1 on l23 = s_max, module 2 on l1 = s_min just below theta_max, module 3 at s_min. The
    # search ends past both of module 2's limits; snapping onto both (their corner) left no solution.
    limits = [ModuleLimits(100.0, 250.0, 2.0, 50.0), ModuleLimits(100.0, 250.0, 2.0, 50.0),
              ModuleLimits(80.0, 200.0, 2.0, 40.0)]
    base, shapes = Pose(0.0, 0.0, 0.0), [(203.125, 0.009230769230769232), (199.90234375, 0.009995114802149487),
                                         (80.0, 0.0)]
    goal = forward(base, shapes)
    _assert_solution(solve_ik_chain(base, goal, limits), base, goal, limits)


@pytest.mark.xfail(strict=True, raises=UnreachableGoalError, reason=(
    "known IK gap (explore run, n=4): a straight goal at exactly the fully shrunk reach with one module "
    "1.35e-8 px above its s_min; the snap reaches the goal to 1e-7 px only on faces that violate a limit "
    "by > LIMIT_TOL (1e-9), and refuses"))
def test_a_straight_goal_at_the_shrunk_reach_with_mixed_limits_round_trips():
    limits = [ModuleLimits(90.0, 225.0, 2.0, 45.0), ModuleLimits(80.0, 200.0, 2.0, 40.0),
              ModuleLimits(80.0, 200.0, 2.0, 40.0), ModuleLimits(120.0, 300.0, 2.0, 60.0)]
    base, shapes = Pose(0.0, 0.0, 0.0), [(90.0000000135, -6.666666340055885e-12), (80.0, 0.0), (80.0, 0.0),
                                         (120.0, 0.0)]
    goal = forward(base, shapes)
    _assert_solution(solve_ik_chain(base, goal, limits), base, goal, limits)


def _at_bound(n, bound):
    """Every other module of the rig exactly at ``bound`` (hence straight), the others on a tendon
    limit at a quarter (s_min) or three quarters (s_max) of their range: the goal is only reachable
    with modules on their limits."""
    shapes = []
    for i in range(n):
        if i % 2 == (0 if bound == "s_min" else 1):
            shapes.append((RIG.s_min if bound == "s_min" else RIG.s_max, 0.0))
        else:
            s = RIG.s_min + (0.25 if bound == "s_min" else 0.75) * (RIG.s_max - RIG.s_min)
            shapes.append((s, RIG.theta_range(s)[0] / s))
    return shapes


@pytest.mark.parametrize("n", [3, 4, 5])
@pytest.mark.parametrize("bound", ["s_min", "s_max"])
def test_modules_exactly_at_a_length_limit_round_trip(n, bound):
    shapes = _at_bound(n, bound)
    goal = forward(BASE, shapes)
    _assert_solution(solve_ik_chain(BASE, goal, [RIG] * n), BASE, goal, [RIG] * n)


def test_round_trips_of_the_bench_goals_all_solve_exactly():
    # The bench's goal generator (50 goals per N there; 15 here) with its own seeds.
    for row in bench_ik(goals=15, seed=3):
        assert row["refused"] == 0, row
        assert row["worst_px"] < 1e-6 and row["worst_deg"] < 1e-6, row
    assert "| 5 | 15 |" in table(bench_ik(modules=(5,), goals=15, seed=3))


def test_feasible_samples_are_exact_solutions_inside_the_limits():
    limits = [RIG] * 4
    goal = forward(BASE, [(200.0, 0.4 / 200.0), (180.0, 0.1 / 180.0), (220.0, -0.3 / 220.0), (160.0, 0.5 / 160.0)])
    result = solve_ik_chain(BASE, goal, limits)
    assert 1 < len(result.feasible) <= ik_chain.FEASIBLE_KEPT + 1
    for sol in result.feasible:
        pos, deg = _tip_error(BASE, sol.shapes, goal)
        assert pos < 1e-6 and deg < 1e-7
        assert all(lim.contains(s, s * k) for (s, k), lim in zip(sol.shapes, limits))
    assert result.best.cost <= min(sol.cost for sol in result.feasible) + 1e-12


# ----------------------------------------------------------------------------------------------
# N = 2 and the natural choice


@pytest.mark.parametrize("goal", [Pose(450.0, 300.0, -1.0), Pose(500.0, 400.0, 0.0), Pose(400.0, 600.0, 1.2)])
def test_two_modules_are_the_closed_form(goal):
    a = solve_ik_chain(BASE, goal, [RIG, RIG])
    b = solve_ik(BASE, goal, [RIG, RIG])
    assert a.best == b.best
    assert len(a.feasible) == len(b.feasible)


@pytest.mark.parametrize("goal", [Pose(450.0, 300.0, -1.0), Pose(400.0, 600.0, 1.2), Pose(600.0, 350.0, 0.3)])
def test_the_general_path_for_two_modules_picks_the_closed_forms_shape(goal):
    # The grouped scan with N = 2 is the 2-module family; same cost, so about the same shape
    # (the closed form refines between samples, the scan does not).
    closed = solve_ik(BASE, goal, [RIG, RIG]).best
    prob = ik_chain._Chain(BASE, goal, (Bounds.of(RIG), Bounds.of(RIG)), (), 0.0, 0.1)
    general, _ = ik_chain._solve(prob)
    assert general.cost == pytest.approx(closed.cost, rel=1e-2, abs=1e-4)
    assert general.s == pytest.approx([s for s, _ in closed.shapes], abs=3.0)
    assert general.th == pytest.approx([s * k for s, k in closed.shapes], abs=0.02)


@pytest.mark.parametrize("n", [3, 4, 5])
def test_straight_goal_gives_equal_straight_modules(n):
    goal = Pose(BASE.u + 190.0 * n, BASE.v, BASE.psi)
    result = solve_ik_chain(BASE, goal, [RIG] * n)
    for s, kappa in result.best.shapes:
        assert s == pytest.approx(190.0, abs=1e-6) and abs(kappa) < 1e-12
    assert result.best.cost == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("n", [3, 4, 5])
def test_a_goal_on_a_circle_is_reached_by_equal_modules_on_it(n):
    # Least sum theta_i^2 for a fixed total turn is the equal split; equal lengths then zero the
    # balance term: one circle shared equally is the optimum, and the scan contains it.
    kappa = 1.0 / 500.0
    goal = forward(BASE, [(170.0, kappa)] * n)
    result = solve_ik_chain(BASE, goal, [RIG] * n)
    assert result.best.cost == pytest.approx(n * (170.0 * kappa) ** 2, rel=1e-4)
    # The balance term is flat near equal lengths (CV = 0.005 adds 2.5e-6): lengths to ~1 %.
    for s, k in result.best.shapes:
        assert s == pytest.approx(170.0, abs=2.0) and k == pytest.approx(kappa, rel=2e-2)


def test_the_search_improves_on_the_two_circle_shapes():
    # A goal made by a three-arc shape: the cheapest two-circle shape (one inflection at most)
    # bends about 45 % more than the shape the search finds.
    limits = [RIG] * 3
    goal = forward(BASE, [(220.0, 0.7 / 220.0), (190.0, -0.4 / 190.0), (230.0, -0.8 / 230.0)])
    prob = ik_chain._Chain(BASE, goal, tuple(Bounds.of(x) for x in limits), (), 0.0, 0.1)
    scan = ik_chain._grouped_scan(prob)
    grouped = float(np.min(np.where(scan.violation <= 1e-9, scan.cost, np.inf)))
    best = solve_ik_chain(BASE, goal, limits).best
    assert best.cost < 0.8 * grouped


def test_water_filling_shares_a_group_as_equally_as_the_limits_allow():
    lo = np.array([[10.0, 50.0, 0.0], [0.0, 0.0, 0.0]])
    hi = np.array([[100.0, 100.0, 30.0], [np.inf, 5.0, np.inf]])
    s = ik_chain._share(np.array([150.0, 20.0]), lo, hi)
    assert s[0] == pytest.approx([60.0, 60.0, 30.0])
    assert s[1] == pytest.approx([7.5, 5.0, 7.5])
    assert np.sum(s, axis=1) == pytest.approx([150.0, 20.0], abs=1e-12)


# ----------------------------------------------------------------------------------------------
# Unreachable goals


@pytest.mark.parametrize("n", [3, 4, 5])
def test_too_far_beyond_reach(n):
    err = _reason(Pose(BASE.u + 280.0 * n + 20.0, BASE.v, 0.0), [RIG] * n)
    assert err.reason == "too_far"
    assert f"{280.0 * n:.1f} px" in str(err)


@pytest.mark.parametrize("n", [3, 4, 5])
def test_too_far_because_the_bend_shortens_the_reach(n):
    # 96 % of the straight reach, but turning 1.5 rad on the way needs longer modules.
    err = _reason(Pose(BASE.u + 0.96 * 280.0 * n, BASE.v, 1.5), [RIG] * n)
    assert err.reason == "too_far"


def test_too_far_at_full_bending_is_found_in_a_feasible_set_narrower_than_the_scan():
    # 6 rad in three rig modules: each must bend its full 2 rad, which its tendons allow only at
    # exactly 224 px. Module 1 at 275 px is too long (l23 = 331 px > 280), and the shapes that
    # reach this goal with the maximum length lifted are a single chord share of the grouped scan,
    # between two samples: only the polish of the rescue finds them (else: "bending_limit").
    goal = forward(BASE, [(275.0, 2.0 / 275.0), (224.0, 2.0 / 224.0), (220.0, 2.0 / 220.0)])
    err = _reason(goal, [RIG] * 3)
    assert err.reason == "too_far"
    assert "280.0 px" in str(err)


@pytest.mark.parametrize("ahead", [100.0, 250.0])
def test_too_close_on_the_rig(ahead):
    # Fully shrunk, three modules are 336 px long and straight, and together they cannot bend
    # the 2 pi of a loop: nothing ends this close ahead of the base.
    err = _reason(Pose(BASE.u + ahead, BASE.v, 0.0), [RIG] * 3)
    assert err.reason == "too_close"
    assert "336.0 px" in str(err)


@pytest.mark.parametrize("n", [3, 4, 5])
@pytest.mark.parametrize("ahead", [0.0, 100.0, 150.0])
def test_too_close(n, ahead):
    # Modules of at most 0.5 rad: with the heading unchanged the path never turns more than
    # 0.25 n rad away from it, so 112 n px of modules end at least 112 n cos(0.25 n) px ahead
    # (> 150 px for n = 3..5). (Four rig modules could curl round a loop to such a goal.)
    stiff = [ModuleLimits(112.0, 280.0, 0.5)] * n
    err = _reason(Pose(BASE.u + ahead, BASE.v, 0.0), stiff)
    assert err.reason == "too_close"
    assert f"{112.0 * n:.1f} px" in str(err)


@pytest.mark.parametrize("n", [3, 4, 5])
def test_bending_limit_total_turn(n):
    stiff = [ModuleLimits(100.0, 300.0, 0.5)] * n
    err = _reason(Pose(400.0, 600.0, 3.0), stiff)
    assert err.reason == "bending_limit"
    assert f"{0.5 * n:.2f} rad" in str(err)


@pytest.mark.parametrize("n", [3, 4, 5])
def test_bending_limit_sideways_goal(n):
    # Heading unchanged, 300 px to the side, 20 px ahead: the path must turn ~90 deg and back,
    # more than modules of 0.4 rad can, whatever their lengths.
    stiff = [ModuleLimits(100.0, 300.0, 0.4)] * n
    err = _reason(Pose(BASE.u + 20.0, BASE.v + 300.0, 0.0), stiff)
    assert err.reason == "bending_limit"


@pytest.mark.parametrize("n", [3, 4, 5])
def test_blocked_by_obstacle_covering_the_goal(n):
    goal = forward(BASE, [(200.0, 0.3 / 200.0)] * n)
    solve_ik_chain(BASE, goal, [RIG] * n)   # reachable without the obstacle
    err = _reason(goal, [RIG] * n, obstacles=[CircleObstacle((goal.u, goal.v), 30.0)], clearance_px=2.0)
    assert err.reason == "blocked_by_obstacle"
    assert "2.0 px" in str(err)


@pytest.mark.parametrize("limits", [(RIG,), (), (RIG, RIG, "x")])
def test_wrong_limits_are_a_configuration_error(limits):
    with pytest.raises(ConfigurationError):
        solve_ik_chain(BASE, Pose(400.0, 400.0, 0.0), limits)


def test_bad_parameters_are_configuration_errors():
    goal = Pose(600.0, 400.0, 0.0)
    with pytest.raises(ConfigurationError):
        solve_ik_chain(BASE, goal, [RIG] * 3, clearance_px=-1.0)
    with pytest.raises(ConfigurationError):
        solve_ik_chain(BASE, goal, [RIG] * 3, obstacles=[object()])
    with pytest.raises(ConfigurationError):
        solve_ik_chain(BASE, goal, [RIG] * 3, obstacles=[CircleObstacle((0.0, 0.0), 5.0)], shrunk_px=[100.0])


@pytest.mark.parametrize("goal", [(400.0, 400.0, 0.0), None])
def test_invalid_goal(goal):
    assert _reason(goal, [RIG] * 3).reason == "invalid_goal"


# ----------------------------------------------------------------------------------------------
# Obstacles and the growth sweep


@pytest.mark.parametrize("n", [3, 4])
def test_obstacle_on_the_preferred_shape_is_avoided_by_the_whole_body(n):
    goal = forward(BASE, [(190.0, 0.25 / 190.0)] * n)
    free = solve_ik_chain(BASE, goal, [RIG] * n).best
    # A disc on the middle of the preferred body.
    pts = chain_points(free.arcs, 1.0)
    centre = tuple(pts[len(pts) // 2])
    disc, clearance = CircleObstacle(centre, 10.0), 3.0
    result = solve_ik_chain(BASE, goal, [RIG] * n, obstacles=[disc], clearance_px=clearance)
    _assert_solution(result, BASE, goal, [RIG] * n)
    dense = float(disc.distance(chain_points(result.best.arcs, 0.05)).min())
    # Between body points <= 2 px apart a circle can come closer by at most 1^2 / (2 (r + c)).
    assert dense >= clearance - 1.0 / (2.0 * (10.0 + clearance))
    assert result.best.clearance >= clearance - 1e-9
    assert result.best.cost > free.cost
    for sol in result.feasible:
        assert sol.clearance >= clearance - 1e-9


def test_a_blocked_growth_sweep_picks_another_shape():
    # The preferred 3-module shape bends; while module 1 grows, modules 2 and 3 are carried
    # straight along its tangent, outside the final curve. A disc there blocks only the growth.
    n, limits, shrunk = 3, [RIG] * 3, [112.0] * 3
    goal = forward(BASE, [(240.0, 0.9 / 240.0)] * n)
    free = solve_ik_chain(BASE, goal, limits).best
    carried_tip = [arcs for i, arcs in growth_bodies(free.arcs, limits, shrunk) if i == 0][-1][-1].tip()
    disc = CircleObstacle((carried_tip.u, carried_tip.v), 6.0)
    assert float(disc.distance(chain_points(free.arcs, 0.5)).min()) > 20.0        # the final body is clear
    assert sweep_clearance(free.arcs, limits, shrunk, [disc])[0] < 0.0             # its growth is not
    result = solve_ik_chain(BASE, goal, limits, obstacles=[disc], clearance_px=2.0, shrunk_px=shrunk)
    _assert_solution(result, BASE, goal, limits)
    assert sweep_clearance(result.best.arcs, limits, shrunk, [disc])[0] >= 2.0
    assert result.best.clearance >= 2.0


def test_a_growth_sweep_blocked_for_every_shape_is_refused_with_the_growth_named():
    # Every growth starts from the fully shrunk arm, 3 x 112 px straight along the base heading: a
    # disc 330 px straight ahead is in the way of every shape, though not of the final body.
    n, limits, shrunk = 3, [RIG] * 3, [112.0] * 3
    goal = forward(BASE, [(240.0, 0.9 / 240.0)] * n)
    disc = CircleObstacle((BASE.u + 330.0, BASE.v), 4.0)
    result = solve_ik_chain(BASE, goal, limits, obstacles=[disc], clearance_px=2.0)   # final body: clear
    assert result.best.clearance > 20.0
    err = _reason(goal, limits, obstacles=[disc], clearance_px=2.0, shrunk_px=shrunk)
    assert err.reason == "blocked_by_obstacle"
    assert "grows" in str(err) and "2.0 px" in str(err)
