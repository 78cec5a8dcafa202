"""The growth rules live once (control/grow.py): the one-process loop and the nodes call the same code.

Two kinds of evidence: the sources of the loop and of the three nodes import the rules from
control/grow.py and hold no copy of them (AST), and a rule changed in a test changes what the loop
does (so the bench and the scenarios measure the rule the nodes run).
"""
import ast
import pathlib

import numpy as np
import pytest

from origami_arm_vs.control import grow
from origami_arm_vs.control.grow import SERVOING, CoastRule, JacobianRestart, LostGrowthRule, StallRule
from origami_arm_vs.control.sequencer import Phase
from origami_arm_vs.model.tendon import nominal_jacobian
from origami_arm_vs.sim.loop import LoopConfig, run_closed_loop
from origami_arm_vs.evaluation.scenario import goal_from_shape
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig

PKG = pathlib.Path(__file__).resolve().parents[1] / "origami_arm_vs"
#: each user of the rules → the rule classes it must import and the rule methods it must call
USERS = {
    "sim/loop.py": ({"CoastRule", "StallRule", "JacobianRestart"},
                    {"coasting", "freeze_due", "clock", "expired", "may_replan", "why_not", "widened", "due", "guess"}),
    "nodes/arc_fitter.py": ({"CoastRule", "LostGrowthRule"}, {"coasting", "freeze_due", "lost_at_start", "cleared"}),
    "nodes/reference_generator.py": ({"StallRule"}, {"clock", "expired", "may_replan", "why_not", "widened"}),
    "nodes/servo_controller.py": ({"JacobianRestart"}, {"due", "guess"}),
}


def _tree(rel):
    return ast.parse((PKG / rel).read_text(), filename=rel)


@pytest.mark.parametrize("rel", sorted(USERS))
def test_users_import_the_rules_from_grow(rel):
    names, calls = USERS[rel]
    tree = _tree(rel)
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                and n.module == "origami_arm_vs.control.grow" for a in n.names}
    assert names <= imported, f"{rel} must import {sorted(names - imported)} from origami_arm_vs.control.grow"
    called = {n.func.attr for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)}
    assert calls <= called, f"{rel} does not call the rule(s) {sorted(calls - called)}"


