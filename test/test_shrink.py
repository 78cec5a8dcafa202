"""Back to shrunk before a new goal (control/shrink.py): which module, in which order, how."""
import numpy as np
import pytest

from origami_arm_vs.control.shrink import ShrinkRule
from origami_arm_vs.errors import ConfigurationError, InvalidInputError


def _run(rule, L, dt=0.1, steps=2000):
    """Shrink like the nodes do: the rule names the module, the command moves it; returns the
    order the modules were shrunk in and the final lengths."""
    L = np.array(L, dtype=float)
    order = []
    for _ in range(steps):
        k = rule.module_to_shrink(L)
        if k is None:
            break
        if not order or order[-1] != k:
            order.append(k)
        L = L + rule.command(L, k, dt).reshape(L.shape) * dt
    return order, L


def test_the_last_module_shrinks_first_and_all_end_shrunk():
    rule = ShrinkRule(shrunk_mm=80.5)
    order, L = _run(rule, [[150.0, 120.0], [180.0, 95.0], [81.0, 80.5]])
    assert order == [1, 0]
    assert np.all(L >= 80.5 - 1e-9) and np.all(L - 80.5 <= rule.tol_mm)


def test_both_channels_of_a_module_arrive_together():
    rule = ShrinkRule(shrunk_mm=80.5)
    L = np.array([[180.0, 100.0]])
    ratios = []
    for _ in range(200):
        if rule.module_to_shrink(L) is None:
            break
        ratios.append((L[0, 0] - 80.5) / (L[0, 1] - 80.5))
        L = L + rule.command(L, 0, 0.1).reshape(1, 2) * 0.1
    # The two excesses keep their ratio: the module straightens as it shortens.
    assert np.allclose(ratios, ratios[0], rtol=1e-9)


def test_speed_is_bounded_and_never_passes_the_shrunk_length():
    rule = ShrinkRule(shrunk_mm=80.5, v_max_mm_s=4.0)  # not the default: the bound is what is tested
    v = rule.command([[200.0, 150.0], [80.5, 80.5]], 0, 0.1)
    assert np.max(np.abs(v)) == pytest.approx(4.0) and np.all(v[2:] == 0)
    v = rule.command([[80.6, 80.5]], 0, 0.5)   # 0.1 mm left: at most 0.1 mm in one period
    assert -v[0] * 0.5 <= 0.1 + 1e-12


def test_an_already_shrunk_arm_has_nothing_to_shrink():
    assert ShrinkRule(shrunk_mm=80.5).module_to_shrink([[81.0, 80.5], [80.5, 81.9]]) is None


def test_refuses_bad_input():
    rule = ShrinkRule()
    with pytest.raises(InvalidInputError):
        rule.module_to_shrink([[80.0, float("nan")]])
    with pytest.raises(InvalidInputError):
        rule.command([[90.0, 90.0]], 1, 0.1)
    with pytest.raises(InvalidInputError):
        rule.command([[90.0, 90.0]], 0, 0.0)
    with pytest.raises(ConfigurationError):
        ShrinkRule(tol_mm=0.0)
