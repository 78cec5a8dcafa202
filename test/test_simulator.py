"""Arm simulator: actuator dynamics, hard stops, true-offset shape, camera frames (latency, drops, noise)."""
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from origami_arm_vs.model.arc import wrap_angle
from origami_arm_vs.sim.pinhole import CameraPose
from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig
from origami_arm_vs.model.tendon import lengths_from_shape, shape_from_lengths

K = 920.0 / 650.0  # px/mm of the default (untilted) camera
TAU = 0.08


def run(sim, cmd, seconds, dt=0.1):
    frames = []
    for _ in range(int(round(seconds / dt))):
        sim.step(cmd, dt)
        frames += sim.poll_frames()
    return frames


def lag_length(v, t, tau=TAU):
    """Length gained from rest under a constant target v after t seconds of first-order lag."""
    return v * (t - tau * (1.0 - math.exp(-t / tau)))


# ------------------------------------------------------------------------- initial state
def test_shrunk_start_is_straight_at_length_min():
    sim = ArmSimulator()
    np.testing.assert_array_equal(sim.tendon_lengths(), np.full((2, 2), 80.0))
    np.testing.assert_array_equal(sim.tendon_velocities(), np.zeros((2, 2)))
    gt = sim.ground_truth()
    assert [(a.s, a.kappa) for a in gt.arcs_mm] == [(80.0, 0.0), (80.0, 0.0)]
    np.testing.assert_allclose(gt.arcs_mm[1].tip().position, [0.0, 160.0], atol=1e-12)
    # Untilted camera: a vertical line at u = 640 from the base (v = 34.46) down.
    np.testing.assert_allclose(gt.body_px[:, 0], 640.0, atol=1e-9)
    assert gt.body_px[0, 1] == pytest.approx(360.0 - 230.0 * K)
    np.testing.assert_allclose(gt.module_tips_px, [[640.0, 360.0 - 150.0 * K], [640.0, 360.0 - 70.0 * K]])
    np.testing.assert_allclose(sim.shrunk_tip_click_px(), [640.0, 147.6923076923077])
    np.testing.assert_allclose(gt.features_px, [[80.0 * K, 0.0], [80.0 * K, 0.0]], atol=1e-12)
    assert [p.psi for p in gt.module_bases_pose_px] == pytest.approx([math.pi / 2] * 2)
    # Body points at most 2 mm apart along the backbone.
    assert np.max(np.linalg.norm(np.diff(gt.body_px, axis=0), axis=1)) <= 2.0 * K + 1e-9


def test_first_frame_is_the_shrunk_arm_after_the_latency():
    sim = ArmSimulator()
    assert sim.poll_frames() == []
    sim.step(np.zeros(4), 0.1)
    (f,) = sim.poll_frames()
    assert (f.stamp, f.available_at) == (0.0, 0.1)
    assert (f.base.u, f.base.v, f.base.psi, f.base.px_per_mm) == pytest.approx(
        (640.0, 360.0 - 230.0 * K, math.pi / 2, K))
    # EE marker centre 20 mm beyond the tip at 160 mm.
    assert (f.ee.u, f.ee.v, f.ee.psi) == pytest.approx((640.0, 360.0 - 50.0 * K, math.pi / 2))
    tip = SimConfig().ee_mount.backbone_pose(f.ee)
    assert (tip.u, tip.v) == pytest.approx((640.0, 360.0 - 70.0 * K))


