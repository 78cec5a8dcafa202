"""Rendered camera frames (render.py) and the ArUco detector core (aruco.py) against the simulator's truth."""
import math
import types

import numpy as np
import pytest

import cv2  # CI must have OpenCV: a missing cv2 is a failure there, not a skip

from origami_arm_vs.vision import aruco  # noqa: E402
from origami_arm_vs.model.arc import wrap_angle  # noqa: E402
from origami_arm_vs.sim.pinhole import CameraPose  # noqa: E402
from origami_arm_vs.errors import ConfigurationError, InvalidInputError  # noqa: E402
from origami_arm_vs.vision.marker import marker_corners, pose_from_corners  # noqa: E402
from origami_arm_vs.sim.render import RenderConfig, _marker_world_poses, render_frame  # noqa: E402
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig  # noqa: E402

TILTS = (0.0, 10.0, 20.0)
N_POSES = 12
SIDE_MM = SimConfig().marker_side_mm


def _drive_to(sim, target, duration_s=10.0):
    """Command each tendon towards its target length (within the actuator limit) for ``duration_s``."""
    vmax = 0.95 * sim.config.actuator_vmax_mm_s
    v = np.clip((np.asarray(target) - sim.tendon_lengths().ravel()) / duration_s, -vmax, vmax)
    sim.step(v, duration_s)


def _scenes(tilt, n=N_POSES, seed=7):
    """(sim ground truth, rendered frame) at n random configurations across the workspace."""
    sim = ArmSimulator(SimConfig(camera_pose=CameraPose(tilt_deg=tilt)))
    g = sim.config.geometry
    rng = np.random.default_rng(seed + int(tilt))
    out = []
    for _ in range(n):
        _drive_to(sim, rng.uniform(g.length_min_mm, g.length_max_mm, 2 * sim.config.n_modules))
        gt = sim.ground_truth()
        out.append((sim, gt, render_frame(sim, RenderConfig(), ground_truth=gt)))
    return out


@pytest.fixture(scope="module")
def detector():
    return aruco.make_detector()


@pytest.fixture(scope="module")
def measured(detector):
    """Per tilt: list of (marker id, centre error px, heading error deg) plus frames and timings."""
    res = {}
    for tilt in TILTS:
        rows, frames = [], []
        for sim, gt, img in _scenes(tilt):
            det = detector.detect(img)
            frames.append((sim, gt, img, det))
            for mid, true in ((0, gt.base_marker_corners_px), (1, gt.ee_marker_corners_px)):
                if mid not in det:
                    rows.append((mid, math.inf, math.inf))
                    continue
                pd, pt = pose_from_corners(det[mid], SIDE_MM), pose_from_corners(true, SIDE_MM)
                rows.append((mid, math.hypot(pd.u - pt.u, pd.v - pt.v),
                             abs(math.degrees(wrap_angle(pd.psi - pt.psi)))))
        res[tilt] = (np.array(rows), frames)
    return res


# ------------------------------------------------------------------------------------ detection
@pytest.mark.parametrize("tilt", TILTS)
def test_both_markers_found_with_their_ids(measured, tilt):
    _, frames = measured[tilt]
    for _, gt, img, det in frames:
        assert set(det) == {0, 1}
        for q in det.values():
            assert q.shape == (4, 2) and q.dtype == float


@pytest.mark.parametrize("tilt", TILTS)
def test_tracking_accuracy_against_ground_truth(measured, tilt):
    rows, _ = measured[tilt]
    centre, heading = rows[:, 1], rows[:, 2]
    assert np.median(centre) < 0.3 and np.max(centre) < 1.0, (np.median(centre), np.max(centre))
    assert np.median(heading) < 0.3, np.median(heading)
    # The base marker never moves and is axis-aligned (half the samples): the moving end-effector
    # marker alone must meet the same bounds. With OpenCV's SUBPIX corners only, its heading error
    # was median 0.19-0.37°, max ~0.55° (each corner slides ~0.2 px along an edge on a rotated
    # marker); the edge-line refinement brings it to ~0.02° (aruco.refine_edges).
    ee = rows[rows[:, 0] == 1]
    assert np.median(ee[:, 1]) < 0.3 and np.max(ee[:, 1]) < 1.0, (np.median(ee[:, 1]), np.max(ee[:, 1]))
    assert np.median(ee[:, 2]) < 0.3 and np.max(ee[:, 2]) < 1.0, (np.median(ee[:, 2]), np.max(ee[:, 2]))


