"""evaluation/soak.py: every invariant counts a violation fed to it, the summary and the verdict."""
import math

import numpy as np
import pytest

from origami_arm_vs.evaluation import soak


def test_command_invariants_count_what_they_should():
    cmds = [[0.0, 1.0, 0.0, 0.0], [math.nan, 0.0, 0.0, 0.0], [0.0, 8.0, 0.0, -8.0], [0.0, 8.5, 0.0, 0.0]]
    assert soak.non_finite_commands(cmds) == 1
    assert soak.commands_over(cmds, 8.0) == 1     # 8.0 is the limit itself; the NaN is counted above
    assert soak.lengths_outside([[80.0, 200.0], [79.9, 100.0], [100.0, 200.1]], 80.0, 200.0) == 2


def cs(stamp, meas, status=0, updated=False):
    return {"stamp": stamp, "measurement_stamp": meas, "status": status, "updated": updated}


def test_a_moving_step_on_old_or_future_data_is_counted():
    states = [cs(10.0, 9.8), cs(10.0, 9.4), cs(10.0, 9.4, status=1), cs(10.0, 10.5), cs(10.0, 9.4, status=9),
              cs(10.0, 0.0)]
    # old (0.6 s) while servoing; the same while STALE (zero command: fine); from the future; shrinking
    # works from tendon state (fine); no measurement yet (fine)
    assert soak.commands_on_stale_data(states, max_age_s=0.5) == 2


def test_jacobian_updates_inside_an_occlusion_are_counted():
    states = [cs(5.0, 4.9, updated=True), cs(6.0, 5.95, updated=True), cs(6.1, 6.0, updated=False)]
    assert soak.jacobian_updates_in(states, [(5.5, 6.5)]) == 1
    assert soak.jacobian_updates_in(states, []) == 0


def test_shown_on_diagnostics_needs_the_right_node_at_warn_within_the_window():
    diags = [(0.5, "arc_fitter: markers", 0), (0.8, "servo_controller: command", 1), (2.5, "arc_fitter: markers", 1)]
    assert soak.shown_on_diagnostics(0.0, ("servo_controller",), diags) == pytest.approx(0.8)
    assert soak.shown_on_diagnostics(0.0, ("arc_fitter",), diags) is None      # OK only, then too late
    assert soak.shown_on_diagnostics(2.0, ("arc_fitter",), diags) == pytest.approx(0.5)


def test_a_window_is_judged_once_a_watching_node_spoke_after_it():
    diags = [(0.5, "arc_fitter: markers", 0), (0.8, "servo_controller: command", 1), (2.5, "arc_fitter: markers", 1)]
    assert not soak.window_closed(0.0, ("servo_controller",), diags)      # nothing from it after 1.0 s yet
    assert soak.window_closed(0.0, ("arc_fitter",), diags)                # its 2.5 s status closes the window
    assert not soak.window_closed(2.0, ("arc_fitter",), diags)
    assert not soak.window_closed(0.0, ("arm_simulator",), diags)
    assert soak.statuses_after(0.6, ("arc_fitter", "servo_controller"), diags) == [
        "-0.10 s arc_fitter: markers level 0", "+0.20 s servo_controller: command level 1",
        "+1.90 s arc_fitter: markers level 1"]
    assert soak.statuses_after(0.6, ("arc_fitter",), diags, limit=1) == ["-0.10 s arc_fitter: markers level 0"]


def test_make_fault_draws_documented_ranges_and_kills_in_turn():
    rng = np.random.default_rng(0)
    assert set(soak.FAULT_KINDS) < set(soak.HIL_FAULT_KINDS)
    for kind in soak.HIL_FAULT_KINDS:
        for k in range(20):
            f = soak.make_fault(kind, rng, k)
            assert f.label in soak.SHOWN_BY
            if kind == "stamp_jump":
                assert 1.0 <= abs(f.value) <= 30.0
            if kind in ("occlude_ee", "occlude_base", "freeze_camera"):
                assert 0.5 <= f.duration_s <= 3.0
    assert [soak.make_fault("kill_node", rng, k).node for k in range(4)] == list(soak.KILLED_NODES) + ["arc_fitter"]
    assert soak.make_fault("kill_board", rng, 0).node == soak.BOARD_CHILD
    assert soak.SHOWN_BY["kill_board"] == ("tendon_driver",)
    with pytest.raises(ValueError):
        soak.make_fault("meteor", rng, 0)


def graph(faults, inv=None, **kw):
    return {"graph": 0, "sim_s": 600.0, "goals": 5, "goals_reached": 5, "goals_failed_with_reason": 0,
            "faults": faults, "invariants": inv or {k: 0 for k in soak.INVARIANTS}, "notes": [], **kw}


def test_combine_and_verdict():
    ok = [{"label": "occlude_ee", "shown_after_s": 0.2, "outcome": "reached"}] * 30
    bad = [{"label": "kill_arc_fitter", "shown_after_s": None, "outcome": "not_recovered"}]
    s = soak.combine([graph(ok), graph(ok[:25] + bad, inv={"non_finite_command": 2})])
    assert s["faults"] == 56 and s["recovered"] == 55 and s["sim_minutes"] == 20.0
    assert s["invariants"]["non_finite_command"] == 2
    assert s["per_kind"]["kill_arc_fitter"]["not_recovered"] == 1
    passed, why = soak.passed(s)
    assert not passed and any("non_finite_command" in w for w in why) and any("not recovered" in w for w in why)
    assert soak.passed(soak.combine([graph(ok), graph(ok)]))[0]
    assert not soak.passed(soak.combine([graph(ok[:10])]))[0]          # too few faults
    md = soak.report_markdown(s, "make soak", 540.0)
    assert "| kill_arc_fitter | 1 | 0 |" in md and "Not passed" in md
