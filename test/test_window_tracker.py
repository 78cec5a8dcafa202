"""Windowed marker tracking (vision/window_tracker.py) against full-frame detection, on frames rendered
by the simulator's renderer and real OpenCV detection."""
import math

import numpy as np
import pytest

import cv2  # noqa: F401 (CI must have OpenCV: a missing cv2 is a failure there, not a skip)

from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.vision import aruco
from origami_arm_vs.vision import window_tracker as wt
from origami_arm_vs.vision.marker import marker_corners, pose_from_corners
from origami_arm_vs.model.arc import wrap_angle
from origami_arm_vs.sim.pinhole import CameraPose
from origami_arm_vs.sim.render import RenderConfig, _marker_world_poses, render_frame
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig

IDS = (0, 1)
SIDE_MM = SimConfig().marker_side_mm
#: Window vs full-frame corners (px). OpenCV's corners agree to float32 precision (~2e-5 px); the
#: edge refinement's 1/32 px sampling grid turns that into up to ~2e-3 px (module docstring of
#: window_tracker) — two orders below the accuracy bounds of test_render_aruco (0.3 px median).
SAME_PX = 5e-3


class CountingDetector:
    """The real detector, recording the size of every image it is given (to tell full frames from crops)."""

    def __init__(self, detector):
        self.detector, self.shapes = detector, []

    def detect(self, image):
        self.shapes.append(image.shape[:2])
        return self.detector.detect(image)


@pytest.fixture(scope="module")
def detector():
    return aruco.make_detector()


def _moving_frames(n, rate_hz, tilt=15.0, seed=3, speed_mm_s=10.0, cfg=RenderConfig()):
    """n rendered frames of the arm driven at up to ``speed_mm_s`` per tendon towards a new random
    configuration every 40 frames, one frame every 1/rate_hz s; with the truth of each."""
    sim = ArmSimulator(SimConfig(camera_pose=CameraPose(tilt_deg=tilt)))
    g = sim.config.geometry
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        if i % 40 == 0:
            target = rng.uniform(g.length_min_mm, g.length_max_mm, 2 * sim.config.n_modules)
        v = np.clip((target - sim.tendon_lengths().ravel()) * rate_hz, -speed_mm_s, speed_mm_s)
        sim.step(v, 1.0 / rate_hz)
        gt = sim.ground_truth()
        out.append((gt, render_frame(sim, cfg, rng=np.random.default_rng(i), ground_truth=gt)))
    return out


def _assert_same(window, full):
    assert set(window) == set(full)
    for k in full:
        assert np.max(np.abs(window[k] - full[k])) < SAME_PX, (k, window[k] - full[k])


def _occlude(img, corners, pad_px=12):
    """The image with a grey patch over a marker (its quiet zone and ``pad_px`` more), as a hand would."""
    out = img.copy()
    lo = np.floor(corners.min(axis=0) - pad_px).astype(int)
    hi = np.ceil(corners.max(axis=0) + pad_px).astype(int)
    out[max(lo[1], 0):hi[1], max(lo[0], 0):hi[0]] = 200
    return out


# ---------------------------------------------------------------------------------- same corners
@pytest.mark.parametrize("rate_hz, speed_mm_s", [(30.0, 10.0), (10.0, SimConfig().actuator_vmax_mm_s)])
def test_window_corners_equal_full_frame_on_a_moving_arm(detector, rate_hz, speed_mm_s):
    """30 Hz at the bench's speed, and the family's slowest camera (10 Hz) with every tendon at the
    actuator's limit: every frame is found in its windows, with the full frame's corners."""
    tracker = wt.WindowTracker(detector, IDS, wt.WindowConfig(full_frame_every_n=1000))
    prev, moves, searches = None, [], []
    for gt, img in _moving_frames(80, rate_hz, speed_mm_s=speed_mm_s):
        full = detector.detect(img)
        window = tracker.detect(img)
        searches.append(tracker.last_search)
        assert set(full) == set(IDS)
        _assert_same(window, full)
        if prev is not None:
            moves.append(np.max(np.abs(gt.ee_marker_corners_px - prev)))
        prev = gt.ee_marker_corners_px
    assert searches[0] == wt.SEARCH_UNTRACKED and set(searches[1:]) == {wt.SEARCH_WINDOW}, searches
    # The end-effector marker really moves, by what the rig does between two frames.
    assert np.median(moves) > (0.3 if rate_hz > 20 else 1.5) and max(moves) < wt.WindowConfig().motion_px, \
        (np.median(moves), max(moves))


