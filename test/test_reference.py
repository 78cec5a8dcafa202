"""Growing reference and the module switch rule."""
import numpy as np
import pytest

from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.control.reference import GrowingReference, ReferenceConfig


def make(speed=10.0, window=5):
    return GrowingReference([(200.0, 0.004), (180.0, -0.002)],
                            ReferenceConfig(speed_px_s=speed, tol_s=0.005, tol_theta_rad=0.01, window=window))


def test_grows_at_fixed_arc_length_speed_with_constant_curvature():
    ref = make()
    ref.start(2.0, 110.0)
    f, fd, growing = ref.reference(5.0)
    assert f == pytest.approx([140.0, 0.004])
    assert fd == pytest.approx([10.0, 0.0])
    assert growing
    f, fd, growing = ref.reference(100.0)
    assert f == pytest.approx([200.0, 0.004])
    assert fd == pytest.approx([0.0, 0.0]) and not growing


def test_reference_shrinks_towards_a_shorter_target():
    ref = make()
    ref.start(0.0, 250.0)
    f, fd, _ = ref.reference(1.0)
    assert f[0] == pytest.approx(240.0) and fd[0] == pytest.approx(-10.0)


def test_switch_needs_final_reference_and_a_full_window_inside_tolerance():
    ref = make(window=5)
    ref.start(0.0, 110.0)
    on_target = (200.0, 0.004)
    # Still growing: no switch whatever the error.
    for k in range(5):
        assert not ref.update(1.0 + 0.1 * k, on_target).switch_due
    # Grown; 4 good frames are not enough, the 5th is.
    t = 20.0
    states = [ref.update(t + 0.1 * k, on_target) for k in range(5)]
    assert [s.switch_due for s in states] == [False] * 4 + [True]
    ref.advance(t + 0.5, 105.0)
    assert ref.active == 1 and ref.switch_times == [0.0, t + 0.5]
    f, _, growing = ref.reference(t + 1.5)
    assert f == pytest.approx([115.0, -0.002]) and growing


def test_one_outlier_in_the_window_can_block_but_noise_averages():
    ref = make(window=4)
    ref.start(0.0, 200.0)  # already at length: reference final at once
    frames = [(201.0, 0.004), (199.0, 0.004), (201.0, 0.004), (199.0, 0.004)]  # ±0.5 %, mean 0
    states = [ref.update(1.0 + k, f) for k, f in enumerate(frames)]
    assert states[-1].switch_due


def test_last_module_holds_when_done():
    ref = GrowingReference([(150.0, 0.0)], ReferenceConfig(window=2))
    ref.start(0.0, 150.0)
    ref.update(1.0, (150.0, 0.0))
    st = ref.update(1.1, (150.0, 0.0))
    assert st.done and not st.switch_due
    with pytest.raises(InvalidInputError):
        ref.advance(1.2, 100.0)


def test_bad_config_and_targets():
    with pytest.raises(ConfigurationError):
        ReferenceConfig(speed_px_s=0.0)
    with pytest.raises(InvalidInputError):
        GrowingReference([(np.nan, 0.0)])
    ref = make()
    with pytest.raises(InvalidInputError):
        ref.update(0.0, (1.0, 0.0))


def _governed(lead=0.03, floor=0.25):
    return GrowingReference([(200.0, 0.004)], ReferenceConfig(speed_px_s=10.0, bend_lead_rad=lead,
                                                              min_growth_fraction=floor))


def test_the_growth_waits_for_the_bend():
    """Bending error |kappa - kappa*| s: under the lead full speed, at twice the lead the floor,
    linear in between; the arc length already grown is kept when the rate changes."""
    ref = _governed()
    ref.start(0.0, 100.0)
    st = ref.update(1.0, (100.0, 0.004 - 0.02 / 100.0))         # 0.02 rad < lead: full speed
    assert st.fdot_ref[0] == pytest.approx(10.0) and st.f_ref[0] == pytest.approx(110.0)
    st = ref.update(2.0, (110.0, 0.0))                          # 0.44 rad >> 2 x lead: the floor
    assert st.f_ref[0] == pytest.approx(120.0)                  # grown at full speed until now
    assert st.fdot_ref[0] == pytest.approx(2.5)
    assert ref.reference(4.0)[0][0] == pytest.approx(125.0)     # 2 s at 2.5 px/s
    st = ref.update(4.0, (125.0, 0.004 - 0.045 / 125.0))        # 1.5 x lead: halfway to the floor
    assert st.fdot_ref[0] == pytest.approx(10.0 * (1 - 0.5 * 0.75))
    st = ref.update(5.0, None)                                  # no fresh frame: the rate stays
    assert st.fdot_ref[0] == pytest.approx(6.25) and st.f_ref[0] == pytest.approx(131.25)
    st = ref.update(6.0, (np.nan, np.nan))                      # a bad frame changes nothing either
    assert st.fdot_ref[0] == pytest.approx(6.25)


def test_without_a_lead_the_growth_ignores_the_bend_and_a_floor_must_be_positive():
    ref = _governed(lead=0.0)
    ref.start(0.0, 100.0)
    st = ref.update(1.0, (110.0, 0.0))
    assert st.fdot_ref[0] == pytest.approx(10.0) and st.f_ref[0] == pytest.approx(110.0)
    with pytest.raises(ConfigurationError):
        ReferenceConfig(min_growth_fraction=0.0)
    with pytest.raises(ConfigurationError):
        ReferenceConfig(bend_lead_rad=-0.01)


def test_a_pause_does_not_count_as_growth_under_the_governor():
    ref = _governed()
    ref.start(0.0, 100.0)
    ref.update(1.0, (110.0, 0.0))        # floor: 2.5 px/s from t = 1 (10 px grown before)
    ref.shift(3.0)                       # paused for 3 s
    assert ref.reference(5.0)[0][0] == pytest.approx(112.5)   # 1 s of growth at 2.5 px/s after the pause
