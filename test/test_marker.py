"""Marker corners, pose from corners (similarity, affine and projective views), marker mounts."""
import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from origami_arm_vs.model.arc import Pose, rotation, wrap_angle
from origami_arm_vs.errors import DegenerateGeometryError, InvalidInputError
from origami_arm_vs.vision.marker import MarkerMount, MarkerPose, marker_corners, pose_from_corners

coords = st.floats(-500, 500)
angles = st.floats(-4 * math.pi, 4 * math.pi)
sides = st.floats(5, 80)


def angle_diff(a, b):
    return abs(wrap_angle(a - b))


def test_corner_order_and_numbers():
    q = marker_corners((10.0, 20.0), 0.0, 4.0)
    np.testing.assert_allclose(q, [[8, 18], [12, 18], [12, 22], [8, 22]])
    # Heading pi/2: marker x points along +v, so corner 0 -> 1 runs down the image.
    q = marker_corners((0.0, 0.0), math.pi / 2, 2.0)
    np.testing.assert_allclose(q, [[1, -1], [1, 1], [-1, 1], [-1, -1]], atol=1e-15)


def test_pose_from_axis_aligned_square():
    m = pose_from_corners([[0, 0], [40, 0], [40, 40], [0, 40]], 20.0)
    assert (m.u, m.v, m.psi, m.px_per_mm) == pytest.approx((20.0, 20.0, 0.0, 2.0))


def test_centre_is_diagonal_intersection_not_corner_mean():
    # A trapezoid (keystoned square): the diagonals cross at v = 40 * 60 / (60 + 20) = 30, while the
    # corner mean sits at v = 20.
    q = [[-30, 0], [30, 0], [10, 40], [-10, 40]]
    m = pose_from_corners(q, 10.0)
    assert (m.u, m.v) == pytest.approx((0.0, 30.0))
    assert m.psi == pytest.approx(0.0)
    assert m.px_per_mm == pytest.approx((60 + 20 + 2 * math.hypot(20, 40)) / 4 / 10.0)


@given(coords, coords, angles, sides, st.floats(0.2, 10), angles, coords, coords)
def test_similarity_view_recovers_centre_heading_scale(x, y, heading, side, k, phi, tx, ty):
    world = marker_corners((x, y), heading, side)
    view = lambda p: k * (np.asarray(p) @ rotation(phi).T) + [tx, ty]
    m = pose_from_corners(view(world), side)
    np.testing.assert_allclose([m.u, m.v], view([x, y]), atol=1e-7 * (1 + k * 1000))
    assert angle_diff(m.psi, heading + phi) < 1e-9
    assert m.px_per_mm == pytest.approx(k, rel=1e-9)


@given(coords, coords, angles, sides,
       st.floats(0.3, 3), st.floats(0.3, 3), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), coords, coords)
def test_affine_view_recovers_centre_heading_scale(x, y, heading, side, a11, a22, a12, a21, tx, ty):
    A = np.array([[a11, a12], [a21, a22]])
    assume(np.linalg.det(A) > 0.1)
    view = lambda p: np.asarray(p) @ A.T + [tx, ty]
    m = pose_from_corners(view(marker_corners((x, y), heading, side)), side)
    np.testing.assert_allclose([m.u, m.v], view([x, y]), atol=1e-6)
    ex, ey = rotation(heading)[:, 0], rotation(heading)[:, 1]
    axe = A @ ex
    assert angle_diff(m.psi, math.atan2(axe[1], axe[0])) < 1e-9
    # Parallel sides stay equal under an affine map: mean side = (|A ex| + |A ey|) / 2 per mm.
    assert m.px_per_mm == pytest.approx(0.5 * (np.linalg.norm(A @ ex) + np.linalg.norm(A @ ey)), rel=1e-9)


@given(st.floats(-100, 100), st.floats(-100, 100), angles, sides,
       st.floats(-2e-3, 2e-3), st.floats(-2e-3, 2e-3), st.floats(0.5, 2))
def test_projective_view_maps_centre_to_centre(x, y, heading, side, h31, h32, k):
    H = np.array([[k, 0.1, 5.0], [-0.05, k, -3.0], [h31, h32, 1.0]])
    def view(p):
        p = np.atleast_2d(p)
        w = np.hstack([p, np.ones((len(p), 1))]) @ H.T
        assert np.all(w[:, 2] > 0)
        return w[:, :2] / w[:, 2:]
    m = pose_from_corners(view(marker_corners((x, y), heading, side)), side)
    np.testing.assert_allclose([m.u, m.v], view([x, y])[0], atol=1e-7)