def test_window_keeps_the_accuracy_against_the_truth_with_noise_and_blur(detector):
    """On noisy, blurred frames the window's corners are the full frame's, so its accuracy is theirs."""
    cfg = RenderConfig(noise_sigma=3.0, blur_sigma_px=0.8)
    tracker = wt.WindowTracker(detector, IDS)
    centre, heading = [], []
    for gt, img in _moving_frames(30, 30.0, tilt=10.0, seed=5, cfg=cfg):
        window = tracker.detect(img)
        _assert_same(window, detector.detect(img))
        pd, pt = pose_from_corners(window[1], SIDE_MM), pose_from_corners(gt.ee_marker_corners_px, SIDE_MM)
        centre.append(math.hypot(pd.u - pt.u, pd.v - pt.v))
        heading.append(abs(math.degrees(wrap_angle(pd.psi - pt.psi))))
    assert tracker.last_search == wt.SEARCH_WINDOW
    assert np.median(centre) < 0.3 and np.max(centre) < 1.0 and np.median(heading) < 0.3


def test_windows_search_crops_not_the_frame(detector):
    counting = CountingDetector(detector)
    tracker = wt.WindowTracker(counting, IDS)
    frames = _moving_frames(3, 30.0)
    for _, img in frames:
        tracker.detect(img)
    h, w = frames[0][1].shape[:2]
    assert counting.shapes[0] == (h, w)                         # first frame: full
    crops = counting.shapes[1:]
    assert len(crops) == 4 and all(ch * cw < 0.05 * h * w for ch, cw in crops), crops


# ------------------------------------------------------------------------------ full-frame fallback
def test_a_lost_marker_is_found_again_by_the_full_frame(detector):
    frames = _moving_frames(12, 30.0)
    counting = CountingDetector(detector)
    tracker = wt.WindowTracker(counting, IDS)
    for _, img in frames[:3]:
        tracker.detect(img)
    assert tracker.last_search == wt.SEARCH_WINDOW
    # A hand over the end-effector marker: its window misses, the same frame is searched in full,
    # the base marker is still reported.
    for gt, img in frames[3:6]:
        hidden = _occlude(img, gt.ee_marker_corners_px)
        out = tracker.detect(hidden)
        assert set(out) == {0}
        _assert_same(out, {0: detector.detect(hidden)[0]})
    # While it is lost, every frame is searched in full (a window needs a last position).
    assert tracker.last_search == wt.SEARCH_UNTRACKED
    assert counting.shapes[-1] == frames[0][1].shape[:2]
    # The hand goes: found at once by the full frame, then tracked in its window again.
    out = tracker.detect(frames[6][1])
    assert tracker.last_search == wt.SEARCH_UNTRACKED
    _assert_same(out, detector.detect(frames[6][1]))
    out = tracker.detect(frames[7][1])
    assert tracker.last_search == wt.SEARCH_WINDOW
    _assert_same(out, detector.detect(frames[7][1]))


