"""plan_shape: the IK with per-module px limits; the last module alone (a re-plan at the switch)."""
import math

import numpy as np
import pytest

from origami_arm_vs.errors import UnreachableGoalError
from origami_arm_vs.model.arc import Arc, Pose
from origami_arm_vs.model.obstacles import CircleObstacle
from origami_arm_vs.model.ik import solve_ik
from origami_arm_vs.model.limits import ModuleLimits
from origami_arm_vs.model.planner import plan_shape, shrunk_lengths_px
from origami_arm_vs.model.sweep import sweep_clearance, sweep_points
from origami_arm_vs.model.tendon import TendonGeometry
from origami_arm_vs.vision.perspective import PlaneScale

GEOM = TendonGeometry()
K = 1.2   # px/mm; 80-200 mm tendons at 8 % margin: s in [~107, ~229] px


def one(start, goal, obstacles=(), clearance=0.0):
    return plan_shape(start, goal, GEOM, [0.08], PlaneScale(), start.position, K, obstacles, clearance)


def test_the_last_module_alone_is_the_arc_from_the_start_through_the_goal_position():
    start = Pose(300.0, 400.0, 0.3)
    target = Arc(start, 180.0, 0.0015)
    tip = target.tip()
    ik, scales = one(start, Pose(tip.u, tip.v, tip.psi + 0.05))   # a heading it cannot also meet
    (s, kappa), = ik.best.shapes
    assert s == pytest.approx(180.0, rel=1e-9) and kappa == pytest.approx(0.0015, rel=1e-9)
    assert np.allclose(ik.best.arcs[0].tip().position, tip.position, atol=1e-9)
    assert scales == [pytest.approx(K)]
    assert math.isinf(ik.best.clearance)


@pytest.mark.parametrize("s, kappa, reason", [(300.0, 0.0, "too_far"), (60.0, 0.0, "too_close"),
                                              (150.0, 0.012, "bending_limit")])
def test_an_arc_outside_the_modules_limits_is_refused_with_the_reason(s, kappa, reason):
    start = Pose(300.0, 400.0, 0.0)
    tip = Arc(start, s, kappa).tip()
    with pytest.raises(UnreachableGoalError) as err:
        one(start, Pose(tip.u, tip.v, tip.psi))
    assert err.value.reason == reason


def test_an_arc_through_an_obstacle_is_refused():
    start = Pose(300.0, 400.0, 0.0)
    arc = Arc(start, 180.0, 0.0)
    tip = arc.tip()
    mid = arc.point(90.0)
    disc = CircleObstacle((float(mid[0]), float(mid[1]) + 12.0), 5.0)
    with pytest.raises(UnreachableGoalError) as err:
        one(start, Pose(tip.u, tip.v, tip.psi), (disc,), clearance=10.0)
    assert err.value.reason == "blocked_by_obstacle"
    ik, _ = one(start, Pose(tip.u, tip.v, tip.psi), (disc,), clearance=5.0)
    assert ik.best.clearance == pytest.approx(7.0, abs=0.1)


def _growth_setup():
    start, goal = Pose(300.0, 400.0, 0.0), Pose(560.0, 520.0, 1.2)
    shrunk = shrunk_lengths_px(start, GEOM, PlaneScale(), start.position, K, 2)
    free, _ = plan_shape(start, goal, GEOM, [0.08, 0.08], PlaneScale(), start.position, K)
    limits = [ModuleLimits.from_tendon_geometry(GEOM, K, 0.08)] * 2
    return start, goal, shrunk, free, limits


def test_a_plan_whose_final_shape_is_clear_but_whose_growth_is_not_is_moved_to_one_that_is():
    start, goal, shrunk, free, limits = _growth_setup()
    assert shrunk == pytest.approx([80.0 * K] * 2)          # no perspective: the tendon minimum at K
    final = np.vstack([a.points(200) for a in free.best.arcs])
    pts = sweep_points(free.best.arcs, limits, shrunk)
    # A small disc where the carried module sweeps farthest from the final body, away from the
    # straight shrunk arm at the start (which every plan passes through).
    off_final = np.array([np.min(np.hypot(*(final - p).T)) for p in pts])
    off_start = np.abs(pts[:, 1] - start.v) + np.maximum(pts[:, 0] - start.u - sum(shrunk), 0.0)
    far = pts[int(np.argmax(np.where(off_start > 25.0, off_final, -1.0)))]
    disc = CircleObstacle((float(far[0]), float(far[1])), 3.0)
    assert float(np.min(disc.distance(final))) > 10.0      # the final shape alone is clear of it
    # Without the shrunk lengths the IK checks the final shape only and keeps its optimum ...
    alone = solve_ik(start, goal, limits, (disc,), clearance_px=5.0)
    assert np.ravel(alone.best.shapes) == pytest.approx(np.ravel(free.best.shapes), rel=1e-6)
    # ... with them, it moves to a shape whose whole growth keeps the clearance.
    ik, _ = plan_shape(start, goal, GEOM, [0.08, 0.08], PlaneScale(), start.position, K, (disc,), 5.0)
    assert np.ravel(ik.best.shapes) != pytest.approx(np.ravel(free.best.shapes), rel=1e-3)
    clear, _ = sweep_clearance(ik.best.arcs, limits, shrunk, (disc,))
    assert clear >= 5.0 and ik.best.clearance <= clear


def test_an_obstacle_only_the_shrunk_arm_meets_is_refused_with_the_reason():
    start, goal, shrunk, free, limits = _growth_setup()
    # On the straight shrunk arm, 150 px out: far from the bent final shape, but in the way of every plan.
    disc = CircleObstacle((start.u + 150.0, start.v - 2.0), 3.0)
    assert float(np.min(disc.distance(np.vstack([a.points(200) for a in free.best.arcs])))) > 5.0
    with pytest.raises(UnreachableGoalError) as err:
        plan_shape(start, goal, GEOM, [0.08, 0.08], PlaneScale(), start.position, K, (disc,), 5.0)
    assert err.value.reason == "blocked_by_obstacle" and "while the arm grows" in str(err.value)


@pytest.mark.parametrize("n", [3, 4])
def test_more_than_two_modules_get_one_arc_each_ending_on_the_goal(n):
    """The planner is the N-module IK's (model/ik_chain) for N > 2: one arc per module, chained
    base to tip, the last tip on the goal pose, each inside its module's limits."""
    start = Pose(640.0, 650.0, -math.pi / 2)
    chain = [(0.6 * GEOM.length_max_mm * K, 0.0015)] * n
    goal = start
    for s, kappa in chain:
        goal = Arc(goal, s, kappa).tip()
    ik, scales = plan_shape(start, goal, GEOM, [0.08] * n, PlaneScale(), start.position, K)
    arcs = ik.best.arcs
    assert len(arcs) == n and len(scales) == n
    assert np.linalg.norm(arcs[-1].tip().position - goal.position) < 0.5
    assert abs(math.remainder(arcs[-1].tip().psi - goal.psi, 2 * math.pi)) < math.radians(0.2)
    for a, b in zip(arcs, arcs[1:]):
        assert np.linalg.norm(a.tip().position - b.base.position) < 1e-6
