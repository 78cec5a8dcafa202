"""ArUco marker detection and marker images (the marker tracker's core; needs OpenCV's ``cv2.aruco``).

Hides the two OpenCV APIs:

* OpenCV >= 4.7 (PyPI ``opencv-python[-headless]``, 5.x): ``cv2.aruco.ArucoDetector(dictionary,
  parameters).detectMarkers(image)``, ``cv2.aruco.DetectorParameters()``,
  ``cv2.aruco.generateImageMarker``.
* OpenCV 4.6 (Ubuntu 24.04 ``python3-opencv``): ``cv2.aruco.detectMarkers(image, dictionary,
  parameters=...)``, ``cv2.aruco.DetectorParameters_create()``, ``cv2.aruco.drawMarker``.

Corners come back as OpenCV reports them: (4, 2) float pixels, integer coordinates at pixel centres
(the convention of :mod:`camera`), in ArUco order — top-left, top-right, bottom-right, bottom-left
of the marker's own image, i.e. clockwise on screen for an unmirrored marker (see :mod:`marker`).

Edge refinement (on by default, :func:`refine_edges`): OpenCV's SUBPIX refinement moves each corner
~0.2 px along an edge on a rotated marker (a corner is a poor feature for a gradient fit), which
turns the heading by up to ~0.5° on a 40 px marker. Fitting a straight line to each of the four
black-square edges, from the 50 % crossing of the dark–bright profile across the edge at many points
along it, and intersecting neighbouring lines uses the whole edge instead of a corner window:
on rendered 1280×720 frames the end-effector heading error drops from median 0.37° to 0.02° and the
centre error from 0.07 px to 0.01 px (measured, see test/test_render_aruco.py). Its cost is its
~45 numpy calls, not its samples: :func:`refine_edges_many` refines several markers (of one image
or of several search windows) in one batch, ~1.3× one marker's time for two.

Window tracking (:mod:`~origami_arm_vs.vision.window_tracker`) calls
:meth:`Detector.detect_windows`: one frame, one box per expected marker, only that marker refined,
the box's contours filtered by the frame's length in px, one refinement batch for all boxes.
OpenCV's thread count (``cv2.setNumThreads``) is left at OpenCV's default, a process-wide
setting this module does not touch. On the 2-core machine, alternating in one process: at load
~1.5 both threads were a little faster on the crops (1.38 against 1.54 ms a windowed frame); at
load ~4 one thread had the same median and a far lower p90 (1.8 against 5.6-6 ms: a parallel
ArUco step waits for a worker another process holds); the full frame needs both (5.1 against
11.3 ms at load ~1.5); and switching around each windowed frame stops and restarts OpenCV's
workers (0.13 ms median, 4 ms p90). Only the refinement's ``cv2.remap`` is kept off the thread
pool (one row: splitting 2000 samples over threads cost more than it saved).

``cv2`` is imported on first use, so the rest of the core imports without OpenCV.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.parameters import DIMENSIONLESS, NOT_A_NUMBER, Param, params_of
from origami_arm_vs.vision.window_tracker import WindowConfig

#: Corner refinement names accepted by :func:`make_detector` (``cv2.aruco.CORNER_REFINE_<name>``).
CORNER_REFINEMENTS = ("NONE", "SUBPIX", "CONTOUR", "APRILTAG")


def _aruco():
    """The ``cv2.aruco`` module (a seam: tests replace it to exercise the old-API branch)."""
    try:
        import cv2  # noqa: PLC0415 (optional dependency of the core)
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ConfigurationError(
            "marker detection needs OpenCV with the aruco module: install opencv-python-headless "
            "(>= 4.7) or python3-opencv") from exc
    aruco = getattr(cv2, "aruco", None)
    if aruco is None:  # pragma: no cover - depends on the installation
        raise ConfigurationError("this OpenCV build has no cv2.aruco module (install opencv-contrib or >= 4.7)")
    return aruco


def dictionary_names() -> tuple[str, ...]:
    """The predefined dictionary names this OpenCV knows (``DICT_4X4_50``, ...)."""
    aruco = _aruco()
    return tuple(sorted(n for n in dir(aruco) if n.startswith("DICT_") and isinstance(getattr(aruco, n), int)))


def _dictionary(name: str):
    aruco = _aruco()
    names = dictionary_names()
    if not isinstance(name, str) or name not in names:
        raise ConfigurationError(f"unknown ArUco dictionary {name!r}; valid: {', '.join(names)}")
    code = getattr(aruco, name)
    if hasattr(aruco, "getPredefinedDictionary"):
        return aruco.getPredefinedDictionary(code)
    return aruco.Dictionary_get(code)  # pragma: no cover - very old OpenCV


def _dictionary_size(dictionary) -> int:
    return int(np.asarray(dictionary.bytesList).shape[0])


def _marker_bits(dictionary) -> int:
    return int(dictionary.markerSize)


class Detector:
    """Finds the markers of one dictionary in an image. Build it with :func:`make_detector`."""

    def __init__(self, dictionary_name: str, dictionary, parameters, legacy: bool, edge_refinement: bool = True):
        self.dictionary_name = dictionary_name
        self.edge_refinement = bool(edge_refinement)
        self._dictionary = dictionary
        self._parameters = parameters
        self.legacy = legacy
        self._detector = None if legacy else _aruco().ArucoDetector(dictionary, parameters)
        # detect_windows' boxes: the same parameters but for minMarkerPerimeterRate, set per box.
        self._crop_parameters = _copy_parameters(_aruco(), parameters)
        self._crop_detector = None if legacy else _aruco().ArucoDetector(dictionary, self._crop_parameters)

    def detect(self, image: np.ndarray) -> dict[int, np.ndarray]:
        """Marker id -> (4, 2) float corners (px, ArUco order) of every marker found.

        ``image``: uint8 gray (h, w) or colour (h, w, 3) BGR / (h, w, 4) BGRA. A marker id seen
        more than once keeps its largest instance (a physical marker exists once; a smaller copy is
        a reflection or a false positive). Raises :class:`InvalidInputError` on other inputs.
        """
        gray = self._gray(_checked_image(image))
        found = {} if gray is None else self._find(gray, None, None)
        return self._refine([(gray, found)])[0]

    def detect_windows(self, image: np.ndarray, windows) -> list[dict[int, np.ndarray]]:
        """:meth:`detect` in search windows of one frame, for the markers expected in each.

        ``image`` as :meth:`detect` takes it (the whole frame); ``windows`` a sequence of
        ``((x0, y0, x1, y1), ids)``: a box (px, ``x1``/``y1`` exclusive, inside the image) and
        the marker ids to report from it. Per window, marker id -> (4, 2) corners (px, relative to
        the box's origin ``(x0, y0)``, ArUco order) of those ids found in the box's pixels. What
        window tracking (:mod:`~origami_arm_vs.vision.window_tracker`) asks for, with the corners
        :meth:`detect` finds on the same pixels and at a fraction of its time:

        * markers of other ids are neither edge-refined nor returned;
        * OpenCV drops contours shorter than ``minMarkerPerimeterRate`` × the image's larger side
          before anything else: on a ~130 px crop that keeps contours the frame drops (4 px
          instead of 38 px at 720p), small texture and noise contours, and analysing them was
          ~10-30 % of ArUco's time on a crop (measured, by crop). A box here drops what the frame
          drops (the same length in px). A marker's contour is ~3-4× its side, far above that on
          any marker ArUco finds, and a dropped contour is smaller: it cannot become the marker,
          and OpenCV keeps the largest of close candidates;
        * the edge refinement of all windows' markers is one :func:`refine_edges_many` call.

        A box covering the whole image is :meth:`detect` restricted to its ids.
        """
        img = _checked_image(image)
        h, w = int(img.shape[0]), int(img.shape[1])
        frame_side = max(h, w)
        base_rate = self._parameters.minMarkerPerimeterRate
        found = []
        for box, ids in windows:
            x0, y0, x1, y1 = (int(v) for v in box)
            if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
                raise InvalidInputError(f"search window {box!r} is not a non-empty box inside the {w}x{h} image")
            gray = self._gray(img[y0:y1, x0:x1])
            side = max(y1 - y0, x1 - x0)
            rate = None if side == frame_side else base_rate * frame_side / side
            found.append((gray, {} if gray is None else self._find(gray, frozenset(int(i) for i in ids), rate)))
        return self._refine(found)

    @staticmethod
    def _gray(img: np.ndarray) -> Optional[np.ndarray]:
        """A checked image (or a view of one) as contiguous uint8 gray; ``None`` when too small for ArUco."""
        if img.ndim == 3:
            if img.shape[2] == 1:
                img = img[:, :, 0]
            else:
                import cv2  # noqa: PLC0415
                code = cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
                img = cv2.cvtColor(img, code)
        if img.shape[0] < 8 or img.shape[1] < 8:
            return None
        return np.ascontiguousarray(img)

    def _find(self, gray: np.ndarray, wanted: Optional[frozenset], min_perimeter_rate: Optional[float]
              ) -> dict[int, np.ndarray]:
        """OpenCV's markers in ``gray`` (the largest instance per id; only ``wanted`` ids unless
        ``None``), unrefined; ``min_perimeter_rate`` replaces ``minMarkerPerimeterRate`` if given."""
        params, detector = self._parameters, self._detector
        if min_perimeter_rate is not None:
            params, detector = self._crop_parameters, self._crop_detector
            params.minMarkerPerimeterRate = min_perimeter_rate
            if detector is not None:
                detector.setDetectorParameters(params)
        if self.legacy:
            corners, ids, _ = _aruco().detectMarkers(gray, self._dictionary, parameters=params)
        else:
            corners, ids, _ = detector.detectMarkers(gray)
        out: dict[int, np.ndarray] = {}
        if ids is None:
            return out
        best_area: dict[int, float] = {}
        for c, i in zip(corners, np.asarray(ids).reshape(-1).tolist()):
            if wanted is not None and i not in wanted:
                continue
            q = np.asarray(c, dtype=float).reshape(4, 2)
            (x0, y0), (x1, y1), (x2, y2), (x3, y3) = q.tolist()
            # Shoelace formula (px²), on Python floats: four numbers are cheaper than numpy calls.
            area = 0.5 * abs((x0 * y1 + x1 * y2 + x2 * y3 + x3 * y0) - (y0 * x1 + y1 * x2 + y2 * x3 + y3 * x0))
            if i not in out or area > best_area[i]:
                out[i], best_area[i] = q, area
        return out

    def _refine(self, found: list) -> list[dict[int, np.ndarray]]:
        """``[(gray, {id: corners})]`` -> ``[{id: corners}]``, edge-refined (if on) in one batch."""
        if not self.edge_refinement:
            return [f for _, f in found]
        refined = iter(refine_edges_many([(gray, q) for gray, f in found for q in f.values()]))
        return [{i: next(refined) for i in f} for _, f in found]


def _checked_image(image) -> np.ndarray:
    img = np.asarray(image)
    if img.dtype != np.uint8 or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] in (1, 3, 4))):
        raise InvalidInputError(
            f"marker detection needs a uint8 gray (h, w) or BGR (h, w, 3) image, got {img.dtype} {img.shape}")
    return img


def _parameters(aruco, corner_refinement: str, params: Optional[dict]):
    p = aruco.DetectorParameters() if hasattr(aruco, "ArucoDetector") else aruco.DetectorParameters_create()
    if not isinstance(corner_refinement, str) or corner_refinement.upper() not in CORNER_REFINEMENTS:
        raise ConfigurationError(
            f"unknown corner_refinement {corner_refinement!r}; valid: {', '.join(CORNER_REFINEMENTS)}")
    method = getattr(aruco, f"CORNER_REFINE_{corner_refinement.upper()}", None)
    if method is None:  # pragma: no cover - depends on the OpenCV version
        raise ConfigurationError(f"this OpenCV has no corner refinement {corner_refinement!r}")
    p.cornerRefinementMethod = method
    valid = sorted(n for n in dir(p) if not n.startswith("_") and not callable(getattr(p, n)))
    for key, value in (params or {}).items():
        if key not in valid:
            raise ConfigurationError(f"unknown ArUco detector parameter {key!r}; valid: {', '.join(valid)}")
        try:
            setattr(p, key, value)
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"ArUco detector parameter {key}={value!r} rejected: {exc}") from exc
    return p


def _copy_parameters(aruco, p):
    """A new ``DetectorParameters`` with every field of ``p``."""
    out = aruco.DetectorParameters() if hasattr(aruco, "ArucoDetector") else aruco.DetectorParameters_create()
    for name in dir(p):
        if not name.startswith("_") and not callable(getattr(p, name)):
            setattr(out, name, getattr(p, name))
    return out


def make_detector(dictionary: str = "DICT_4X4_50", corner_refinement: str = "SUBPIX",
                  params: Optional[dict] = None, edge_refinement: bool = True) -> Detector:
    """A :class:`Detector` for a predefined dictionary, on whichever OpenCV API is installed.

    ``corner_refinement`` is one of :data:`CORNER_REFINEMENTS`; ``params`` sets further
    ``cv2.aruco.DetectorParameters`` fields by name (e.g. ``{"cornerRefinementWinSize": 3}``).
    Unknown names raise :class:`ConfigurationError` listing the valid ones. ``edge_refinement``
    refines OpenCV's corners by :func:`refine_edges` (module docstring).
    """
    aruco = _aruco()
    d = _dictionary(dictionary)
    p = _parameters(aruco, corner_refinement, params)
    return Detector(dictionary, d, p, legacy=not hasattr(aruco, "ArucoDetector"), edge_refinement=edge_refinement)


#: marker_tracker's parameters (named like ros2_aruco's where they overlap).
TRACKER_PARAMETERS: tuple[Param, ...] = (
    Param("image_topic", "camera/image_raw", NOT_A_NUMBER, "image topic to track markers in"),
    Param("aruco_dictionary_id", "DICT_4X4_50", NOT_A_NUMBER, "ArUco dictionary (an OpenCV predefined one)"),
    Param("marker_size", 0.030, "m", "printed side of the markers' black square", gt=0.0),
    Param("base_marker_id", 0, DIMENSIONLESS, "ArUco id of the base marker", low=0),
    Param("ee_marker_id", 1, DIMENSIONLESS, "ArUco id of the end-effector marker", low=0),
    Param("corner_refinement", "SUBPIX", NOT_A_NUMBER, "OpenCV's corner refinement", choices=CORNER_REFINEMENTS),
    Param("edge_refinement", True, NOT_A_NUMBER, "refit OpenCV's corners from lines along the marker edges "
          "(heading ~0.02° instead of ~0.4°; refine_edges)"),
    Param("publish_debug_image", False, NOT_A_NUMBER, "publish markers/debug_image with the detections drawn"),
    Param("window_tracking", True, NOT_A_NUMBER, "search each marker in a window around its last detection, "
          "the full frame when one is lost and periodically (same corners, a fraction of the time; window_tracker)"),
    *params_of(WindowConfig),
)


#: Edge refinement settings: profile half length across the edge and its sampling step (px); the
#: window stays inside the black border cell and the white quiet zone of a marker >= 20 px across.
EDGE_HALF_WINDOW_PX = 2.5
EDGE_STEP_PX = 0.25
EDGE_SAMPLES = 24           #: profiles per edge
EDGE_END_MARGIN = 0.15      #: fraction of the edge left out at each corner (the corners blur both edges)
EDGE_MIN_CONTRAST = 20.0    #: grey levels between the dark and bright ends of a usable profile
EDGE_MIN_PROFILES = 8       #: usable profiles an edge needs, else the corners are kept as detected
EDGE_MAX_SHIFT_PX = 2.0     #: a refined corner farther than this from OpenCV's is distrusted
#: Where the profiles sit along an edge (fraction of it) and the sample offsets across it (px).
_EDGE_TS = np.linspace(EDGE_END_MARGIN, 1.0 - EDGE_END_MARGIN, EDGE_SAMPLES)
_EDGE_OFFS = np.arange(-EDGE_HALF_WINDOW_PX, EDGE_HALF_WINDOW_PX + 1e-9, EDGE_STEP_PX)
#: Sample weights summing the 3 samples at the dark (column 0) and bright (column 1) end of a profile.
_EDGE_END_SUMS = np.zeros((_EDGE_OFFS.size, 2))
_EDGE_END_SUMS[:3, 0] = _EDGE_END_SUMS[-3:, 1] = 1.0
#: Distance (px) from the window centre of the crossing between sample s and s + 1.
_EDGE_CROSS_DIST = np.abs(_EDGE_OFFS[:-1] + 0.5 * EDGE_STEP_PX)


def refine_edges(gray: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Corners (4, 2) px refined by fitting a line to each edge of the marker's black square.

    Along each edge, :data:`EDGE_SAMPLES` intensity profiles across it (bilinear, pixel-centre
    coordinates) give the sub-pixel point where the profile crosses halfway between its dark
    (inside) and bright (outside) ends — the crossing nearest to the detected edge, so noise
    elsewhere in the window does not pull it. A total-least-squares line through those points per
    edge; neighbouring lines intersect in the new corners. Falls back to the input corners (never
    a guess) when an edge has too few usable profiles, two edges are near parallel, or a corner
    would move more than :data:`EDGE_MAX_SHIFT_PX`.
    """
    return refine_edges_many([(gray, corners)])[0]


