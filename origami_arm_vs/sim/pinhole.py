"""Pinhole camera looking at the robot plane (eye-to-hand), numpy only.

Frames and units
----------------
* World ``W`` (mm): the arm moves in the plane ``z = 0``; ``x`` right, ``y`` down (the arm hangs
  from its base at the origin, base tangent ``+y``), ``z = x × y`` points away from the camera.
* Camera ``C``: the OpenCV camera frame, ``x`` right, ``y`` down, ``z`` forward along the optical
  axis. ``X_C = R X_W + t`` (:attr:`PinholeCamera.R`, :attr:`PinholeCamera.t`, the ``rvec``/``tvec``
  pair of ``cv2.projectPoints`` after Rodrigues).
* Image: pixels, ``u`` right, ``v`` down, OpenCV convention (integer coordinates are pixel centres).

Camera placement (:class:`CameraPose`): the optical axis hits the plane at ``target_mm`` and the
camera centre is ``distance_mm`` from that point. Untilted, the camera axes coincide with ``W``'s,
so the image is a uniformly scaled copy of the plane (``f / distance`` px/mm, 1.415 with the
defaults) and the base at the origin appears near the top centre of the image. Tilt, pan and roll
turn the camera *about the target point* (it orbits; the optical axis keeps hitting the target), so
changing them never moves the target away from the principal point. The camera-to-world rotation
is ``R_y(pan) · R_x(tilt) · R_z(roll)`` (right-handed, about world ``y``, world ``x`` and the
optical axis). Positive tilt moves the camera towards ``+y`` — the arm's tip side — so the far end
of the arm is nearer and looks bigger than the base; positive pan moves it towards ``-x``.

Lens distortion is OpenCV's ``plumb_bob`` model ``(k1, k2, p1, p2, k3)``, applied in normalised
image coordinates exactly as ``cv2.projectPoints`` does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.parameters import param

#: Points closer than this (mm) to the camera's image plane, or behind it, cannot be projected.
MIN_DEPTH_MM = 1e-6


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics (px) and plumb_bob distortion ``(k1, k2, p1, p2, k3)``.

    Defaults: a 1280×720 camera with a ~70° horizontal field of view (the rig's RealSense D435i
    colour stream is of that kind).
    """

    width: int = 1280
    height: int = 720
    fx: float = 920.0
    fy: float = 920.0
    cx: float = 640.0
    cy: float = 360.0
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self):
        if int(self.width) != self.width or int(self.height) != self.height or self.width <= 0 \
                or self.height <= 0:
            raise ConfigurationError(f"image size must be positive integers, got {self.width}x{self.height}")
        vals = (self.fx, self.fy, self.cx, self.cy)
        if not all(math.isfinite(x) for x in vals) or self.fx <= 0 or self.fy <= 0:
            raise ConfigurationError(f"need finite fx, fy > 0 and finite cx, cy, got {vals}")
        dist = tuple(float(x) for x in self.dist)
        if len(dist) != 5 or not all(math.isfinite(x) for x in dist):
            raise ConfigurationError(f"dist must be 5 finite numbers (k1, k2, p1, p2, k3), got {self.dist!r}")
        object.__setattr__(self, "dist", dist)

    def matrix(self) -> np.ndarray:
        """The 3×3 camera matrix ``K``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class CameraPose:
    """Where the camera is, relative to the robot plane (see the module docstring for the conventions)."""

    target_mm: tuple[float, float] = (0.0, 230.0)
    distance_mm: float = param(650.0, "mm", "camera distance to the robot plane", gt=0.0,
                               name="camera_distance_mm")
    tilt_deg: float = param(0.0, "deg", "camera tilt about the image x axis", low=-89.0, high=89.0,
                            name="camera_tilt_deg")
    pan_deg: float = 0.0
    roll_deg: float = 0.0

    def __post_init__(self):
        target = tuple(float(x) for x in self.target_mm)
        vals = target + (self.distance_mm, self.tilt_deg, self.pan_deg, self.roll_deg)
        if len(target) != 2 or not all(math.isfinite(x) for x in vals):
            raise ConfigurationError(f"camera pose must be finite with a 2-D target, got {self!r}")
        if self.distance_mm <= 0:
            raise ConfigurationError(f"camera distance must be > 0 mm, got {self.distance_mm}")
        # At 90° the optical axis would lie in the plane and the plane would not be imaged.
        if abs(self.tilt_deg) >= 89.0 or abs(self.pan_deg) >= 89.0:
            raise ConfigurationError(
                f"|tilt| and |pan| must stay below 89° (camera must face the plane), got "
                f"tilt={self.tilt_deg}, pan={self.pan_deg}")
        object.__setattr__(self, "target_mm", target)


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _as_points(points_mm) -> np.ndarray:
    """(n, 2) or (n, 3) finite points (mm); a single point becomes (1, 2|3)."""
    p = np.asarray(points_mm, dtype=float)
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise InvalidInputError(f"points must have shape (n, 2) or (n, 3) (mm), got {np.shape(points_mm)}")
    if not np.isfinite(p).all():
        raise InvalidInputError("points to project must be finite")
    return p


class PinholeCamera:
    """Projects world points (mm) to pixels; see the module docstring for frames."""

    def __init__(self, intrinsics: Intrinsics = Intrinsics(), pose: CameraPose = CameraPose()):
        self.intrinsics = intrinsics
        self.pose = pose
        r_cw = (_rot_y(math.radians(pose.pan_deg)) @ _rot_x(math.radians(pose.tilt_deg))
                @ _rot_z(math.radians(pose.roll_deg)))
        target = np.array([pose.target_mm[0], pose.target_mm[1], 0.0])
        centre = target - pose.distance_mm * r_cw[:, 2]
        self._R = r_cw.T
        self._t = -self._R @ centre
        self._centre = centre
        # Points on the plane z = 0 need only R's first two columns: no column of zeros to stack
        # onto every call's points (the simulator projects a few points thousands of times a run).
        self._RT_rows = {2: self._R.T[:2].copy(), 3: self._R.T.copy()}
        for a in (self._R, self._t, self._centre, *self._RT_rows.values()):
            a.setflags(write=False)
        self._dist = np.array(intrinsics.dist)
        self._distorted = bool(np.any(self._dist != 0.0))
        # The numbers a point on the plane needs, as floats for :meth:`project_xy` / :meth:`jacobian_xy`:
        # R's first two columns row by row, then t.
        (r00, r01, _), (r10, r11, _), (r20, r21, _) = self._R.tolist()
        self._plane_rt = (r00, r01, r10, r11, r20, r21, *self._t.tolist())

    @property
    def R(self) -> np.ndarray:
        """World-to-camera rotation (3×3)."""
        return self._R

    @property
    def t(self) -> np.ndarray:
        """World-to-camera translation (mm): ``X_C = R X_W + t``."""
        return self._t

    @property
    def centre_mm(self) -> np.ndarray:
        """Camera centre in the world frame (mm); ``z < 0`` (in front of the plane)."""
        return self._centre

    def _normalised(self, points_mm):
        p = _as_points(points_mm)
        xc = p @ self._RT_rows[p.shape[1]] + self._t
        z = xc[:, 2]
        if (z <= MIN_DEPTH_MM).any():
            bad = p[np.argmin(z)]
            raise InvalidInputError(
                f"point {tuple(bad)} (mm) is behind the camera or on its image plane: cannot project it")
        return xc[:, 0] / z, xc[:, 1] / z, z

    def _distort(self, a, b):
        k1, k2, p1, p2, k3 = self._dist
        r2 = a * a + b * b
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        x = a * radial + 2.0 * p1 * a * b + p2 * (r2 + 2.0 * a * a)
        y = b * radial + p1 * (r2 + 2.0 * b * b) + 2.0 * p2 * a * b
        return x, y

    def project(self, points_mm) -> np.ndarray:
        """Pixels (n, 2) of world points given as (n, 2) on the plane ``z = 0`` or (n, 3).

        Raises :class:`InvalidInputError` for non-finite points and points behind the camera.
        """
        a, b, _ = self._normalised(points_mm)
        if self._distorted:
            a, b = self._distort(a, b)
        k = self.intrinsics
        out = np.empty((a.shape[0], 2))
        out[:, 0] = k.fx * a + k.cx
        out[:, 1] = k.fy * b + k.cy
        return out

    def _normalised_xy(self, x: float, y: float) -> tuple[float, float, float]:
        # X_C = R [x, y, 0] + t, summed in the order of the matmul in _normalised.
        r00, r01, r10, r11, r20, r21, t0, t1, t2 = self._plane_rt
        if not (math.isfinite(x) and math.isfinite(y)):
            raise InvalidInputError("points to project must be finite")
        z = (x * r20 + y * r21) + t2
        if not z > MIN_DEPTH_MM:
            raise InvalidInputError(
                f"point {(x, y)} (mm) is behind the camera or on its image plane: cannot project it")
        return ((x * r00 + y * r01) + t0) / z, ((x * r10 + y * r11) + t1) / z, z

    def project_xy(self, points_xy) -> list[tuple[float, float]]:
        """:meth:`project` of a few points ``(x, y)`` on the plane ``z = 0`` (mm), in floats: the
        same formulas, equal to round-off. Why: the simulator projects four marker corners at every
        frame and four ends of the arcs at every control cycle, where numpy's per-call overhead was
        most of the cost. Raises :class:`InvalidInputError` as :meth:`project` does."""
        k = self.intrinsics
        fx, fy, cx, cy = k.fx, k.fy, k.cx, k.cy
        r00, r01, r10, r11, r20, r21, t0, t1, t2 = self._plane_rt
        out = []
        for x, y in points_xy:
            x, y = float(x), float(y)
            z = (x * r20 + y * r21) + t2
            if not (math.isfinite(z) and z > MIN_DEPTH_MM):
                self._normalised_xy(x, y)   # raises the error that fits
            a, b = ((x * r00 + y * r01) + t0) / z, ((x * r10 + y * r11) + t1) / z
            if self._distorted:
                a, b = self._distort(a, b)
            out.append((fx * a + cx, fy * b + cy))
        return out

    def jacobian_xy(self, x: float, y: float) -> tuple[tuple[float, float], tuple[float, float]]:
        """:meth:`jacobian` at one point ``(x, y)`` on the plane (mm) as floats ``((du/dx, du/dy),
        (dv/dx, dv/dy))`` px/mm (see :meth:`project_xy` for why)."""
        a, b, z = self._normalised_xy(float(x), float(y))
        r00, r01, r10, r11, r20, r21 = self._plane_rt[:6]
        da0, da1 = (r00 - a * r20) / z, (r01 - a * r21) / z
        db0, db1 = (r10 - b * r20) / z, (r11 - b * r21) / z
        if self._distorted:
            k1, k2, p1, p2, k3 = self.intrinsics.dist
            r2 = a * a + b * b
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
            d00 = radial + 2.0 * a * a * dradial + 2.0 * p1 * b + 6.0 * p2 * a
            d01 = d10 = 2.0 * a * b * dradial + 2.0 * p1 * a + 2.0 * p2 * b
            d11 = radial + 2.0 * b * b * dradial + 6.0 * p1 * b + 2.0 * p2 * a
        else:
            d00, d01, d10, d11 = 1.0, 0.0, 0.0, 1.0
        fx, fy = self.intrinsics.fx, self.intrinsics.fy
        return ((fx * (d00 * da0 + d01 * db0), fx * (d00 * da1 + d01 * db1)),
                (fy * (d10 * da0 + d11 * db0), fy * (d10 * da1 + d11 * db1)))

    def jacobian(self, points_mm) -> np.ndarray:
        """``∂(u, v)/∂(x, y[, z])`` (px/mm) at each point, shape (n, 2, 2) for planar input, (n, 2, 3) for 3-D.

        Analytic, including distortion: maps a small world displacement (mm) to an image one (px),
        e.g. the backbone tangent to its image direction.
        """
        ncols = np.asarray(points_mm).shape[-1] if np.ndim(points_mm) >= 1 else 0
        a, b, z = self._normalised(points_mm)
        R = self._R
        # d(a, b)/dX_W for a = X_C/Z_C, b = Y_C/Z_C.
        da = (R[0][None, :] - a[:, None] * R[2][None, :]) / z[:, None]
        db = (R[1][None, :] - b[:, None] * R[2][None, :]) / z[:, None]
        n = a.shape[0]
        D = np.zeros((n, 2, 2))
        if self._distorted:
            k1, k2, p1, p2, k3 = self._dist
            r2 = a * a + b * b
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r²
            D[:, 0, 0] = radial + 2.0 * a * a * dradial + 2.0 * p1 * b + 6.0 * p2 * a
            D[:, 0, 1] = 2.0 * a * b * dradial + 2.0 * p1 * a + 2.0 * p2 * b
            D[:, 1, 0] = 2.0 * a * b * dradial + 2.0 * p1 * a + 2.0 * p2 * b
            D[:, 1, 1] = radial + 2.0 * b * b * dradial + 6.0 * p1 * b + 2.0 * p2 * a
        else:
            D[:, 0, 0] = D[:, 1, 1] = 1.0
        dn = np.stack([da, db], axis=1)  # (n, 2, 3)
        f = np.array([self.intrinsics.fx, self.intrinsics.fy])
        J = f[None, :, None] * (D @ dn)
        return J[:, :, :2] if ncols == 2 else J

    def px_per_mm_at(self, point_mm):
        """Local image scale (px/mm) of the plane through ``point_mm`` parallel to ``z = 0``.

        The geometric mean ``sqrt|det ∂(u,v)/∂(x,y)|``: a small square of side 1 mm there images to
        an area of ``scale²`` px². Uniform (``f/distance``) for an untilted camera without
        distortion; under tilt it grows towards the near side. A single point gives a float, (n, 2|3)
        points give (n,).
        """
        single = np.ndim(point_mm) == 1
        J = self.jacobian(point_mm)[:, :, :2]
        scale = np.sqrt(np.abs(np.linalg.det(J)))
        return float(scale[0]) if single else scale
