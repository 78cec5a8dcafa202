"""capture.py: source parsing, back-off, the capture policy (scripted opener) and real OpenCV files."""
import os
import threading
import time

import numpy as np
import pytest

from origami_arm_vs.vision.capture import (Backoff, CaptureLoop, CaptureSettings, Source, fourcc_for,
                                    open_video_capture, parse_source)
from origami_arm_vs.errors import CaptureError, ConfigurationError

import cv2


# ------------------------------------------------------------------------------ parsing, settings
def test_parse_source_kinds(tmp_path):
    f = tmp_path / "v.avi"
    f.write_bytes(b"x")
    assert parse_source("0") == Source("device", 0)
    assert parse_source(3) == Source("device", 3)
    assert parse_source(" 2 ") == Source("device", 2)
    assert parse_source("/dev/video4") == Source("device", "/dev/video4")
    assert parse_source("rtsp://127.0.0.1:8554/cam") == Source("url", "rtsp://127.0.0.1:8554/cam")
    assert parse_source("HTTP://127.0.0.1/x.mjpg").kind == "url"
    assert parse_source(str(f)) == Source("file", str(f))
    assert parse_source("/dev/video4").retries and not parse_source(str(f)).retries


@pytest.mark.parametrize("bad", ["", "   ", -1, True, "/no/such/file.avi", "camera"])
def test_parse_source_rejects(bad):
    with pytest.raises(ConfigurationError):
        parse_source(bad)


def test_pixel_formats_and_settings():
    assert fourcc_for("yuyv") == "YUYV" and fourcc_for("MJPEG") == "MJPG" and fourcc_for("") is None
    with pytest.raises(ConfigurationError, match="valid: yuyv"):
        fourcc_for("h264")
    for kw in ({"image_width": -1}, {"image_height": 1.5}, {"framerate": 0.0}, {"framerate": float("nan")},
               {"pixel_format": "bogus"}):
        with pytest.raises(ConfigurationError):
            CaptureSettings(**kw)


def test_backoff_doubles_caps_and_resets():
    b = Backoff(0.5, 3.0)
    assert [b.next_delay() for _ in range(5)] == [0.5, 1.0, 2.0, 3.0, 3.0]
    b.reset()
    assert b.next_delay() == 0.5
    with pytest.raises(ConfigurationError):
        Backoff(0.0, 1.0)
    with pytest.raises(ConfigurationError):
        Backoff(2.0, 1.0)


# ------------------------------------------------------------------- the policy, scripted opener
class FakeCap:
    """A VideoCapture stand-in that yields ``frames`` images, then fails its reads."""

    def __init__(self, frames):
        self.left, self.released = frames, False

    def read(self):
        if self.left <= 0:
            return False, None
        self.left -= 1
        return True, np.zeros((4, 6, 3), np.uint8)

    def release(self):
        self.released = True


def run_policy(source, script, settings=CaptureSettings(framerate=1000.0), max_s=5.0, want_frames=None):
    """Run a CaptureLoop whose opener returns the scripted results in turn (an int = a source with
    that many frames, None = cannot open; an exhausted script can't open). Stops once the script is
    used up and every scripted frame was delivered, the loop ended, or ``max_s`` passed."""
    opened, logs, frames = [], [], []
    expected = want_frames if want_frames is not None else sum(x for x in script if x)
    script = list(script)

    def opener(src, s):
        item = script.pop(0) if script else None
        cap = FakeCap(item) if item is not None else None
        if cap is not None:
            opened.append(cap)
        return cap

    loop = CaptureLoop(source, settings, lambda img, t: frames.append(t), lambda lvl, txt: logs.append((lvl, txt)),
                       opener=opener, backoff=Backoff(0.01, 0.04), rewind=lambda cap: setattr(cap, "left", 3))
    th = threading.Thread(target=loop.run, daemon=True)
    th.start()
    deadline = time.monotonic() + max_s
    while th.is_alive() and time.monotonic() < deadline and (script or len(frames) < expected):
        time.sleep(0.01)
    loop.stop()
    th.join(2.0)
    assert not th.is_alive()
    return loop, opened, logs, frames


def test_missing_device_is_retried_with_backoff_and_reported():
    loop, opened, logs, frames = run_policy(Source("device", "/dev/video9"), [None, None, None, 5])
    assert loop.open_attempts >= 4 and len(frames) == 5
    errors = [t for lvl, t in logs if lvl == "error"]
    assert sum("cannot open device /dev/video9" in t for t in errors) == 3
    assert "retrying in 0.0" in errors[0] and "retrying in 0.0" in errors[1]   # 0.01 s, 0.02 s ...