def test_a_miss_is_searched_again_in_the_same_frame(detector):
    """The marker jumped beyond its window (a dropped stretch of frames): the frame's result is
    still the full frame's, not a lost marker."""
    sim = ArmSimulator(SimConfig(camera_pose=CameraPose(tilt_deg=15.0)))
    tracker = wt.WindowTracker(detector, IDS)
    before = sim.ground_truth()
    tracker.detect(render_frame(sim, RenderConfig(), ground_truth=before))
    sim.step([10.0, -10.0, 10.0, -10.0], 3.0)                # 3 s without a frame
    after = sim.ground_truth()
    img = render_frame(sim, RenderConfig(), ground_truth=after)
    jump = np.max(np.abs(after.ee_marker_corners_px - before.ee_marker_corners_px))
    assert jump > 3 * wt.WindowConfig().motion_px, jump
    out = tracker.detect(img)
    assert tracker.last_search == wt.SEARCH_MISSED
    _assert_same(out, detector.detect(img))


def test_no_markers_at_all(detector):
    sim = ArmSimulator(SimConfig())
    tracker = wt.WindowTracker(detector, IDS)
    blank = render_frame(sim, RenderConfig(draw_markers=False))
    assert tracker.detect(blank) == {} and tracker.last_search == wt.SEARCH_UNTRACKED
    assert tracker.detect(blank) == {} and tracker.last_search == wt.SEARCH_UNTRACKED
    img = render_frame(sim, RenderConfig())
    _assert_same(tracker.detect(img), detector.detect(img))


def test_periodic_full_frame_refresh(detector):
    counting = CountingDetector(detector)
    tracker = wt.WindowTracker(counting, IDS, wt.WindowConfig(full_frame_every_n=4))
    frames = _moving_frames(10, 30.0)
    searches = []
    for _, img in frames:
        _assert_same(tracker.detect(img), detector.detect(img))
        searches.append(tracker.last_search)
    u, w, p = wt.SEARCH_UNTRACKED, wt.SEARCH_WINDOW, wt.SEARCH_PERIODIC
    assert searches == [u, w, w, w, p, w, w, w, p, w]
    full = [s for s in counting.shapes if s == frames[0][1].shape[:2]]
    assert len(full) == 3 and len(counting.shapes) == 3 + 2 * 7
    every = wt.WindowTracker(detector, IDS, wt.WindowConfig(full_frame_every_n=1))
    for _, img in frames[:3]:
        every.detect(img)
        assert every.last_search in (u, p)
    assert every.last_search == p


def test_a_new_image_size_is_searched_in_full(detector):
    _, img = _moving_frames(1, 30.0)[0]
    tracker = wt.WindowTracker(detector, IDS)
    tracker.detect(img)
    small = np.ascontiguousarray(img[40:680, 100:1180])
    out = tracker.detect(small)
    assert tracker.last_search == wt.SEARCH_RESIZED
    _assert_same(out, detector.detect(small))
    tracker.reset()
    tracker.detect(small)
    assert tracker.last_search == wt.SEARCH_UNTRACKED


# ------------------------------------------------------------------------------------ image edge
def test_a_marker_near_the_image_edge(detector):
    """The base marker sliding towards the image's top-left corner, 1 px per frame, until it is cut
    (a camera panning away: fixed-size views of a rendered frame). The window, clipped at the image
    edge, finds what the full frame finds, frame by frame, and the full frame confirms the loss."""
    gt, img = _moving_frames(1, 30.0, tilt=15.0)[0]
    q = gt.base_marker_corners_px
    left, top = int(math.floor(q[:, 0].min())), int(math.floor(q[:, 1].min()))
    size = 400
    assert left >= 14 and top >= 14 and left + size < img.shape[1] and top + size < img.shape[0]
    tracker = wt.WindowTracker(detector, (0,), wt.WindowConfig(full_frame_every_n=1000))
    seen, searches = [], []
    for gap in range(14, -8, -1):                  # px from the image edge to the black square
        frame = np.ascontiguousarray(img[top - gap:top - gap + size, left - gap:left - gap + size])
        full = detector.detect(frame)
        out = tracker.detect(frame)
        _assert_same(out, {k: v for k, v in full.items() if k == 0})
        seen.append(0 in full)
        searches.append(tracker.last_search)
    assert seen[0] and not seen[-1], seen
    first_lost = seen.index(False)
    assert all(seen[:first_lost]) and not any(seen[first_lost:]), seen
    assert first_lost >= 10, seen                  # found with only a few px of quiet zone left
    assert set(searches[1:first_lost]) == {wt.SEARCH_WINDOW}, searches
    assert searches[first_lost] == wt.SEARCH_MISSED


