"""Tendon model of a planar module (doc/design.md §2): inverse pair, limits, nominal Jacobian."""
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.model.tendon import (TendonGeometry, lengths_from_shape, nominal_jacobian,
                                   shape_from_lengths)


@given(st.floats(20, 400), st.floats(-0.02, 0.02), st.floats(10, 60))
def test_shape_to_lengths_to_shape(s, kappa, d):
    l1, l23 = lengths_from_shape(s, kappa, d)
    s2, k2 = shape_from_lengths(l1, l23, d)
    assert s2 == pytest.approx(s, rel=1e-12)
    assert k2 == pytest.approx(kappa, abs=1e-14)


@given(st.floats(80, 200), st.floats(80, 200))
def test_lengths_to_shape_to_lengths(l1, l23):
    s, k = shape_from_lengths(l1, l23, 40.0)
    assert lengths_from_shape(s, k, 40.0) == pytest.approx([l1, l23], rel=1e-12)


def test_rig_numbers_by_hand():
    # 40 mm offset, l1 = 100, l23 = 160: s = 140 mm, theta = 2*60/120 = 1 rad.
    s, k = shape_from_lengths(100.0, 160.0, 40.0)
    assert s == pytest.approx(140.0)
    assert k * s == pytest.approx(1.0)


@given(st.floats(80, 200))
def test_theta_range_keeps_tendons_inside(s):
    g = TendonGeometry()
    lo, hi = g.theta_range(s)
    for theta in (lo, hi, 0.5 * (lo + hi)):
        assert g.contains(lengths_from_shape(s, theta / s, g.offset_mm), tol_mm=1e-9)
    assert not g.contains(lengths_from_shape(s, (hi + 0.01) / s, g.offset_mm))


def test_shrunk_module_cannot_bend():
    lo, hi = TendonGeometry().theta_range(80.0)
    assert lo == pytest.approx(0.0) and hi == pytest.approx(0.0)


def test_bad_geometry_and_input():
    with pytest.raises(ConfigurationError):
        TendonGeometry(offset_mm=0.0)
    with pytest.raises(ConfigurationError):
        TendonGeometry(length_min_mm=200.0, length_max_mm=80.0)
    with pytest.raises(InvalidInputError):
        shape_from_lengths(float("nan"), 100.0, 40.0)
    with pytest.raises(InvalidInputError):
        lengths_from_shape(-1.0, 0.0, 40.0)


def test_nominal_jacobian_matches_finite_differences():
    px_per_mm, d, s = 1.4, 40.0, 140.0
    J = nominal_jacobian(px_per_mm, d, s)
    l0 = np.array([s, s])
    h = 1e-6
    for j in range(2):
        dl = np.zeros(2)
        dl[j] = h
        s1, k1 = shape_from_lengths(*(l0 + dl), d)
        s0, k0 = shape_from_lengths(*(l0 - dl), d)
        assert J[0, j] == pytest.approx((s1 - s0) / (2 * h) * px_per_mm, rel=1e-6)
        assert J[1, j] == pytest.approx((k1 - k0) / (2 * h) / px_per_mm, rel=1e-6)