def refine_edges_many(markers) -> list[np.ndarray]:
    """:func:`refine_edges` of several markers, ``markers`` a sequence of (gray image, (4, 2) px
    corners in it) pairs (one image or one per marker, e.g. search windows): the list of refined
    corners, each what :func:`refine_edges` returns for its pair, in about the time of one marker.
    """
    import cv2  # noqa: PLC0415

    # The cost is numpy's per-call overhead, not its arithmetic (a call costs 1-3 µs on 4 numbers
    # or on 4000, and a broadcast whose innermost axis is x/y, of length 2, ~10x that; a Python
    # loop per edge with numpy inside was ~1 ms a marker). So: the per-edge and per-corner geometry
    # (4 numbers a marker) in plain Python floats; numpy only for the (edge, profile, sample) arrays
    # of all markers at once, laid out x/y-first so every inner loop runs along profiles or samples,
    # in as few calls as the same formulas allow (one matrix product for the profile ends, one
    # compare for the crossings, flat indexing for the crossing samples). Every step is per row
    # (edge or profile), so a marker's result does not depend on the others in the batch.
    qs = [np.asarray(q, dtype=float) for _, q in markers]
    out = list(qs)                                                 # the fallback: corners as given
    geo: list[list[float]] = [[], [], [], [], [], []]              # per edge: start a, direction d, normal n (x, y)
    live = []                                                      # markers with four profilable edges
    for idx, q in enumerate(qs):
        (x0, y0), (x1, y1), (x2, y2), (x3, y3) = q.tolist()
        xs, ys = (x0, x1, x2, x3), (y0, y1, y2, y3)
        cx, cy = (x0 + x1 + x2 + x3) / 4.0, (y0 + y1 + y2 + y3) / 4.0
        edges = []
        for k in range(4):                                         # edge k runs from corner k to k+1
            ax, ay, bx, by = xs[k], ys[k], xs[(k + 1) % 4], ys[(k + 1) % 4]
            dx, dy = bx - ax, by - ay
            length = math.hypot(dx, dy)
            if length < 4.0 * EDGE_HALF_WINDOW_PX:
                break
            nx, ny = dy / length, -dx / length
            if (0.5 * (ax + bx) - cx) * nx + (0.5 * (ay + by) - cy) * ny < 0:   # outwards: dark → bright
                nx, ny = -nx, -ny
            edges.append((ax, ay, dx, dy, nx, ny))
        else:
            for e in edges:
                for row, v in zip(geo, e):
                    row.append(v)
            live.append(idx)
    if not live:
        return out
    nm, ns, no = len(live), EDGE_SAMPLES, _EDGE_OFFS.size
    geo_a = np.array(geo)
    a, d, n = geo_a[0:2, :, None], geo_a[2:4, :, None], geo_a[4:6, :, None]   # (xy, edge, 1)
    pts = a + d * _EDGE_TS                                         # (xy, edge, profile)
    # The sample positions as one row per marker: remap splits its output by rows over OpenCV's
    # threads, which on 2000 samples costs more than it saves (~17 µs as (profiles, samples),
    # ~12 µs as one row; the same values).
    grid = (pts[..., None] + n[..., None] * _EDGE_OFFS).reshape(2, nm, -1).astype(np.float32)
    prof = [cv2.remap(np.asarray(markers[idx][0]), grid[0, k:k + 1], grid[1, k:k + 1], cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE) for k, idx in enumerate(live)]
    prof = (prof[0] if nm == 1 else np.concatenate(prof)).astype(float).reshape(4 * nm * ns, no)
    ends = np.dot(prof, _EDGE_END_SUMS) / 3.0                      # mean of the 3 samples at each end (exact sums)
    prof = prof.reshape(4 * nm, ns, no)
    lo, hi = ends[:, 0].reshape(4 * nm, ns), ends[:, 1].reshape(4 * nm, ns)
    mid = 0.5 * (lo + hi)
    above = prof >= mid[..., None]
    cross = above[..., 1:] > above[..., :-1]                       # sample s below mid, s + 1 at or above it
    ok = ((hi - lo) > EDGE_MIN_CONTRAST) & cross.any(axis=-1)
    cnt = ok.sum(axis=1)
    usable = (cnt.reshape(nm, 4).min(axis=1) >= EDGE_MIN_PROFILES).tolist()
    if not any(usable):
        return out
    # Per profile, the crossing nearest the window centre (the detected edge).
    j = np.argmin(np.where(cross, _EDGE_CROSS_DIST, np.inf), axis=-1)
    flat = (np.arange(4 * nm * ns) * no).reshape(4 * nm, ns) + j
    p0, p1 = prof.ravel()[flat], prof.ravel()[flat + 1]
    frac = (mid - p0) / np.where(ok, p1 - p0, 1.0)                   # p1 > p0 where ok (a crossing)
    e = pts + (_EDGE_OFFS[j] + frac * EDGE_STEP_PX) * n            # (xy, edge, profile)
    # Total-least-squares line per edge through its usable points: centroid and principal axis
    # (an edge without any belongs to an unusable marker: its zeros are never read).
    w = ok.astype(float)
    m = (e * w).sum(axis=-1) / np.maximum(cnt, 1)                  # (xy, edge)
    r = (e - m[..., None]) * w
    mom = (r.transpose(1, 0, 2) @ r.transpose(1, 2, 0)).tolist()   # per edge [[sxx, sxy], [sxy, syy]]
    ml = m.T.tolist()
    for k, idx in enumerate(live):
        if usable[k]:
            refined = _intersect_edges(ml[4 * k:4 * k + 4], mom[4 * k:4 * k + 4], qs[idx].tolist())
            if refined is not None:
                out[idx] = np.array(refined)
    return out


