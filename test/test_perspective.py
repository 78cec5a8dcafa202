"""Plane perspective from markers: exact offsets under a tilted camera, round trips, and the
shape estimator against the simulator's ground truth."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from origami_arm_vs.camera import CameraPose, PinholeCamera
from origami_arm_vs.errors import CalibrationError, DegenerateGeometryError, InvalidInputError
from origami_arm_vs.marker import marker_corners
from origami_arm_vs.perspective import MarkerView, PlaneScale, quad_area
from origami_arm_vs.shape import ShapeEstimator, calibrate_tip_offset
from origami_arm_vs.simulator import ArmSimulator, SimConfig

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