# --------------------------------------------------------------------------- actuators
def test_constant_command_follows_first_order_lag_then_commanded_speed():
    sim = ArmSimulator()
    sim.step([5.0, 0.0, 0.0, 0.0], 0.08)  # one time constant
    assert sim.tendon_velocities()[0, 0] == pytest.approx(5.0 * (1 - math.exp(-1)), rel=1e-12)  # 3.1606
    assert sim.tendon_lengths()[0, 0] == pytest.approx(80.1471518, abs=1e-7)  # 80 + 5 tau / e
    sim.step([5.0, 0.0, 0.0, 0.0], 0.92)
    l1 = sim.tendon_lengths()[0, 0]
    assert l1 == pytest.approx(80.0 + lag_length(5.0, 1.0), abs=1e-9)
    run(sim, [5.0, 0.0, 0.0, 0.0], 1.0)
    # Steady speed: the lag's transient is down to e^-12.5 after 1 s.
    assert sim.tendon_lengths()[0, 0] - l1 == pytest.approx(5.0 * (1 - TAU * (math.exp(-1 / TAU) - math.exp(-2 / TAU))),
                                                           abs=1e-9)
    assert sim.tendon_lengths()[0, 0] == pytest.approx(89.6, abs=1e-9)      # 80 + 5 (2 - tau)
    np.testing.assert_array_equal(sim.tendon_lengths().ravel()[1:], [80.0, 80.0, 80.0])
    assert sim.t == pytest.approx(2.0)


def test_result_does_not_depend_on_step_size():
    a, b = ArmSimulator(), ArmSimulator()
    cmd = [3.0, 7.0, 1.0, 2.0]
    run(a, cmd, 1.3, dt=0.1)
    run(b, cmd, 1.3, dt=0.013)
    np.testing.assert_allclose(a.tendon_lengths(), b.tendon_lengths(), atol=1e-9)
    np.testing.assert_allclose(a.tendon_lengths()[0, 1], 80.0 + lag_length(7.0, 1.3), atol=1e-9)


def test_saturation():
    sim = ArmSimulator()
    run(sim, [30.0, -30.0, 12.5, 0.0], 2.0)
    np.testing.assert_allclose(sim.tendon_velocities(), [[12.0, 0.0], [12.0, 0.0]], atol=1e-9)
    # Channel 2 is pinned at its lower stop; 1 and 3 saturate at 12 mm/s: 80 + 12 (2 - tau).
    np.testing.assert_allclose(sim.tendon_lengths(), [[103.04, 80.0], [103.04, 80.0]], atol=1e-9)


def test_dead_zone_is_subtractive():
    sim = ArmSimulator(SimConfig(dead_band_mm_s=1.5, initial_lengths_mm=((150.0, 150.0), (150.0, 150.0))))
    run(sim, [1.4, -1.5, 4.0, -4.0], 2.0)
    np.testing.assert_array_equal(sim.tendon_lengths()[0], [150.0, 150.0])  # |v| <= db: no motion at all
    np.testing.assert_allclose(sim.tendon_lengths()[1], [150.0 + lag_length(2.5, 2.0), 150.0 - lag_length(2.5, 2.0)],
                               atol=1e-9)
    np.testing.assert_allclose(sim.tendon_velocities()[1], [2.5, -2.5], atol=1e-9)


def test_gain_error_per_module_before_saturation():
    sim = ArmSimulator(SimConfig(actuator_gain_error=(0.5, -0.3)))
    run(sim, [10.0, 4.0, 10.0, 4.0], 2.0)
    # Module 1: 1.5 x 10 = 15 saturates to 12; 1.5 x 4 = 6. Module 2: 0.7 x (10, 4) = (7, 2.8).
    np.testing.assert_allclose(sim.tendon_velocities(), [[12.0, 6.0], [7.0, 2.8]], atol=1e-9)


def test_hard_stop_is_exact_and_velocity_goes_to_zero():
    sim = ArmSimulator(SimConfig(initial_lengths_mm=((195.0, 100.0), (85.0, 100.0))))
    run(sim, [12.0, 0.0, -12.0, 0.0], 1.0)
    np.testing.assert_array_equal(sim.tendon_lengths()[:, 0], [200.0, 80.0])
    np.testing.assert_array_equal(sim.tendon_velocities()[:, 0], [0.0, 0.0])
    # Reversing leaves the stop through the lag again.
    sim.step([-6.0, 0.0, 6.0, 0.0], 0.5)
    np.testing.assert_allclose(sim.tendon_lengths()[:, 0], [200.0 - lag_length(6.0, 0.5), 80.0 + lag_length(6.0, 0.5)],
                               atol=1e-9)


