"""Frame capture from a V4L2 device, a video file or a stream URL (camera_capture's core).

:func:`parse_source` turns usb_cam's ``video_device`` string into a :class:`Source`:

* ``"0"``, ``"2"`` … or ``"/dev/video4"`` → a V4L2 device (index or path; OpenCV's V4L2 backend).
  A RealSense D435i's colour stream is a UVC device like any other (its ``/dev/video*`` node with
  the RGB format; 1280×720 at 30 fps is its top 720p mode).
* ``"rtsp://…"``, ``"http://…"``, ``"https://…"``, ``"udp://…"`` → a stream URL (FFmpeg backend).
* anything else → a video file path (must exist).

:class:`CaptureLoop` owns the ``cv2.VideoCapture`` and the policies around it, and is what the
node's capture thread runs: open with back-off while a device or stream is missing (reported once
per attempt, never a crash loop), reopen when a device vanishes mid-run (``read`` fails), rewind
or end at the end of a file, and pace a file to ``framerate`` (a file reads as fast as the disk
allows; a device paces itself). Each frame goes to ``on_frame(image, t_capture_s)`` as soon as it
is read — the publisher keeps only the newest, nothing queues here.

``cv2`` is only touched through the ``opener`` callable (default :func:`open_video_capture`), so
the policies are tested with a scripted stand-in and the OpenCV path with real files.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from typing import Callable, Optional, Union

import numpy as np

from origami_arm_vs.errors import CaptureError, ConfigurationError
from origami_arm_vs.parameters import DIMENSIONLESS, NOT_A_NUMBER, Param, param, params_of

#: usb_cam ``pixel_format`` names → the V4L2 FourCC OpenCV is asked for (it converts to BGR).
PIXEL_FORMATS = {"yuyv": "YUYV", "yuyv2rgb": "YUYV", "uyvy": "UYVY", "uyvy2rgb": "UYVY",
                 "mjpeg": "MJPG", "mjpeg2rgb": "MJPG", "rgb24": "RGB3", "bgr24": "BGR3", "grey": "GREY",
                 "mono8": "GREY"}
URL_SCHEMES = ("rtsp://", "rtsps://", "http://", "https://", "udp://", "tcp://", "rtmp://")


@dataclass(frozen=True)
class Source:
    """Where frames come from: ``kind`` is ``"device"``, ``"file"`` or ``"url"``."""

    kind: str
    target: Union[int, str]

    @property
    def retries(self) -> bool:
        """A missing device or stream may appear later (plugged in, server started): keep trying."""
        return self.kind in ("device", "url")

    def __str__(self) -> str:
        return f"{self.kind} {self.target}"


def parse_source(video_device) -> Source:
    """usb_cam's ``video_device`` (see module docstring) → :class:`Source`; a missing file raises."""
    if isinstance(video_device, bool):
        raise ConfigurationError(f"video_device must be a device index, /dev/video* path, file or URL, "
                                 f"got {video_device!r}")
    if isinstance(video_device, int):
        if video_device < 0:
            raise ConfigurationError(f"video_device index must be >= 0, got {video_device}")
        return Source("device", video_device)
    text = str(video_device).strip()
    if not text:
        raise ConfigurationError("video_device is empty: give a device index (0), /dev/videoN, a file or a URL")
    if text.isdigit():
        return Source("device", int(text))
    if text.lower().startswith(URL_SCHEMES):
        return Source("url", text)
    if text.startswith("/dev/"):
        return Source("device", text)
    path = os.path.expanduser(text)
    if not os.path.isfile(path):
        raise ConfigurationError(f"video_device {text!r} is neither a device (index, /dev/video*), a URL "
                                 f"({', '.join(s[:-3] for s in URL_SCHEMES)}) nor an existing video file")
    return Source("file", path)


def fourcc_for(pixel_format: str) -> Optional[str]:
    """The FourCC for a usb_cam ``pixel_format`` (``""`` → the device's default, ``None``)."""
    key = str(pixel_format).strip().lower()
    if not key:
        return None
    if key not in PIXEL_FORMATS:
        raise ConfigurationError(f"unknown pixel_format {pixel_format!r}; valid: {', '.join(PIXEL_FORMATS)}")
    return PIXEL_FORMATS[key]


