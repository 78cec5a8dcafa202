"""Tests of a module's image-space limits (origami_arm_vs.model.limits), by hand numbers."""
import pytest

from origami_arm_vs.errors import ConfigurationError
from origami_arm_vs.model.limits import ModuleLimits
from origami_arm_vs.model.tendon import TendonGeometry

# The rig in px at 1.4 px/mm, no margin: 80-200 mm -> 112-280 px, tendon offset 40 mm -> 56 px.
RIG = ModuleLimits.from_tendon_geometry(TendonGeometry(40.0, 80.0, 200.0), 1.4, margin=0.0)


def test_rig_limits_from_tendon_geometry_by_hand():
    geom = TendonGeometry(offset_mm=40.0, length_min_mm=80.0, length_max_mm=200.0)
    # margin 0: 80 * 1.4 = 112, 200 * 1.4 = 280, 40 * 1.4 = 56; theta_max = 2 (280 - 112) / (3 * 56) = 2.
    lim = ModuleLimits.from_tendon_geometry(geom, 1.4, margin=0.0)
    assert lim.s_min == pytest.approx(112.0, abs=1e-12)
    assert lim.s_max == pytest.approx(280.0, abs=1e-12)
    assert lim.tendon_offset == pytest.approx(56.0, abs=1e-12)
    assert lim.theta_max == pytest.approx(2.0, abs=1e-12)
    # Default margin 0.05 of the 120 mm width = 6 mm at each end: 86-194 mm -> 120.4-271.6 px;
    # theta_max = 2 * 151.2 / 168 = 1.8 rad; the offset is not shrunk.
    lim = ModuleLimits.from_tendon_geometry(geom, 1.4)
    assert lim.s_min == pytest.approx(120.4, abs=1e-9)
    assert lim.s_max == pytest.approx(271.6, abs=1e-9)
    assert lim.theta_max == pytest.approx(1.8, abs=1e-12)
    assert lim.tendon_offset == pytest.approx(56.0, abs=1e-12)


def test_rig_theta_range_by_hand():
    # Largest bend +2 rad at s = (112 + 2*280)/3 = 224 (l1 = 224 - 112 = 112, l23 = 224 + 56 = 280);
    # largest -2 rad at s = (2*112 + 280)/3 = 168.
    assert RIG.theta_range(224.0) == pytest.approx((-1.0, 2.0), abs=1e-12)
    assert RIG.theta_range(168.0) == pytest.approx((-2.0, 1.0), abs=1e-12)
    # s = 200: lo = (200 - 280)/56 = -1.428571..., hi = (200 - 112)/56 = 1.571428...
    assert RIG.theta_range(200.0) == pytest.approx((-80 / 56, 88 / 56), abs=1e-12)
    # Fully shrunk or fully extended: cannot bend.
    assert RIG.theta_range(112.0) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert RIG.theta_range(280.0) == pytest.approx((0.0, 0.0), abs=1e-12)
    lo, hi = RIG.theta_range(300.0)
    assert lo > hi
    # Same as the mm tendon model (angles do not depend on the scale).
    geom = TendonGeometry(40.0, 80.0, 200.0)
    for s in (115.0, 150.0, 190.0, 250.0, 275.0):
        assert RIG.theta_range(s) == pytest.approx(geom.theta_range(s / 1.4), abs=1e-12)


def test_contains():
    assert RIG.contains(224.0, 2.0)
    assert not RIG.contains(224.0, 2.001)
    assert not RIG.contains(112.0, 0.01)       # shrunk module cannot bend
    assert not RIG.contains(111.9, 0.0)
    assert not RIG.contains(280.1, 0.0)
    assert RIG.contains(200.0, -80 / 56)
    assert not RIG.contains(200.0, -80 / 56 - 1e-6)
    plain = ModuleLimits(100.0, 200.0, 1.0)
    assert plain.contains(100.0, 1.0) and plain.contains(200.0, -1.0)
    assert not plain.contains(150.0, 1.01)
    assert plain.theta_range(150.0) == (-1.0, 1.0)


@pytest.mark.parametrize("args", [(0.0, 100.0, 1.0), (200.0, 100.0, 1.0), (10.0, 100.0, 0.0),
                                  (10.0, 100.0, 7.0), (10.0, float("nan"), 1.0), (10.0, 100.0, 1.0, -5.0)])
def test_bad_limits_raise(args):
    with pytest.raises(ConfigurationError):
        ModuleLimits(*args)
