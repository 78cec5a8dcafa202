"""The tip-offset calibration of every module boundary (vision/shape.py): which boundary a click on
the shrunk arm sets (module 1's tip first, then the next without an offset; after the last, a new
calibration from module 1), and that each offset set that way puts that module's tip back where it
was clicked. No ROS (test/test_core_imports.py covers the module)."""
import numpy as np
import pytest

from origami_arm_vs.errors import CalibrationError, InvalidInputError
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig
from origami_arm_vs.vision.shape import ShapeEstimator, TipOffset, next_tip_module


@pytest.mark.parametrize("n, have, expected", [
    (2, [], (0, False)),
    (2, [0], (0, True)),          # the only boundary set: a click redoes it
    (3, [], (0, False)),
    (3, [0], (1, False)),
    (3, [0, 1], (0, True)),       # all set: a new calibration from module 1
    (5, [0, 1, 2], (3, False)),
    (5, [0, 1, 2, 3], (0, True)),
    (4, [1], (0, False)),         # a gap (a hand-edited file): the lowest missing first
    (4, [0, 2], (1, False)),
    (3, [0, 2, 7], (1, False)),   # offsets beyond the boundaries (a longer arm's file) count for nothing
    (2, [1], (0, False)),
])
def test_the_click_sets_the_lowest_boundary_without_an_offset_then_starts_over(n, have, expected):
    assert next_tip_module(n, have) == expected


def test_a_one_module_arm_has_nothing_to_click():
    with pytest.raises(InvalidInputError, match="no module boundary"):
        next_tip_module(1, [])


def shrunk_views(n: int):
    """An estimator for an ``n``-module simulated shrunk arm at rest, its last EE view, the sim."""
    cfg = SimConfig(n_modules=n, offset_error=(0.0,) * n, actuator_gain_error=(0.0,) * n, latency_s=(0.0, 0.0))
    sim = ArmSimulator(cfg)
    est = ShapeEstimator(n, cfg.base_mount, cfg.ee_mount, cfg.marker_side_mm)
    sim.step(np.zeros(2 * n), 0.5)
    for f in sim.poll_frames():
        _, ee_v = est.observe(f.base_corners_px, f.ee_corners_px)
    return est, ee_v, sim


def test_clicks_in_order_calibrate_every_boundary_of_a_four_module_arm_and_a_fifth_starts_over():
    est, ee, sim = shrunk_views(4)
    tips = [sim.shrunk_tip_click_px(i) for i in range(3)]
    assert len({tuple(np.round(t, 6)) for t in tips}) == 3, tips   # three distinct points
    for i, tip in enumerate(tips):
        with pytest.raises(CalibrationError, match="click each module's tip"):
            est.check_calibrated()
        assert est.uncalibrated() == list(range(i, 3))
        off, restart = est.calibrate_next_tip(ee, tip)
        assert (off.module, restart) == (i, False)
        # The offset maps back onto the clicked pixel: the module's own tip, not another's.
        np.testing.assert_allclose(off.tip_px(ee), tip, atol=1e-6)
    est.check_calibrated()
    assert sorted(est.tip_offsets) == [0, 1, 2] and est.uncalibrated() == []

    # All set: the next click redoes module 1 and drops the others, to be clicked again in order.
    off, restart = est.calibrate_next_tip(ee, tips[0] + 1.0)
    assert (off.module, restart) == (0, True)
    assert list(est.tip_offsets) == [0]
    assert est.uncalibrated() == [1, 2] and est.uncalibrated(2) == [2]
    with pytest.raises(CalibrationError, match=r"module\(s\) \[2, 3\]"):
        est.check_calibrated()


def test_an_unusable_click_changes_nothing_even_when_it_would_start_over():
    est, ee, sim = shrunk_views(3)
    for i in range(2):
        est.calibrate_next_tip(ee, sim.shrunk_tip_click_px(i))
    before = dict(est.tip_offsets)
    for bad in ((np.nan, 100.0), (1.0, 2.0, 3.0)):
        with pytest.raises(InvalidInputError):
            est.calibrate_next_tip(ee, bad)
        assert est.tip_offsets == before, "a refused click dropped the calibration"


def test_offsets_reloaded_from_a_file_are_continued():
    est, ee, sim = shrunk_views(3)
    est.set_tip_offset(TipOffset(0, (-99.0, 0.0)))    # as arc_fitter reloads a two-module arm's file
    off, restart = est.calibrate_next_tip(ee, sim.shrunk_tip_click_px(1))
    assert (off.module, restart) == (1, False) and est.tip_offsets[0].offset_mm == (-99.0, 0.0)
