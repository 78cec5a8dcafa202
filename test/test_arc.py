"""Geometry of arcs and PCC chains: round trips, κ→0 safety, distances, degenerate input."""
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from origami_arm_vs.model.arc import (Arc, Pose, arcs_points, chain, chain_points, chain_tip, distance_to_arc, fit_arc,
                                local_displacement, wrap_angle)
from origami_arm_vs.errors import DegenerateGeometryError, InvalidInputError

coords = st.floats(-2000, 2000)
headings = st.floats(-math.pi, math.pi)
lengths = st.floats(1.0, 1000.0)
thetas = st.one_of(st.floats(-1.9 * math.pi, 1.9 * math.pi), st.floats(-1e-7, 1e-7), st.just(0.0))


@given(coords, coords, headings, lengths, thetas)
def test_fit_inverts_evaluate(u, v, psi, s, theta):
    arc = Arc(Pose(u, v, psi), s, theta / s)
    fitted = fit_arc(arc.base, arc.tip().position)
    assert fitted.s == pytest.approx(s, rel=1e-9)
    # κ relative to the arc's own scale 1/s, since κ may be exactly 0.
    assert abs(fitted.kappa - arc.kappa) * s <= 1e-9 * max(1.0, abs(theta))


@given(coords, coords, headings, lengths, thetas)
def test_tip_heading_is_base_plus_theta(u, v, psi, s, theta):
    arc = Arc(Pose(u, v, psi), s, theta / s)
    assert arc.tip().psi == pytest.approx(psi + theta, abs=1e-12)


def test_small_curvature_matches_straight_line_and_series():
    for k in (0.0, 1e-12, -1e-12, 1e-9):
        d = local_displacement(100.0, k)
        assert d[0] == pytest.approx(100.0, rel=1e-12)
        assert d[1] == pytest.approx(0.5 * k * 100.0 ** 2, abs=1e-12)


def test_quarter_circle_by_hand():
    # Base at origin heading +x, radius 100 px, quarter turn: tip at (100, 100), heading +90°.
    arc = Arc(Pose(0.0, 0.0, 0.0), 0.5 * math.pi * 100.0, 0.01)
    tip = arc.tip()
    assert (tip.u, tip.v) == pytest.approx((100.0, 100.0), abs=1e-9)
    assert tip.psi == pytest.approx(0.5 * math.pi)


def test_fit_matches_paper_eq1_eq2():
    # Paper §II-B: R = l1^2 / 2l, theta = 2 (pi/2 - arccos(l / l1)) for a base tangent along y.
    base = Pose(0.0, 0.0, math.pi / 2)
    tip = np.array([30.0, 80.0])
    l1 = float(np.hypot(*tip))
    l = 30.0  # projection of E on the base normal
    R = l1 ** 2 / (2 * l)
    theta = 2 * (math.pi / 2 - math.acos(l / l1))
    arc = fit_arc(base, tip)
    assert abs(1 / arc.kappa) == pytest.approx(R, rel=1e-12)
    assert abs(arc.theta) == pytest.approx(theta, rel=1e-12)


def test_chain_connects_tips_to_bases():
    arcs = chain(Pose(10, 20, 0.3), [(100, 0.004), (150, -0.01), (80, 0.0)])
    for a, b in zip(arcs, arcs[1:]):
        assert b.base.position == pytest.approx(a.tip().position)
        assert b.base.psi == pytest.approx(a.tip().psi)


@given(st.floats(10, 500), st.floats(-1.8 * math.pi, 1.8 * math.pi), st.floats(-300, 300), st.floats(-300, 300))
def test_distance_to_arc_matches_dense_sampling(s, theta, qx, qy):
    arc = Arc(Pose(5.0, -3.0, 0.7), s, theta / s)
    q = np.array([[qx, qy]])
    dense = arc.points(40001)
    brute = float(np.min(np.hypot(*(dense - q).T)))
    exact = float(distance_to_arc(q, arc)[0])
    assert exact <= brute + 2e-6 * s
    assert exact == pytest.approx(brute, abs=s * 2e-4)


def test_points_on_the_arc_have_zero_distance():
    arc = Arc(Pose(0, 0, 1.0), 300.0, -0.015)
    assert np.max(distance_to_arc(arc.points(50), arc)) < 1e-9


@pytest.mark.parametrize("tip", [(0.0, 0.0), (1e-12, 0.0)])
def test_degenerate_chord_is_an_error(tip):
    with pytest.raises(DegenerateGeometryError):
        fit_arc(Pose(0.0, 0.0, 0.0), tip)


def test_tip_straight_behind_is_an_error():
    with pytest.raises(DegenerateGeometryError):
        fit_arc(Pose(0.0, 0.0, 0.0), (-50.0, 0.0))


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_is_an_error(bad):
    with pytest.raises(InvalidInputError):
        fit_arc(Pose(0.0, 0.0, 0.0), (bad, 1.0))
    with pytest.raises(InvalidInputError):
        Pose(bad, 0.0, 0.0)
    with pytest.raises(InvalidInputError):
        Arc(Pose(0, 0, 0), 10.0, bad)


def test_chain_points_spacing_and_wrap():
    pts = chain_points(chain(Pose(0, 0, 0), [(100, 0.0), (50, 0.0)]), spacing=2.0)
    assert np.max(np.hypot(*np.diff(pts, axis=0).T)) <= 2.0 + 1e-9
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)


@given(coords, coords, headings, st.lists(st.tuples(lengths, st.floats(-0.01, 0.01)), min_size=1, max_size=4))
def test_chain_tip_is_the_last_arcs_tip(u, v, psi, shapes):
    """chain_tip (the simulator's per-frame path) gives the same bits as building the chain."""
    tip = chain(Pose(u, v, psi), shapes)[-1].tip()
    assert chain_tip(Pose(u, v, psi), shapes) == (tip.u, tip.v, tip.psi)


@given(st.lists(st.tuples(coords, coords, headings, lengths, thetas), min_size=1, max_size=5))
def test_arcs_points_is_points_of_each_arc(rows):
    arcs = [Arc(Pose(u, v, psi), s, theta / s) for u, v, psi, s, theta in rows]
    batch = arcs_points(arcs, 17)
    assert batch.shape == (len(arcs), 17, 2)
    for a, pts in zip(arcs, batch):
        assert np.allclose(pts, a.points(17), rtol=1e-12, atol=1e-9)