def test_window_box_margin_and_clipping():
    cfg = wt.WindowConfig(margin_ratio=0.5, motion_px=10.0)
    q = np.array([[100.0, 200.0], [140.0, 200.0], [140.0, 230.0], [100.0, 230.0]])
    # side 40 px: margin 20 px + 10 px motion per side
    assert wt.window_box(q, (720, 1280), cfg) == (70, 170, 171, 261)
    # a small marker: the floor margin, so ArUco's threshold window stays inside the crop
    small = q[:1] + 0.1 * (q - q[:1])
    x0, y0, x1, y1 = wt.window_box(small, (720, 1280, 3), cfg)
    assert x0 == math.floor(100 - wt.MIN_MARGIN_PX - 10) and x1 == math.ceil(104 + wt.MIN_MARGIN_PX + 10) + 1
    # clipped at the image edge; nothing left when the marker is far outside
    assert wt.window_box(q - [90.0, 0.0], (720, 1280), cfg)[0] == 0
    assert wt.window_box(q + [1280.0 - 130.0, 0.0], (720, 1280), cfg)[2] == 1280
    assert wt.window_box(q + [2000.0, 0.0], (720, 1280), cfg) is None


# -------------------------------------------------------------------------------------- config
@pytest.mark.parametrize("kwargs, name", [
    ({"margin_ratio": 0.0}, "margin_ratio"), ({"margin_ratio": -0.5}, "margin_ratio"),
    ({"margin_ratio": math.nan}, "margin_ratio"), ({"margin_ratio": 11.0}, "margin_ratio"),
    ({"motion_px": -1.0}, "motion_px"), ({"motion_px": math.inf}, "motion_px"),
    ({"full_frame_every_n": 0}, "full_frame_every_n"), ({"full_frame_every_n": 2.5}, "full_frame_every_n"),
    ({"full_frame_every_n": True}, "full_frame_every_n"),
])
def test_config_validation(kwargs, name):
    with pytest.raises(ConfigurationError, match=name):
        wt.WindowConfig(**kwargs)


def test_tracker_arguments(detector):
    with pytest.raises(ConfigurationError, match="distinct"):
        wt.WindowTracker(detector, (1, 1))
    with pytest.raises(ConfigurationError, match="distinct"):
        wt.WindowTracker(detector, ())
    with pytest.raises(ConfigurationError, match="WindowConfig"):
        wt.WindowTracker(detector, IDS, {"motion_px": 3})
    tracker = wt.WindowTracker(detector, IDS)
    with pytest.raises(InvalidInputError):
        tracker.detect(np.zeros(10, np.uint8))
    with pytest.raises(InvalidInputError):
        tracker.detect(np.zeros((100, 100), float))


def test_the_white_quiet_zone_is_inside_the_default_window():
    """The default margin keeps the rendered marker's quiet zone (4 mm on a 30 mm marker) inside the
    crop with the motion allowance to spare, whatever the marker's size in the image."""
    sim = ArmSimulator(SimConfig())
    gt = sim.ground_truth()
    _, pose_ee = _marker_world_poses(sim, gt)
    quiet = sim.project(marker_corners(pose_ee.position, pose_ee.psi, SIDE_MM + 2 * RenderConfig().quiet_zone_mm))
    x0, y0, x1, y1 = wt.window_box(gt.ee_marker_corners_px, (720, 1280), wt.WindowConfig())
    motion = wt.WindowConfig().motion_px
    assert x0 + motion < quiet[:, 0].min() and quiet[:, 0].max() < x1 - 1 - motion
    assert y0 + motion < quiet[:, 1].min() and quiet[:, 1].max() < y1 - 1 - motion
