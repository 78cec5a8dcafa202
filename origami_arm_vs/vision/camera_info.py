"""Camera calibration as ``sensor_msgs/CameraInfo`` carries it, and camera_info_manager's YAML files.

A :class:`CameraInfoFields` holds the fields of a ``CameraInfo`` message (the node copies them into
the message, as :mod:`image` does for images). Three sources:

* :func:`uncalibrated` — what camera_info_manager publishes without a calibration: the image size
  and all-zero matrices (``K[0] == 0`` is how consumers recognise "uncalibrated").
* :func:`from_intrinsics` — the simulator's pinhole camera (:class:`camera.Intrinsics`), exact.
* :func:`load_camera_info` — a ``camera_info_url``: ``file:///abs/path.yaml``, a plain path, or
  ``package://<pkg>/<path>`` (resolved with ``ament_index_python`` when that is installed). The file
  format is the one ``camera_calibration`` writes and camera_info_manager reads::

      image_width: 1280
      image_height: 720
      camera_name: d435i_color
      camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
      distortion_model: plumb_bob
      distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}
      rectification_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}
      projection_matrix: {rows: 3, cols: 4, data: [fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0]}

Units: pixels for K and P, dimensionless distortion coefficients. Frame: the camera's optical
frame (z forward, x right, y down), named by the publishing node's ``frame_id``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Optional
from urllib.parse import unquote, urlparse

from origami_arm_vs.errors import CalibrationError, ConfigurationError

DISTORTION_MODELS = ("plumb_bob", "rational_polynomial", "equidistant")
_IDENTITY3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class CameraInfoFields:
    """The calibration fields of a ``sensor_msgs/CameraInfo`` (row-major matrices)."""

    width: int
    height: int
    distortion_model: str = "plumb_bob"
    d: tuple[float, ...] = ()
    k: tuple[float, ...] = (0.0,) * 9
    r: tuple[float, ...] = (0.0,) * 9
    p: tuple[float, ...] = (0.0,) * 12
    camera_name: str = ""

    @property
    def calibrated(self) -> bool:
        return self.k[0] != 0.0


def uncalibrated(width: int, height: int, camera_name: str = "") -> CameraInfoFields:
    """camera_info_manager's answer without a calibration file: size only, zero matrices."""
    return CameraInfoFields(int(width), int(height), "plumb_bob", (), (0.0,) * 9, (0.0,) * 9, (0.0,) * 12,
                            camera_name)


def from_intrinsics(intrinsics, camera_name: str = "simulated") -> CameraInfoFields:
    """The exact calibration of a :class:`camera.Intrinsics` (plumb_bob, no rectification)."""
    k = intrinsics
    kk = (k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0)
    pp = (k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0)
    return CameraInfoFields(int(k.width), int(k.height), "plumb_bob", tuple(float(x) for x in k.dist),
                            tuple(float(x) for x in kk), _IDENTITY3, tuple(float(x) for x in pp), camera_name)


def resolve_url(url: str) -> Optional[str]:
    """The file path a ``camera_info_url`` names, or ``None`` for an empty url (uncalibrated)."""
    if not isinstance(url, str):
        raise ConfigurationError(f"camera_info_url must be a string, got {url!r}")
    url = url.strip()
    if not url:
        return None
    parsed = urlparse(url)
    if parsed.scheme in ("", "file"):
        path = unquote(parsed.path) if parsed.scheme == "file" else url
        if parsed.scheme == "file" and parsed.netloc not in ("", "localhost"):
            raise ConfigurationError(f"camera_info_url {url!r}: only local files (file:///...) are supported")
        return os.path.expanduser(path)
    if parsed.scheme == "package":
        try:
            from ament_index_python.packages import get_package_share_directory  # noqa: PLC0415
        except ImportError as exc:
            raise ConfigurationError(
                f"camera_info_url {url!r}: package:// needs ament_index_python (a ROS install); "
                "use file:///absolute/path.yaml instead") from exc
        try:
            share = get_package_share_directory(parsed.netloc)
        except Exception as exc:  # PackageNotFoundError, a KeyError subclass
            raise ConfigurationError(f"camera_info_url {url!r}: package {parsed.netloc!r} not found") from exc
        return os.path.join(share, parsed.path.lstrip("/"))
    raise ConfigurationError(
        f"camera_info_url {url!r}: unsupported scheme {parsed.scheme!r} (use file://, package:// or a path)")