def test_vanished_device_is_reported_and_reopened():
    loop, opened, logs, frames = run_policy(Source("device", 0), [4, None, 3])
    assert len(frames) == 7 and loop.reopens == 1
    assert opened[0].released
    texts = [t for _, t in logs]
    assert any("delivered no frame" in t for t in texts) and any("is back" in t for t in texts)


def test_file_ends_or_loops():
    loop, _, logs, frames = run_policy(Source("file", "x.avi"), [5])
    assert loop.ended and len(frames) == 5 and any("end of file x.avi after 5 frames" in t for _, t in logs)
    looping = CaptureSettings(framerate=1000.0, loop=True)
    loop, _, _, frames = run_policy(Source("file", "x.avi"), [5], settings=looping, want_frames=11)
    assert not loop.ended and len(frames) >= 11        # rewound twice (the fake restarts with 3 frames)


def test_unopenable_file_raises():
    loop = CaptureLoop(Source("file", "x.avi"), CaptureSettings(), lambda *a: None, lambda *a: None,
                       opener=lambda s, c: None)
    with pytest.raises(CaptureError, match="cannot open file x.avi"):
        loop.run()
    assert loop.open_attempts == 1


def test_stop_interrupts_the_backoff_wait():
    loop = CaptureLoop(Source("device", 0), CaptureSettings(), lambda *a: None, lambda *a: None,
                       opener=lambda s, c: None, backoff=Backoff(30.0, 30.0))
    th = threading.Thread(target=loop.run, daemon=True)
    th.start()
    time.sleep(0.1)
    t0 = time.monotonic()
    loop.stop()
    th.join(2.0)
    assert not th.is_alive() and time.monotonic() - t0 < 1.0 and loop.open_attempts == 1


# ----------------------------------------------------------------------- real OpenCV, real files
def write_rendered_video(path, n_frames=12, fps=30.0, size=(640, 360)):
    """A video file of the simulator's rendered camera while the arm grows (MJPG in AVI)."""
    from origami_arm_vs.sim.render import RenderConfig, render_frame
    from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig

    sim = ArmSimulator(SimConfig())
    cfg = RenderConfig()
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    assert w.isOpened()
    for _ in range(n_frames):
        sim.step([6.0, 9.0, 0.0, 0.0], 0.2)
        w.write(cv2.resize(render_frame(sim, cfg), size, interpolation=cv2.INTER_AREA))
    w.release()
    return path


def test_real_video_file_paced_then_ends(tmp_path):
    path = write_rendered_video(tmp_path / "arm.avi", n_frames=12)
    frames = []
    loop = CaptureLoop(parse_source(str(path)), CaptureSettings(framerate=60.0),
                       lambda img, t: frames.append((img.shape, time.monotonic())), lambda *a: None)
    loop.run()                                            # returns by itself at the end of the file
    assert loop.ended and len(frames) == 12 and frames[0][0] == (360, 640, 3)
    span = frames[-1][1] - frames[0][1]
    assert span >= 11 / 60.0 * 0.9                        # paced at 60 fps, not read in one burst


def test_real_video_file_loops(tmp_path):
    path = write_rendered_video(tmp_path / "arm.avi", n_frames=5)
    loop = CaptureLoop(parse_source(str(path)), CaptureSettings(framerate=500.0, loop=True),
                       lambda img, t: None, lambda *a: None)
    th = threading.Thread(target=loop.run, daemon=True)
    th.start()
    deadline = time.monotonic() + 10.0
    while loop.frames < 12 and time.monotonic() < deadline:
        time.sleep(0.01)
    loop.stop()
    th.join(2.0)
    assert loop.frames >= 12 and not loop.ended


def test_real_opencv_on_missing_device_and_garbage_file(tmp_path):
    assert open_video_capture(Source("device", "/dev/video_does_not_exist"), CaptureSettings()) is None
    junk = tmp_path / "junk.avi"
    junk.write_bytes(os.urandom(2048))
    assert open_video_capture(Source("file", str(junk)), CaptureSettings()) is None
    loop = CaptureLoop(Source("file", str(junk)), CaptureSettings(), lambda *a: None, lambda *a: None)
    with pytest.raises(CaptureError, match="not a video file"):
        loop.run()
