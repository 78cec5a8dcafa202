"""What a camera would see of the simulated arm: a BGR frame with the body and both ArUco markers.

Geometry comes from the simulator's camera model, so the rendered markers' black squares have
exactly the corners the simulator reports as truth
(:attr:`simulator.GroundTruth.base_marker_corners_px` / ``ee_marker_corners_px``): each marker image
is warped with the homography that maps its square onto those projected corners. For an
undistorted pinhole camera that homography is the exact image of the marker plane; with lens
distortion the corners are still exact but the marker's inside is only approximately curved.

Anti-aliasing: each marker is drawn at ``supersample``× resolution inside its bounding box (source
image sampled at about one source pixel per supersampled pixel, bilinear) and area-averaged back,
so edges carry sub-pixel position information as a real camera's pixels do. The quiet zone
(``quiet_zone_mm`` of white around the black square) is the world square enlarged by that margin
and projected, as a printed marker's white margin would be.

Layers, bottom to top: background, obstacles, base plate, body (one thick polyline per module),
markers; then optional Gaussian blur and Gaussian gray-level noise (the same noise on all three
channels, rounded to whole gray levels, saturating at 0 and 255). Needs OpenCV (``cv2``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np

from origami_arm_vs.model.arc import Pose
from origami_arm_vs.vision.aruco import _dictionary, _marker_bits, marker_image
from origami_arm_vs.errors import ConfigurationError
from origami_arm_vs.parameters import param
from origami_arm_vs.vision.marker import marker_corners

#: Base plate size (mm): along the base tangent (behind the base point) and across it.
BASE_PLATE_MM = (14.0, 90.0)
BASE_PLATE_COLOUR = (90, 90, 90)
OBSTACLE_COLOUR = (150, 150, 150)
#: Body polyline sample spacing (mm).
BODY_STEP_MM = 2.0
_SHIFT = 4  # fixed-point bits for cv2 drawing (1/16 px)


@dataclass(frozen=True)
class RenderConfig:
    """How a frame looks. Colours are BGR; sizes in image px unless the name says mm."""

    width: int = 1280
    height: int = 720
    background: tuple[int, int, int] = (235, 235, 235)
    body_width_px: int = 10
    #: Module 1..5: orange, purple, blue, dark red, olive (cycled beyond): distinct from one another,
    #: from the grey plate and background, and from the markers' black and white.
    module_colours: tuple[tuple[int, int, int], ...] = ((0, 140, 255), (180, 80, 200), (200, 120, 0), (40, 40, 170),
                                                        (0, 150, 130))
    base_plate: bool = True
    marker_dictionary: str = "DICT_4X4_50"
    base_id: int = 0
    ee_id: int = 1
    quiet_zone_mm: float = 4.0
    noise_sigma: float = param(0.0, "grey levels", "sigma of the rendered image's pixel noise", low=0.0,
                               name="image_noise_sigma")
    blur_sigma_px: float = param(0.0, "px", "sigma of the rendered image's Gaussian blur", low=0.0,
                                 name="image_blur_sigma_px")
    obstacles: tuple[tuple[float, float, float], ...] = ()
    supersample: int = 2
    draw_markers: bool = True

    def __post_init__(self):
        if int(self.width) != self.width or int(self.height) != self.height or self.width <= 0 or self.height <= 0:
            raise ConfigurationError(f"image size must be positive integers, got {self.width}x{self.height}")
        if int(self.supersample) != self.supersample or self.supersample < 1:
            raise ConfigurationError(f"supersample must be an integer >= 1, got {self.supersample}")
        for name in ("quiet_zone_mm", "noise_sigma", "blur_sigma_px"):
            x = getattr(self, name)
            if not (math.isfinite(x) and x >= 0):
                raise ConfigurationError(f"{name} must be finite and >= 0, got {x}")
        if int(self.body_width_px) != self.body_width_px or self.body_width_px < 1:
            raise ConfigurationError(f"body_width_px must be an integer >= 1, got {self.body_width_px}")
        if not self.module_colours:
            raise ConfigurationError("module_colours needs at least one colour")
        for c in (self.background,) + tuple(self.module_colours):
            if len(c) != 3 or not all(0 <= v <= 255 for v in c):
                raise ConfigurationError(f"colours must be BGR triples in [0, 255], got {c!r}")
        obstacles = tuple(tuple(float(x) for x in o) for o in self.obstacles)
        if not all(len(o) == 3 and all(math.isfinite(x) for x in o) and o[2] > 0 for o in obstacles):
            raise ConfigurationError(f"obstacles must be finite circles (u, v, r > 0) px, got {self.obstacles!r}")
        object.__setattr__(self, "obstacles", obstacles)
        if self.base_id == self.ee_id:
            raise ConfigurationError(f"base_id and ee_id must differ, got {self.base_id}")
        _dictionary(self.marker_dictionary)  # unknown name -> ConfigurationError listing valid ones


def _fixed(points_px: np.ndarray, scale: float = 1.0, offset=(0.0, 0.0)) -> np.ndarray:
    """Pixel coordinates to cv2 drawing fixed point (int32, ``_SHIFT`` fractional bits)."""
    p = (np.asarray(points_px, dtype=float) - np.asarray(offset)) * scale
    return np.round(p * (1 << _SHIFT)).astype(np.int32)


# Padded BGR marker images by (dictionary, id, pixels per cell): (image, pad_px, side_px).
_MARKER_CACHE: dict[tuple[str, int, int], tuple[np.ndarray, int, int]] = {}


def _marker_source(dictionary: str, marker_id: int, cell_px: int):
    key = (dictionary, int(marker_id), int(cell_px))
    hit = _MARKER_CACHE.get(key)
    if hit is None:
        cells = _marker_bits(_dictionary(dictionary)) + 2
        side = cells * cell_px
        pad = max(2, cell_px)
        img = cv2.copyMakeBorder(marker_image(dictionary, marker_id, side), pad, pad, pad, pad,
                                 cv2.BORDER_CONSTANT, value=255)
        hit = (cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), pad, side)
        if len(_MARKER_CACHE) < 512:
            _MARKER_CACHE[key] = hit
    return hit


def _draw_marker(frame: np.ndarray, corners_px: np.ndarray, quiet_px: np.ndarray, dictionary: str,
                 marker_id: int, ss: int) -> None:
    """Warp one marker (black square onto ``corners_px``, white quiet zone ``quiet_px``) into ``frame``."""
    h, w = frame.shape[:2]
    allp = np.vstack([corners_px, quiet_px])
    x0 = max(int(math.floor(allp[:, 0].min())) - 2, 0)
    y0 = max(int(math.floor(allp[:, 1].min())) - 2, 0)
    x1 = min(int(math.ceil(allp[:, 0].max())) + 3, w)
    y1 = min(int(math.ceil(allp[:, 1].max())) + 3, h)
    if x1 <= x0 or y1 <= y0:
        return  # entirely outside the image
    roi = frame[y0:y1, x0:x1]
    canvas = cv2.resize(roi, None, fx=ss, fy=ss, interpolation=cv2.INTER_NEAREST) if ss > 1 else roi.copy()
    # A 1x pixel i spans [i - 0.5, i + 0.5]; in the supersampled ROI that is ss (i - x0) - 0.5 + [0, ss].
    off = np.array([x0, y0], dtype=float)

    def to_ss(p):
        return ss * (np.asarray(p, dtype=float) - off + 0.5) - 0.5

    cv2.fillConvexPoly(canvas, _fixed(to_ss(quiet_px)), (255, 255, 255), cv2.LINE_AA, _SHIFT)
    dst = to_ss(corners_px).astype(np.float32)
    side_ss = 0.25 * sum(float(np.hypot(*(dst[(k + 1) % 4] - dst[k]))) for k in range(4))
    cells = _marker_bits(_dictionary(dictionary)) + 2
    cell_px = max(1, int(round(side_ss / cells)))
    src_img, pad, side = _marker_source(dictionary, marker_id, cell_px)
    a, b = pad - 0.5, pad + side - 0.5  # the black square's corners in source pixel coordinates
    src = np.array([[a, a], [b, a], [b, b], [a, b]], dtype=np.float32)
    H = cv2.getPerspectiveTransform(src, dst)
    cv2.warpPerspective(src_img, H, (canvas.shape[1], canvas.shape[0]), dst=canvas,
                        flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT)
    if ss > 1:
        roi[...] = cv2.resize(canvas, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    else:
        roi[...] = canvas


def _marker_world_poses(sim, gt):
    cfg = sim.config
    base = Pose(cfg.base_xy_mm[0], cfg.base_xy_mm[1], cfg.base_heading_rad)
    return (cfg.base_mount.marker_pose_world(base), cfg.ee_mount.marker_pose_world(gt.arcs_mm[-1].tip()))


def render_frame(sim, config: RenderConfig = RenderConfig(), rng=None, ground_truth=None) -> np.ndarray:
    """The (height, width, 3) uint8 BGR frame a camera would capture of ``sim`` now.

    ``rng`` (``numpy.random.Generator``) draws the pixel noise (a fresh default generator when
    ``None`` and ``noise_sigma > 0``). ``ground_truth`` may pass ``sim.ground_truth()`` when the
    caller already has it. The frame size should match the simulator's intrinsics.
    """
    gt = sim.ground_truth() if ground_truth is None else ground_truth
    w, h = int(config.width), int(config.height)
    frame = np.empty((h, w, 3), dtype=np.uint8)
    frame[...] = np.asarray(config.background, dtype=np.uint8)
    for (u, v, r) in config.obstacles:
        cv2.circle(frame, (int(round(u * 16)), int(round(v * 16))), int(round(r * 16)), OBSTACLE_COLOUR,
                   -1, cv2.LINE_AA, _SHIFT)
    if config.base_plate:
        cfg = sim.config
        base = Pose(cfg.base_xy_mm[0], cfg.base_xy_mm[1], cfg.base_heading_rad)
        depth, width = BASE_PLATE_MM
        local = np.array([[0.0, -width / 2], [0.0, width / 2], [-depth, width / 2], [-depth, -width / 2]])
        plate = np.array([base.to_world(p) for p in local])
        cv2.fillConvexPoly(frame, _fixed(sim.project(plate)), BASE_PLATE_COLOUR, cv2.LINE_AA, _SHIFT)
    for i, arc in enumerate(gt.arcs_mm):
        n = max(2, int(math.ceil(arc.s / BODY_STEP_MM)) + 1)
        pts = sim.project(arc.points(n))
        colour = tuple(int(c) for c in config.module_colours[i % len(config.module_colours)])
        cv2.polylines(frame, [_fixed(pts)], False, colour, int(config.body_width_px), cv2.LINE_AA, _SHIFT)
    if config.draw_markers:
        side = sim.config.marker_side_mm
        q = config.quiet_zone_mm
        poses = _marker_world_poses(sim, gt)
        corners = (gt.base_marker_corners_px, gt.ee_marker_corners_px)
        ids = (config.base_id, config.ee_id)
        for pose, c, mid in zip(poses, corners, ids):
            quiet = sim.project(marker_corners(pose.position, pose.psi, side + 2.0 * q))
            _draw_marker(frame, np.asarray(c, dtype=float), quiet, config.marker_dictionary, mid,
                         int(config.supersample))
    if config.blur_sigma_px > 0:
        frame = cv2.GaussianBlur(frame, (0, 0), config.blur_sigma_px)
    if config.noise_sigma > 0:
        rng = np.random.default_rng() if rng is None else rng
        noise = _gray_noise(rng, config.noise_sigma, (h, w))
        frame = cv2.add(frame, cv2.merge([noise, noise, noise]), dtype=cv2.CV_8U)  # saturating
    return frame


_STD_NORMAL_QUANTILES: Optional[np.ndarray] = None


def _gray_noise(rng: np.random.Generator, sigma: float, shape) -> np.ndarray:
    """Gaussian noise (int16, rounded to whole gray levels) of std ``sigma``, one value per pixel.

    Drawn by inverse-CDF lookup of 16-bit uniform draws (65536 equiprobable quantiles, tails cut
    at 4.3 sigma): about 3x faster than ``rng.standard_normal`` for a 1280x720 frame. Adding
    rounded noise to the integer image is the same as rounding the noisy image.
    """
    global _STD_NORMAL_QUANTILES
    if _STD_NORMAL_QUANTILES is None:
        from statistics import NormalDist  # noqa: PLC0415
        inv = NormalDist().inv_cdf
        _STD_NORMAL_QUANTILES = np.array([inv((i + 0.5) / 65536.0) for i in range(65536)])
    lut = np.clip(np.rint(_STD_NORMAL_QUANTILES * sigma), -255, 255).astype(np.int16)
    n = int(np.prod(shape))
    idx = np.frombuffer(rng.bytes(2 * n), dtype=np.uint16).reshape(shape)
    return lut.take(idx)
