"""The plant a controller cannot see inside: tendon actuators + PCC arm + camera + marker detection.

Frames and units
----------------
* World ``W`` (mm, robot plane ``z = 0``, ``x`` right, ``y`` down; see :mod:`camera`). The arm's base
  pose is ``(base_xy_mm, base_heading_rad)``, default the origin pointing ``+y`` (down).
* Tendon lengths in mm, velocities in mm/s, time in s. Command/state channel order (doc/design.md §5):
  ``[m1 tendon 1, m1 tendons 2+3, m2 tendon 1, m2 tendons 2+3, ...]``; positive = lengthen.
* Everything the controller may use comes out of :meth:`ArmSimulator.poll_frames` as image-space
  marker poses (px). :meth:`ArmSimulator.ground_truth` is for tests and plots only.

Plant model
-----------
Each channel has a low-level P-controlled actuator: the command passes a subtractive dead zone
(``sign(v) (|v| - db)``), the module's true velocity gain ``1 + e`` and saturation at ``±vmax``;
the actuator velocity follows that target through a first-order lag ``τ v̇ = v_target − v``,
integrated exactly over each ``physics_dt`` substep (vectorised over all substeps of a call).
Tendon lengths hard-stop at the geometry limits; a channel that reaches a stop has its velocity
set to 0 there and stays put while the target pushes into the stop.
The shape follows from the lengths through :func:`tendon.shape_from_lengths` with the *true*
tendon offset ``d (1 + offset_error)`` — the model error a model-based controller would suffer.

Camera: frames are captured at ``k / camera_rate_hz`` (k = 0, 1, …; frame 0 at construction) at
the state of that instant. A capture projects the true marker corners, adds i.i.d. Gaussian pixel
noise, misses each marker independently with ``drop_probability`` (or when any corner falls outside
the image), and estimates marker poses with :func:`marker.pose_from_corners`. Each frame becomes
available ``latency ~ U(latency_s)`` after capture; frames are delivered in capture order (one
camera stream does not overtake itself), so an availability time is ``max(own, previous)`` — still
inside the configured range. Random draws per frame are fixed (latency, 2 drops, 16 noise values),
so changing the noise or drop settings does not shift the other draws of a seeded run.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from origami_arm_vs.model.arc import Arc, Pose, chain, chain_points, chain_tip, fit_arc
from origami_arm_vs.sim.pinhole import CameraPose, Intrinsics, PinholeCamera
from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.vision.marker import (MarkerMount, MarkerPose, marker_corners, marker_corners_xy,
                                          pose_from_corner_list)
from origami_arm_vs.model.tendon import TendonGeometry, shape_from_lengths
from origami_arm_vs.parameters import DIMENSIONLESS, N_MODULES, NOT_A_NUMBER, OBSTACLES, Param, param, params_of
from origami_arm_vs.sim.render import RenderConfig

#: Spacing (mm) of the ground-truth backbone points.
BODY_SPACING_MM = 2.0
# Times closer than this (s) count as equal (capture schedule vs accumulated step times).
_TIME_EPS = 1e-9
#: A plant step whose channels all stay this far (mm) from the stops is integrated in closed form;
#: far above the rounding of a length (~1e-14 mm), so the grid could not have found a stop there.
STOP_CLEARANCE_MM = 1e-9


@dataclass(frozen=True)
class SimConfig:
    """Everything about the simulated rig, including the errors the controller must not know."""

    n_modules: int = 2
    geometry: TendonGeometry = TendonGeometry()
    offset_error: tuple[float, ...] = param((0.0,), DIMENSIONLESS, "true tendon offset error, a fraction of the "
                                            "nominal offset: one per module, or one for every module", gt=-1.0)
    actuator_gain_error: tuple[float, ...] = param((0.0,), DIMENSIONLESS, "actuator gain error, a fraction: one "
                                                   "per module, or one for every module", gt=-1.0)
    actuator_tau_s: float = param(0.08, "s", "actuator lag time constant", low=0.0)
    actuator_vmax_mm_s: float = param(12.0, "mm/s", "actuator speed limit", gt=0.0)
    dead_band_mm_s: float = param(0.0, "mm/s", "actuator dead band", low=0.0)
    initial_lengths_mm: Optional[tuple[tuple[float, float], ...]] = None
    base_xy_mm: tuple[float, float] = (0.0, 0.0)
    base_heading_rad: float = math.pi / 2
    marker_side_mm: float = param(30.0, "mm", "printed marker side", gt=0.0)
    base_mount: MarkerMount = MarkerMount()
    ee_mount: MarkerMount = MarkerMount(offset_mm=(-20.0, 0.0))
    intrinsics: Intrinsics = Intrinsics()
    camera_pose: CameraPose = CameraPose()
    pixel_noise_px: float = param(0.0, "px", "sigma of the marker corner noise", low=0.0)
    drop_probability: float = param(0.0, DIMENSIONLESS, "probability a marker is missed in a frame", low=0.0, high=1.0)
    latency_s: tuple[float, float] = (0.1, 0.1)
    camera_rate_hz: float = param(30.0, "Hz", "camera frame rate", gt=0.0)
    physics_dt_s: float = 0.002
    seed: int = param(0, DIMENSIONLESS, "random seed of noise, drops and latency")

    def __post_init__(self):
        n = self.n_modules
        if int(n) != n or n < 1:
            raise ConfigurationError(f"n_modules must be a positive integer, got {n}")
        for name in ("offset_error", "actuator_gain_error"):
            val = tuple(float(x) for x in getattr(self, name))
            val = val * n if len(val) == 1 else val      # one value: the same error on every module
            if len(val) != n or not all(math.isfinite(x) and x > -1.0 for x in val):
                raise ConfigurationError(
                    f"{name} needs {n} finite values > -1 (one per module) or one for every module, "
                    f"got {getattr(self, name)!r}")
            object.__setattr__(self, name, val)
        scalars = {"actuator_tau_s": self.actuator_tau_s, "actuator_vmax_mm_s": self.actuator_vmax_mm_s,
                   "dead_band_mm_s": self.dead_band_mm_s, "pixel_noise_px": self.pixel_noise_px,
                   "marker_side_mm": self.marker_side_mm, "camera_rate_hz": self.camera_rate_hz,
                   "physics_dt_s": self.physics_dt_s, "base_heading_rad": self.base_heading_rad}
        for name, x in scalars.items():
            if not math.isfinite(x):
                raise ConfigurationError(f"{name} must be finite, got {x}")
        for name in ("actuator_vmax_mm_s", "marker_side_mm", "camera_rate_hz", "physics_dt_s"):
            if scalars[name] <= 0:
                raise ConfigurationError(f"{name} must be > 0, got {scalars[name]}")
        for name in ("actuator_tau_s", "dead_band_mm_s", "pixel_noise_px"):
            if scalars[name] < 0:
                raise ConfigurationError(f"{name} must be >= 0, got {scalars[name]}")
        if not 0.0 <= self.drop_probability <= 1.0:
            raise ConfigurationError(f"drop_probability must be in [0, 1], got {self.drop_probability}")
        lat = tuple(float(x) for x in self.latency_s)
        if len(lat) != 2 or not all(math.isfinite(x) for x in lat) or not 0.0 <= lat[0] <= lat[1]:
            raise ConfigurationError(f"latency_s must be (min, max) with 0 <= min <= max, got {self.latency_s!r}")
        object.__setattr__(self, "latency_s", lat)
        base = tuple(float(x) for x in self.base_xy_mm)
        if len(base) != 2 or not all(math.isfinite(x) for x in base):
            raise ConfigurationError(f"base_xy_mm must be a finite 2-vector, got {self.base_xy_mm!r}")
        object.__setattr__(self, "base_xy_mm", base)
        if self.initial_lengths_mm is not None:
            init = np.asarray(self.initial_lengths_mm, dtype=float)
            if init.shape != (n, 2) or not np.all(np.isfinite(init)) or not self.geometry.contains(init):
                g = self.geometry
                raise ConfigurationError(
                    f"initial_lengths_mm must be {n}x2 finite lengths in [{g.length_min_mm}, "
                    f"{g.length_max_mm}] mm, got {self.initial_lengths_mm!r}")
            object.__setattr__(self, "initial_lengths_mm", tuple(tuple(float(x) for x in row) for row in init))

    @property
    def true_offsets_mm(self) -> np.ndarray:
        """True tendon offset of each module (mm): nominal × (1 + offset_error)."""
        return self.geometry.offset_mm * (1.0 + np.asarray(self.offset_error))


#: arm_simulator's parameters: the node's own, then :class:`SimConfig`'s (its camera's tilt and
#: distance, its latency as two bounds) and :class:`~origami_arm_vs.sim.render.RenderConfig`'s.
SIMULATOR_PARAMETERS: tuple[Param, ...] = (
    N_MODULES,
    Param("step_rate_hz", 100.0, "Hz", "how often the plant is advanced", low=1.0, high=10000.0),
    Param("state_rate_hz", 20.0, "Hz", "tendons/state and ground-truth rate (at most one per plant step)",
          low=0.1, high=10000.0),
    Param("command_timeout_s", 0.5, "s", "no command for this long: channels stop", low=0.0),
    Param("auto_tip_click", True, NOT_A_NUMBER, "publish the simulated tip clicks: each module boundary's true "
          "tip once, module 1's first, the next once arc_fitter has taken one"),
    Param("tip_click_delay_s", 1.5, "s", "delay of the first simulated tip click after start", low=0.0),
    Param("frame_id", "camera_color_optical_frame", NOT_A_NUMBER, "frame id of the image"),
    Param("tendon_source", "command", NOT_A_NUMBER, "command: integrate tendons/command with the simulated "
          "actuators; state: follow tendons/state of real or emulated actuators (hil)", choices=("command", "state")),
    Param("render_images", True, NOT_A_NUMBER, "publish rendered camera/image_raw for marker_tracker instead of "
          "the markers topic directly"),
    *params_of(CameraPose),
    Param("latency_min_s", SimConfig.latency_s[0], "s", "camera latency, min", low=0.0),
    Param("latency_max_s", SimConfig.latency_s[1], "s", "camera latency, max", low=0.0),
    *params_of(SimConfig),
    *params_of(RenderConfig),
    OBSTACLES,
)


@dataclass(frozen=True, eq=False)
class Frame:
    """One camera frame as the marker tracker reports it. ``None`` = marker not detected.

    ``*_corners_px`` are the measured (noisy) corners (4, 2) behind each detected pose, for
    diagnostics and tests; ``None`` when the marker was not detected.
    """

    stamp: float
    available_at: float
    base: Optional[MarkerPose]
    ee: Optional[MarkerPose]
    base_corners_px: Optional[np.ndarray] = None
    ee_corners_px: Optional[np.ndarray] = None


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """The true state at ``stamp`` (s), in world mm and in noise-free image px.

    ``features_px[i] = [s, kappa]`` of ``arc.fit_arc(module_bases_pose_px[i], module_tips_px[i])``:
    what a perfect tracker with perfect tip knowledge would measure. Under a tilted camera the image
    of a module is not exactly a circle, so these are the image-space truth *features*, not a
    projection of ``arcs_mm``.
    """

    stamp: float
    tendon_lengths_mm: np.ndarray
    arcs_mm: tuple[Arc, ...]
    module_tips_px: np.ndarray
    module_bases_pose_px: tuple[Pose, ...]
    features_px: np.ndarray
    base_marker_corners_px: np.ndarray = field(default=None)
    ee_marker_corners_px: np.ndarray = field(default=None)
    camera: Optional[PinholeCamera] = field(default=None, repr=False)  #: projects :attr:`body_px`

    @functools.cached_property
    def body_px(self) -> np.ndarray:
        """Backbone points ``BODY_SPACING_MM`` apart along the whole arm, projected (k, 2) px.

        Computed on first use: the closed loop reads the ground truth every control cycle but not
        the body, which was a third of the cost of :meth:`ArmSimulator.ground_truth`."""
        return self.camera.project(chain_points(self.arcs_mm, BODY_SPACING_MM))


class ArmSimulator:
    """Camera + arm stand-in. Drive it with :meth:`step`, read it with :meth:`poll_frames`."""

    def __init__(self, config: SimConfig = SimConfig()):
        self.config = config
        self.camera = PinholeCamera(config.intrinsics, config.camera_pose)
        self._rng = np.random.default_rng(config.seed)
        n = config.n_modules
        g = config.geometry
        self._lo, self._hi = g.length_min_mm, g.length_max_mm
        self._offsets = config.true_offsets_mm
        self._gain = np.repeat(1.0 + np.asarray(config.actuator_gain_error), 2).tolist()   # per channel
        if config.initial_lengths_mm is None:
            self._L = np.full(2 * n, g.length_min_mm)
        else:
            self._L = np.asarray(config.initial_lengths_mm, dtype=float).reshape(-1).copy()
        self._V = np.zeros(2 * n)
        self._t = 0.0
        self._base_pose = Pose(config.base_xy_mm[0], config.base_xy_mm[1], config.base_heading_rad)
        self._queue: deque[Frame] = deque()
        self._last_available = -math.inf
        self._next_capture = 0
        w, h = config.intrinsics.width, config.intrinsics.height
        # Pixel centres are integer coordinates, so the image covers [-0.5, size - 0.5).
        self._box = (-0.5, -0.5, float(w) - 0.5, float(h) - 0.5)   # (u_lo, v_lo, u_hi, v_hi)
        # The base never moves: its marker's world corners are a constant of the rig.
        mb = config.base_mount.marker_pose_world(self._base_pose)
        self._base_corners_mm = marker_corners(mb.position, mb.psi, config.marker_side_mm)
        self._base_corners_px = self.camera.project(self._base_corners_mm)
        self._base_corners_px_list = self._base_corners_px.tolist()
        # The shape and the true marker corners are functions of the tendon lengths alone, and the
        # same lengths are asked for several times (a capture and the ground truth at a control
        # tick, every frame of an arm at rest): kept for the last lengths seen, as
        # [lengths, (s, kappa) per module, corners (2, 4, 2) px, arcs or None until asked for,
        #  the last module's tip pose (u, v, psi) mm].
        self._shape_of: list | None = None
        self._capture()

    # ----------------------------------------------------------------------------------- time
    @property
    def t(self) -> float:
        """Simulation time (s)."""
        return self._t

    def step(self, v_cmd_mm_s, dt_s: float) -> None:
        """Apply tendon velocity commands (mm/s, 2 per module) for ``dt_s`` seconds.

        Captures the camera frames that fall into ``(t, t + dt]``. Raises
        :class:`InvalidInputError` (state untouched) on a wrong shape or non-finite values.
        """
        c = 2 * self.config.n_modules
        v = np.asarray(v_cmd_mm_s, dtype=float)
        if v.shape != (c,):
            raise InvalidInputError(f"tendon command needs {c} channels (mm/s), got shape {v.shape}")
        v = v.tolist()
        if not all(map(math.isfinite, v)):
            raise InvalidInputError(f"tendon command must be finite, got {v}")
        dt = float(dt_s)
        if not math.isfinite(dt) or dt < 0:
            raise InvalidInputError(f"dt_s must be finite and >= 0, got {dt_s}")
        target = self._actuator_target(v)
        t_end = self._t + dt
        rate = self.config.camera_rate_hz
        while self._next_capture / rate <= t_end + _TIME_EPS:
            tc = self._next_capture / rate
            self._advance(target, tc - self._t)
            self._t = max(self._t, tc)
            self._capture()
        self._advance(target, t_end - self._t)
        self._t = t_end

    def follow(self, lengths_mm, velocities_mm_s, dt_s: float) -> None:
        """Advance ``dt_s`` with the tendon lengths measured outside (hardware in the loop: the
        actuators are real or emulated, this simulates only the arm and the camera).

        The lengths move linearly from the current ones to ``lengths_mm`` (2 per module, clipped
        to the geometry limits) over the step; frames captured inside it see the interpolated
        state. Raises :class:`InvalidInputError` (state untouched) on a wrong shape or non-finite values.
        """
        c = 2 * self.config.n_modules
        L1 = np.asarray(lengths_mm, dtype=float).reshape(-1)
        V1 = np.asarray(velocities_mm_s, dtype=float).reshape(-1)
        if L1.shape != (c,) or V1.shape != (c,) or not (np.all(np.isfinite(L1)) and np.all(np.isfinite(V1))):
            raise InvalidInputError(f"tendon state needs {c} finite lengths (mm) and velocities (mm/s)")
        dt = float(dt_s)
        if not math.isfinite(dt) or dt < 0:
            raise InvalidInputError(f"dt_s must be finite and >= 0, got {dt_s}")
        L1 = np.clip(L1, self._lo, self._hi)
        L0, t0, t_end = self._L.copy(), self._t, self._t + dt
        rate = self.config.camera_rate_hz
        while self._next_capture / rate <= t_end + _TIME_EPS:
            tc = self._next_capture / rate
            frac = min(max((tc - t0) / dt, 0.0), 1.0) if dt > 0 else 1.0
            self._L = L0 + (L1 - L0) * frac
            self._t = max(self._t, tc)
            self._capture()
        self._L, self._V, self._t = L1, V1.copy(), t_end

    def _actuator_target(self, v: list[float]) -> list[float]:
        """Per channel: dead zone, gain, saturation (module doc), in floats: np.sign, np.maximum and
        np.clip's operations on a few channels, 10 times a simulated second."""
        cfg = self.config
        db, vmax = cfg.dead_band_mm_s, cfg.actuator_vmax_mm_s
        out = []
        for x, g in zip(v, self._gain):
            sign = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
            out.append(min(max(g * (sign * max(abs(x) - db, 0.0)), -vmax), vmax))
        return out

    def _advance(self, vt: list[float], duration: float) -> None:
        """Integrate ``duration`` s at constant actuator targets ``vt`` on the physics_dt grid.

        The lag has a closed form, so all substeps are evaluated at once; the loop only restarts
        after a substep at which some channel hit a stop (a few times per call at most).
        """
        if duration <= 0.0:
            return
        m = max(1, int(math.ceil(duration / self.config.physics_dt_s - 1e-9)))
        h = duration / m
        if self._advance_clear_of_stops(vt, m * h):
            return
        vt = np.array(vt)
        tau = self.config.actuator_tau_s
        lo, hi = self._lo, self._hi
        L, V = self._L, self._V
        done = 0
        while done < m:
            # A channel resting on a stop with its target pushing into it stays there with v = 0.
            pinned = ((L >= hi) & (vt >= 0) & (V >= 0)) | ((L <= lo) & (vt <= 0) & (V <= 0))
            vt_eff = np.where(pinned, 0.0, vt)
            v0 = np.where(pinned, 0.0, V)
            k = np.arange(1, m - done + 1)[:, None] * h
            if tau > 0.0:
                decay = np.exp(-k / tau)
                Vk = vt_eff + (v0 - vt_eff) * decay
                Lk = L + vt_eff * k - (v0 - vt_eff) * tau * np.expm1(-k / tau)
            else:
                Vk = np.broadcast_to(vt_eff, (k.shape[0], vt.shape[0]))
                Lk = L + vt_eff * k
            out = (Lk > hi) | (Lk < lo)
            rows = np.flatnonzero(out.any(axis=1))
            if rows.size == 0:
                L, V = Lk[-1], Vk[-1].copy()
                break
            j = int(rows[0])
            L = np.clip(Lk[j], lo, hi)
            V = np.where(out[j], 0.0, Vk[j])
            done += j + 1
        # Rounding can leave a stop-pushing velocity too small to move L off the stop (|v h| below
        # one ulp of L); the actuator is at its stop, so its velocity is 0 there.
        V = np.where(((L >= hi) & (V > 0)) | ((L <= lo) & (V < 0)), 0.0, V)
        self._L, self._V = L, V

    def _advance_clear_of_stops(self, vt: list[float], duration: float) -> bool:
        """:meth:`_advance` in closed form at its last substep, when no channel can reach a stop
        during ``duration`` s (the usual case); ``False``, state untouched, when one might.

        Why: the substep grid is only needed to find the substep at which a channel hits a stop;
        evaluating it cost more than the rest of the plant. Under a first-order lag the velocity
        changes sign at most once, so a channel's length over the call lies between its values at
        the start, at the end and at that one extremum. If all of them keep ``STOP_CLEARANCE_MM``
        from both stops, no substep can reach one, and the last substep of the grid is the same
        formula evaluated here. Channels pinned at a stop stay there (velocity 0), as on the grid.
        """
        tau = self.config.actuator_tau_s
        lo, hi = self._lo + STOP_CLEARANCE_MM, self._hi - STOP_CLEARANCE_MM
        lengths, velocities = [], []
        for L, V, target in zip(self._L.tolist(), self._V.tolist(), vt):
            if (L >= self._hi and target >= 0 and V >= 0) or (L <= self._lo and target <= 0 and V <= 0):
                lengths.append(L)
                velocities.append(0.0)
                continue
            if tau > 0.0:
                L_end = L + target * duration - (V - target) * tau * math.expm1(-duration / tau)
                V_end = target + (V - target) * math.exp(-duration / tau)
                extremes = [L, L_end]
                if V * target < 0.0:
                    t_turn = tau * math.log1p(-V / target)  # where the velocity is 0 (inf: never)
                    if 0.0 < t_turn < duration:
                        extremes.append(L + target * t_turn - (V - target) * tau * math.expm1(-t_turn / tau))
            else:
                L_end, V_end, extremes = L + target * duration, target, [L, L + target * duration]
            if min(extremes) < lo or max(extremes) > hi:
                return False
            lengths.append(L_end)
            velocities.append(V_end)
        self._L, self._V = np.array(lengths), np.array(velocities)
        return True

    # ---------------------------------------------------------------------------------- state
    def tendon_lengths(self) -> np.ndarray:
        """True tendon lengths (n_modules, 2), mm."""
        return self._L.reshape(-1, 2).copy()

    def tendon_velocities(self) -> np.ndarray:
        """True actuator velocities (n_modules, 2), mm/s."""
        return self._V.reshape(-1, 2).copy()

    def _shape(self) -> list:
        """``self._shape_of`` for the current lengths: the true (s, kappa) of each module (mm) and the
        noise-free marker corners (2, 4, 2) px.

        In floats from the lengths to the corners' pixels (:func:`chain_tip`,
        :meth:`PinholeCamera.project_xy`): this runs at every camera frame, on a handful of numbers,
        where numpy's and the frozen dataclasses' per-call costs were a quarter of the loop's time.
        The arcs are built only when asked for (:meth:`_arcs`)."""
        key = self._L.tolist()
        if self._shape_of is None or self._shape_of[0] != key:
            cfg = self.config
            shapes = [shape_from_lengths(key[2 * m], key[2 * m + 1], d) for m, d in enumerate(self._offsets.tolist())]
            tip = chain_tip(self._base_pose, shapes)
            x, y, heading = cfg.ee_mount.marker_xy_world(*tip)
            ee_px = self.camera.project_xy(marker_corners_xy(x, y, heading, cfg.marker_side_mm))
            corners = np.array([self._base_corners_px_list, ee_px])  # the base's are a constant
            corners.setflags(write=False)
            self._shape_of = [key, shapes, corners, None, tip]
        return self._shape_of

    def _arcs(self) -> tuple[Arc, ...]:
        """The true arcs (mm) for the current lengths."""
        shape = self._shape()
        if shape[3] is None:
            shape[3] = chain(self._base_pose, shape[1])
        return shape[3]

    def project(self, points_mm) -> np.ndarray:
        """World points (mm) to pixels with the simulated camera."""
        return self.camera.project(points_mm)

    def shrunk_tip_click_px(self, module: int = 0) -> np.ndarray:
        """True image position (2,) of module ``module``'s tip (0-based, default module 1's): what
        the user clicks for that boundary's tip-offset calibration (meant for the fully shrunk arm;
        returns the current tip whatever the state); ``module`` in 0 .. n_modules - 1, though only
        0 .. n_modules - 2 are boundaries (the last module's tip is the end-effector's point)."""
        if not (isinstance(module, (int, np.integer)) and 0 <= module < self.config.n_modules):
            raise InvalidInputError(f"no module {module!r} on a {self.config.n_modules}-module arm: "
                                    f"0 .. {self.config.n_modules - 1}")
        a = self._arcs()[module]
        return self.camera.project(a.point(a.s)[None, :])[0]

    def ground_truth(self) -> GroundTruth:
        """The true state now (see :class:`GroundTruth`)."""
        arcs, shape = self._arcs(), self._shape()
        corners = shape[2]
        # Floats: a few points, every control cycle (see _shape). Each module's tip is the next
        # one's base (chain() made it so), the last one's is the one _shape placed the marker at.
        bases = [(a.base.u, a.base.v) for a in arcs]
        n = len(arcs)
        ends_px = self.camera.project_xy(bases + bases[1:] + [shape[4][:2]])
        base_px, tips_px = ends_px[:n], ends_px[n:]
        base_poses = []
        for a, (x, y), (u, v) in zip(arcs, bases, base_px):
            (j00, j01), (j10, j11) = self.camera.jacobian_xy(x, y)
            c, s = math.cos(a.base.psi), math.sin(a.base.psi)
            base_poses.append(Pose(u, v, math.atan2(j10 * c + j11 * s, j00 * c + j01 * s)))
        fits = [fit_arc(b, tp) for b, tp in zip(base_poses, tips_px)]
        return GroundTruth(
            stamp=self._t,
            tendon_lengths_mm=self.tendon_lengths(),
            arcs_mm=arcs,
            module_tips_px=np.array(tips_px),
            module_bases_pose_px=tuple(base_poses),
            features_px=np.array([(f.s, f.kappa) for f in fits]),
            base_marker_corners_px=corners[0].copy(),
            ee_marker_corners_px=corners[1].copy(),
            camera=self.camera,
        )

    # --------------------------------------------------------------------------------- camera
    def _capture(self) -> None:
        cfg = self.config
        stamp = self._next_capture / cfg.camera_rate_hz
        self._next_capture += 1
        true_px = self._shape()[2]
        # One draw of three for the latency and the two drops: what uniform(lo, hi) and random(2)
        # draw one after the other (uniform is lo + (hi - lo) u), in one call.
        u_lat, u_drop0, u_drop1 = self._rng.random(3).tolist()
        lat_lo, lat_hi = cfg.latency_s
        latency = lat_lo + (lat_hi - lat_lo) * u_lat
        dropped = (u_drop0 < cfg.drop_probability, u_drop1 < cfg.drop_probability)
        measured = true_px + cfg.pixel_noise_px * self._rng.standard_normal((2, 4, 2))
        box_u0, box_v0, box_u1, box_v1 = self._box
        poses: list[Optional[MarkerPose]] = [None, None]
        corners: list[Optional[np.ndarray]] = [None, None]
        for i, marker in enumerate(measured.tolist()):
            if dropped[i] or not all(box_u0 <= u < box_u1 and box_v0 <= v < box_v1 for u, v in marker):
                continue
            q = measured[i]
            try:
                poses[i] = pose_from_corner_list(marker, cfg.marker_side_mm)
            except InvalidInputError:
                continue
            q.setflags(write=False)
            corners[i] = q
        available = max(stamp + latency, self._last_available)
        self._last_available = available
        self._queue.append(Frame(stamp, available, poses[0], poses[1], corners[0], corners[1]))

    def poll_frames(self) -> list[Frame]:
        """Frames that have become available by now (``available_at <= t``), in capture order, each once."""
        out = []
        while self._queue and self._queue[0].available_at <= self._t + _TIME_EPS:
            out.append(self._queue.popleft())
        return out