def test_edge_refinement_beats_opencv_corners_alone(measured):
    """Same frames without the refinement: the refinement must lower the EE heading error."""
    plain = aruco.make_detector(edge_refinement=False)
    before, after = [], []
    for _, gt, img, det in measured[0.0][1]:
        pt = pose_from_corners(gt.ee_marker_corners_px, SIDE_MM)
        for out, corners in ((before, plain.detect(img)[1]), (after, det[1])):
            out.append(abs(wrap_angle(pose_from_corners(corners, SIDE_MM).psi - pt.psi)))
    assert np.median(after) < 0.5 * np.median(before), (np.median(before), np.median(after))


def test_edge_refinement_keeps_corners_it_cannot_trust():
    flat = np.full((100, 100), 128, np.uint8)                  # no edge anywhere: no contrast
    q = np.array([[30.0, 30.0], [70.0, 30.0], [70.0, 70.0], [30.0, 70.0]])
    assert np.array_equal(aruco.refine_edges(flat, q), q)
    tiny = q[:1] + 0.1 * (q - q[:1])                           # 4 px marker: too small to profile
    assert np.array_equal(aruco.refine_edges(flat, tiny), tiny)
    img = np.full((100, 100), 255, np.uint8)
    img[30:71, 30:71] = 0                                      # a real black square ...
    shifted = q + 6.0                                          # ... far from the given corners
    assert np.array_equal(aruco.refine_edges(img, shifted), shifted)
    near = aruco.refine_edges(img, q + 0.4)                    # near: pulled onto the square's edges
    assert np.max(np.abs(near - np.array([[29.5, 29.5], [70.5, 29.5], [70.5, 70.5], [29.5, 70.5]]))) < 0.05


def test_workspace_is_covered(measured):
    """The poses are spread out: the end-effector marker moves by well over a marker size."""
    _, frames = measured[0.0]
    c = np.array([gt.ee_marker_corners_px.mean(axis=0) for _, gt, _, _ in frames])
    assert np.ptp(c[:, 0]) > 150 and np.ptp(c[:, 1]) > 100


def test_detection_survives_noise_and_blur(detector):
    for sim, gt, _ in _scenes(10.0, n=3, seed=3):
        img = render_frame(sim, RenderConfig(noise_sigma=3.0, blur_sigma_px=0.8), rng=np.random.default_rng(0),
                           ground_truth=gt)
        det = detector.detect(img)
        assert set(det) == {0, 1}
        for mid, true in ((0, gt.base_marker_corners_px), (1, gt.ee_marker_corners_px)):
            pd, pt = pose_from_corners(det[mid], SIDE_MM), pose_from_corners(true, SIDE_MM)
            assert math.hypot(pd.u - pt.u, pd.v - pt.v) < 1.0


@pytest.mark.parametrize("tilt", TILTS)
def test_no_detection_without_markers(detector, tilt):
    for sim, gt, _ in _scenes(tilt, n=2, seed=11):
        cfg = RenderConfig(draw_markers=False, obstacles=((300.0, 400.0, 60.0), (900.0, 300.0, 40.0)),
                           noise_sigma=2.0)
        assert detector.detect(render_frame(sim, cfg, rng=np.random.default_rng(1), ground_truth=gt)) == {}


def test_no_detection_on_pure_noise(detector):
    rng = np.random.default_rng(5)
    assert detector.detect(rng.integers(0, 256, (720, 1280, 3), dtype=np.uint8)) == {}
    noisy_gray = np.clip(128 + 40 * rng.standard_normal((720, 1280)), 0, 255).astype(np.uint8)
    assert detector.detect(noisy_gray) == {}
    assert detector.detect(np.zeros((4, 4), np.uint8)) == {}


# ------------------------------------------------------------------------------------- rendering
def test_frame_format_and_markers_on_top_of_the_body():
    sim = ArmSimulator(SimConfig())
    sim.step([6.0, 12.0, 12.0, 4.0], 6.0)
    gt = sim.ground_truth()
    img = render_frame(sim, RenderConfig(), ground_truth=gt)
    assert img.shape == (720, 1280, 3) and img.dtype == np.uint8
    # The body passes under the end-effector marker (mount offset -20 mm): inside the quiet zone
    # (shrunk by 1.5 px against anti-aliasing) every pixel is gray, i.e. no module colour shows.
    _, pose_ee = _marker_world_poses(sim, gt)
    quiet = sim.project(marker_corners(pose_ee.position, pose_ee.psi, SIDE_MM + 2 * RenderConfig().quiet_zone_mm))
    mask = np.zeros(img.shape[:2], np.uint8)
    cv2.fillConvexPoly(mask, np.round(quiet).astype(np.int32), 255)
    mask = cv2.erode(mask, np.ones((5, 5), np.uint8))
    pix = img[mask > 0].astype(int)
    assert pix.size and np.all(np.ptp(pix, axis=1) <= 2)
    # ... while the body is visible outside it (orange module 1 next to the base).
    b = gt.arcs_mm[0].point(0.5 * gt.arcs_mm[0].s)
    u, v = np.round(sim.project(b[None])[0]).astype(int)
    assert tuple(img[v, u]) == RenderConfig().module_colours[0]
    # Inside the black border cell next to corner 0: black.
    q = gt.ee_marker_corners_px
    p = q[0] + (q[2] - q[0]) / 12.0
    assert img[int(round(p[1])), int(round(p[0]))].max() < 40


