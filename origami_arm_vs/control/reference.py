"""Growing references and module sequencing (paper §III-E; doc/design.md §4).

For the active module ``i`` with final target ``(s*_i, kappa*_i)`` (from the IK), the reference
keeps ``kappa_ref = kappa*_i`` and moves the arc length along the same circle from the module's
length at activation to ``s*_i`` at a fixed arc-length speed (px/s)::

    s_ref(t) = s_0 + sign(s* - s_0) min(speed (t - t_0), |s* - s_0|)
    fdot*    = [ds_ref/dt, 0]

The paper raises the central angle at a fixed rate; a fixed arc-length speed is the same motion
along the circle and does not need a special case at kappa* = 0.

Switch rule: module ``i`` is done when its reference has reached ``s*_i`` and, over the last
``window`` fresh measurements taken since then, the mean relative length error
``|mean(e_s)| / s*`` is below ``tol_s`` and the mean bending-angle error ``|mean(e_kappa)| s*`` is
below ``tol_theta_rad``. A window mean, not one frame, because the tip estimate is noisy and a
one-frame test flickers (doc/design.md §3); zero-mean noise averages out, a steady error does not. Then the next
module becomes active; after the last one the sequencer holds the final reference.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.parameters import DIMENSIONLESS, param


@dataclass(frozen=True)
class ReferenceConfig:
    #: Arc-length growth speed of the reference (px/s). With 8 mm/s tendon speed saturation and
    #: ~1.2 px/mm the arm grows at most ~10 px/s; the reference must leave room for corrections.
    speed_px_s: float = param(6.0, "px/s", "arc-length growth speed of the reference", gt=0.0,
                              name="growth_speed_px_s")
    tol_s: float = param(0.004, DIMENSIONLESS, "switch when mean |e_s| / s* is below this", gt=0.0,
                         name="switch_tol_s")
    tol_theta_rad: float = param(0.008, "rad", "... and mean |e_kappa| s* below this", gt=0.0,
                                 name="switch_tol_theta_rad")
    window: int = param(10, DIMENSIONLESS, "fresh measurements averaged by the switch rule", low=1,
                        name="switch_window")
    #: The growth waits for the bend (doc/design.md §3): the reference grows at the full speed only
    #: while the measured bending error of the module, ``|kappa - kappa*| s`` (rad at its current
    #: length), is under ``bend_lead_rad``; beyond it the speed falls off linearly to
    #: ``min_growth_fraction`` x the speed at twice that error. A module starts straight and must
    #: bend before it grows, or its body leaves the curve (issue 12).
    bend_lead_rad: float = param(0.03, "rad", "growth slows down when the bending error exceeds this (0 = off)",
                                 low=0.0, name="growth_bend_lead_rad")
    min_growth_fraction: float = param(0.25, DIMENSIONLESS, "the slowest growth, as a fraction of the speed, while "
                                       "the bend catches up (> 0: the growth never stops on a bend it cannot make)",
                                       gt=0.0, high=1.0, name="growth_min_fraction")
    #: Baseline only (``baselines.py``: direct shape servoing, the authors' previous approach): the
    #: reference stands at the final target from the moment a module is activated — no growth, no
    #: feed-forward. The module sequencing and the switch rule are unchanged.
    jump: bool = False

    def __post_init__(self):
        if not (math.isfinite(self.speed_px_s) and self.speed_px_s > 0):
            raise ConfigurationError(f"growth speed must be > 0 px/s, got {self.speed_px_s}")
        if not (self.tol_s > 0 and self.tol_theta_rad > 0):
            raise ConfigurationError("switch tolerances must be > 0")
        if not (math.isfinite(self.bend_lead_rad) and self.bend_lead_rad >= 0):
            raise ConfigurationError(f"growth_bend_lead_rad must be >= 0, got {self.bend_lead_rad}")
        if not 0.0 < self.min_growth_fraction <= 1.0:
            raise ConfigurationError(f"growth_min_fraction must be in (0, 1], got {self.min_growth_fraction}")
        if int(self.window) < 1:
            raise ConfigurationError(f"switch window must be >= 1, got {self.window}")


@dataclass(frozen=True)
class ReferenceState:
    """What the sequencer says at one instant."""

    active: int                  #: index of the active module (0-based)
    f_ref: np.ndarray            #: [s_ref (px), kappa_ref (1/px)]
    fdot_ref: np.ndarray         #: [ds_ref/dt (px/s), 0]
    growing: bool                #: the reference is still moving
    switch_due: bool             #: the switch rule fired: call :meth:`GrowingReference.advance`
    done: bool                   #: every module reached its final reference; holding


class GrowingReference:
    """Sequencer: grows module 0, then 1, … along the desired shape; holds at the end."""

    def __init__(self, targets: Sequence[Sequence[float]], config: ReferenceConfig | None = None):
        self.config = config or ReferenceConfig()
        self.targets = [np.array([float(s), float(k)]) for s, k in targets]
        if not self.targets:
            raise ConfigurationError("need at least one module target")
        for tgt in self.targets:
            if not (np.all(np.isfinite(tgt)) and tgt[0] > 0):
                raise InvalidInputError(f"module targets need finite s* > 0, got {tgt}")
        self.active = -1
        self.done = False
        self._t0 = 0.0          # time the growth is counted from (s)
        self._s0 = 0.0
        self._travelled = 0.0   # arc length the reference has grown by at _t0 (px)
        self._rate = 1.0        # fraction of the speed it grows at since _t0
        self._errors: deque = deque(maxlen=int(self.config.window))
        self.switch_times: list[float] = []

    @property
    def started(self) -> bool:
        return self.active >= 0

    def start(self, t: float, s_start_px: float) -> None:
        """Begin growing module 0 from its measured length ``s_start_px`` at time ``t`` (s)."""
        self._activate(0, t, s_start_px)

    def _activate(self, i: int, t: float, s_start_px: float) -> None:
        if not (math.isfinite(s_start_px) and s_start_px > 0):
            raise InvalidInputError(f"start length must be > 0 px, got {s_start_px}")
        self.active = i
        self._restart(t, s_start_px)
        self.switch_times.append(float(t))

    def _restart(self, t: float, s_start_px: float) -> None:
        self._t0 = float(t)
        self._s0 = float(s_start_px)
        self._travelled = 0.0
        self._rate = 1.0
        self._errors.clear()

    def _growth_rate(self, f_measured) -> float:
        """The fraction of the speed to grow at, from the active module's measured bending error."""
        lead = self.config.bend_lead_rad
        if lead <= 0 or f_measured is None:
            return self._rate if lead > 0 else 1.0
        f = _features(f_measured)
        if f is None:
            return self._rate
        bend_error = abs(f[1] - float(self.targets[self.active][1])) * abs(f[0])
        slow = min(1.0, max(0.0, bend_error / lead - 1.0))
        return 1.0 - slow * (1.0 - self.config.min_growth_fraction)

    def reference(self, t: float, module: int | None = None) -> tuple[np.ndarray, np.ndarray, bool]:
        """``(f_ref, fdot_ref, growing)`` of the active module (or a finished one) at time ``t``."""
        i = self.active if module is None else module
        if i < 0:
            raise InvalidInputError("the reference has not been started")
        s_star, k_star = self.targets[i]
        if i < self.active or self.done:
            return np.array([s_star, k_star]), np.zeros(2), False
        if self.config.jump:
            return np.array([s_star, k_star]), np.zeros(2), False
        span = s_star - self._s0
        speed = self.config.speed_px_s * self._rate
        travelled = self._travelled + speed * max(0.0, t - self._t0)
        if travelled < abs(span):
            direction = math.copysign(1.0, span)
            return (np.array([self._s0 + direction * travelled, k_star]),
                    np.array([direction * speed, 0.0]), True)
        return np.array([s_star, k_star]), np.zeros(2), False

    def shift(self, dt: float) -> None:
        """Delay the active module's reference by ``dt`` seconds (a pause)."""
        self._t0 += float(dt)

    def retarget(self, t: float, targets: Sequence[Sequence[float]], s_start_px: float) -> None:
        """A re-plan: new final targets for the active module and the ones after it. The active
        module's reference restarts from its measured length ``s_start_px`` at time ``t``."""
        if not self.started:
            raise InvalidInputError("the reference has not been started")
        new = [np.array([float(s), float(k)]) for s, k in targets]
        if len(new) != len(self.targets) - self.active or not all(np.all(np.isfinite(x)) and x[0] > 0 for x in new):
            raise InvalidInputError(
                f"a re-plan needs {len(self.targets) - self.active} finite targets, got {targets!r}")
        if not (math.isfinite(s_start_px) and s_start_px > 0):
            raise InvalidInputError(f"start length must be > 0 px, got {s_start_px}")
        self.targets[self.active:] = new
        self._restart(t, s_start_px)

    def advance(self, t: float, s_start_px: float) -> None:
        """Make the next module active, growing from its measured length ``s_start_px``."""
        if not self.started or self.active + 1 >= len(self.targets):
            raise InvalidInputError("there is no next module to grow")
        self._activate(self.active + 1, t, s_start_px)

    def update(self, t: float, f_measured=None) -> ReferenceState:
        """Apply the switch rule at time ``t`` with the active module's fresh features (or None).

        When it fires for a module that is not the last, the state says ``switch_due`` and the
        caller measures the next module's current length and calls :meth:`advance`; after the last
        module the sequencer is ``done`` and holds the final reference.
        """
        if not self.started:
            raise InvalidInputError("the reference has not been started")
        switch_due = False
        if not self.done and self.active >= 0 and not self.config.jump:
            # Bank the growth so far at the old rate, then grow at the rate the bend allows now.
            self._travelled += self.config.speed_px_s * self._rate * max(0.0, t - self._t0)
            self._t0 = max(self._t0, float(t))
            self._rate = self._growth_rate(f_measured)
        _, _, growing = self.reference(t)
        if f_measured is not None and not self.done:
            f = _features(f_measured)
            if growing:
                self._errors.clear()  # the window counts only frames after the reference stopped
            elif f is not None:
                s_star, k_star = self.targets[self.active].tolist()
                self._errors.append(((f[0] - s_star) / s_star, (f[1] - k_star) * s_star))
            if not growing and len(self._errors) == self._errors.maxlen:
                # sum / n: what np.mean over the window's rows adds, in the same order.
                n = len(self._errors)
                es, et = abs(sum(e[0] for e in self._errors) / n), abs(sum(e[1] for e in self._errors) / n)
                if es < self.config.tol_s and et < self.config.tol_theta_rad:
                    if self.active + 1 < len(self.targets):
                        switch_due = True
                    else:
                        self.done = True
        f_ref, fdot_ref, growing = self.reference(t)
        return ReferenceState(self.active, f_ref, fdot_ref, growing, switch_due, self.done)


def _features(f_measured) -> tuple[float, float] | None:
    """``(s, kappa)`` as floats, or ``None`` unless they are two finite numbers."""
    f = np.asarray(f_measured, dtype=float)
    if f.shape != (2,):
        return None
    s, kappa = f.tolist()
    return (s, kappa) if math.isfinite(s) and math.isfinite(kappa) else None
