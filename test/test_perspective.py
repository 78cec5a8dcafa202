"""Plane perspective from markers: exact offsets under a tilted camera, round trips, and the
shape estimator against the simulator's ground truth."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from origami_arm_vs.sim.pinhole import CameraPose, PinholeCamera
from origami_arm_vs.errors import CalibrationError, DegenerateGeometryError, InvalidInputError
from origami_arm_vs.vision.marker import marker_corners
from origami_arm_vs.vision.perspective import MarkerView, MetricField, PlaneScale, quad_area
from origami_arm_vs.vision.shape import ShapeEstimator, calibrate_tip_offset
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig

SIDE = 30.0


def field_for(cam, points=((0, 0), (200, 300), (-150, 250), (120, 80))):
    f = PlaneScale()
    for p in points:
        f.add(cam.project(marker_corners(p, 0.3, SIDE)), SIDE)
    return f


@settings(max_examples=60)
@given(st.floats(-25, 25), st.floats(-20, 20), st.floats(-200, 200), st.floats(0, 400),
       st.floats(-math.pi, math.pi), st.floats(-120, 120), st.floats(-120, 120))
def test_offset_point_maps_exactly_through_the_plane(tilt, pan, x, y, heading, ox, oy):
    cam = PinholeCamera(pose=CameraPose(tilt_deg=tilt, pan_deg=pan))
    world_c = np.array([x, y])
    view = MarkerView(cam.project(marker_corners(world_c, heading, SIDE)), SIDE, field_for(cam))
    c, s = math.cos(heading), math.sin(heading)
    world_p = world_c + np.array([[c, -s], [s, c]]) @ np.array([ox, oy])
    truth = cam.project(world_p[None])[0]
    # Not bit-exact: a marker's area samples w a little off its centre and the fit is ridged, but
    # the error stays well below 0.1 px, against 5-8 px for a similarity offset.
    assert np.allclose(view.to_image((ox, oy)), truth, atol=0.1)
    assert np.allclose(view.to_marker(view.to_image((ox, oy))), (ox, oy), atol=1e-9)


def test_without_perspective_samples_it_is_the_affine_model():
    cam = PinholeCamera(pose=CameraPose(tilt_deg=0.0))
    view = MarkerView(cam.project(marker_corners((0, 100), 0.0, SIDE)), SIDE)
    assert np.allclose(view.to_image((100.0, 0.0)), cam.project(np.array([[100.0, 100.0]]))[0], atol=1e-9)


def test_pose_at_gives_the_projected_tangent():
    cam = PinholeCamera(pose=CameraPose(tilt_deg=20.0))
    view = MarkerView(cam.project(marker_corners((50, 300), 1.0, SIDE)), SIDE, field_for(cam))
    pose = view.pose_at((-20.0, 0.0))
    p0 = np.array([50, 300]) + (-20.0) * np.array([math.cos(1.0), math.sin(1.0)])
    p1 = p0 + 1e-3 * np.array([math.cos(1.0), math.sin(1.0)])
    q = cam.project(np.stack([p0, p1]))
    assert pose.position == pytest.approx(q[0], abs=0.02)
    assert pose.psi == pytest.approx(math.atan2(*(q[1] - q[0])[::-1]), abs=2e-4)


def test_bad_quads_are_errors():
    with pytest.raises(InvalidInputError):
        MarkerView(np.full((4, 2), np.nan), SIDE)
    with pytest.raises(DegenerateGeometryError):
        PlaneScale().add(np.zeros((4, 2)), SIDE)
    assert quad_area(marker_corners((0, 0), 0.0, 2.0)) == pytest.approx(4.0)


def test_estimator_matches_ground_truth_under_tilt_without_noise():
    cfg = SimConfig(camera_pose=CameraPose(tilt_deg=15.0), latency_s=(0.0, 0.0), offset_error=(0.2, -0.2))
    sim = ArmSimulator(cfg)
    est = ShapeEstimator(2, cfg.base_mount, cfg.ee_mount, cfg.marker_side_mm)
    with pytest.raises(CalibrationError):
        est.check_calibrated()
    sim.step(np.zeros(4), 0.5)
    for f in sim.poll_frames():
        base_v, ee_v = est.observe(f.base_corners_px, f.ee_corners_px)
    est.set_tip_offset(calibrate_tip_offset(0, ee_v, sim.shrunk_tip_click_px()))
    sim.step(np.array([2.0, 7.0, 0.0, 0.0]), 12.0)  # module 1 bends and grows
    sim.step(np.zeros(4), 1.0)
    for f in sim.poll_frames():
        base_v, ee_v = est.observe(f.base_corners_px, f.ee_corners_px)
    arc = est.fit_active(base_v, ee_v)
    truth = sim.ground_truth().features_px[0]
    # Noise-free estimator bias: well under the 1 % / 0.02 rad acceptance bands.
    assert abs(arc.s - truth[0]) < 0.5
    assert abs(arc.kappa - truth[1]) * truth[0] < 2e-3


@pytest.mark.parametrize("tilt, pan, roll", [(0.0, 0.0, 0.0), (20.0, 0.0, 0.0), (15.0, -12.0, 40.0)])
def test_shrunk_module_lengths_are_exact_under_perspective(tilt, pan, roll):
    # The simulator starts fully shrunk: the true image lengths are those of its ground truth.
    cfg = SimConfig(camera_pose=CameraPose(tilt_deg=tilt, pan_deg=pan, roll_deg=roll), latency_s=(0.0, 0.0))
    sim = ArmSimulator(cfg)
    est = ShapeEstimator(2, cfg.base_mount, cfg.ee_mount, cfg.marker_side_mm)
    sim.step(np.zeros(4), 0.5)
    for f in sim.poll_frames():
        base_v, _ = est.observe(f.base_corners_px, f.ee_corners_px)
    got = est.shrunk_lengths_px(base_v, cfg.geometry.length_min_mm)
    truth = [float(np.sum(np.hypot(*np.diff(sim.project(a.points(64)), axis=0).T))) for a in sim.ground_truth().arcs_mm]
    assert got == pytest.approx(truth, abs=0.3)
    with pytest.raises(InvalidInputError):
        est.shrunk_lengths_px(base_v, 0.0)


def _tilted_marker(heading=0.7):
    cam = PinholeCamera(pose=CameraPose(tilt_deg=15.0))
    return cam, field_for(cam), cam.project(marker_corners((40, 250), heading, SIDE))


def test_metric_view_with_the_free_views_own_metric_is_the_free_view():
    _, plane, corners = _tilted_marker()
    free = MarkerView(corners, SIDE, plane)
    fixed = MarkerView(corners, SIDE, plane, metric=free.metric)
    for X in ((-100.0, 0.0), (30.0, 60.0), (0.0, 0.0)):
        assert np.allclose(fixed.to_image(X), free.to_image(X), atol=1e-9)


def test_averaged_metric_scatters_a_far_point_less_than_a_free_fit():
    """Module 1's tip is ~100 mm from the EE marker: with the map's shape averaged over 100 frames
    the tip scatters less across the lever (rotation noise only) and far less along it."""
    rng = np.random.default_rng(3)
    _, plane, corners = _tilted_marker()
    lever = (-100.0, 0.0)
    truth = MarkerView(corners, SIDE, plane).to_image(lever)
    noisy = lambda: corners + 0.5 * rng.standard_normal((4, 2))  # noqa: E731
    metric = np.mean([MarkerView(noisy(), SIDE, plane).metric for _ in range(100)], axis=0)
    free, fixed = [], []
    for _ in range(600):
        q = noisy()
        free.append(MarkerView(q, SIDE, plane).to_image(lever) - truth)
        fixed.append(MarkerView(q, SIDE, plane, metric=metric).to_image(lever) - truth)
    along = truth - corners.mean(axis=0)
    along /= np.linalg.norm(along)
    across = np.array([-along[1], along[0]])
    sd = lambda e, d: float(np.std(np.asarray(e) @ d))  # noqa: E731
    assert sd(fixed, across) < 0.8 * sd(free, across), (sd(fixed, across), sd(free, across))
    assert sd(fixed, along) < 0.4 * sd(free, along), (sd(fixed, along), sd(free, along))
    # The mean's own noise is left in every tip: ~0.15 px per axis at 100 frames (no other bias).
    assert np.linalg.norm(np.mean(fixed, axis=0)) < 0.45


def test_metric_view_keeps_a_mirrored_image_mirrored_and_checks_its_metric():
    _, plane, corners = _tilted_marker()
    mirrored = corners * np.array([-1.0, 1.0])
    free = MarkerView(mirrored, SIDE)
    fixed = MarkerView(mirrored, SIDE, metric=free.metric)
    assert np.allclose(fixed.to_image((-100.0, 20.0)), free.to_image((-100.0, 20.0)), atol=1e-9)
    for bad in (np.eye(3), np.diag([1.0, -1.0]), np.array([[1.0, 0.5], [0.0, 1.0]]), np.full((2, 2), np.nan)):
        with pytest.raises(InvalidInputError):
            MarkerView(corners, SIDE, plane, metric=bad)


def test_estimator_uses_the_averaged_metric_after_a_few_frames():
    cfg = SimConfig(camera_pose=CameraPose(tilt_deg=15.0), latency_s=(0.0, 0.0), pixel_noise_px=0.5, seed=5)
    sim = ArmSimulator(cfg)
    sim.step(np.zeros(4), 2.0)
    frames = [f for f in sim.poll_frames() if f.ee is not None]
    true_corners = sim.ground_truth().ee_marker_corners_px  # the arm is at rest
    for n_avg in (0, 100):
        est = ShapeEstimator(2, cfg.base_mount, cfg.ee_mount, cfg.marker_side_mm, metric_average_frames=n_avg)
        errs_view, errs_free = [], []
        for k, f in enumerate(frames):
            _, ee_v = est.observe(f.base_corners_px, f.ee_corners_px)
            free = MarkerView(f.ee_corners_px, SIDE, est.plane)
            if k < 4 or n_avg == 0:
                assert np.allclose(ee_v.metric, free.metric, rtol=1e-9)
            if k >= 30:
                true_metric = MarkerView(true_corners, SIDE, est.plane).metric
                errs_view.append(np.linalg.norm(ee_v.metric - true_metric))
                errs_free.append(np.linalg.norm(free.metric - true_metric))
        if n_avg:
            assert np.mean(errs_view) < 0.5 * np.mean(errs_free)
    with pytest.raises(InvalidInputError):
        ShapeEstimator(2, cfg.base_mount, cfg.ee_mount, cfg.marker_side_mm, metric_average_frames=-1)


def test_metric_field_follows_a_moving_marker_without_lag():
    """A shape that changes linearly across the image is tracked where a running mean of the same
    memory lags by half its window (the ridge on the gradient leaves a few % of that lag)."""
    G = lambda p: np.array([[1.0 + 1e-3 * p[0], 2e-4 * p[1]], [2e-4 * p[1], 1.2 - 5e-4 * p[1]]])  # noqa: E731
    field = MetricField(memory_frames=100)
    path = [np.array([600.0 + 0.3 * k, 300.0 - 0.2 * k]) for k in range(300)]
    for p in path:
        field.add(p, G(p))
    mean = np.mean([G(p) for p in path[-100:]], axis=0)
    lag_mean = np.max(np.abs(mean - G(path[-1])))
    lag_field = np.max(np.abs(field(path[-1]) - G(path[-1])))
    assert lag_mean > 1e-2 and lag_field < 0.1 * lag_mean, (lag_field, lag_mean)
    assert field.samples == pytest.approx(100.0, rel=0.06)
    with pytest.raises(DegenerateGeometryError):
        MetricField()((0.0, 0.0))
    for bad in (dict(memory_frames=0.5), dict(spread_px=0.0), dict(memory_frames=math.nan)):
        with pytest.raises(InvalidInputError):
            MetricField(**bad)
