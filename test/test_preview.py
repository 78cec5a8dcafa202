"""The click tool's IK preview: from simulated marker frames, feasible goals give a shape that
reaches them, infeasible ones the IK's reason, an obstacle over the shape blocks it."""
import math

import numpy as np
import pytest

from origami_arm_vs.model.arc import Pose
from origami_arm_vs.sim.pinhole import CameraPose
from origami_arm_vs.errors import CalibrationError, InvalidInputError, UnreachableGoalError
from origami_arm_vs.model.ik import forward
from origami_arm_vs.vision.marker import MarkerMount
from origami_arm_vs.tool.preview import GoalPreview, rectangle
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig
from origami_arm_vs.model.tendon import TendonGeometry


def frames(n=40):
    sim = ArmSimulator(SimConfig(n_modules=2, camera_pose=CameraPose(tilt_deg=15.0, distance_mm=650.0), seed=1))
    out = []
    while len(out) < n:
        sim.step(np.zeros(4), 1 / 30)
        for f in sim.poll_frames():
            if f.base is not None and f.ee is not None:
                out.append({"base_detected": 1, "ee_detected": 1, "marker_side_mm": sim.config.marker_side_mm,
                            "base_px_per_mm": f.base.px_per_mm, "base_corners": np.ravel(f.base_corners_px),
                            "ee_corners": np.ravel(f.ee_corners_px)})
    return out


@pytest.fixture(scope="module")
def preview():
    gp = GoalPreview(2, MarkerMount((0.0, 0.0), 0.0), MarkerMount((-20.0, 0.0), 0.0), TendonGeometry(40.0, 80.0, 200.0),
                     0.08)
    with pytest.raises(CalibrationError):
        gp.plan(Pose(726.0, 450.0, 1.9))
    assert not gp.observe({**frames(1)[0], "ee_detected": 0})
    for m in frames():
        assert gp.observe(m)
    assert gp.ready
    return gp


def test_feasible_goal_gives_a_shape_that_reaches_it(preview):
    goal = Pose(726.0, 450.0, math.radians(112.0))
    ik = preview.plan(goal)
    tip = forward(ik.best.arcs[0].base, ik.best.shapes)
    assert math.hypot(tip.u - goal.u, tip.v - goal.v) < 1e-6
    assert abs(math.remainder(tip.psi - goal.psi, 2 * math.pi)) < 1e-6
    assert all(s > 0 for s, _ in ik.best.shapes)


def test_infeasible_goal_raises_with_its_reason(preview):
    with pytest.raises(UnreachableGoalError) as exc:
        preview.plan(Pose(100.0, 650.0, math.pi))
    assert exc.value.reason == "too_far"
    with pytest.raises(InvalidInputError):
        preview.plan((1.0, 2.0, 3.0))


def test_an_obstacle_over_the_shape_blocks_it(preview):
    goal = Pose(726.0, 450.0, math.radians(112.0))
    plain = preview.plan(goal).best
    mid = plain.arcs[1].point(0.5 * plain.arcs[1].s)
    box = rectangle(mid[0] - 40, mid[1] - 40, mid[0] + 40, mid[1] + 40)
    assert min(box.distance(plain.arcs[1].points(50))) < 0, "the box covers the plain shape"
    try:
        ik = preview.plan(goal, [box])
    except UnreachableGoalError as exc:
        assert exc.reason == "blocked_by_obstacle"
    else:  # another shape goes around it
        assert ik.best.clearance >= 0.0 and ik.best.shapes != plain.shapes
    with pytest.raises(InvalidInputError):
        rectangle(5, 5, 5, 50)        # no area
