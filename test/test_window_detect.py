"""Detector.detect_windows and refine_edges_many (vision/aruco.py), the detection window tracking asks
for: only the expected ids, a crop's contours filtered as in the frame it was cut from, the edge
refinement of every window's marker in one batch. Real OpenCV on rendered frames."""
import types

import numpy as np
import pytest

import cv2  # CI must have OpenCV: a missing cv2 is a failure there, not a skip

from origami_arm_vs.errors import InvalidInputError
from origami_arm_vs.vision import aruco
from origami_arm_vs.vision import window_tracker as wt
from origami_arm_vs.sim.pinhole import CameraPose
from origami_arm_vs.sim.render import RenderConfig, render_frame
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig


@pytest.fixture(scope="module")
def detector():
    return aruco.make_detector()


def _frames(n=12, tilt=15.0, seed=3, cfg=RenderConfig()):
    """n rendered frames of the arm at random configurations across the workspace."""
    sim = ArmSimulator(SimConfig(camera_pose=CameraPose(tilt_deg=tilt)))
    g = sim.config.geometry
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        target = rng.uniform(g.length_min_mm, g.length_max_mm, 2 * sim.config.n_modules)
        sim.step(np.clip((target - sim.tendon_lengths().ravel()) / 5.0, -8.0, 8.0), 5.0)
        out.append(render_frame(sim, cfg, rng=np.random.default_rng(i)))
    return out


@pytest.mark.parametrize("cfg", [RenderConfig(), RenderConfig(noise_sigma=3.0, blur_sigma_px=0.8)])
def test_a_crop_filtered_as_its_frame_gives_the_crops_corners(detector, cfg):
    """The frame's contour-length filter on a crop drops only contours smaller than the marker's:
    the same corners as detecting on the crop with its own (looser) filter, to float precision."""
    n = 0
    for img in _frames(cfg=cfg):
        full = detector.detect(img)
        assert set(full) == {0, 1}
        for i, q in full.items():
            x0, y0, x1, y1 = wt.window_box(q, img.shape, wt.WindowConfig())
            crop = img[y0:y1, x0:x1]
            own = detector.detect(crop)
            out = detector.detect_windows(img, [((x0, y0, x1, y1), (i,))])[0]
            assert list(out) == [i]
            assert np.max(np.abs(out[i] - own[i])) < 1e-6, (i, out[i] - own[i])
            # and the full frame's, to the edge refinement's sampling grid (window_tracker docstring)
            assert np.max(np.abs(out[i] + [x0, y0] - q)) < 5e-3
            n += 1
    assert n == 24


def test_several_windows_at_once_are_each_window_alone(detector):
    """One call for both markers' windows (one batch of edge refinement) gives each window's corners."""
    for img in _frames(4):
        full = detector.detect(img)
        windows = [(wt.window_box(full[i], img.shape, wt.WindowConfig()), (i,)) for i in (1, 0)]
        both = detector.detect_windows(img, windows)
        for (box, ids), out in zip(windows, both):
            alone = detector.detect_windows(img, [(box, ids)])[0]
            assert list(out) == list(ids) and np.array_equal(out[ids[0]], alone[ids[0]])
    with pytest.raises(InvalidInputError, match="window"):
        detector.detect_windows(img, [((-1, 0, 50, 50), (0,))])
    with pytest.raises(InvalidInputError, match="window"):
        detector.detect_windows(img, [((10, 0, 10, 50), (0,))])
    assert detector.detect_windows(img, [((0, 0, 5, 5), (0,))]) == [{}]       # too small for ArUco


def test_refine_edges_many_is_refine_edges_per_marker():
    """Batched or not, the same corners, fallbacks included (a flat image, a too small marker)."""
    img = np.full((120, 200), 255, np.uint8)
    img[30:71, 30:71] = 0
    img[40:91, 110:161] = 0
    flat = np.full((100, 100), 128, np.uint8)
    q = np.array([[30.0, 30.0], [70.0, 30.0], [70.0, 70.0], [30.0, 70.0]])
    pairs = [(img, q + 0.4), (flat, q), (img, q[:1] + 0.1 * (q - q[:1])), (img, (q - 30) * 1.25 + [110.3, 40.2]),
             (img, q + 6.0)]
    many = aruco.refine_edges_many(pairs)
    assert len(many) == len(pairs)
    for (g, c), out in zip(pairs, many):
        assert np.array_equal(out, aruco.refine_edges(g, c))
    assert np.array_equal(many[1], q) and np.array_equal(many[4], q + 6.0)        # kept: no edge, too far
    assert np.max(np.abs(many[0] - [[29.5, 29.5], [70.5, 29.5], [70.5, 70.5], [29.5, 70.5]])) < 0.05
    assert np.max(np.abs(many[3] - [[109.5, 39.5], [160.5, 39.5], [160.5, 90.5], [109.5, 90.5]])) < 0.05
    assert aruco.refine_edges_many([]) == []


