"""Adaptive image-based shape servo of the active module (paper §III-C, III-D; doc/design.md §3).

Control law, eq. (4), with a bounded integral term added against actuator dead band::

    v = J^+ (-lambda e - k_i ∫e dt + fdot*)

``v`` = the active module's two tendon velocities (mm/s), ``e = f - f*`` with ``f = [s, kappa]``
(px, 1/px), ``J^+`` the damped pseudo-inverse of the adapted forward Jacobian (eqs. 5–6, see
:mod:`origami_arm_vs.control.jacobian`).

Feature scaling: ``s`` (hundreds of px) and ``kappa`` (~1e-3 /px) differ by five orders of
magnitude, so the servo works internally on ``f~ = [s / L, kappa * L]`` with ``L`` (px) the active
module's length scale (its final reference length). Then ``e~ = [e_s / L, e_kappa * L]`` is a
relative length error and a bending angle (rad) — both O(0.01..1), and the same units the metrics
report — so the Broyden step and the damped inverse are well conditioned.

Latency and noise: a frame shows the arm as it was ``age`` seconds ago, and the tip of module 1 —
a marker pose plus a 100 mm lever — carries pixels of noise, which at the start of growth is tens
of milliradians of bending. So:

* each measured feature change used for the Broyden update is paired with the mean of the
  commands actually applied between the two frames' capture stamps (not the last command), over a
  baseline that is stretched until the change stands out of the estimated noise;
* the features fed back are a filtered estimate: predicted from frame to frame with ``J`` and the
  applied commands, corrected towards each new frame by ``observer_gain``, then predicted forward
  from the last frame's capture stamp to now (a model-free Smith predictor). At rest the
  prediction is zero and the estimate converges to the mean measurement, so the filter adds no
  steady-state bias, whatever ``J``'s error.

Safety: no fresh valid measurement within ``max_measurement_age_s`` → zero command; missing tendon
state when limits are to be enforced → zero command; every channel is clipped so that one control
period cannot carry it past its tendon limit (less a margin); the speed is saturated at
``v_max_mm_s`` keeping the direction.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.control.history import CommandHistory
from origami_arm_vs.control.jacobian import broyden_update, damped_pinv, project_to_bounds
from origami_arm_vs.control.shrink import ShrinkRule
from origami_arm_vs.control.tip_align import TipAlignConfig
from origami_arm_vs.model.tendon import TendonGeometry
from origami_arm_vs.parameters import (DIMENSIONLESS, N_MODULES, TENDON_STATE_TIMEOUT, Param, param, params_of,
                                      parameter)


@dataclass(frozen=True)
class ServoConfig:
    """Servo parameters. Scaled units: see module docstring (fraction of L, rad)."""

    #: 1.5 rather than 1: a module starts straight and has to bend onto the curve before its body
    #: strays from it; over 20 family rigs 1.5 cut the body deviation's median 2.2 -> 2.0 px
    #: (issue 12). The latency (up to 150 ms) leaves room: 2.0 gave the same shape and more overshoot.
    gain: float = param(1.5, "1/s", "lambda of eq. 4", low=0.0)
    integral_gain: float = param(0.4, "1/s^2", "integral gain k_i on the scaled error", low=0.0)
    integral_limit: float = param(0.02, "s (scaled units)",
                                  "clamp of each component of the integral of the scaled error",
                                  low=0.0)
    eta: float = param(0.3, DIMENSIONLESS, "Broyden step of eq. 5", low=0.0, high=1.0)
    #: Typical |v|^2 here is 4–100 (mm/s)^2.
    mu: float = param(2.0, "(mm/s)^2", "Broyden weight of eq. 5", gt=0.0)
    damping: float = param(0.05, DIMENSIONLESS, "damping rho of the pseudo-inverse, fraction of the largest "
                           "singular value of J0", gt=0.0)
    jacobian_bounds: tuple[float, float] = (0.1, 10.0)  #: each |J_ij| kept in [lo, hi] x |J0_ij|, sign of J0
    v_max_mm_s: float = param(8.0, "mm/s", "speed limit per tendon channel", gt=0.0)
    min_update_speed_mm_s: float = 0.5   #: skip Broyden updates below this mean |v| (mm/s)
    noise_s_px: float = 1.0              #: floor of the feature noise of s (px)
    noise_theta_rad: float = 0.01        #: floor of the feature noise of kappa*L (rad)
    noise_factor: float = 3.0            #: a change below this many noise σ is "inside the noise"
    noise_warmup_frames: int = 20        #: no Broyden update before the noise estimate has this many samples
    observer_gain: float = param(0.35, DIMENSIONLESS, "weight of a new frame in the feature estimate (1 = raw)",
                                 gt=0.0, high=1.0)
    max_measurement_age_s: float = param(0.5, "s", "newest features older than this: stop", low=0.0)
    max_update_interval_s: float = 2.0   #: longest baseline between two frames paired for an update (s)
    tendon_min_mm: float = param(80.0, "mm", "software lower tendon limit enforced on the command")
    tendon_max_mm: float = param(200.0, "mm", "software upper tendon limit enforced on the command")
    limit_margin_mm: float = param(0.5, "mm", "stay this far inside the tendon limits", low=0.0)
    require_tendon_state: bool = True    #: without tendon lengths, stop rather than guess
    predict_latency: bool = True         #: predict the measured features forward to now

    def __post_init__(self):
        for name in ("gain", "integral_gain", "integral_limit", "mu", "damping", "v_max_mm_s",
                     "min_update_speed_mm_s", "noise_s_px", "noise_theta_rad", "noise_factor",
                     "max_measurement_age_s", "max_update_interval_s", "limit_margin_mm", "noise_warmup_frames"):
            x = getattr(self, name)
            if not (isinstance(x, (int, float)) and math.isfinite(x) and x >= 0):
                raise ConfigurationError(f"servo parameter {name} must be a finite number >= 0, got {x!r}")
        if not 0.0 < self.observer_gain <= 1.0:
            raise ConfigurationError(f"servo parameter observer_gain must be in (0, 1], got {self.observer_gain}")
        if not 0.0 <= self.eta <= 1.0:
            raise ConfigurationError(f"servo parameter eta must be in [0, 1], got {self.eta}")
        if self.mu <= 0 or self.v_max_mm_s <= 0 or self.damping <= 0:
            raise ConfigurationError("servo parameters mu, v_max_mm_s and damping must be > 0")
        lo_hi = tuple(float(x) for x in self.jacobian_bounds)
        if len(lo_hi) != 2 or not 0.0 < lo_hi[0] <= 1.0 <= lo_hi[1] < math.inf:
            raise ConfigurationError(f"jacobian_bounds must be (low, high) with 0 < low <= 1 <= high, "
                                     f"got {self.jacobian_bounds!r}")
        object.__setattr__(self, "jacobian_bounds", lo_hi)
        if not self.tendon_min_mm + 2 * self.limit_margin_mm < self.tendon_max_mm:
            raise ConfigurationError("tendon limits leave no room inside the margin")


#: A measurement stamped this far (s) ahead of the control step's time is refused: a camera clock
#: jumped (arc_fitter refuses such frames too, vision/frame_check.py; this guards any other source).
FUTURE_STAMP_S = 0.2

#: servo_controller's parameters: :class:`ServoConfig`'s, the tip alignment's (``tip_align_*``;
#: its tendon limits are the servo's), then the node's own.
SERVO_NODE_PARAMETERS: tuple[Param, ...] = (
    N_MODULES,
    Param("control_rate_hz", 10.0, "Hz", "control rate", low=0.1, high=1000.0),
    *params_of(ServoConfig),
    *params_of(TipAlignConfig),
    parameter(params_of(TendonGeometry), "tendon_offset_mm"),
    Param("initial_jacobian_gain", 1.0, DIMENSIONLESS, "scale of the initial Jacobian guess (experiments)", low=0.0),
    TENDON_STATE_TIMEOUT,
    parameter(params_of(ShrinkRule), "shrink_v_max_mm_s"),
    # reference_generator sends one every control step: silence means it is gone, and growing
    # on towards the last s_ref it sent would be moving with no one planning.
    Param("max_reference_age_s", 0.5, "s", "no reference stamped within this long: command zero", gt=0.0),
    # Reported before the command stops, so a dead upstream node shows within a second even on a
    # loaded machine (the soak saw 1.0 s once with the 0.5 s ages alone).
    Param("input_timeout_s", 0.3, "s", "no features or no reference for this long: WARN on /diagnostics "
          "(the command stops at max_measurement_age_s / max_reference_age_s)", gt=0.0),
)


@dataclass(frozen=True)
class Measurement:
    """Features of the active module measured in one frame: ``f = [s (px), kappa (1/px)]``."""

    stamp: float   #: capture time of the frame (s)
    f: tuple[float, float]

    @property
    def valid(self) -> bool:
        return math.isfinite(self.stamp) and all(math.isfinite(x) for x in self.f) and self.f[0] > 0

    @staticmethod
    def mean(items: "list[Measurement]") -> "Measurement | None":
        """One measurement from the valid frames of one control period (mean stamp and features).

        The camera runs faster than the control loop; averaging the frames of a period lowers the
        feature noise by sqrt(frames) at the cost of half a frame period of extra latency.
        """
        ok = [m for m in items if m.valid]
        if not ok:
            return None
        # sum / len, not np.mean: a few floats per control period (numpy sums those in the same order).
        n = len(ok)
        return Measurement(sum(m.stamp for m in ok) / n, (sum(m.f[0] for m in ok) / n, sum(m.f[1] for m in ok) / n))


@dataclass(frozen=True)
class ServoOutput:
    """What one control step decided."""

    v: np.ndarray               #: command of the active module's two channels (mm/s)
    error: np.ndarray           #: e = f - f* (px, 1/px), predicted to now
    error_scaled: np.ndarray    #: [e_s / L, e_kappa * L]
    jacobian: np.ndarray        #: current J in unscaled units ((px/s, 1/px/s) per mm/s)
    updated: bool               #: the Jacobian was updated in this step
    saturated: np.ndarray       #: per channel: speed-saturated or clipped at a tendon limit
    status: str                 #: "ok", "stale", "invalid", "no_tendon_state", "inactive", "hold"…
    at_limit: np.ndarray = field(default_factory=lambda: np.zeros(2, dtype=bool))  #: clipped at a tendon limit


class _History(CommandHistory):
    """Piecewise-constant commands of the active module's two channels (mm/s) applied from given
    times (s); used to pair Δf with v (:class:`~origami_arm_vs.control.history.CommandHistory`)."""

    def integral(self, t0: float, t1: float) -> np.ndarray:
        """∫ v dt over [t0, t1] (mm)."""
        return super().integral(t0, t1, 2)


class AdaptiveServo:
    """Adaptive Jacobian servo of one active module at a time. Deterministic for given inputs."""

    def __init__(self, config: ServoConfig | None = None):
        self.config = config or ServoConfig()
        self._active = False
        self._J0 = np.eye(2)
        self._J = np.eye(2)
        self._scale = np.ones(2)
        self._rho = 1.0
        self._integral = np.zeros(2)
        self._history = _History()
        self._last_pair: Measurement | None = None   # baseline frame of the next update
        self._last_stamp = -math.inf                 # newest frame seen
        self._last_meas: Measurement | None = None
        self._x: np.ndarray | None = None            # observer estimate (scaled) at _x_stamp
        self._x_stamp = -math.inf
        self._raw: deque = deque(maxlen=3)           # last raw frames, for the noise estimate
        self._noise_var = np.zeros(2)                # running noise variance (scaled units²)
        self._noise_samples = 0
        self.reset_count = 0

    # -- scaling ------------------------------------------------------------------------------
    def _to_scaled(self, f) -> np.ndarray:
        return np.asarray(f, dtype=float) * self._scale

    @property
    def jacobian(self) -> np.ndarray:
        """Current forward Jacobian in unscaled units."""
        return self._J / self._scale[:, None]

    @property
    def active(self) -> bool:
        return self._active

    def activate(self, J0: np.ndarray, length_scale_px: float, t: float) -> None:
        """Start servoing a (new) module: reset ``J`` to ``J0`` (§III-D) and forget all history.

        ``J0`` is the initial guess in unscaled units: rows ``[ds/dt (px/s), dkappa/dt (1/px/s)]``
        per ``mm/s`` of ``[tendon 1, tendons 2+3]``.
        """
        J0 = np.asarray(J0, dtype=float)
        if J0.shape != (2, 2) or not np.all(np.isfinite(J0)):
            raise InvalidInputError(f"initial Jacobian must be a finite 2x2 array, got {J0!r}")
        if not (math.isfinite(length_scale_px) and length_scale_px > 0):
            raise InvalidInputError(f"length scale must be > 0 px, got {length_scale_px}")
        self._scale = np.array([1.0 / length_scale_px, length_scale_px])
        self._J0 = self._scale[:, None] * J0
        if np.linalg.matrix_rank(self._J0) < 2:
            raise InvalidInputError("initial Jacobian guess is singular: both features must respond")
        self._J = self._J0.copy()
        self._rho = self.config.damping * float(np.linalg.svd(self._J0, compute_uv=False)[0])
        self._integral = np.zeros(2)
        self._history = _History()
        self._history.push(t, np.zeros(2))
        self._last_pair = None
        self._last_meas = None
        self._last_stamp = -math.inf
        self._x = None
        self._x_stamp = -math.inf
        self._raw.clear()
        self._noise_var = np.zeros(2)
        self._noise_samples = 0
        self._active = True
        self.reset_count += 1

    def deactivate(self, t: float) -> None:
        self._active = False
        self._history.push(t, np.zeros(2))

    # -- one control step ---------------------------------------------------------------------
    def _stop(self, t: float, status: str, f_ref) -> ServoOutput:
        self._history.push(t, np.zeros(2))
        nan_free = np.zeros(2)
        return ServoOutput(np.zeros(2), nan_free, nan_free.copy(), self.jacobian, False,
                           np.zeros(2, dtype=bool), status)

    def noise(self) -> np.ndarray:
        """Feature noise σ (scaled units): the running estimate, never below the configured floor."""
        var_s, var_theta = self._noise_var.tolist()
        return np.array([max(self.config.noise_s_px * float(self._scale[0]), math.sqrt(var_s)),
                         max(self.config.noise_theta_rad, math.sqrt(var_theta))])

    def _track_noise(self, f_scaled: np.ndarray) -> None:
        # Second differences of successive frames: a smooth motion nearly cancels, white noise of
        # variance σ² gives 6σ². An exponential average forgets old lengths (noise grows as the
        # module shortens the chord).
        # Per component in floats: the same operations as on the 2-vectors, numpy's overhead apart.
        self._raw.append(f_scaled.tolist())
        if len(self._raw) == 3:
            (a0, a1), (b0, b1), (c0, c1) = self._raw
            d0, d1 = c0 - 2.0 * b0 + a0, c1 - 2.0 * b1 + a1
            sample = (d0 * d0 / 6.0, d1 * d1 / 6.0)
            self._noise_samples += 1
            v0, v1 = self._noise_var.tolist()
            if not (v0 or v1):
                self._noise_var = np.array(sample)
            else:
                self._noise_var = np.array([0.95 * v0 + 0.05 * sample[0], 0.95 * v1 + 0.05 * sample[1]])

    def _observe(self, m: Measurement) -> None:
        """Fold a frame into the feature estimate: predict with J and the applied commands from the
        previous frame's stamp, then correct towards the frame (a complementary filter)."""
        f = self._to_scaled(m.f)
        if self._x is None:
            self._x = f
        else:
            pred = self._x + self._J @ self._history.integral(self._x_stamp, m.stamp)
            self._x = pred + self.config.observer_gain * (f - pred)
        self._x_stamp = m.stamp

    def hold(self, t: float, status: str = "hold") -> ServoOutput:
        """Command zero at ``t`` (e.g. while a module switch measures the arm at rest)."""
        return self._stop(t, status, None)

    def _maybe_update(self, m: Measurement) -> bool:
        """Broyden update from the previous paired frame to ``m`` (eqs. 5–6)."""
        cfg = self.config
        prev = self._last_pair
        if prev is None or not (0.0 < m.stamp - prev.stamp <= cfg.max_update_interval_s):
            self._last_pair = m  # first frame, or too long a gap: start a new baseline here
            return False
        if self._noise_samples < cfg.noise_warmup_frames:
            # The gate below compares a change with the noise: until the noise is known, a single
            # noisy frame passes it (one 0.09 rad kappa outlier 0.3 s into a module flattened a
            # Jacobian column to its bound and bent the module 30 % past its target).
            self._last_pair = m
            return False
        dt = m.stamp - prev.stamp
        v_mean = self._history.integral(prev.stamp, m.stamp) / dt
        df = self._to_scaled(m.f) - self._to_scaled(prev.f)
        noise = cfg.noise_factor * math.sqrt(2.0) * self.noise()  # two frames' noise in a difference
        predicted = self._J @ v_mean * dt
        # Learn only from an interval whose commanded motion is expected to move a feature by
        # more than the noise: until then keep the older frame as the baseline, so a slow motion is
        # learnt over a longer interval. The gate is the expected change, not the measured one: a
        # noisy frame alone must not trigger an update (on the acceptance set a measured-change
        # gate let kappa outliers through and bent 8 of 38 modules > 7 % past their targets; 2
        # with this gate, both within 0.014 rad, i.e. at the noise level).
        (p0, p1), (n0, n1) = predicted.tolist(), noise.tolist()
        if abs(p0) < n0 and abs(p1) < n1:
            return False
        self._last_pair = m
        if float(np.linalg.norm(v_mean)) < cfg.min_update_speed_mm_s:
            return False
        J = broyden_update(self._J, df / dt, v_mean, cfg.eta, cfg.mu)
        self._J = project_to_bounds(J, self._J0, *cfg.jacobian_bounds)
        return True

    def step(self, t: float, measurement: Measurement | None, f_ref, fdot_ref,
             tendon_lengths_mm=None, dt_s: float = 0.1) -> ServoOutput:
        """One control cycle at time ``t`` (s) with the newest measurement available.

        ``f_ref``, ``fdot_ref``: reference features at ``t`` and their rate (px, 1/px; per s).
        ``tendon_lengths_mm``: the active module's current ``[l1, l23]``, for the limit clip.
        ``dt_s``: the control period, the horizon of the limit clip.
        """
        cfg = self.config
        f_ref = np.asarray(f_ref, dtype=float)
        fdot_ref = np.asarray(fdot_ref, dtype=float)
        if not self._active:
            return self._stop(t, "inactive", f_ref)
        # Checks of 2-vectors in floats (numpy's per-call cost is most of a control step's).
        fdot_ref_list = fdot_ref.ravel().tolist()
        if not all(map(math.isfinite, f_ref.ravel().tolist() + fdot_ref_list)):
            raise InvalidInputError("reference features must be finite")

        updated = False
        if measurement is not None and measurement.stamp > t + FUTURE_STAMP_S:
            # From the future: the camera clock jumped. Taken, it would pass for fresh until the
            # clock caught up, and every true frame after it would look old: not a measurement.
            measurement = None
        if measurement is not None and measurement.stamp > self._last_stamp:
            if not measurement.valid:
                return self._stop(t, "invalid", f_ref)
            self._last_stamp = measurement.stamp
            self._last_meas = measurement
            self._track_noise(self._to_scaled(measurement.f))
            updated = self._maybe_update(measurement)
            self._observe(measurement)
            fresh = True
        else:
            fresh = False
        m = self._last_meas
        if m is None or t - m.stamp > cfg.max_measurement_age_s:
            return self._stop(t, "stale", f_ref)

        lengths = None
        if tendon_lengths_mm is not None:
            lengths = np.asarray(tendon_lengths_mm, dtype=float).reshape(-1)
            if lengths.shape != (2,) or not all(map(math.isfinite, lengths.tolist())):
                return self._stop(t, "no_tendon_state", f_ref)
        elif cfg.require_tendon_state:
            return self._stop(t, "no_tendon_state", f_ref)

        f_now = self._x.copy()
        if cfg.predict_latency:
            f_now = f_now + self._J @ self._history.integral(self._x_stamp, t)
        e = f_now - self._to_scaled(f_ref)

        # The plain eq. 4 gain at every length. A short module's kappa is noisier (the tip scatter
        # over a short arc), but scaling its gain down by (s_ref / s*)^4 against that noise left
        # the body straight while it grew, and with it removed the grown body is as close to its
        # curve in px (doc/design.md §3: 50 family rigs, body deviation 1.96 / 7.91 px without,
        # 1.96 / 7.97 px with).
        u = -cfg.gain * e - cfg.integral_gain * self._integral + self._to_scaled(fdot_ref)
        v = damped_pinv(self._J, self._rho) @ u
        v_list = v.tolist()
        if not all(map(math.isfinite, v_list + e.tolist())):
            # Absurd but finite inputs can overflow; never pass a NaN on to the actuators.
            return self._stop(t, "invalid", f_ref)

        # Saturation and the limit clip per channel in floats: the same comparisons and products.
        saturated = [False] * len(v_list)
        peak = max(map(abs, v_list))
        if peak > cfg.v_max_mm_s:
            v_list = [x * (cfg.v_max_mm_s / peak) for x in v_list]
            saturated = [abs(x) >= cfg.v_max_mm_s * (1 - 1e-12) for x in v_list]
        if lengths is not None:
            at_limit = []
            for k, L in enumerate(lengths.tolist()):
                lo = (cfg.tendon_min_mm + cfg.limit_margin_mm - L) / dt_s
                hi = (cfg.tendon_max_mm - cfg.limit_margin_mm - L) / dt_s
                clipped = min(max(v_list[k], min(lo, 0.0)), max(hi, 0.0))
                at_limit.append(clipped != v_list[k])
                saturated[k] = saturated[k] or at_limit[-1]
                v_list[k] = clipped
        else:
            at_limit = [False] * len(v_list)
        v = np.array(v_list)

        # The integral is there for the dead band at the end, not for tracking: it runs only
        # while the reference holds still (fdot* = 0), on fresh frames and unsaturated — so it
        # cannot wind up during growth (that is an overshoot of kappa when the module arrives),
        # against a limit, or while the arm is blind.
        if fresh and not any(saturated) and not any(fdot_ref_list):
            self._integral = np.clip(self._integral + e * dt_s, -cfg.integral_limit, cfg.integral_limit)

        self._history.push(t, v)
        error = e / self._scale
        return ServoOutput(v, error, e, self.jacobian, updated, np.array(saturated), "ok", np.array(at_limit))
