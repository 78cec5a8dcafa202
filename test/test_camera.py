"""Pinhole camera: hand-computed numbers, invariants, and a cross-check against cv2.projectPoints."""
import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from origami_arm_vs.model.arc import Pose, chain, chain_points
from origami_arm_vs.sim.pinhole import CameraPose, Intrinsics, PinholeCamera
from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.vision.marker import MarkerMount, marker_corners

try:  # the cross-check needs OpenCV, the core does not
    import cv2
except ImportError:
    cv2 = None

F_OVER_D = 920.0 / 650.0  # default px/mm of the untilted camera

poses = st.builds(
    CameraPose,
    target_mm=st.tuples(st.floats(-200, 200), st.floats(0, 400)),
    distance_mm=st.floats(300, 1500),
    tilt_deg=st.floats(-40, 40),
    pan_deg=st.floats(-40, 40),
    roll_deg=st.floats(-180, 180),
)
dists = st.tuples(st.floats(-0.3, 0.3), st.floats(-0.1, 0.1), st.floats(-0.005, 0.005),
                  st.floats(-0.005, 0.005), st.floats(-0.05, 0.05))


def test_intrinsics_matrix_defaults():
    k = Intrinsics()
    assert (k.width, k.height) == (1280, 720)
    np.testing.assert_array_equal(k.matrix(), [[920.0, 0, 640.0], [0, 920.0, 360.0], [0, 0, 1]])
    assert k.dist == (0.0,) * 5


