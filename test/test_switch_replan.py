"""At each switch the remaining modules are planned again from the measured tip (sim/loop.py),
and the body then follows the curve as the user judges it (issue 12)."""
import numpy as np
import pytest

from origami_arm_vs.evaluation.user_metrics import user_metrics
from origami_arm_vs.sim.loop import LoopConfig, run_closed_loop
from origami_arm_vs.sim.rig_family import FamilyRanges, draw_rig
from origami_arm_vs.sim.simulator import ArmSimulator

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run():
    rig = draw_rig(FamilyRanges(), 0, 2)        # a short growth (about 20 s) with both modules bent
    rec = run_closed_loop(ArmSimulator(rig.sim), rig.goal, LoopConfig())
    return rig, rec


def test_module_2_is_planned_again_when_it_starts_and_its_arc_ends_on_the_goal(run):
    rig, rec = run
    assert len(rec.switch_times) == 2
    at_switch = [r for r in rec.replans if r[1] == 1]
    assert at_switch and at_switch[0][0] == pytest.approx(rec.switch_times[1])
    # The re-planned last arc runs from module 1's measured tip through the goal position.
    last = rec.desired[1]
    assert np.allclose(last.tip().position, rec.goal.position, atol=1e-6)
    assert np.allclose(rec.targets[1], [last.s, last.kappa])


def test_the_run_is_on_the_goal_and_the_body_on_the_curve(run):
    rig, rec = run
    m = user_metrics(rec, rig.sim)
    assert m["converged"], m["failure"]
    assert m["ee_err_px"] <= 3.0 and m["heading_err_deg"] <= 1.0
    assert m["body_dev_px"] <= 3.0, m["body_dev_px"]


def test_without_the_replan_the_plan_from_the_base_is_kept():
    rig = draw_rig(FamilyRanges(), 0, 2)
    rec = run_closed_loop(ArmSimulator(rig.sim), rig.goal, LoopConfig(replan_at_switch=False, max_time_s=30.0))
    assert len(rec.switch_times) == 2       # module 2 did start
    assert not [r for r in rec.replans if r[1] == 1 and r[0] == pytest.approx(rec.switch_times[1])]