def _intersect_edges(centroids, moments, corners) -> Optional[list]:
    """The 4 corners (px) where neighbouring edge lines meet, each line through its points'
    centroid along their principal axis (``moments`` [[sxx, sxy], [sxy, syy]]); ``None`` when two
    edges are near parallel or a corner lands more than :data:`EDGE_MAX_SHIFT_PX` from ``corners``."""
    u = []
    for (sxx, sxy), (_, syy) in moments:
        theta = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
        u.append((math.cos(theta), math.sin(theta)))
    out = []
    for k in range(4):                         # corner k joins edge k-1 (into it) and edge k (out of it)
        (pix, piy), (dix, diy) = centroids[k - 1], u[k - 1]
        (pox, poy), (dox, doy) = centroids[k], u[k]
        den = dix * (-doy) - diy * (-dox)
        if abs(den) < 0.2:                     # edges within ~11° of parallel: not a square's corner
            return None
        s1 = ((pox - pix) * (-doy) - (poy - piy) * (-dox)) / den
        ox, oy = pix + s1 * dix, piy + s1 * diy
        if not (math.isfinite(ox) and math.isfinite(oy)) or math.hypot(ox - corners[k][0], oy - corners[k][1]) > \
                EDGE_MAX_SHIFT_PX:
            return None
        out.append((ox, oy))
    return out