def test_untilted_default_pose_is_identity_rotation():
    cam = PinholeCamera()
    np.testing.assert_allclose(cam.R, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(cam.t, [0.0, -230.0, 650.0], atol=1e-12)
    np.testing.assert_allclose(cam.centre_mm, [0.0, 230.0, -650.0], atol=1e-12)


def test_untilted_projection_hand_numbers():
    cam = PinholeCamera()
    px = cam.project([[0.0, 0.0], [0.0, 230.0], [100.0, 300.0], [-50.0, 80.0]])
    expected = [
        [640.0, 360.0 - 920.0 * 230.0 / 650.0],      # base: (640, 34.46) near the top centre
        [640.0, 360.0],                               # the target hits the principal point
        [640.0 + 920.0 * 100.0 / 650.0, 360.0 + 920.0 * 70.0 / 650.0],
        [640.0 - 920.0 * 50.0 / 650.0, 360.0 - 920.0 * 150.0 / 650.0],
    ]
    np.testing.assert_allclose(px, expected, atol=1e-9)
    np.testing.assert_allclose(px[0], [640.0, 34.461538461538], atol=1e-9)
    # A 3-D point 100 mm nearer the camera scales by 650/550.
    np.testing.assert_allclose(cam.project([[55.0, 230.0, -100.0]]), [[640.0 + 920.0 * 55.0 / 550.0, 360.0]])


def test_untilted_scale_is_uniform():
    cam = PinholeCamera()
    pts = np.array([[0.0, 0.0], [150.0, 420.0], [-300.0, 100.0]])
    np.testing.assert_allclose(cam.px_per_mm_at(pts), F_OVER_D, rtol=1e-12)
    assert cam.px_per_mm_at([0.0, 0.0]) == pytest.approx(F_OVER_D, rel=1e-12)
    J = cam.jacobian(pts)
    assert J.shape == (3, 2, 2)
    np.testing.assert_allclose(J, np.broadcast_to(F_OVER_D * np.eye(2), (3, 2, 2)), atol=1e-12)


def test_tilt_moves_camera_to_tip_side_and_scales_far_end_up():
    cam = PinholeCamera(pose=CameraPose(tilt_deg=25.0))
    d = 650.0
    np.testing.assert_allclose(cam.centre_mm, [0.0, 230.0 + d * math.sin(math.radians(25)),
                                              -d * math.cos(math.radians(25))], atol=1e-9)
    base, tip = cam.px_per_mm_at([0.0, 0.0]), cam.px_per_mm_at([0.0, 440.0])
    assert tip > 1.2 * base  # clearly non-similar (about 1.47 here)
    # Depth along the optical axis decides the scale: check one value by hand. A plane point at
    # (0, y) has depth z = d - (y - 230) sin(tilt); along x the scale is f / z.
    z = d - (440.0 - 230.0) * math.sin(math.radians(25))
    assert cam.jacobian([[0.0, 440.0]])[0, 0, 0] == pytest.approx(920.0 / z, rel=1e-12)


@given(poses)
def test_target_always_hits_principal_point(pose):
    cam = PinholeCamera(pose=pose)
    np.testing.assert_allclose(cam.project([pose.target_mm]), [[640.0, 360.0]], atol=1e-7)
    assert np.linalg.norm(cam.centre_mm - [*pose.target_mm, 0.0]) == pytest.approx(pose.distance_mm, rel=1e-12)
    np.testing.assert_allclose(cam.R @ cam.R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(cam.R) == pytest.approx(1.0)


@given(poses, dists, st.floats(-250, 250), st.floats(-50, 500))
def test_jacobian_matches_finite_differences(pose, dist, x, y):
    cam = PinholeCamera(Intrinsics(dist=dist), pose)
    p = np.array([x, y, 0.0])
    # Only points well in front of the camera: near its image plane the projection (rightly)
    # refuses, and finite differences there are meaningless.
    assume((cam.R @ p + cam.t)[2] > 50.0)
    h = 1e-4
    num = np.stack([(cam.project([p + h * e]) - cam.project([p - h * e]))[0] / (2 * h) for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(cam.jacobian([p])[0], num, rtol=1e-5, atol=1e-6)


def test_radial_distortion_hand_number():
    cam = PinholeCamera(Intrinsics(dist=(0.1, 0.0, 0.0, 0.0, 0.0)))
    # Normalised point a = 130/650 = 0.2, r² = 0.04: radial factor 1.004.
    px = cam.project([[130.0, 230.0]])
    np.testing.assert_allclose(px, [[640.0 + 920.0 * 0.2 * 1.004, 360.0]], atol=1e-9)


def test_default_view_contains_the_grown_arm_for_moderate_bends():
    cam = PinholeCamera()
    base = Pose(0.0, 0.0, math.pi / 2)
    mount = MarkerMount(offset_mm=(-20.0, 0.0))
    for th1 in np.radians([-60, -30, 0, 30, 60]):
        for th2 in np.radians([-60, -30, 0, 30, 60]):
            arcs = chain(base, [(200.0, th1 / 200.0), (200.0, th2 / 200.0)])
            m = mount.marker_pose_world(arcs[-1].tip())
            pts = np.vstack([chain_points(arcs), marker_corners(m.position, m.psi, 30.0),
                             marker_corners((0.0, 0.0), math.pi / 2, 30.0)])
            px = cam.project(pts)
            assert np.all((px[:, 0] >= 0) & (px[:, 0] < 1280) & (px[:, 1] >= 0) & (px[:, 1] < 720)), \
                (math.degrees(th1), math.degrees(th2))
    # Straight and fully grown: the EE marker's far edge (tip + 20 + 15 mm) at v = 360 + 920 (435 - 230)/650.
    arcs = chain(base, [(200.0, 0.0), (200.0, 0.0)])
    m = mount.marker_pose_world(arcs[-1].tip())
    far = cam.project(marker_corners(m.position, m.psi, 30.0))[:, 1].max()
    assert far == pytest.approx(360.0 + 920.0 * (435.0 - 230.0) / 650.0)


def test_behind_camera_and_bad_input_rejected():
    cam = PinholeCamera()
    with pytest.raises(InvalidInputError, match="behind"):
        cam.project([[0.0, 230.0, -700.0]])
    with pytest.raises(InvalidInputError, match="behind"):
        cam.project([[0.0, 230.0, -650.0]])  # on the camera centre
    with pytest.raises(InvalidInputError):
        cam.project([[np.nan, 0.0]])
    with pytest.raises(InvalidInputError):
        cam.project(np.zeros((3, 4)))


@pytest.mark.parametrize("kwargs", [dict(fx=0.0), dict(width=0), dict(dist=(0.1, 0.0)), dict(cy=math.inf)])
def test_bad_intrinsics(kwargs):
    with pytest.raises(ConfigurationError):
        Intrinsics(**kwargs)


@pytest.mark.parametrize("kwargs", [dict(distance_mm=0.0), dict(tilt_deg=90.0), dict(target_mm=(0.0, math.nan))])
def test_bad_camera_pose(kwargs):
    with pytest.raises(ConfigurationError):
        CameraPose(**kwargs)


@pytest.mark.skipif(cv2 is None, reason="opencv-python-headless not installed in this interpreter")
@given(poses, dists, st.lists(st.tuples(st.floats(-250, 250), st.floats(-50, 500), st.floats(-100, 100)),
                              min_size=1, max_size=8))
def test_matches_cv2_project_points(pose, dist, pts):
    k = Intrinsics(dist=dist)
    cam = PinholeCamera(k, pose)
    p = np.array(pts, dtype=float)
    assume(np.all((p @ cam.R.T + cam.t)[:, 2] > 50.0))  # in front of the camera
    # OpenCV gets the points already in the camera frame (zero rvec, tvec): going through
    # cv2.Rodrigues(cam.R) loses ~1e-8 rad, which the distortion polynomial amplifies to several
    # thousandths of a pixel far off-axis (0.0067 px seen), and a tolerance loose enough for that
    # would hide a real model error. The pose itself is checked by the hand-number and
    # principal-point tests above; this one checks projection and distortion against OpenCV.
    cam_frame = p @ cam.R.T + cam.t
    ref, _ = cv2.projectPoints(cam_frame.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k.matrix(), np.array(k.dist))
    np.testing.assert_allclose(cam.project(p), ref.reshape(-1, 2), rtol=1e-9, atol=1e-6)


@given(poses, dists, st.floats(-300, 300), st.floats(-100, 500))
def test_float_paths_match_the_array_ones(pose, dist, x, y):
    """project_xy / jacobian_xy (the simulator's per-frame path) are project / jacobian in floats."""
    cam = PinholeCamera(Intrinsics(dist=dist), pose)
    try:
        ref = cam.project(np.array([[x, y]]))[0]
    except InvalidInputError:
        with pytest.raises(InvalidInputError):
            cam.project_xy([(x, y)])
        return
    assert cam.project_xy([(x, y)])[0] == pytest.approx(tuple(ref), rel=1e-12, abs=1e-9)
    assert np.allclose(cam.jacobian_xy(x, y), cam.jacobian(np.array([[x, y]]))[0], rtol=1e-12, atol=1e-12)
