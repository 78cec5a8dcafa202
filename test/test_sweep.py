"""The growth sweep (model/sweep.py): the followable arc, the bodies of the ideal growth with the
shrunk modules carried at the tip, and their clearance to obstacles."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from origami_arm_vs.errors import ConfigurationError
from origami_arm_vs.model.arc import Arc, Pose, chain, distance_to_chain
from origami_arm_vs.model.limits import ModuleLimits
from origami_arm_vs.model.obstacles import CircleObstacle
from origami_arm_vs.model.sweep import followable_arc, growth_bodies, sweep_clearance, sweep_points

FREE = ModuleLimits(s_min=50.0, s_max=400.0, theta_max=3.0)   # no tendon coupling: any angle at any length


def test_followable_arc_bends_only_as_far_as_the_tendons_allow_and_stops_at_the_target_length():
    desired = Arc(Pose(0.0, 0.0, 0.0), 100.0, 0.01)   # θ* = 1 rad
    a = followable_arc(desired, 50.0, (0.0, 0.2))
    assert (a.s, a.theta) == pytest.approx((50.0, 0.2))
    b = followable_arc(desired, 50.0, (-1.0, 1.0))     # free to follow: the desired prefix
    assert (b.s, b.kappa) == pytest.approx((50.0, 0.01))
    c = followable_arc(desired, 150.0, (-3.0, 3.0))
    assert (c.s, c.theta) == pytest.approx((100.0, 1.0))
    assert followable_arc(desired, 80.0, (0.0, 0.0)).theta == 0.0   # shrunk: straight


def test_the_shrunk_module_is_carried_straight_along_the_tangent_at_the_growing_tip():
    desired = chain(Pose(0.0, 0.0, 0.0), [(200.0, 1.0 / 200.0), (150.0, 0.0)])
    bodies = list(growth_bodies(desired, [FREE, FREE], [60.0, 100.0], step_px=10.0))
    first = [arcs for i, arcs in bodies if i == 0]
    assert len(first) == 15                       # 60 -> 200 px in 14 steps of 10 px, both ends
    for arcs in first:
        grown, carried = arcs
        assert carried.kappa == 0.0 and carried.s == pytest.approx(100.0)
        tip = grown.tip()
        assert (carried.base.u, carried.base.v, carried.base.psi) == pytest.approx((tip.u, tip.v, tip.psi))
    # The last body of module 1 is the desired module 1 with module 2 shrunk; module 2 then grows.
    assert first[-1][0].s == pytest.approx(200.0) and first[-1][0].kappa == pytest.approx(1 / 200)
    second = [arcs for i, arcs in bodies if i == 1]
    assert second[0][1].s == pytest.approx(100.0) and second[-1][1].s == pytest.approx(150.0)


def test_on_the_outside_of_a_bend_the_carried_module_sweeps_kappa_l2_over_2_beyond_the_curve():
    # Module 1 is a quarter circle of radius 200; module 2 (100 px shrunk) sticks out straight
    # from each partial tip. Beyond the final curve by about kappa L^2 / 2 = 25 px (exactly
    # hypot(R, L) - R = 23.6 px for a tangent of length L to a circle of radius R).
    R, L = 200.0, 100.0
    desired = chain(Pose(0.0, 0.0, 0.0), [(R * math.pi / 2, 1.0 / R), (120.0, 1.0 / R)])
    pts = sweep_points(desired, [FREE, FREE], [60.0, L], step_px=2.0, spacing_px=1.0)
    beyond = float(np.max(distance_to_chain(pts, desired)))
    assert beyond == pytest.approx(math.hypot(R, L) - R, abs=0.5)


def test_a_disc_beside_the_final_shape_can_still_be_hit_by_the_sweep():
    R, L = 200.0, 100.0
    desired = chain(Pose(0.0, 0.0, 0.0), [(R * math.pi / 2, 1.0 / R), (120.0, 1.0 / R)])
    # Outside module 1 at 60 % of its length, 12 px off the curve: the final body clears it by 12 px.
    phi = 0.6 * math.pi / 2
    centre = (R * math.sin(phi) + (12.0 + 10.0) * math.sin(phi), R - R * math.cos(phi) - (12.0 + 10.0) * math.cos(phi))
    disc = CircleObstacle(centre, 10.0)
    final = float(np.min(disc.distance(np.vstack([a.points(200) for a in desired]))))
    assert final == pytest.approx(12.0, abs=0.1)
    clear, which = sweep_clearance(desired, [FREE, FREE], [60.0, L], [disc])
    assert which == 0 and clear < 0.0
    assert sweep_clearance(desired, [FREE, FREE], [60.0, L], []) == (math.inf, -1)


@settings(max_examples=60, deadline=None)
@given(st.floats(-2.5, 2.5), st.floats(-2.5, 2.5), st.floats(120.0, 300.0), st.floats(120.0, 300.0),
       st.floats(-math.pi, math.pi))
def test_the_sweep_ends_on_the_final_shape_and_starts_at_the_shrunk_arm(th1, th2, s1, s2, psi):
    lim = ModuleLimits(s_min=50.0, s_max=300.0, theta_max=3.0, tendon_offset=40.0)
    base = Pose(10.0, -20.0, psi)
    desired = chain(base, [(s1, th1 / s1), (s2, th2 / s2)])
    bodies = list(growth_bodies(desired, [lim, lim], [50.0, 50.0]))
    start, end = bodies[0][1], bodies[-1][1]
    # At the start both modules are at their shrunk length, where the tendons allow no bending.
    assert [a.s for a in start] == pytest.approx([50.0, 50.0]) and [a.theta for a in start] == pytest.approx([0, 0])
    lo, hi = lim.theta_range(s2)
    want2 = float(np.clip(th2, lo, hi))
    # At the end module 1 is its desired arc and module 2 as far along it as its tendons allow.
    assert end[0] == desired[0] and end[1].s == pytest.approx(s2) and end[1].theta == pytest.approx(want2)


def test_bad_input_is_refused_with_a_reason():
    desired = chain(Pose(0.0, 0.0, 0.0), [(200.0, 0.0), (150.0, 0.0)])
    with pytest.raises(ConfigurationError, match="one limit and one shrunk length"):
        list(growth_bodies(desired, [FREE], [60.0, 100.0]))
    with pytest.raises(ConfigurationError, match="shrunk lengths"):
        list(growth_bodies(desired, [FREE, FREE], [60.0, float("nan")]))
    with pytest.raises(ConfigurationError, match="step_px"):
        list(growth_bodies(desired, [FREE, FREE], [60.0, 100.0], step_px=0.0))
