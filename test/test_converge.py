"""When a launch counts as converged (the --watch helper's rule)."""
from origami_arm_vs.runtime.converge import HoldDetector


def test_hold_detector_needs_a_sustained_hold():
    d = HoldDetector(2.0)
    d.update(0.0, True)
    assert not d.converged(1.9)
    d.update(1.0, False)
    d.update(1.5, True)
    assert not d.converged(3.4) and d.converged(3.5)
