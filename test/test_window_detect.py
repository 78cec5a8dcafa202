"""Detector.detect_expected (vision/aruco.py), the detection window tracking asks for: only the expected
ids, and a crop's contours filtered as in the frame it was cut from. Real OpenCV on rendered frames."""
import types

import numpy as np
import pytest

import cv2  # CI must have OpenCV: a missing cv2 is a failure there, not a skip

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
            out = detector.detect_expected(crop, (i,), img.shape)
            assert list(out) == [i]
            assert np.max(np.abs(out[i] - own[i])) < 1e-6, (i, out[i] - own[i])
            # and the full frame's, to the edge refinement's sampling grid (window_tracker docstring)
            assert np.max(np.abs(out[i] + [x0, y0] - q)) < 5e-3
            n += 1
    assert n == 24


def test_only_the_expected_ids_are_refined_and_returned(detector, monkeypatch):
    img = _frames(1)[0]
    full = detector.detect(img)
    calls = []
    real = aruco.refine_edges
    monkeypatch.setattr(aruco, "refine_edges", lambda gray, q: calls.append(q) or real(gray, q))
    out = detector.detect_expected(img, (1, 7))
    assert list(out) == [1] and np.array_equal(out[1], full[1]) and len(calls) == 1
    assert detector.detect_expected(img, ()) == {} and len(calls) == 1
    # the frame itself as frame_shape: the frame's own filter, i.e. detect
    both = detector.detect_expected(img, (0, 1), img.shape)
    assert set(both) == {0, 1} and all(np.array_equal(both[k], full[k]) for k in full)


def test_the_crop_filter_does_not_leak_into_detect(detector):
    """detect_expected's per-crop filter lives in its own parameters: detect keeps the configured ones."""
    img = _frames(1)[0]
    before = detector.detect(img)
    q = before[1]
    x0, y0, x1, y1 = wt.window_box(q, img.shape, wt.WindowConfig())
    detector.detect_expected(img[y0:y1, x0:x1], (1,), img.shape)
    assert detector._parameters.minMarkerPerimeterRate == pytest.approx(0.03)
    after = detector.detect(img)
    assert all(np.array_equal(before[k], after[k]) for k in before)


def test_detect_expected_on_the_old_opencv_api(monkeypatch, detector):
    """OpenCV 4.6 takes the parameters per call: the crop's filter goes with them."""
    img = _frames(1)[0]
    q = detector.detect(img)[0]
    x0, y0, x1, y1 = wt.window_box(q, img.shape, wt.WindowConfig())
    crop = np.ascontiguousarray(img[y0:y1, x0:x1])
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
    out = legacy.detect_expected(crop, (0,), img.shape)
    assert seen == [pytest.approx(0.03 * img.shape[1] / max(crop.shape[:2]))]
    assert list(out) == [0] and np.max(np.abs(out[0] + [x0, y0] - q)) < 5e-3
    legacy.detect(crop)
    assert seen[-1] == pytest.approx(0.03)


def test_the_tracker_uses_detect_expected_when_the_detector_has_it(detector):
    """A plain detect(image) detector still works (the tracker filters its output); a Detector is asked
    for the expected ids with the frame's shape."""
    calls = []

    class Recording:
        def detect(self, image):
            return detector.detect(image)

        def detect_expected(self, image, ids, frame_shape=None):
            calls.append((image.shape[:2], tuple(ids), None if frame_shape is None else frame_shape[:2]))
            return detector.detect_expected(image, ids, frame_shape)

    frames = _frames(1) * 2                                          # the second frame: found in its windows
    tracker = wt.WindowTracker(Recording(), (0, 1))
    for img in frames:
        tracker.detect(img)
    assert tracker.last_search == wt.SEARCH_WINDOW
    h, w = frames[0].shape[:2]
    assert calls[0] == ((h, w), (0, 1), None)                       # the full frame: both ids
    assert [c[1] for c in calls[1:]] == [(0,), (1,)] and all(c[2] == (h, w) for c in calls[1:])