def test_only_the_expected_ids_are_refined_and_returned(detector, monkeypatch):
    img = _frames(1)[0]
    full = detector.detect(img)
    calls = []
    real = aruco.refine_edges_many
    monkeypatch.setattr(aruco, "refine_edges_many", lambda pairs: calls.extend(pairs) or real(pairs))
    h, w = img.shape[:2]
    # a window covering the frame: detect for its ids
    out = detector.detect_windows(img, [((0, 0, w, h), (1, 7))])[0]
    assert list(out) == [1] and np.array_equal(out[1], full[1]) and len(calls) == 1
    assert detector.detect_windows(img, [((0, 0, w, h), ())]) == [{}] and len(calls) == 1
    both = detector.detect_windows(img, [((0, 0, w, h), (0, 1))])[0]
    assert set(both) == {0, 1} and all(np.array_equal(both[k], full[k]) for k in full)


def test_the_crop_filter_does_not_leak_into_detect(detector):
    """detect_windows' per-box filter lives in its own parameters: detect keeps the configured ones."""
    img = _frames(1)[0]
    before = detector.detect(img)
    q = before[1]
    x0, y0, x1, y1 = wt.window_box(q, img.shape, wt.WindowConfig())
    detector.detect_windows(img, [((x0, y0, x1, y1), (1,))])
    assert detector._parameters.minMarkerPerimeterRate == pytest.approx(0.03)
    after = detector.detect(img)
    assert all(np.array_equal(before[k], after[k]) for k in before)


def test_detect_windows_on_the_old_opencv_api(monkeypatch, detector):
    """OpenCV 4.6 takes the parameters per call: the crop's filter goes with them."""
    img = _frames(1)[0]
    q = detector.detect(img)[0]
    x0, y0, x1, y1 = wt.window_box(q, img.shape, wt.WindowConfig())
    crop = img[y0:y1, x0:x1]
    real = cv2.aruco
    seen = []
    ns = types.SimpleNamespace(**{n: getattr(real, n) for n in dir(real) if n.startswith(("DICT_", "CORNER_REFINE_"))})
    ns.getPredefinedDictionary = real.getPredefinedDictionary
    ns.DetectorParameters_create = real.DetectorParameters

    def detectMarkers(image, dictionary, parameters=None):  # noqa: N802 (OpenCV's name)
        seen.append(parameters.minMarkerPerimeterRate)
        return real.ArucoDetector(dictionary, parameters).detectMarkers(image)

    ns.detectMarkers = detectMarkers
    monkeypatch.setattr(aruco, "_aruco", lambda: ns)
    legacy = aruco.make_detector()
    assert legacy.legacy
    out = legacy.detect_windows(img, [((x0, y0, x1, y1), (0,))])[0]
    assert seen == [pytest.approx(0.03 * img.shape[1] / max(crop.shape[:2]))]
    assert list(out) == [0] and np.max(np.abs(out[0] + [x0, y0] - q)) < 5e-3
    legacy.detect(crop)
    assert seen[-1] == pytest.approx(0.03)


def test_the_tracker_uses_detect_windows_when_the_detector_has_it(detector):
    """A plain detect(image) detector still works (the tracker filters its output, test_window_tracker);
    a Detector is given the frame, one box per expected marker, in one call."""
    calls = []

    class Recording:
        def detect(self, image):
            raise AssertionError("detect_windows, not detect")

        def detect_windows(self, image, windows):
            calls.append((image.shape[:2], [(tuple(b), tuple(ids)) for b, ids in windows]))
            return detector.detect_windows(image, windows)

    frames = _frames(1) * 2                                          # the second frame: found in its windows
    tracker = wt.WindowTracker(Recording(), (0, 1))
    for img in frames:
        tracker.detect(img)
    assert tracker.last_search == wt.SEARCH_WINDOW
    h, w = frames[0].shape[:2]
    assert calls[0] == ((h, w), [((0, 0, w, h), (0, 1))])           # the full frame: both ids
    assert len(calls) == 2 and calls[1][0] == (h, w) and [ids for _, ids in calls[1][1]] == [(0,), (1,)]
    assert all((x1 - x0) * (y1 - y0) < 0.05 * h * w for (x0, y0, x1, y1), _ in calls[1][1])