def test_corner_noise_averaged_in_heading():
    rng = np.random.default_rng(1)
    q0 = marker_corners((300.0, 200.0), 0.4, 60.0)
    psis = [pose_from_corners(q0 + rng.normal(0, 0.5, (4, 2)), 30.0).psi for _ in range(4000)]
    # Heading from the sum of two 60 px edges, each end with sigma 0.5 px: sigma = 0.5 / 60 rad.
    assert np.std(psis) == pytest.approx(0.5 / 60.0, rel=0.05)
    assert np.mean(psis) == pytest.approx(0.4, abs=3e-4)


@pytest.mark.parametrize("corners, err", [
    ([[0, 0], [10, 0], [0, 10], [10, 10]], InvalidInputError),          # bow tie (2 and 3 swapped)
    ([[0, 0], [10, 0], [2, 2], [0, 10]], InvalidInputError),            # concave
    ([[0, 0], [0, 10], [10, 10], [10, 0]], InvalidInputError),          # mirrored (counter-clockwise on screen)
    ([[0, 0], [10, 0], [20, 0], [30, 0]], DegenerateGeometryError),     # collinear
    ([[5, 5]] * 4, DegenerateGeometryError),                            # collapsed
    ([[0, 0], [10, 0], [10, np.nan], [0, 10]], InvalidInputError),
    ([[0, 0], [10, 0], [10, 10]], InvalidInputError),                   # three corners
])
def test_bad_quads_rejected(corners, err):
    with pytest.raises(err):
        pose_from_corners(corners, 10.0)


def test_bad_side_and_marker_pose_rejected():
    q = marker_corners((0.0, 0.0), 0.0, 10.0)
    for side in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(InvalidInputError):
            pose_from_corners(q, side)
    with pytest.raises(InvalidInputError):
        marker_corners((0.0, 0.0), 0.0, 0.0)
    with pytest.raises(InvalidInputError):
        MarkerPose(0.0, 0.0, 0.0, 0.0)
    with pytest.raises(InvalidInputError):
        MarkerPose(0.0, math.nan, 0.0, 1.0)


def test_mount_numbers():
    # EE mount: backbone point 20 mm behind the marker centre along the marker x-axis.
    m = MarkerPose(100.0, 200.0, math.pi / 2, 2.0)
    b = MarkerMount(offset_mm=(-20.0, 0.0)).backbone_pose(m)
    assert (b.u, b.v, b.psi) == pytest.approx((100.0, 160.0, math.pi / 2))
    # Marker turned 90° against the tangent, backbone point 5 mm along marker y.
    b = MarkerMount(offset_mm=(0.0, 5.0), angle_rad=math.pi / 2).backbone_pose(MarkerPose(0.0, 0.0, 0.0, 3.0))
    assert (b.u, b.v, b.psi) == pytest.approx((0.0, 15.0, -math.pi / 2))
    w = MarkerMount(offset_mm=(-20.0, 0.0)).marker_pose_world(Pose(0.0, 160.0, math.pi / 2))
    assert (w.u, w.v, w.psi, w.px_per_mm) == pytest.approx((0.0, 180.0, math.pi / 2, 1.0))
    default = MarkerMount().backbone_pose(m)
    assert (default.u, default.v, default.psi) == pytest.approx((100.0, 200.0, math.pi / 2))


mounts = st.builds(MarkerMount, offset_mm=st.tuples(st.floats(-50, 50), st.floats(-50, 50)), angle_rad=angles)


@given(mounts, coords, coords, angles)
def test_mount_round_trip_world(mount, x, y, psi):
    b = Pose(x, y, psi)
    back = mount.backbone_pose(mount.marker_pose_world(b))
    np.testing.assert_allclose([back.u, back.v], [x, y], atol=1e-9)
    assert angle_diff(back.psi, psi) < 1e-12
    m = MarkerPose(x, y, wrap_angle(psi), 1.0)
    again = mount.marker_pose_world(mount.backbone_pose(m))
    np.testing.assert_allclose([again.u, again.v], [x, y], atol=1e-9)
    assert angle_diff(again.psi, m.psi) < 1e-12


@given(mounts, coords, coords, angles, sides, st.floats(0.3, 5), angles, coords, coords)
def test_mount_through_corners_under_similarity_view(mount, x, y, psi, side, k, phi, tx, ty):
    # The whole tracker path for an untilted camera: backbone (mm) -> marker in the plane ->
    # corners -> image -> marker pose -> backbone pose (px) = the image of the backbone pose.
    view = lambda p: k * (np.asarray(p) @ rotation(phi).T) + [tx, ty]
    w = mount.marker_pose_world(Pose(x, y, psi))
    m = pose_from_corners(view(marker_corners(w.position, w.psi, side)), side)
    b = mount.backbone_pose(m)
    np.testing.assert_allclose([b.u, b.v], view([x, y]), atol=1e-6)
    assert angle_diff(b.psi, psi + phi) < 1e-9
