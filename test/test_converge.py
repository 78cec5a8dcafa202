"""When a launch counts as converged (the --watch helper's rule)."""
from origami_arm_vs.runtime.converge import (PHASE_HOLDING, STATUS_ALIGNING, HoldDetector, convergence_summary,
                                             settled, tip_verdict)


def test_hold_detector_needs_a_sustained_hold():
    d = HoldDetector(2.0)
    d.update(0.0, True)
    assert not d.converged(1.9)
    d.update(1.0, False)
    d.update(1.5, True)
    assert not d.converged(3.4) and d.converged(3.5)


def test_settled_needs_the_final_shape_and_the_tip_alignment_finished():
    holding, growing = {"phase": PHASE_HOLDING}, {"phase": 1}
    assert not settled(holding, {"status": STATUS_ALIGNING})
    assert not settled(growing, {"status": 5})
    assert not settled(holding, None)     # nothing known of the tip
    assert settled(holding, {"status": 5})


def test_the_verdict_is_the_measured_tip_against_the_goal():
    state = {"tip_valid": True, "tip_error_px": 1.2, "tip_error_deg": 0.3, "status": 5,
             "error_s": 0.0, "error_kappa": 0.0}
    assert tip_verdict(state)[0]
    assert not tip_verdict(dict(state, tip_error_px=3.5))[0]
    assert not tip_verdict(dict(state, tip_error_deg=1.5))[0]
    assert not tip_verdict(dict(state, tip_valid=False))[0]
    line = convergence_summary(None, dict(state, tip_error_px=4.0), 2.0, 10.0)
    assert line.startswith("NOT converged: tip 4.00 px") and "OFF the goal" in line