def marker_image(dictionary: str, marker_id: int, side_px: int, border_bits: int = 1) -> np.ndarray:
    """The (side_px, side_px) uint8 image of a marker (black border included, no white margin).

    ``side_px`` should be a multiple of ``markerSize + 2 border_bits`` for equal cells. Raises
    :class:`ConfigurationError` for an unknown dictionary and :class:`InvalidInputError` for an id
    outside the dictionary or a too small side.
    """
    aruco = _aruco()
    d = _dictionary(dictionary)
    n = _dictionary_size(d)
    if isinstance(marker_id, bool) or int(marker_id) != marker_id or not 0 <= marker_id < n:
        raise InvalidInputError(f"marker id must be an integer in [0, {n - 1}] for {dictionary}, got {marker_id!r}")
    if isinstance(border_bits, bool) or int(border_bits) != border_bits or border_bits < 1:
        raise InvalidInputError(f"border_bits must be an integer >= 1, got {border_bits!r}")
    cells = _marker_bits(d) + 2 * int(border_bits)
    if isinstance(side_px, bool) or int(side_px) != side_px or side_px < cells:
        raise InvalidInputError(
            f"side_px must be an integer >= {cells} (cells of a {dictionary} marker with border {border_bits}), "
            f"got {side_px!r}")
    if hasattr(aruco, "generateImageMarker"):
        img = aruco.generateImageMarker(d, int(marker_id), int(side_px), borderBits=int(border_bits))
    else:  # OpenCV 4.6
        img = aruco.drawMarker(d, int(marker_id), int(side_px), borderBits=int(border_bits))
    return np.asarray(img, dtype=np.uint8)