@dataclass(frozen=True)
class CaptureSettings:
    """What to ask the source for. ``0`` / ``""`` keep the source's own value.

    ``image_width``/``image_height`` px, ``framerate`` frames/s (also the pace of a file source),
    ``pixel_format`` a usb_cam name, ``loop`` rewinds a file at its end instead of ending.
    """

    image_width: int = param(1280, "px", "image width asked of a device (0 = the device's default)", low=0)
    image_height: int = param(720, "px", "image height asked of a device (0 = the device's default)", low=0)
    framerate: float = param(30.0, "1/s", "frames/s asked of a device; the replay rate of a file",
                             gt=0.0, high=1000.0)
    pixel_format: str = param("", NOT_A_NUMBER, "usb_cam pixel format (yuyv, uyvy, mjpeg, rgb24, grey ...; "
                              "'' = the device's default)")
    loop: bool = param(False, NOT_A_NUMBER, "a file source rewinds at its end; when false the node ends "
                       "(exit 0) after the last frame", name="loop_file")

    def __post_init__(self):
        for name in ("image_width", "image_height"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 0:
                raise ConfigurationError(f"{name} must be an integer >= 0 px, got {v!r}")
        if not (isinstance(self.framerate, (int, float)) and 0 < self.framerate <= 1000):
            raise ConfigurationError(f"framerate must be in (0, 1000] frames/s, got {self.framerate!r}")
        fourcc_for(self.pixel_format)


#: camera_capture's parameters, named as usb_cam names them.
CAPTURE_PARAMETERS: tuple[Param, ...] = (
    Param("video_device", "0", NOT_A_NUMBER, "device index (\"0\"), /dev/video*, a video file path or a stream "
          "URL (rtsp://, http://)"),
    Param("frame_id", "camera_color_optical_frame", NOT_A_NUMBER, "optical frame of the images"),
    Param("camera_info_url", "", NOT_A_NUMBER, "camera calibration YAML: file:///path.yaml, a path, "
          "package://pkg/path or '' (uncalibrated)"),
    Param("camera_name", "camera", NOT_A_NUMBER, "camera name (for the calibration file)"),
    *params_of(CaptureSettings),
    Param("reconnect_initial_s", 0.5, "s", "first delay before reopening a device or URL, doubling", low=0.0),
    Param("reconnect_max_s", 8.0, "s", "longest delay between reopen attempts", low=0.0),
    Param("file_wait_subscribers", 1, DIMENSIONLESS, "a file starts playing once camera/image_raw has this many "
          "subscribers (or after file_wait_timeout_s), so a clip is not spent before the processing nodes "
          "are discovered; 0 = play at once", low=0),
    Param("file_wait_timeout_s", 10.0, "s", "longest wait for those subscribers", low=0.0),
)


class Backoff:
    """Retry delays ``initial_s, 2·initial_s, …`` capped at ``max_s``; :meth:`reset` after a success."""

    def __init__(self, initial_s: float = 0.5, max_s: float = 8.0):
        if not (0 < initial_s <= max_s):
            raise ConfigurationError(f"back-off needs 0 < initial_s <= max_s, got {initial_s}, {max_s}")
        self.initial_s, self.max_s = float(initial_s), float(max_s)
        self._next = self.initial_s

    def next_delay(self) -> float:
        d = self._next
        self._next = min(2.0 * self._next, self.max_s)
        return d

    def reset(self) -> None:
        self._next = self.initial_s


def open_video_capture(source: Source, settings: CaptureSettings):
    """A real ``cv2.VideoCapture`` for ``source`` with ``settings`` applied, or ``None`` if it won't open."""
    import cv2  # noqa: PLC0415

    if source.kind == "device":
        cap = cv2.VideoCapture(source.target, cv2.CAP_V4L2)
        fourcc = fourcc_for(settings.pixel_format)
        if fourcc:
            cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*fourcc))
        if settings.image_width:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, settings.image_width)
        if settings.image_height:
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, settings.image_height)
        cap.set(cv2.CAP_PROP_FPS, settings.framerate)
        # One driver buffer: a slow consumer then drops frames instead of reading old ones.
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
    else:
        cap = cv2.VideoCapture(source.target, cv2.CAP_FFMPEG)
    if not cap.isOpened():
        cap.release()
        return None
    return cap


def _rewind(cap) -> None:
    import cv2  # noqa: PLC0415

    cap.set(cv2.CAP_PROP_POS_FRAMES, 0)