def test_noise_is_reproducible_and_markers_can_be_hidden():
    sim = ArmSimulator(SimConfig())
    cfg = RenderConfig(noise_sigma=4.0, blur_sigma_px=0.5)
    a = render_frame(sim, cfg, rng=np.random.default_rng(3))
    b = render_frame(sim, cfg, rng=np.random.default_rng(3))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, render_frame(sim, cfg, rng=np.random.default_rng(4)))
    clean = render_frame(sim, RenderConfig())
    assert abs(float(a.astype(float).mean() - clean.astype(float).mean())) < 1.0
    hidden = render_frame(sim, RenderConfig(draw_markers=False))
    assert cv2.cvtColor(hidden, cv2.COLOR_BGR2GRAY).min() > 50  # no black marker cells anywhere


def test_render_config_validation():
    with pytest.raises(ConfigurationError, match="DICT_4X4_50"):
        RenderConfig(marker_dictionary="DICT_9X9_1")
    with pytest.raises(ConfigurationError):
        RenderConfig(base_id=3, ee_id=3)
    with pytest.raises(ConfigurationError):
        RenderConfig(supersample=0)
    with pytest.raises(ConfigurationError):
        RenderConfig(noise_sigma=-1.0)
    with pytest.raises(ConfigurationError):
        RenderConfig(obstacles=((1.0, 2.0, -3.0),))


# --------------------------------------------------------------------------------- aruco module
def _with_quiet_zone(img, pad):
    return cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)


def test_marker_image_and_self_detection(detector):
    img = aruco.marker_image("DICT_4X4_50", 7, 60)
    assert img.shape == (60, 60) and img.dtype == np.uint8
    assert set(np.unique(img)) <= {0, 255}
    assert img[:10].max() == 0 and img[:, :10].max() == 0  # one black border cell (10 px) all round
    det = detector.detect(_with_quiet_zone(img, 20))
    assert list(det) == [7]
    # ArUco order: the image's top-left corner first, clockwise on screen (pixel-centre coordinates).
    expected = np.array([[19.5, 19.5], [79.5, 19.5], [79.5, 79.5], [19.5, 79.5]])
    assert np.abs(det[7] - expected).max() < 1.0
    wide = aruco.marker_image("DICT_4X4_50", 7, 80, border_bits=2)
    assert wide[:20].max() == 0


def test_marker_image_errors():
    with pytest.raises(ConfigurationError, match="DICT_4X4_50"):
        aruco.marker_image("DICT_4x4_50", 0, 60)
    with pytest.raises(InvalidInputError):
        aruco.marker_image("DICT_4X4_50", 50, 60)  # ids 0..49
    with pytest.raises(InvalidInputError):
        aruco.marker_image("DICT_4X4_50", -1, 60)
    with pytest.raises(InvalidInputError):
        aruco.marker_image("DICT_4X4_50", 1.5, 60)
    with pytest.raises(InvalidInputError):
        aruco.marker_image("DICT_4X4_50", 0, 5)  # fewer pixels than cells
    with pytest.raises(InvalidInputError):
        aruco.marker_image("DICT_4X4_50", 0, 60, border_bits=0)


def test_make_detector_options_and_errors():
    assert "DICT_4X4_50" in aruco.dictionary_names() and "DICT_6X6_250" in aruco.dictionary_names()
    with pytest.raises(ConfigurationError, match="valid: .*DICT_4X4_50"):
        aruco.make_detector("DICT_4X4_51")
    with pytest.raises(ConfigurationError, match="SUBPIX"):
        aruco.make_detector(corner_refinement="BEST")
    with pytest.raises(ConfigurationError, match="cornerRefinementWinSize"):
        aruco.make_detector(params={"cornerRefinementWindow": 3})
    img = _with_quiet_zone(aruco.marker_image("DICT_6X6_250", 123, 80), 20)
    for method in aruco.CORNER_REFINEMENTS:
        det = aruco.make_detector("DICT_6X6_250", method, params={"minMarkerPerimeterRate": 0.01})
        assert list(det.detect(img)) == [123], method
    assert aruco.make_detector("DICT_4X4_50").detect(img) == {}  # other dictionary