def _naive_plant(cfg, L, V, cmd, dt):
    """Reference: one exact lag step per physics substep, then clip (what the vectorised code must equal)."""
    g = cfg.geometry
    m = max(1, math.ceil(dt / cfg.physics_dt_s - 1e-9))
    h = dt / m
    L, V = list(L), list(V)
    for c in range(len(L)):
        v = cmd[c]
        v = math.copysign(max(abs(v) - cfg.dead_band_mm_s, 0.0), v) * (1.0 + cfg.actuator_gain_error[c // 2])
        vt = min(max(v, -cfg.actuator_vmax_mm_s), cfg.actuator_vmax_mm_s)
        e = math.exp(-h / cfg.actuator_tau_s)
        for _ in range(m):
            v_new = vt + (V[c] - vt) * e
            l_new = L[c] + vt * h + (V[c] - vt) * cfg.actuator_tau_s * (1.0 - e)
            if l_new > g.length_max_mm or l_new < g.length_min_mm:
                l_new, v_new = min(max(l_new, g.length_min_mm), g.length_max_mm), 0.0
            if (l_new >= g.length_max_mm and v_new > 0) or (l_new <= g.length_min_mm and v_new < 0):
                v_new = 0.0
            L[c], V[c] = l_new, v_new
    return L, V


commands = st.lists(st.tuples(st.lists(st.floats(-40, 40), min_size=4, max_size=4), st.floats(0.005, 0.25)),
                    min_size=1, max_size=8)
lengths = st.tuples(*[st.floats(80, 200)] * 4)


@given(lengths, commands, st.floats(0.0, 2.0), st.floats(-0.5, 0.5))
def test_vectorised_plant_equals_naive_substeps(init, seq, db, gain):
    cfg = SimConfig(initial_lengths_mm=(init[:2], init[2:]), dead_band_mm_s=db, actuator_gain_error=(gain, -gain),
                    physics_dt_s=0.01, camera_rate_hz=1e-6)  # one capture at t = 0: no split steps
    sim = ArmSimulator(cfg)
    L, V = list(init), [0.0] * 4
    for cmd, dt in seq:
        sim.step(cmd, dt)
        L, V = _naive_plant(cfg, L, V, cmd, dt)
        np.testing.assert_allclose(sim.tendon_lengths().ravel(), L, atol=1e-9)
        np.testing.assert_allclose(sim.tendon_velocities().ravel(), V, atol=1e-9)


@given(lengths, st.lists(st.tuples(st.lists(st.floats(-100, 100), min_size=4, max_size=4), st.floats(0.0, 3.0)),
                         min_size=1, max_size=12))
def test_hard_stops_never_exceeded(init, seq):
    sim = ArmSimulator(SimConfig(initial_lengths_mm=(init[:2], init[2:]), camera_rate_hz=1.0))
    for cmd, dt in seq:
        sim.step(cmd, dt)
        L, V = sim.tendon_lengths(), sim.tendon_velocities()
        assert np.all((L >= 80.0) & (L <= 200.0))
        assert np.all(V[L == 200.0] <= 0.0) and np.all(V[L == 80.0] >= 0.0)
        assert np.all(np.abs(V) <= 12.0 + 1e-12)


def test_non_finite_or_malformed_command_rejected_and_state_untouched():
    sim = ArmSimulator(SimConfig(latency_s=(0.06, 0.14)))
    run(sim, [2.0, 3.0, 4.0, 5.0], 0.5)
    before = (sim.t, sim.tendon_lengths(), sim.tendon_velocities())
    for bad in ([np.nan, 0, 0, 0], [0, math.inf, 0, 0], [0, 0, 0], np.zeros((2, 2))):
        with pytest.raises(InvalidInputError):
            sim.step(bad, 0.1)
    for dt in (-0.1, math.nan):
        with pytest.raises(InvalidInputError):
            sim.step(np.zeros(4), dt)
    assert sim.t == before[0]
    np.testing.assert_array_equal(sim.tendon_lengths(), before[1])
    np.testing.assert_array_equal(sim.tendon_velocities(), before[2])
    assert np.all(np.isfinite(sim.tendon_lengths()))


# ------------------------------------------------------------------------------ shape
def test_offset_error_changes_curvature_as_tendon_model_predicts():
    init = ((100.0, 130.0), (80.0, 80.0))
    nominal = ArmSimulator(SimConfig(initial_lengths_mm=init)).ground_truth()
    true = ArmSimulator(SimConfig(initial_lengths_mm=init, offset_error=(0.25, 0.0))).ground_truth()
    # s = (100 + 260)/3 = 120 either way; kappa = 2*30/(3 d 120): 1/240 at d = 40, 1/300 at d = 50.
    assert (nominal.arcs_mm[0].s, nominal.arcs_mm[0].kappa) == pytest.approx((120.0, 1 / 240))
    assert (true.arcs_mm[0].s, true.arcs_mm[0].kappa) == pytest.approx((120.0, 1 / 300))
    assert true.arcs_mm[0].kappa == pytest.approx(shape_from_lengths(100.0, 130.0, 50.0)[1])
    # Tip of module 1: base at the origin heading +y, theta = 0.4 rad turning towards -x.
    np.testing.assert_allclose(true.arcs_mm[0].tip().position, [-300 * (1 - math.cos(0.4)), 300 * math.sin(0.4)])
    assert true.arcs_mm[1].base.psi == pytest.approx(math.pi / 2 + 0.4)
    # Untilted camera: image features are the mm features scaled by f/distance.
    np.testing.assert_allclose(true.features_px, [[120.0 * K, 1 / 300 / K], [80.0 * K, 0.0]], rtol=1e-9, atol=1e-15)
    assert true.module_bases_pose_px[1].psi == pytest.approx(math.pi / 2 + 0.4)
    # The lengths a nominal model would command for the true shape are off by the same ratio.
    l_model = lengths_from_shape(120.0, 1 / 300, 40.0)
    assert (l_model[1] - l_model[0]) == pytest.approx(0.8 * 30.0)


def test_three_modules():
    cfg = SimConfig(n_modules=3, offset_error=(0.0,) * 3, actuator_gain_error=(0.0,) * 3,
                    camera_pose=CameraPose(target_mm=(0.0, 300.0), distance_mm=900.0))
    sim = ArmSimulator(cfg)
    run(sim, [0.0, 0.0, 0.0, 0.0, 6.0, 6.0], 1.0)
    gt = sim.ground_truth()
    assert gt.features_px.shape == (3, 2)
    assert gt.arcs_mm[2].s == pytest.approx(80.0 + lag_length(6.0, 1.0))
    with pytest.raises(InvalidInputError):
        sim.step(np.zeros(4), 0.1)


# ------------------------------------------------------------------------------ camera
def test_frames_latency_order_and_drops():
    cfg = SimConfig(latency_s=(0.06, 0.14), drop_probability=0.3, seed=3,
                    initial_lengths_mm=((120.0, 120.0), (120.0, 120.0)))
    sim = ArmSimulator(cfg)
    got = []
    for _ in range(200):  # 20 s
        sim.step([0.5, -0.5, 0.5, -0.5], 0.1)
        got += [(sim.t, f) for f in sim.poll_frames()]
    frames = [f for _, f in got]
    stamps = np.array([f.stamp for f in frames])
    avail = np.array([f.available_at for f in frames])
    # Every capture delivered once, in order, 1/30 s apart; the last few are still in flight.
    np.testing.assert_allclose(stamps, np.arange(len(frames)) / 30.0, atol=1e-12)
    assert 596 <= len(frames) <= 599
    lat = avail - stamps
    assert lat.min() >= 0.06 - 1e-12 and lat.max() <= 0.14 + 1e-12
    assert lat.min() < 0.065 and lat.max() > 0.135
    assert np.all(np.diff(avail) >= 0)
    # Each frame handed out at the first poll after it became available.
    for t_poll, f in got:
        assert f.available_at <= t_poll + 1e-9 < f.available_at + 0.1 + 1e-9
    # Markers missed independently with p = 0.3: binomial(2n, 0.3) within 4 sigma.
    missing = sum(f.base is None for f in frames) + sum(f.ee is None for f in frames)
    n = 2 * len(frames)
    assert abs(missing - 0.3 * n) < 4 * math.sqrt(n * 0.3 * 0.7)
    both = sum(f.base is None and f.ee is None for f in frames)
    assert abs(both - 0.09 * len(frames)) < 4 * math.sqrt(len(frames) * 0.09 * 0.91)


@pytest.mark.parametrize("p, expect_missing", [(0.0, 0), (1.0, 2 * 31)])
def test_drop_probability_extremes(p, expect_missing):
    sim = ArmSimulator(SimConfig(drop_probability=p))
    frames = run(sim, np.zeros(4), 1.1)
    assert len(frames) == 31  # stamps 0 .. 1.0 s
    assert sum(f.base is None for f in frames) + sum(f.ee is None for f in frames) == expect_missing


def test_pixel_noise_sigma_shows_in_corners():
    sim = ArmSimulator(SimConfig(pixel_noise_px=0.7, seed=11))
    frames = run(sim, np.zeros(4), 10.0)
    gt = sim.ground_truth()  # the arm never moved
    dev = np.concatenate([np.stack([f.base_corners_px - gt.base_marker_corners_px,
                                    f.ee_corners_px - gt.ee_marker_corners_px]).ravel() for f in frames])
    assert dev.size == len(frames) * 16 and len(frames) >= 298
    assert np.std(dev) == pytest.approx(0.7, rel=0.04)
    assert abs(np.mean(dev)) < 0.04
    # The pose estimates scatter too (centre: diagonal intersection of noisy corners).
    us = [f.base.u for f in frames]
    assert 0.2 < np.std(us) < 0.7


def test_noise_free_corners_are_exact():
    sim = ArmSimulator()
    (f,) = run(sim, np.zeros(4), 0.1)
    gt = sim.ground_truth()
    np.testing.assert_array_equal(f.base_corners_px, gt.base_marker_corners_px)
    np.testing.assert_array_equal(f.ee_corners_px, gt.ee_marker_corners_px)


def test_tilted_camera_is_not_a_similarity():
    full = ((200.0, 200.0), (200.0, 200.0))
    flat = ArmSimulator(SimConfig(initial_lengths_mm=full))
    tilted = ArmSimulator(SimConfig(initial_lengths_mm=full, camera_pose=CameraPose(tilt_deg=25.0)))
    (f0,) = run(flat, np.zeros(4), 0.1)
    (f1,) = run(tilted, np.zeros(4), 0.1)
    assert f0.ee.px_per_mm == pytest.approx(f0.base.px_per_mm, rel=1e-12)
    assert f0.ee.px_per_mm == pytest.approx(K, rel=1e-12)
    # Tilted: the tip side is nearer the camera (depth 570 vs 747 mm), its marker about 1.5x as
    # large as the base marker.
    ratio = f1.ee.px_per_mm / f1.base.px_per_mm
    assert 1.45 < ratio < 1.55
    for m, y in ((f1.base, 0.0), (f1.ee, 420.0)):
        assert m.px_per_mm == pytest.approx(tilted.camera.px_per_mm_at([0.0, y]), rel=0.01)
    # Two equal straight modules no longer have equal image lengths.
    s1, s2 = tilted.ground_truth().features_px[:, 0]
    assert s2 / s1 > 1.25
    np.testing.assert_allclose(flat.ground_truth().features_px[:, 0], [200.0 * K] * 2)


def test_image_base_headings_are_projected_tangents():
    init = ((100.0, 140.0), (150.0, 110.0))
    rolled = ArmSimulator(SimConfig(camera_pose=CameraPose(roll_deg=10.0)))
    (f,) = run(rolled, np.zeros(4), 0.1)
    # Rolling the camera by +10° turns the image content by -10°.
    assert rolled.ground_truth().module_bases_pose_px[0].psi == pytest.approx(math.pi / 2 - math.radians(10.0))
    assert f.base.psi == pytest.approx(math.pi / 2 - math.radians(10.0))
    sim = ArmSimulator(SimConfig(initial_lengths_mm=init, camera_pose=CameraPose(tilt_deg=30.0, pan_deg=20.0)))
    gt = sim.ground_truth()
    for arc, pose in zip(gt.arcs_mm, gt.module_bases_pose_px):
        p0, p1 = sim.project(np.stack([arc.point(0.0), arc.point(1e-4)]))
        d = p1 - p0
        assert wrap_angle(pose.psi - math.atan2(d[1], d[0])) == pytest.approx(0.0, abs=1e-5)
        np.testing.assert_allclose([pose.u, pose.v], p0)
    np.testing.assert_allclose(gt.module_tips_px[0], [gt.module_bases_pose_px[1].u, gt.module_bases_pose_px[1].v])
    # Under this view the projected tangent differs clearly from the world heading.
    assert abs(wrap_angle(gt.module_bases_pose_px[1].psi - gt.arcs_mm[1].base.psi)) > 0.05


def test_marker_outside_the_image_is_not_detected():
    sim = ArmSimulator(SimConfig(camera_pose=CameraPose(distance_mm=300.0)))  # 3.07 px/mm: base above the image
    (f,) = run(sim, np.zeros(4), 0.1)
    assert f.base is None and f.base_corners_px is None
    assert f.ee is not None and f.ee.v == pytest.approx(360.0 - 50.0 * 920.0 / 300.0)


def _trace(seed):
    sim = ArmSimulator(SimConfig(pixel_noise_px=0.5, drop_probability=0.2, latency_s=(0.06, 0.14), seed=seed))
    out = []
    for i in range(30):
        sim.step([3.0, -1.0 if i < 15 else 4.0, 2.0, 5.0], 0.1)
        out += [(f.stamp, f.available_at, f.base, f.ee) for f in sim.poll_frames()]
    return out, sim.tendon_lengths()


def test_deterministic_for_equal_seeds():
    (a, la), (b, lb), (c, _) = _trace(5), _trace(5), _trace(6)
    assert a == b and len(a) > 80
    np.testing.assert_array_equal(la, lb)
    assert a != c


def test_config_validation():
    assert SimConfig(offset_error=(0.1,)).offset_error == (0.1, 0.1)   # one value: every module
    assert SimConfig(n_modules=3).actuator_gain_error == (0.0, 0.0, 0.0)
    with pytest.raises(ConfigurationError, match="one per module"):
        SimConfig(n_modules=3, offset_error=(0.2, -0.2))   # a 2-module list on a 3-module arm
    with pytest.raises(ConfigurationError):
        SimConfig(offset_error=(0.1, 0.1, 0.1))
    with pytest.raises(ConfigurationError):
        SimConfig(initial_lengths_mm=((79.0, 100.0), (100.0, 100.0)))
    with pytest.raises(ConfigurationError):
        SimConfig(latency_s=(0.2, 0.1))
    with pytest.raises(ConfigurationError):
        SimConfig(drop_probability=1.5)
    with pytest.raises(ConfigurationError):
        SimConfig(actuator_gain_error=(-1.0, 0.0))


def test_shrunk_tip_click_of_each_module():
    """The simulated user's click for each boundary is that module's true tip (default module 1's)."""
    cfg = SimConfig(n_modules=3, offset_error=(0.0,) * 3, actuator_gain_error=(0.0,) * 3)
    sim = ArmSimulator(cfg)
    tips = sim.ground_truth().module_tips_px
    np.testing.assert_allclose(sim.shrunk_tip_click_px(), tips[0])
    for i in range(3):
        np.testing.assert_allclose(sim.shrunk_tip_click_px(i), tips[i], atol=1e-9)
    for bad in (-1, 3, 1.0):
        with pytest.raises(InvalidInputError):
            sim.shrunk_tip_click_px(bad)