def _matrix(doc: dict, key: str, rows: int, cols: Optional[int], path: str) -> tuple[float, ...]:
    m = doc.get(key)
    if not isinstance(m, dict) or "data" not in m:
        raise CalibrationError(f"{path}: {key} must be a mapping with rows, cols and data")
    data = m["data"]
    if not isinstance(data, (list, tuple)):
        raise CalibrationError(f"{path}: {key}.data must be a list of numbers")
    try:
        vals = tuple(float(x) for x in data)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"{path}: {key}.data must be numbers, got {data!r}") from exc
    if not all(math.isfinite(x) for x in vals):
        raise CalibrationError(f"{path}: {key}.data has non-finite values")
    r, c = m.get("rows", rows), m.get("cols", cols)
    if cols is not None and (r != rows or c != cols or len(vals) != rows * cols):
        raise CalibrationError(f"{path}: {key} must be {rows}x{cols} ({rows * cols} numbers), "
                               f"got rows={r}, cols={c} with {len(vals)} numbers")
    if cols is None and isinstance(r, int) and isinstance(c, int) and r * c != len(vals):
        raise CalibrationError(f"{path}: {key} says {r}x{c} but has {len(vals)} numbers")
    return vals


def parse_camera_info(doc, path: str = "<yaml>") -> CameraInfoFields:
    """A :class:`CameraInfoFields` from the parsed YAML of a calibration file (see module docstring)."""
    if not isinstance(doc, dict):
        raise CalibrationError(f"{path}: a camera calibration file is a YAML mapping, got {type(doc).__name__}")
    try:
        width, height = int(doc["image_width"]), int(doc["image_height"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CalibrationError(f"{path}: image_width and image_height (integers) are required") from exc
    if width <= 0 or height <= 0:
        raise CalibrationError(f"{path}: image size must be positive, got {width}x{height}")
    model = str(doc.get("distortion_model", "plumb_bob"))
    if model not in DISTORTION_MODELS:
        raise CalibrationError(f"{path}: unknown distortion_model {model!r}; valid: {', '.join(DISTORTION_MODELS)}")
    k = _matrix(doc, "camera_matrix", 3, 3, path)
    if not (k[0] > 0 and k[4] > 0):
        raise CalibrationError(f"{path}: camera_matrix needs fx, fy > 0, got fx={k[0]}, fy={k[4]}")
    d = _matrix(doc, "distortion_coefficients", 1, None, path) if "distortion_coefficients" in doc else ()
    r = _matrix(doc, "rectification_matrix", 3, 3, path) if "rectification_matrix" in doc else _IDENTITY3
    if "projection_matrix" in doc:
        p = _matrix(doc, "projection_matrix", 3, 4, path)
    else:
        p = (k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0)
    return CameraInfoFields(width, height, model, d, k, r, p, str(doc.get("camera_name", "")))


def load_camera_info(url: str, width: int = 0, height: int = 0, camera_name: str = "") -> CameraInfoFields:
    """The calibration a ``camera_info_url`` names; :func:`uncalibrated` for an empty url.

    Raises :class:`ConfigurationError` for an unusable url and :class:`CalibrationError` for a file
    that is missing, unreadable or malformed (the message names the file and the field).
    """
    path = resolve_url(url)
    if path is None:
        return uncalibrated(width, height, camera_name)
    import yaml  # noqa: PLC0415 (pyyaml: only needed when a file is given)

    try:
        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh)
    except FileNotFoundError as exc:
        raise CalibrationError(f"camera calibration file {path} does not exist (camera_info_url {url!r})") from exc
    except (OSError, yaml.YAMLError) as exc:
        raise CalibrationError(f"camera calibration file {path} cannot be read: {exc}") from exc
    return parse_camera_info(doc, path)
