"""vision/frame_check.py: which marker frames arc_fitter refuses, and the status it reports."""
import math

import numpy as np

from origami_arm_vs.diagnostics import OK, WARN
from origami_arm_vs.vision.frame_check import FrameCheck


def frame(stamp, rng, base=True, ee=True, corners=None):
    c = corners if corners is not None else tuple(rng.normal(300.0, 50.0, 16))
    return {"stamp": stamp, "base_detected": base, "ee_detected": ee,
            "base_corners": c[:8] if base else (0.0,) * 8, "ee_corners": c[8:] if ee else (0.0,) * 8}


def test_live_frames_pass_and_the_status_is_ok():
    rng = np.random.default_rng(0)
    fc = FrameCheck()
    for k in range(20):
        assert fc.judge(frame(100.0 + k / 30, rng), now=100.1 + k / 30) is None
    assert fc.status.level == OK


def test_a_frame_from_the_future_is_refused_then_live_frames_pass_again():
    rng = np.random.default_rng(1)
    fc = FrameCheck(max_future_stamp_s=0.2)
    assert fc.judge(frame(10.0, rng), 10.05) is None
    why = fc.judge(frame(25.0, rng), 10.1)
    assert why and "future" in why and fc.status.level == WARN
    assert fc.judge(frame(10.1, rng), 10.15) is None     # the refused stamp did not become the newest


def test_a_stamp_going_back_is_refused():
    rng = np.random.default_rng(2)
    fc = FrameCheck()
    assert fc.judge(frame(10.0, rng), 10.05) is None
    why = fc.judge(frame(4.0, rng), 10.1)
    assert why and "went back" in why


def test_identical_corners_are_a_frozen_camera_after_frozen_frames():
    rng = np.random.default_rng(3)
    fc = FrameCheck(frozen_frames=5)
    c = tuple(rng.normal(300.0, 50.0, 16))
    results = [fc.judge(frame(1.0 + k / 30, rng, corners=c), 1.0 + k / 30) for k in range(6)]
    assert results[:4] == [None] * 4
    assert all(r and "frozen" in r for r in results[4:])
    assert fc.judge(frame(2.0, rng), 2.0) is None          # noisy again: live


def test_frozen_check_off_accepts_repeats():
    rng = np.random.default_rng(4)
    fc = FrameCheck(frozen_frames=0)
    c = tuple(rng.normal(300.0, 50.0, 16))
    assert all(fc.judge(frame(1.0 + k / 30, rng, corners=c), 1.0 + k / 30) is None for k in range(10))


def test_a_missing_marker_is_named():
    rng = np.random.default_rng(5)
    fc = FrameCheck()
    assert "end-effector" in fc.judge(frame(1.0, rng, ee=False), 1.0)
    assert "base" in fc.judge(frame(1.1, rng, base=False), 1.1)
    assert fc.status.level == WARN


def test_silence_is_reported_after_the_timeout():
    rng = np.random.default_rng(6)
    fc = FrameCheck(frame_timeout_s=0.3)
    fc.silence(5.0)
    assert fc.status.level == OK                           # nothing seen yet: waiting, not lost
    fc.judge(frame(5.0, rng), 5.0)
    fc.silence(5.2)
    assert fc.status.level == OK
    fc.silence(5.5)
    assert fc.status.level == WARN and "no marker frame" in fc.status.message
    assert not math.isnan(fc.last_stamp)
