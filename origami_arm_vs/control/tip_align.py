"""Final tip alignment: servo the measured end-effector pose onto the goal with every channel
(issue 12 item 2; doc/design.md §3).

Why: module by module, each module converges in its own features ``(s, kappa)`` — the arc fitted
from its base pose to its tip point. Under a tilted camera a projected arc is not a circle, so a
module matching its target features still ends with its *tip heading* off the planned one (on 16
rigs of the family: up to 3.3° after module 1). Module 2 then grows from that heading, matches its
own features, and the end effector lands up to 11 px and 3.5° off the goal, although every feature
error is zero. Two modules have four tendon channels and the goal pose has three numbers, so the
whole arm can still put the tip on the goal; one module alone cannot.

How, with the paper's constraints (no camera calibration, no robot model in the controller): once
the last module's switch rule fires, the features become the measured end-effector pose
``x = [u / L, v / L, psi]`` (image px over the last module's length scale ``L``, rad) — what the
user sees — and the command is all ``2 N`` channels::

    v = J^+ (-lambda e - k_i ∫e dt),   e = x - x*

with the same machinery as the module servo (:mod:`origami_arm_vs.control.jacobian`): a damped
pseudo-inverse of a forward Jacobian adapted by the Broyden step from the measured pose changes
and the commands applied between the frames, each entry kept on its initial guess's side of zero.
The initial guess needs no model beyond the image: the chain of image arcs the controller already
estimated, differentiated with respect to each module's features, times each module's own
learned feature Jacobian. The stage is done when the mean error over a window of fresh frames is
within tolerance; then it keeps servoing (holding the tip) at the same law.

Units: px, rad, mm, mm/s, s.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from origami_arm_vs.control.history import CommandHistory
from origami_arm_vs.control.jacobian import broyden_update, damped_pinv, project_to_bounds
from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.model.arc import Pose, chain, wrap_angle
from origami_arm_vs.parameters import DIMENSIONLESS, NOT_A_NUMBER, param


@dataclass(frozen=True)
class TipAlignConfig:
    """Tip-alignment parameters; scaled pose units ``[u / L, v / L, psi]`` (see module doc)."""

    enabled: bool = param(True, NOT_A_NUMBER, "after the last module's switch rule, servo the measured "
                          "end-effector pose onto the goal with every channel (false: hold the features)",
                          name="tip_align_enabled")
    gain: float = param(0.6, "1/s", "lambda of the tip alignment on the scaled pose error", gt=0.0,
                        name="tip_align_gain")
    integral_gain: float = 0.5      #: k_i, 1/s^2: a few px of error ask for less than the dead band
    integral_limit: float = 0.05    #: clamp of each component of the scaled ∫e dt
    integral_zone_px: float = 6.0   #: integrate only this close to the goal (px): the integral is for
                                    #: the dead band, and wound up on the approach it overshoots
    integral_zone_rad: float = 0.05  #: ... and with the heading this close (rad)
    integral_below_mm_s: float = 0.5  #: ... or anywhere the proportional command is slower than this
                                      #: (mm/s): too slow to move through the dead band
    eta: float = 0.2                #: Broyden step in [0, 1]
    mu: float = 1.0                 #: Broyden weight, (mm/s)^2
    damping: float = 0.05           #: rho as a fraction of the largest singular value of J0
    v_max_mm_s: float = param(3.0, "mm/s", "speed limit per tendon channel while aligning the tip (small "
                              "corrections)", gt=0.0, name="tip_align_v_max_mm_s")
    min_update_speed_mm_s: float = 0.3  #: no Broyden update below this mean |v| (mm/s)
    noise_px: float = 0.3           #: σ of the filtered tip position (px): changes below 3σ teach nothing
    noise_rad: float = 0.004        #: σ of the filtered tip heading (rad)
    observer_gain: float = 0.3      #: weight of a new control period's mean pose in the estimate
    tol_px: float = param(0.8, "px", "tip aligned when the mean position error over the window is below this",
                          gt=0.0, name="tip_align_tol_px")
    tol_rad: float = param(math.radians(0.35), "rad", "... and the mean heading error below this", gt=0.0,
                           name="tip_align_tol_rad")
    window: int = param(15, DIMENSIONLESS, "fresh control periods averaged for the aligned test", low=1,
                        name="tip_align_window")
    max_time_s: float = param(40.0, "s", "stop trying to improve after this long (the tip is still held)",
                              gt=0.0, name="tip_align_max_time_s")
    max_measurement_age_s: float = 0.5  #: newest pose older than this: zero command (s; the servo's)
    tendon_min_mm: float = 80.0     #: software tendon limits (mm): the servo's, set by the caller
    tendon_max_mm: float = 200.0
    limit_margin_mm: float = 0.5

    def limited_as(self, servo) -> "TipAlignConfig":
        """This config with the feature servo's safety limits (``ServoConfig``: tendon limits, their
        margin, the measurement age): one set of limits for the whole run."""
        return replace(self, tendon_min_mm=servo.tendon_min_mm, tendon_max_mm=servo.tendon_max_mm,
                       limit_margin_mm=servo.limit_margin_mm, max_measurement_age_s=servo.max_measurement_age_s)

    def __post_init__(self):
        if not (0.0 <= self.eta <= 1.0 and self.mu > 0 and self.gain > 0 and self.v_max_mm_s > 0
                and self.damping > 0 and 0.0 < self.observer_gain <= 1.0 and int(self.window) >= 1):
            raise ConfigurationError(f"tip alignment parameters out of range: {self}")


def chain_tip_jacobian(base: Pose, shapes: Sequence[Sequence[float]], step: float = 1e-4) -> np.ndarray:
    """d[u, v, psi] of the chain's tip / d[s_1, kappa_1, …, s_N, kappa_N] (3 x 2N), image geometry
    only, by central differences (relative steps: s in px, kappa scaled by the module length)."""
    f = np.asarray(shapes, dtype=float).reshape(-1)

    def tip(x):
        t = chain(base, x.reshape(-1, 2))[-1].tip()
        return np.array([t.u, t.v, t.psi])

    J = np.zeros((3, f.size))
    for k in range(f.size):
        s = f[k - k % 2]
        h = step * s if k % 2 == 0 else step / max(s, 1.0)
        a, b = f.copy(), f.copy()
        a[k] += h
        b[k] -= h
        d = tip(a) - tip(b)
        d[2] = wrap_angle(d[2])
        J[:, k] = d / (2 * h)
    return J


def tip_error(goal: Pose, tip: Pose) -> tuple[float, float]:
    """(position error px, absolute heading error deg) of an image tip pose against the goal: what
    the user sees, reported by the nodes (measured) and the metrics (ground truth)."""
    return (float(math.hypot(tip.u - goal.u, tip.v - goal.v)),
            float(abs(math.degrees(wrap_angle(tip.psi - goal.psi)))))


def tip_jacobian_guess(base: Pose, shapes: Sequence[Sequence[float]],
                       module_jacobians: Sequence[np.ndarray]) -> np.ndarray:
    """The initial (3, 2N) d[u, v, psi]/d(tendon velocities) (px, px, rad per mm): the image
    chain's derivative (:func:`chain_tip_jacobian`, at ``shapes`` = (s, kappa) per module from
    ``base``) times each module's own learned 2x2 feature Jacobian (px/mm, 1/px/mm), as a block
    diagonal. No camera or robot model: only what the module servos learned and the image arcs."""
    n = len(shapes)
    if len(module_jacobians) != n:
        raise InvalidInputError(f"need one learned Jacobian per module ({n}), got {len(module_jacobians)}")
    B = np.zeros((2 * n, 2 * n))
    for i, J in enumerate(module_jacobians):
        J = np.asarray(J, dtype=float)
        if J.shape != (2, 2) or not np.all(np.isfinite(J)):
            raise InvalidInputError(f"module {i + 1}'s Jacobian must be a finite 2x2 array, got {J!r}")
        B[2 * i:2 * i + 2, 2 * i:2 * i + 2] = J
    return chain_tip_jacobian(base, shapes) @ B


def pose_mean(poses: Sequence[Pose]) -> np.ndarray:
    """[u, v, psi] mean of image poses, at least one (circular mean of the headings)."""
    # sum / len, not np.mean: a few poses per control period (numpy sums those in the same order).
    n = len(poses)
    u = sum(p.u for p in poses) / n
    v = sum(p.v for p in poses) / n
    psi = math.atan2(sum(math.sin(p.psi) for p in poses) / n, sum(math.cos(p.psi) for p in poses) / n)
    return np.array([u, v, psi])


class TipAligner:
    """Adaptive servo of the end-effector pose on all channels (see module doc)."""

    def __init__(self, config: TipAlignConfig | None = None):
        self.config = config or TipAlignConfig()
        self.active = False
        self.done = False       #: the stage has finished: aligned, or given up after max_time_s
        self.aligned = False    #: ... and the tip was within tolerance when it finished

    def activate(self, goal: Pose, length_scale_px: float, J0_px: np.ndarray, t: float) -> None:
        """Start at ``t`` (s) towards ``goal``. ``J0_px``: (3, 2N) initial d[u, v, psi]/d(tendon
        velocities) in px, px, rad per mm."""
        J0_px = np.asarray(J0_px, dtype=float)
        if J0_px.ndim != 2 or J0_px.shape[0] != 3 or not np.all(np.isfinite(J0_px)):
            raise InvalidInputError(f"tip Jacobian must be a finite (3, 2N) array, got {J0_px!r}")
        if not (math.isfinite(length_scale_px) and length_scale_px > 0):
            raise InvalidInputError(f"length scale must be > 0 px, got {length_scale_px}")
        self._scale = np.array([1.0 / length_scale_px, 1.0 / length_scale_px, 1.0])
        self._goal = np.array([goal.u, goal.v, goal.psi]) * self._scale
        self._J0 = self._scale[:, None] * J0_px
        self._J = self._J0.copy()
        self._rho = self.config.damping * float(np.linalg.svd(self._J0, compute_uv=False)[0])
        self._x: np.ndarray | None = None
        self._stamp = -math.inf
        self._pair: tuple[float, np.ndarray] | None = None
        self._history = CommandHistory(max_items=512, keep_items=256)
        self._history.push(t, np.zeros(J0_px.shape[1]))
        self._errors: deque = deque(maxlen=int(self.config.window))
        self._integral_e = np.zeros(3)
        self._t0 = t
        self.active, self.done, self.aligned = True, False, False

    def hold(self, t: float) -> None:
        """A control period with a zero command (missing tendon state): recorded as applied, so
        the next Jacobian update pairs the pose change with what really happened."""
        if self.active:
            self._history.push(t, np.zeros(self._J.shape[1]))

    def fresh(self, t: float) -> bool:
        """Whether a measured pose newer than ``max_measurement_age_s`` is in hand at ``t`` (s):
        otherwise :meth:`step` commands zero (stop, don't guess)."""
        return self._x is not None and t - self._stamp <= self.config.max_measurement_age_s

    def _integral(self, t0: float, t1: float) -> np.ndarray:
        return self._history.integral(t0, t1, self._J.shape[1])

    def _error(self, x: np.ndarray) -> np.ndarray:
        e = x - self._goal
        e[2] = wrap_angle(e[2])
        return e

    def step(self, t: float, stamp: float | None, pose, lengths_mm: np.ndarray,
             dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """One control cycle: ``pose`` = [u, v, psi] mean of this period's frames (captured at mean
        ``stamp``; None: no fresh frame), ``lengths_mm`` (N, 2) the tendon lengths. Returns the
        (2N,) command (mm/s) and the error [px, px, rad] predicted to now."""
        cfg = self.config
        if not self.active:
            raise InvalidInputError("tip alignment is not active")
        if stamp is not None and stamp > self._stamp:
            x = np.asarray(pose, dtype=float) * self._scale
            if self._x is None:
                self._x = x
            else:
                pred = self._x + self._J @ self._integral(self._stamp, stamp)
                d = x - pred
                d[2] = wrap_angle(d[2])
                self._x = pred + cfg.observer_gain * d
            self._stamp = stamp
            self._learn(stamp, x)
            e_meas = self._error(self._x) / self._scale
            # Magnitudes, not the error vectors: a tip sweeping across the goal has a small mean error.
            self._errors.append((math.hypot(e_meas[0], e_meas[1]), abs(e_meas[2])))
            if len(self._errors) == self._errors.maxlen and not self.done:
                # sum / n: what np.mean over the window's rows adds, in the same order (a float pair a cycle).
                n = len(self._errors)
                m = (sum(e[0] for e in self._errors) / n, sum(e[1] for e in self._errors) / n)
                if m[0] < cfg.tol_px and m[1] < cfg.tol_rad:
                    self.done = self.aligned = True
        if not self.done and t - self._t0 >= cfg.max_time_s:
            self.done = True
        if not self.fresh(t):
            self._history.push(t, np.zeros(self._J.shape[1]))
            return np.zeros(self._J.shape[1]), np.zeros(3)
        e = self._error(self._x + self._J @ self._integral(self._stamp, t))
        u = -cfg.gain * e - cfg.integral_gain * self._integral_e
        pinv = damped_pinv(self._J, self._rho)   # one inverse for both uses: the same matrix
        slow = float(np.max(np.abs(pinv @ (-cfg.gain * e)))) < cfg.integral_below_mm_s
        # The per-channel limits, blocking, saturation and clip in floats: the same comparisons and
        # products as on the (2N,) arrays, without numpy's per-call cost (~20 calls a cycle).
        L = np.asarray(lengths_mm, dtype=float).reshape(-1).tolist()
        lo = [(cfg.tendon_min_mm + cfg.limit_margin_mm - x) / dt_s for x in L]
        hi = [(cfg.tendon_max_mm - cfg.limit_margin_mm - x) / dt_s for x in L]
        v = pinv @ u
        vl = v.tolist()
        # A channel held at a tendon limit that the law pushes further is dropped, and the pose is
        # solved with the others: with 2N >= 4 channels for 3 numbers there is one to spare.
        near_limit = cfg.v_max_mm_s * 0.05
        blocked = [(x > 0 and h < near_limit) or (x < 0 and lo_k > -near_limit) for x, lo_k, h in zip(vl, lo, hi)]
        if any(blocked) and not all(blocked):
            free = ~np.array(blocked)
            v = np.zeros_like(v)
            v[free] = damped_pinv(self._J[:, free], self._rho) @ u
            vl = v.tolist()
        peak = max(map(abs, vl))
        saturated = peak > cfg.v_max_mm_s
        if saturated:
            vl = [x * (cfg.v_max_mm_s / peak) for x in vl]
        clipped = [min(max(x, min(lo_k, 0.0)), max(h, 0.0)) for x, lo_k, h in zip(vl, lo, hi)]
        saturated = saturated or any(c != x for c, x in zip(clipped, vl))
        v = np.array(clipped)
        e_px = e / self._scale
        near = math.hypot(e_px[0], e_px[1]) < cfg.integral_zone_px and abs(e_px[2]) < cfg.integral_zone_rad
        if stamp is not None and not saturated and (near or slow):
            # Against the actuators' dead band; never wound up while saturated or blind, nor on an
            # approach fast enough to get there without it.
            self._integral_e = np.clip(self._integral_e + e * dt_s, -cfg.integral_limit, cfg.integral_limit)
        self._history.push(t, v)
        return v, e / self._scale

    def _learn(self, stamp: float, x: np.ndarray) -> None:
        """Broyden update from the previous paired frame (eqs. 5–6), when the commanded motion
        over the interval should stand out of the noise."""
        cfg = self.config
        if self._pair is None or not (0.0 < stamp - self._pair[0] <= 2.0):
            self._pair = (stamp, x)
            return
        t0, x0 = self._pair
        dt = stamp - t0
        v_mean = self._integral(t0, stamp) / dt
        k = 3.0 * math.sqrt(2.0)
        noise = (k * (cfg.noise_px * float(self._scale[0])),) * 2 + (k * cfg.noise_rad,)
        if all(abs(d) < n for d, n in zip((self._J @ v_mean * dt).tolist(), noise)):
            return
        self._pair = (stamp, x)
        if float(np.linalg.norm(v_mean)) < cfg.min_update_speed_mm_s:
            return
        dx = x - x0
        dx[2] = wrap_angle(dx[2])
        self._J = project_to_bounds(broyden_update(self._J, dx / dt, v_mean, cfg.eta, cfg.mu), self._J0, 0.1, 10.0)


class TipStage:
    """The final stage as the one-process loop and ``servo_controller`` both run it: the feature
    Jacobian each module's servo had learned when it finished, and the start of the aligner once
    growth is done (the sequencer holds the final shape)."""

    def __init__(self, config: TipAlignConfig, n_modules: int):
        self.config = config
        self.aligner = TipAligner(config)
        self.module_jacobians: list[np.ndarray | None] = [None] * int(n_modules)

    def remember(self, module: int, jacobian: np.ndarray) -> None:
        """Keep ``module``'s learned 2x2 feature Jacobian (unscaled) as it finishes."""
        if 0 <= module < len(self.module_jacobians):
            self.module_jacobians[module] = np.array(jacobian, dtype=float)

    def due(self, holding: bool) -> bool:
        """Whether the aligner is to start now: enabled, growth done, not yet running."""
        return self.config.enabled and holding and not self.aligner.active

    def start(self, goal: Pose, base: Pose, targets: Sequence[Sequence[float]], t: float) -> None:
        """Start aligning at ``t`` (s): ``base`` and ``targets`` (s*, kappa* per module) are the
        desired shape, at which the image chain is differentiated. Raises InvalidInputError when a
        module's Jacobian is unknown (it never finished) or the goal or shape is unusable."""
        missing = [i + 1 for i, J in enumerate(self.module_jacobians) if J is None]
        if missing:
            raise InvalidInputError(f"no learned Jacobian of module(s) {missing}: they never finished growing")
        J0 = tip_jacobian_guess(base, targets, self.module_jacobians)
        self.aligner.activate(goal, float(targets[-1][0]), J0, t)

    def stop(self) -> None:
        """Growth left its final state (a new goal, a pause, a reset): the aligner stops. The
        learned Jacobians stay; each module overwrites its own as it finishes again."""
        self.aligner.active = self.aligner.done = self.aligner.aligned = False