@pytest.mark.parametrize("rel", sorted(USERS))
def test_users_hold_no_copy_of_a_rule(rel):
    tree = _tree(rel)
    defined = {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    assert not defined & {"CoastRule", "StallRule", "JacobianRestart", "coasting", "freeze_due", "may_replan"}
    assigned = {t.id for n in ast.walk(tree) if isinstance(n, ast.Assign) for t in n.targets if isinstance(t, ast.Name)}
    assert "SERVOING" not in assigned, f"{rel} redefines the servoing phases"
    for n in ast.walk(tree):
        # The Jacobian guess is built only in grow.JacobianRestart.guess.
        if isinstance(n, ast.Call):
            fn = n.func.id if isinstance(n.func, ast.Name) else getattr(n.func, "attr", "")
            assert fn != "nominal_jacobian", f"{rel}:{n.lineno} builds a Jacobian guess itself"
        # The stall timer runs only in grow.StallRule.clock ("phase == SETTLING and at a limit").
        if isinstance(n, ast.Compare) and any(isinstance(op, ast.Eq) for op in n.ops):
            sides = [n.left, *n.comparators]
            assert not any(getattr(x, "attr", "") == "SETTLING" for x in sides), \
                f"{rel}:{n.lineno} tests for the settling phase itself (the stall rule)"
        # The coast window is added only in grow.CoastRule.coasting.
        if isinstance(n, ast.BinOp) and isinstance(n.op, ast.Add):
            for side in (n.left, n.right):
                name = side.id if isinstance(side, ast.Name) else getattr(side, "attr", "")
                assert name not in ("coast_s", "replan_margin_step", "replan_step"), \
                    f"{rel}:{n.lineno} applies {name} itself"
        if isinstance(n, ast.AugAssign):
            name = n.value.id if isinstance(n.value, ast.Name) else getattr(n.value, "attr", "")
            assert name not in ("replan_margin_step", "replan_step"), f"{rel}:{n.lineno} widens a margin itself"


# -- the rules themselves ----------------------------------------------------------------

def test_coast_window_is_half_open_and_needs_a_stop():
    rule = CoastRule(0.4)
    assert rule.coasting(10.0, 10.0) and rule.coasting(10.0, 10.399)
    assert not rule.coasting(10.0, 10.4) and not rule.coasting(None, 10.0)
    assert CoastRule.freeze_due(0, 1) and not CoastRule.freeze_due(1, 1) and not CoastRule.freeze_due(0, 0)


def test_a_fitter_started_while_a_later_module_grows_fits_nothing_until_the_arm_is_shrunk():
    lost, cleared = LostGrowthRule.lost_at_start, LostGrowthRule.cleared
    assert lost(True, Phase.GROWING, 1) and lost(True, Phase.SWITCHING, 1) and lost(True, Phase.SHRINKING, 1)
    assert not lost(True, Phase.GROWING, 0)        # module 1 grows: nothing measured was lost
    assert not lost(True, Phase.IDLE, 1)
    assert not lost(False, Phase.GROWING, 1)       # not the first reference: this fitter saw it all
    assert cleared(Phase.IDLE, 0) and not cleared(Phase.SHRINKING, 0) and not cleared(Phase.IDLE, 1)


def test_stall_clock_runs_only_while_settling_at_a_limit():
    rule = StallRule(stall_time_s=3.0)
    t = 0.0
    for _ in range(30):
        assert not rule.expired(t)
        t = rule.clock(t, Phase.SETTLING, True, 0.1)
    assert rule.expired(t)  # 30 periods of 0.1 s are 3 s, whatever the rounding
    assert rule.clock(t, Phase.SETTLING, False, 0.1) == 0.0
    assert rule.clock(t, Phase.GROWING, True, 0.1) == 0.0


def test_every_module_but_the_last_is_replanned_a_bounded_number_of_times():
    rule = StallRule(max_replans=2, replan_margin_step=0.05)
    assert rule.may_replan(0, 2, 0) and rule.may_replan(0, 2, 1) and not rule.may_replan(0, 2, 2)
    assert not rule.may_replan(1, 2, 0)
    # N modules: the IK re-plans modules i..N-1 from module i's base, two of them at least.
    assert rule.may_replan(0, 3, 0) and rule.may_replan(1, 3, 0) and not rule.may_replan(2, 3, 0)
    assert "the last" in rule.why_not(2, 3) and "after 2 re-plan" in rule.why_not(1, 3)
    assert rule.widened(0.08) == pytest.approx(0.13)


def test_jacobian_restarts_on_a_module_change_while_servoing():
    assert JacobianRestart.due(Phase.GROWING, 1, 0) and not JacobianRestart.due(Phase.GROWING, 1, 1)
    assert not JacobianRestart.due(Phase.SWITCHING, 1, 0) and set(SERVOING) == {
        Phase.GROWING, Phase.SETTLING, Phase.HOLDING}
    J = JacobianRestart(offset_mm=40.0, gain=1.5).guess(2.0, 100.0, 0.004)
    assert np.array_equal(J, 1.5 * nominal_jacobian(2.0, 40.0, 50.0, 0.008))


# -- a rule changed here changes the closed loop ---------------------------------------------

def _run(max_time_s=90.0):
    sim = ArmSimulator(SimConfig(latency_s=(0.1, 0.1), pixel_noise_px=0.3, seed=4))
    goal = goal_from_shape(sim, [(150.0, 0.5), (150.0, -0.4)])
    return run_closed_loop(sim, goal, LoopConfig(jacobian_gain_error=0.5, max_time_s=max_time_s))


@pytest.fixture(scope="module")
def base():
    """The unchanged run, once for both tests (the loop is deterministic for a seed:
    test_loop.test_deterministic_for_a_seed)."""
    return _run()


#: How much longer than the unchanged run the run with a broken freeze rule is given (s).
STUCK_MARGIN_S = 15.0


@pytest.mark.slow
def test_a_changed_jacobian_guess_changes_the_loop(base, monkeypatch):
    real = grow.JacobianRestart.guess
    monkeypatch.setattr(grow.JacobianRestart, "guess", lambda self, *a: 0.5 * real(self, *a))
    changed = _run()
    # Module 1 starts from the same measured length, so its guess is exactly half; from then on the
    # run itself differs (module 2 starts from another length).
    assert len(base.initial_jacobians) == len(changed.initial_jacobians) == 2
    assert np.array_equal(changed.initial_jacobians[0], 0.5 * base.initial_jacobians[0])
    assert not np.array_equal(base.v, changed.v)


@pytest.mark.slow
def test_a_changed_freeze_rule_changes_the_loop(base, monkeypatch):
    assert base.failure is None and len(base.switch_times) == 2
    # The unchanged run is done (tip aligned) well inside its 90 s: the broken one gets its time plus 15 s.
    assert base.done_time is not None and base.done_time < 90.0 - STUCK_MARGIN_S, base.done_time
    # Never freeze a finished module: the sequencer waits for features of module 2 that never
    # come, so the run cannot finish.
    monkeypatch.setattr(grow.CoastRule, "freeze_due", staticmethod(lambda n_frozen, active: False))
    stuck = _run(base.done_time + STUCK_MARGIN_S)
    assert stuck.failure is not None and "did not converge" in stuck.failure
    assert len(stuck.switch_times) == 1
