"""Final tip alignment (control/tip_align.py): its Jacobian guess and its servo on a plant it does
not know exactly."""
import math

import numpy as np
import pytest

from origami_arm_vs.control.tip_align import TipAligner, TipAlignConfig, chain_tip_jacobian, pose_mean
from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.model.arc import Pose, chain


def test_chain_tip_jacobian_matches_the_arc_geometry():
    base = Pose(10.0, 20.0, 0.4)
    shapes = [(150.0, 0.004), (200.0, -0.003)]
    J = chain_tip_jacobian(base, shapes)
    # The heading is the base heading plus every bending angle: d psi / d(s_i, kappa_i) = (kappa_i, s_i).
    assert J[2] == pytest.approx([0.004, 150.0, -0.003, 200.0], rel=1e-6)
    # Lengthening the last module moves the tip along its own tangent, by 1 px per px.
    tip = chain(base, shapes)[-1].tip()
    assert J[:2, 2] == pytest.approx(tip.tangent, abs=1e-6)


def test_pose_mean_averages_headings_across_the_wrap():
    m = pose_mean([Pose(0.0, 0.0, math.pi - 0.01), Pose(2.0, 4.0, -math.pi + 0.01)])
    assert m[:2] == pytest.approx([1.0, 2.0])
    assert abs(abs(m[2]) - math.pi) < 1e-9


class _LinearPlant:
    """Tip pose [u, v, psi] = p0 + A (L - L0): the controller is given a 40 % wrong A."""

    def __init__(self, A, p0, L0):
        self.A, self.p0, self.L0 = np.asarray(A, float), np.asarray(p0, float), np.asarray(L0, float)
        self.L = self.L0.copy()

    def pose(self):
        return self.p0 + self.A @ (self.L - self.L0)


def _run(plant, goal, J0, cfg=None, steps=600, dt=0.1, hold_steps=40):
    """Servo until done, then keep holding for ``hold_steps`` cycles as the loop does."""
    tip = TipAligner(cfg or TipAlignConfig())
    tip.activate(goal, 200.0, J0, 0.0)
    left = hold_steps
    for k in range(steps):
        t = k * dt
        v, _ = tip.step(t, t - 1e-3, plant.pose(), plant.L.reshape(-1, 2), dt)
        plant.L = plant.L + v * dt
        left -= tip.done
        if left <= 0:
            break
    return tip


A = np.array([[0.8, -0.6, 1.1, -0.9], [0.5, 0.7, 0.4, 0.8], [0.004, -0.004, 0.006, -0.006]])


def test_converges_with_a_wrong_initial_jacobian():
    plant = _LinearPlant(A, [600.0, 300.0, 0.5], [140.0, 140.0, 150.0, 150.0])
    goal = Pose(606.0, 296.0, 0.5 + math.radians(2.0))
    tip = _run(plant, goal, 1.4 * A)
    assert tip.done and tip.aligned
    p = plant.pose()
    assert math.hypot(p[0] - goal.u, p[1] - goal.v) < 1.0
    assert abs(p[2] - goal.psi) < math.radians(0.4)


def test_a_channel_at_its_tendon_limit_is_dropped_and_the_others_still_reach_the_goal():
    # Channel 4 sits at the upper limit; the direct solution would lengthen it.
    plant = _LinearPlant(A, [600.0, 300.0, 0.5], [140.0, 140.0, 150.0, 199.5])
    goal = Pose(604.0, 303.0, 0.5 + math.radians(1.0))
    cfg = TipAlignConfig(tendon_max_mm=200.0, limit_margin_mm=0.5)
    tip = _run(plant, goal, A, cfg)
    assert plant.L[3] <= 199.5 + 1e-9
    p = plant.pose()
    assert tip.aligned and math.hypot(p[0] - goal.u, p[1] - goal.v) < 1.0


def test_rejects_bad_input():
    with pytest.raises(ConfigurationError):
        TipAlignConfig(eta=2.0)
    with pytest.raises(InvalidInputError):
        TipAligner().activate(Pose(0, 0, 0), 100.0, np.zeros((2, 4)), 0.0)
    with pytest.raises(InvalidInputError):
        TipAligner().step(0.0, None, None, np.zeros((2, 2)), 0.1)


def test_a_tip_sweeping_across_the_goal_is_not_aligned():
    # The window's mean *error vector* of a tip that swings to either side of the goal is ~0; the
    # aligned test must look at the error's size (seen in the loop: "aligned" mid-overshoot).
    goal = Pose(600.0, 300.0, 0.5)
    tip = TipAligner(TipAlignConfig(window=10))
    tip.activate(goal, 200.0, A, 0.0)
    L = np.full((2, 2), 140.0)
    for k in range(60):
        t = 0.1 * k
        side = 1.0 if k % 2 else -1.0
        tip.step(t, t - 1e-3, [goal.u + 8.0 * side, goal.v, goal.psi], L, 0.1)
    assert not tip.done


def test_giving_up_is_done_but_not_aligned():
    # A plant that does not move: the stage ends after its max time and says it did not align.
    plant = _LinearPlant(np.zeros_like(A), [600.0, 300.0, 0.5], [140.0, 140.0, 150.0, 150.0])
    tip = _run(plant, Pose(610.0, 300.0, 0.5), A, TipAlignConfig(max_time_s=5.0), steps=100, hold_steps=1)
    assert tip.done and not tip.aligned

