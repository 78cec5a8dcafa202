"""Windowed marker tracking: search each expected marker in a crop around its last detection.

Full-frame ArUco costs what the frame costs (adaptive thresholds and contours over every pixel),
while the markers cover a few thousand pixels of it. :class:`WindowTracker` wraps a detector
(:class:`origami_arm_vs.vision.aruco.Detector`, or anything with its ``detect(image)``) and, per
frame, runs it on one crop per expected marker: the marker's last bounding box grown on every side
by ``margin_ratio`` × its side plus ``motion_px`` (:func:`window_box`). Corners found in a crop
are offset back to full-frame pixel coordinates (integer coordinates at pixel centres, as the
detector reports them, so the offset is the crop's integer origin and nothing else). A detector
with ``detect_windows(image, [(box, ids), ...])`` (``Detector`` has it) is given the frame and the
boxes with the one id expected in each, so it edge-refines nothing else, drops a crop's short
contours as the frame would and refines both markers in one batch (``Detector.detect_windows``:
the same corners in less time); any other detector is given the crops one by one.

The whole frame is searched instead when

* a marker has no track (the first frame, or it was not found by the last full-frame search),
* a crop misses its marker (it moved farther than the allowance, it was occluded, or the crop,
  clipped at the image edge, no longer holds it): the same frame is searched again in full, so a
  miss costs time but never a detection,
* every ``full_frame_every_n``-th frame since the last full-frame search, so a marker the windows
  keep locked onto a wrong instance (a reflection) is corrected within that many frames,
* the image size changed.

Why the result matches full-frame detection: ArUco's thresholding, contour and corner steps are
local (adaptive threshold windows up to 23 px, the SUBPIX window 11 px, the edge refinement's
profiles 2.5 px), so a crop that keeps the marker's white quiet zone and those windows inside it
sees the same pixels around the marker. Measured on rendered 1280×720 frames of the arm moving
(0°–20° tilt, with and without noise and blur): OpenCV's corners agree to float32 precision
(~2e-5 px); after :func:`~origami_arm_vs.vision.aruco.refine_edges` to at most ~2e-3 px (its
bilinear sampling, ``cv2.remap``, rounds sample positions to 1/32 px, which turns the float32
difference into that much), against an accuracy of ~0.01 px to the truth.

Output: like ``Detector.detect``, marker id -> (4, 2) float corners (px, full frame, ArUco order),
but only for the expected ids (a windowed frame cannot see the others; full-frame frames drop them
too, so the output does not depend on which search ran).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Optional

import numpy as np

from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.parameters import DIMENSIONLESS, param

#: Margin floor per side (px) whatever the marker's size: half of ArUco's largest default adaptive
#: threshold window (23 px) plus its SUBPIX window half (5 px), rounded up, so pixels next to the
#: marker are thresholded and refined exactly as in the full frame even for a small marker.
MIN_MARGIN_PX = 17.0

#: Why a frame was searched as it was (:attr:`WindowTracker.last_search`).
SEARCH_WINDOW = "window"        # every expected marker found in its own crop
SEARCH_UNTRACKED = "untracked"  # some marker has no track (the first frame, or lost in the last one)
SEARCH_MISSED = "missed"        # a crop missed its marker: this frame searched again in full
SEARCH_PERIODIC = "periodic"    # the full-frame refresh every full_frame_every_n frames
SEARCH_RESIZED = "resized"      # the image size changed since the last frame


@dataclass(frozen=True)
class WindowConfig:
    """How the search windows are sized and how often the full frame is searched.

    Crop per side = max(``margin_ratio`` × marker side px, :data:`MIN_MARGIN_PX`) + ``motion_px``,
    the side being the larger extent of the marker's last bounding box (image px). The default
    ``motion_px`` is over twice the largest motion measured on the simulated rig: the end-effector
    marker moves up to 3 px per frame at 30 Hz and 10 px at 10 Hz (the family's slowest camera)
    with every tendon at the actuator's speed limit. A larger motion costs a full-frame search, not
    a detection.
    """

    margin_ratio: float = param(0.5, DIMENSIONLESS, "search window margin per side, as a fraction of the "
                                "marker's side in the image (keeps its white quiet zone inside the crop)",
                                gt=0.0, high=10.0, name="window_margin_ratio")
    motion_px: float = param(24.0, "px", "extra search window margin per side for the marker's motion "
                             "between two frames", low=0.0, name="window_motion_px")
    full_frame_every_n: int = param(30, "frames", "search the full frame at least every this many frames "
                                    "(1: every frame, i.e. no windows)", low=1, name="window_full_frame_every_n")

    def __post_init__(self):
        if isinstance(self.margin_ratio, bool) or not (isinstance(self.margin_ratio, (int, float))
                                                       and math.isfinite(self.margin_ratio)
                                                       and 0.0 < self.margin_ratio <= 10.0):
            raise ConfigurationError(
                f"window margin_ratio must be in (0, 10] (a fraction of the marker's side; 0.5 keeps a "
                f"quiet zone of one cell with room to spare), got {self.margin_ratio!r}")
        if isinstance(self.motion_px, bool) or not (isinstance(self.motion_px, (int, float))
                                                    and math.isfinite(self.motion_px) and self.motion_px >= 0.0):
            raise ConfigurationError(
                f"window motion_px must be a finite number >= 0 px (the largest marker motion between "
                f"two frames you expect), got {self.motion_px!r}")
        n = self.full_frame_every_n
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ConfigurationError(
                f"window full_frame_every_n must be an integer >= 1 frames (1 searches every frame in "
                f"full), got {n!r}")


def window_box(corners: np.ndarray, image_shape: tuple[int, ...], config: WindowConfig
               ) -> Optional[tuple[int, int, int, int]]:
    """The crop ``(x0, y0, x1, y1)`` (px, full frame, ``x1``/``y1`` exclusive) to search a marker
    last seen at ``corners`` (4, 2) px in, clipped to an image of ``image_shape`` (h, w[, c]).

    ``None`` when nothing of the box is left inside the image (the marker left the frame).
    """
    (ax, ay), (bx, by), (cx, cy), (dx, dy) = np.asarray(corners, dtype=float).reshape(4, 2).tolist()
    h, w = int(image_shape[0]), int(image_shape[1])
    lox, hix, loy, hiy = min(ax, bx, cx, dx), max(ax, bx, cx, dx), min(ay, by, cy, dy), max(ay, by, cy, dy)
    side = max(hix - lox, hiy - loy)
    margin = max(config.margin_ratio * side, MIN_MARGIN_PX) + config.motion_px
    x0, y0 = max(int(math.floor(lox - margin)), 0), max(int(math.floor(loy - margin)), 0)
    x1, y1 = min(int(math.ceil(hix + margin)) + 1, w), min(int(math.ceil(hiy + margin)) + 1, h)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


def _crop_by_crop(detector):
    """``detect_windows(image, windows)`` (as ``Detector``'s) for a detector with ``detect(image)`` only."""
    def detect_windows(image, windows):
        out = []
        for (x0, y0, x1, y1), ids in windows:
            # A view, not a copy: the detector makes it contiguous when it converts it to gray.
            found = detector.detect(image[y0:y1, x0:x1])
            out.append({i: found[i] for i in ids if i in found})
        return out
    return detect_windows


class WindowTracker:
    """Tracks the markers ``ids`` through a sequence of frames with ``detector`` (module docstring).

    Stateful by nature (it remembers the last corners); :func:`window_box` is the pure part.
    """

    def __init__(self, detector, ids: Iterable[int], config: WindowConfig = WindowConfig()):
        ids = tuple(int(i) for i in ids)
        if not ids or len(set(ids)) != len(ids):
            raise ConfigurationError(f"window tracking needs distinct marker ids, got {ids!r}")
        if not isinstance(config, WindowConfig):
            raise ConfigurationError(f"window tracking needs a WindowConfig, got {type(config).__name__}")
        self.detector = detector
        self.ids = ids
        # A detector with Detector.detect_windows is told what the tracker keeps (one id per crop,
        # the expected ids on the full frame), so it refines nothing else; any other
        # detect(image) detector is given each crop alone (module docstring).
        self._detect_windows = getattr(detector, "detect_windows", None) or _crop_by_crop(detector)
        self.config = config
        self._last: dict[int, np.ndarray] = {}      # id -> corners (px, full frame) of its last detection
        self._shape: Optional[tuple[int, int]] = None
        self._since_full = 0                         # frames since the last full-frame search
        #: How the last frame was searched: one of the ``SEARCH_*`` names.
        self.last_search: Optional[str] = None

    def reset(self) -> None:
        """Forget every track: the next frame is searched in full."""
        self._last.clear()
        self._shape = None
        self._since_full = 0
        self.last_search = None

    def detect(self, image: np.ndarray) -> dict[int, np.ndarray]:
        """Expected marker id -> (4, 2) float corners (px, full frame, ArUco order) in ``image``.

        ``image`` as ``Detector.detect`` takes it (uint8 gray or BGR/BGRA); raises
        :class:`InvalidInputError` on anything else.
        """
        img = np.asarray(image)
        if img.ndim not in (2, 3):
            raise InvalidInputError(f"marker tracking needs an image (h, w[, c]), got shape {img.shape}")
        shape = (int(img.shape[0]), int(img.shape[1]))
        reason = None
        if shape != self._shape:
            reason = SEARCH_RESIZED if self._shape is not None else SEARCH_UNTRACKED
        elif any(i not in self._last for i in self.ids):
            reason = SEARCH_UNTRACKED
        elif self._since_full + 1 >= self.config.full_frame_every_n:
            reason = SEARCH_PERIODIC
        if reason is None:
            found = self._search_windows(img)
            if found is not None:
                self._since_full += 1
                return self._keep(found, SEARCH_WINDOW)
            reason = SEARCH_MISSED
        self._shape = shape
        self._since_full = 0
        found = self._detect_windows(img, [((0, 0, shape[1], shape[0]), self.ids)])[0]
        return self._keep({i: found[i] for i in self.ids if i in found}, reason)

    def _search_windows(self, img: np.ndarray) -> Optional[dict[int, np.ndarray]]:
        """Every expected marker from its own crop, or ``None`` when one crop misses."""
        boxes = [window_box(self._last[i], img.shape, self.config) for i in self.ids]
        if any(b is None for b in boxes):
            return None
        # Each crop's pixels converted to gray by the detector, not the whole frame once: that
        # costs ~20x one crop.
        found = self._detect_windows(img, [(b, (i,)) for b, i in zip(boxes, self.ids)])
        out = {}
        for (x0, y0, _, _), i, hits in zip(boxes, self.ids, found):
            if i not in hits:
                return None
            out[i] = hits[i] + np.array([x0, y0], dtype=float)
        return out

    def _keep(self, found: dict[int, np.ndarray], reason: str) -> dict[int, np.ndarray]:
        self._last = {i: q.copy() for i, q in found.items()}
        self.last_search = reason
        return found
