"""plan_shape: the IK with per-module px limits; the last module alone (a re-plan at the switch)."""
import math

import numpy as np
import pytest

from origami_arm_vs.errors import UnreachableGoalError
from origami_arm_vs.model.arc import Arc, Pose
from origami_arm_vs.model.obstacles import CircleObstacle
from origami_arm_vs.model.planner import plan_shape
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