def test_detect_input_forms(detector):
    gray = _with_quiet_zone(aruco.marker_image("DICT_4X4_50", 3, 60), 20)
    bgr = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    bgra = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGRA)
    ref = detector.detect(gray)
    for img in (bgr, bgra, gray[:, :, None]):
        out = detector.detect(img)
        assert list(out) == [3] and np.allclose(out[3], ref[3])
    for bad in (gray.astype(float), np.zeros((10, 10, 2), np.uint8), np.zeros(10, np.uint8)):
        with pytest.raises(InvalidInputError):
            detector.detect(bad)


def test_duplicate_id_keeps_the_largest(detector):
    small = _with_quiet_zone(aruco.marker_image("DICT_4X4_50", 4, 48), 12)
    big = _with_quiet_zone(aruco.marker_image("DICT_4X4_50", 4, 96), 24)
    canvas = np.full((200, 300), 255, np.uint8)
    canvas[10:10 + small.shape[0], 10:10 + small.shape[1]] = small
    canvas[10:10 + big.shape[0], 120:120 + big.shape[1]] = big
    out = detector.detect(canvas)
    assert list(out) == [4] and out[4][:, 0].min() > 120


def _legacy_aruco():
    """A stand-in for OpenCV 4.6's cv2.aruco: module functions only, no ArucoDetector/generateImageMarker."""
    real = cv2.aruco
    ns = types.SimpleNamespace()
    for name in dir(real):
        if name.startswith(("DICT_", "CORNER_REFINE_")):
            setattr(ns, name, getattr(real, name))
    calls = {"detect": 0, "draw": 0}
    ns.getPredefinedDictionary = real.getPredefinedDictionary
    ns.DetectorParameters_create = real.DetectorParameters

    def detectMarkers(image, dictionary, parameters=None):  # noqa: N802 (OpenCV's name)
        calls["detect"] += 1
        return real.ArucoDetector(dictionary, parameters).detectMarkers(image)

    def drawMarker(dictionary, marker_id, side, borderBits=1):  # noqa: N802,N803
        calls["draw"] += 1
        return real.generateImageMarker(dictionary, marker_id, side, borderBits=borderBits)

    ns.detectMarkers, ns.drawMarker, ns.calls = detectMarkers, drawMarker, calls
    return ns


def test_old_opencv_api_shim(monkeypatch, detector):
    new_img = aruco.marker_image("DICT_4X4_50", 9, 60)
    frame = _with_quiet_zone(new_img, 20)
    ref = detector.detect(frame)
    legacy = _legacy_aruco()
    monkeypatch.setattr(aruco, "_aruco", lambda: legacy)
    det = aruco.make_detector("DICT_4X4_50", "SUBPIX", params={"cornerRefinementWinSize": 5})
    assert det.legacy and not detector.legacy
    out = det.detect(frame)
    assert legacy.calls["detect"] == 1
    assert list(out) == [9] and np.allclose(out[9], ref[9])
    assert np.array_equal(aruco.marker_image("DICT_4X4_50", 9, 60), new_img)
    assert legacy.calls["draw"] == 1
    with pytest.raises(ConfigurationError):
        aruco.make_detector("DICT_NOPE")


@pytest.mark.parametrize("n", [3, 5])
def test_each_of_n_modules_is_drawn_in_its_own_colour_and_both_markers_are_found(n):
    cfg = SimConfig(n_modules=n, offset_error=(0.0,) * n, actuator_gain_error=(0.0,) * n)
    sim = ArmSimulator(cfg)
    sim.step([4.0, 6.0] * n, 6.0 / n)           # every module grown a little, bent a little; the tip in view
    gt = sim.ground_truth()
    img = render_frame(sim, RenderConfig(), ground_truth=gt)
    colours = RenderConfig().module_colours[:n]
    assert len(set(colours)) == n
    for i, arc in enumerate(gt.arcs_mm):
        u, v = np.round(sim.project(arc.point(0.5 * arc.s)[None])[0]).astype(int)
        assert tuple(img[v, u]) == colours[i], (i, tuple(img[v, u]))
    found = aruco.make_detector().detect(img)
    assert set(found) >= {0, 1}