class CaptureLoop:
    """The capture policy (module docstring). :meth:`run` blocks until :meth:`stop` or the end.

    ``on_frame(image, t_s)``: ``image`` uint8 (h, w, 3) BGR or (h, w) gray, ``t_s`` the
    ``clock()`` reading right after the read returned (the capture stamp). ``log(level, text)``
    with ``level`` in ``"info"``, ``"warn"``, ``"error"``. ``clock`` returns seconds; it is the
    node's ROS clock in the node so stamps match other nodes'.
    """

    def __init__(self, source: Source, settings: CaptureSettings, on_frame: Callable, log: Callable,
                 opener: Callable = open_video_capture, clock: Callable[[], float] = time.time,
                 backoff: Optional[Backoff] = None, rewind: Callable = _rewind):
        self.source, self.settings = source, settings
        self.on_frame, self.log, self.opener, self.clock = on_frame, log, opener, clock
        self.backoff = backoff or Backoff()
        self.rewind = rewind
        self._stop = threading.Event()
        self.frames = 0           #: frames delivered
        self.open_attempts = 0    #: calls of the opener
        self.reopens = 0          #: successful opens after a lost source
        self.ended = False        #: a file ended (loop off)
        self._size_reported = False

    def stop(self) -> None:
        self._stop.set()

    @property
    def stopped(self) -> bool:
        """:meth:`stop` was called (as opposed to the source ending by itself)."""
        return self._stop.is_set()

    def wait(self, seconds: float) -> bool:
        """Sleep ``seconds`` unless stopped first; True if stopped."""
        return self._stop.wait(seconds)

    def _open(self):
        while not self._stop.is_set():
            self.open_attempts += 1
            try:
                cap = self.opener(self.source, self.settings)
            except Exception as exc:  # noqa: BLE001 - OpenCV raises cv2.error for odd URLs
                cap, why = None, f": {exc}"
            else:
                why = ""
            if cap is not None:
                self.backoff.reset()
                return cap
            if not self.source.retries:
                raise CaptureError(f"cannot open {self.source}{why}: not a video file OpenCV can read")
            delay = self.backoff.next_delay()
            self.log("error", f"cannot open {self.source}{why} (attempt {self.open_attempts}); "
                              f"retrying in {delay:.1f} s")
            if self.wait(delay):
                return None
        return None

    def _check_size(self, img: np.ndarray) -> None:
        if self._size_reported:
            return
        self._size_reported = True
        h, w = img.shape[:2]
        want = (self.settings.image_width, self.settings.image_height)
        if self.source.kind == "device" and all(want) and (w, h) != want:
            self.log("warn", f"{self.source} delivers {w}x{h}, not the {want[0]}x{want[1]} asked for")
        else:
            self.log("info", f"{self.source}: {w}x{h} frames")

    def run(self) -> None:
        """Capture until stopped, or until a file ends (``loop`` off). Raises :class:`CaptureError`
        only for a file that cannot be opened (a device or URL is retried instead)."""
        period = 1.0 / self.settings.framerate
        cap, lost_once = None, False
        next_t = time.monotonic()
        try:
            while not self._stop.is_set():
                if cap is None:
                    cap = self._open()
                    if cap is None:
                        return
                    if lost_once:
                        self.reopens += 1
                        self.log("info", f"{self.source} is back (reopened)")
                    else:
                        self.log("info", f"opened {self.source}")
                ok, img = cap.read()
                if not ok or img is None:
                    if self.source.kind == "file":
                        if self.settings.loop and self.frames > 0:
                            self.rewind(cap)
                            continue
                        self.ended = True
                        self.log("info", f"end of {self.source} after {self.frames} frames")
                        return
                    cap.release()
                    cap, lost_once = None, True
                    delay = self.backoff.next_delay()
                    self.log("error", f"{self.source} delivered no frame (unplugged or stopped?); "
                                      f"reopening in {delay:.1f} s")
                    if self.wait(delay):
                        return
                    continue
                t = self.clock()
                self._check_size(img)
                self.frames += 1
                self.on_frame(img, t)
                if self.source.kind == "file":
                    next_t += period
                    lag = next_t - time.monotonic()
                    if lag > 0:
                        if self.wait(lag):
                            return
                    else:
                        next_t = time.monotonic()   # behind: don't burst to catch up
        finally:
            if cap is not None:
                cap.release()
