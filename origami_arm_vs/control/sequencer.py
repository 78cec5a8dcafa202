"""The grow-to-shape sequence as one state machine (doc/design.md §4), shared by the one-process loop and
the ``reference_generator`` node.

Phases (numbers as in ``msg_defs/msg/Reference.msg``)::

    IDLE ──start──▶ GROWING(i) ──reference at s*──▶ SETTLING(i) ──switch rule──▶ SWITCHING(i)
       ▲                                                                           │ settle_s at rest
       └────reset──── HOLDING ◀──last module── SETTLING(N-1)        SWITCHING(i+1) ◀┘ (module i frozen)
                                                                          │ first features of i+1
                                                                          ▼
                                                                      GROWING(i+1)

* GROWING: the reference moves along the desired circle; SETTLING: it stands at the target and
  the windowed switch rule is evaluated (:class:`~origami_arm_vs.control.reference.GrowingReference`).
* SWITCHING(i): the switch rule fired; the module is stopped and measured at rest for
  ``switch_settle_s`` (its tip pose, averaged, becomes the next module's base). Then the active
  index moves to ``i+1`` — the moment the shape estimator freezes module ``i`` — and the sequence
  waits for the first features of module ``i+1`` to start its growth from its measured length.
* PAUSED: the reference stands still (time does not advance for it); resume continues.

Times are seconds on any monotonic clock the caller uses consistently.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from origami_arm_vs.errors import InvalidInputError
from origami_arm_vs.control.reference import GrowingReference, ReferenceConfig
from origami_arm_vs.control.shrink import ShrinkRule
from origami_arm_vs.model.tendon import TendonGeometry
from origami_arm_vs.parameters import (DIMENSIONLESS, MOUNTS, N_MODULES, NOT_A_NUMBER, OBSTACLES,
                                      TENDON_STATE_TIMEOUT, Param, param, parameter, params_of)


class Phase(enum.IntEnum):
    IDLE = 0
    GROWING = 1
    SETTLING = 2
    SWITCHING = 3
    HOLDING = 4
    PAUSED = 5
    SHRINKING = 6   #: back to fully shrunk, the last module first, before a new goal (control/shrink.py)

    @classmethod
    def of(cls, value: int) -> "Phase":
        """The phase of a received number; an unknown one is IDLE (hold still)."""
        return cls(value) if value in cls._value2member_map_ else cls.IDLE


@dataclass(frozen=True)
class SequencerConfig:
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    switch_settle_s: float = param(2.0, "s", "at a switch, hold the module still this long before freezing it",
                                   low=0.0)


@dataclass(frozen=True)
class SequencerState:
    phase: Phase
    active: int                 #: active module (0-based); -1 before any plan
    f_ref: np.ndarray           #: [s_ref px, kappa_ref 1/px] of the active module (zeros if none)
    fdot_ref: np.ndarray        #: their rates (px/s, 1/px/s)
    stopped_at: float | None    #: when the current switch stopped the module (s)
    froze: bool                 #: the active index moved on in this update: freeze the previous module


class GrowSequencer:
    """Sequences the modules' growth; feed it the active module's fresh features every cycle."""

    def __init__(self, config: SequencerConfig | None = None):
        self.config = config or SequencerConfig()
        self.ref: GrowingReference | None = None
        self.phase = Phase.IDLE
        self.active = -1
        self.stopped_at: float | None = None
        self._paused_from: Phase | None = None
        self._pause_t = 0.0

    # -- commands ------------------------------------------------------------------------
    def set_targets(self, targets: Sequence[Sequence[float]]) -> None:
        """A new plan: final features per module. Back to IDLE until :meth:`start`."""
        self.ref = GrowingReference(targets, self.config.reference)
        self.phase = Phase.IDLE
        self.active = -1
        self.stopped_at = None
        self._paused_from = None

    @property
    def targets(self) -> list[np.ndarray]:
        return [] if self.ref is None else self.ref.targets

    def start(self, t: float, s_start_px: float) -> None:
        """Grow module 0 from its measured length (or resume after a pause)."""
        if self.phase == Phase.PAUSED:
            self.resume(t)
            return
        if self.ref is None:
            raise InvalidInputError("no desired shape yet: send a goal first")
        if self.phase != Phase.IDLE:
            raise InvalidInputError(f"cannot start while {self.phase.name.lower()}")
        self.ref.start(t, s_start_px)
        self.active = 0
        self.phase = Phase.GROWING

    def pause(self, t: float) -> None:
        if self.phase in (Phase.GROWING, Phase.SETTLING):
            self._paused_from, self._pause_t, self.phase = self.phase, t, Phase.PAUSED

    def resume(self, t: float) -> None:
        if self.phase == Phase.PAUSED:
            self.ref.shift(t - self._pause_t)
            self.phase, self._paused_from = self._paused_from, None

    def reset(self) -> None:
        """Forget the progress (not the plan): back to IDLE with module 0 next."""
        if self.ref is not None:
            self.set_targets(self.ref.targets)

    def shrink(self, module: int) -> None:
        """Shrink the arm back before growing again: ``module`` is the one retracting now (the
        caller moves on to the one before it as each finishes, :class:`~origami_arm_vs.control.
        shrink.ShrinkRule`). The plan stays; :meth:`reset` ends the shrinking."""
        self.phase, self.active, self.stopped_at, self._paused_from = Phase.SHRINKING, int(module), None, None

    def retarget(self, t: float, targets: Sequence[Sequence[float]], s_start_px: float) -> None:
        """A re-plan of the active module and the ones after it."""
        self.ref.retarget(t, targets, s_start_px)
        self.phase = Phase.GROWING

    # -- one cycle -----------------------------------------------------------------------
    def _state(self, t: float, froze: bool = False) -> SequencerState:
        if self.active < 0 or self.ref is None or self.phase == Phase.SHRINKING:
            return SequencerState(self.phase, self.active, np.zeros(2), np.zeros(2), self.stopped_at, froze)
        if self.phase == Phase.PAUSED:
            f_ref, _, _ = self.ref.reference(self._pause_t)
            return SequencerState(self.phase, self.active, f_ref, np.zeros(2), self.stopped_at, froze)
        f_ref, fdot_ref, _ = self.ref.reference(t)
        if self.phase == Phase.SWITCHING:
            fdot_ref = np.zeros(2)
        return SequencerState(self.phase, self.active, f_ref, fdot_ref, self.stopped_at, froze)

    def update(self, t: float, active_of_features: int | None = None, f=None) -> SequencerState:
        """Advance at time ``t`` with the fresh features ``f`` of module ``active_of_features``
        (or ``None`` when no fresh frame arrived)."""
        fresh = f is not None and active_of_features is not None
        if self.phase in (Phase.GROWING, Phase.SETTLING):
            st = self.ref.update(t, f if fresh and active_of_features == self.active else None)
            if st.done:
                self.phase = Phase.HOLDING
            elif st.switch_due:
                self.phase, self.stopped_at = Phase.SWITCHING, t
            else:
                self.phase = Phase.GROWING if st.growing else Phase.SETTLING
            return self._state(t)
        if self.phase == Phase.SWITCHING:
            froze = False
            if self.active == self.ref.active and t - self.stopped_at >= self.config.switch_settle_s - 1e-9:
                self.active += 1  # module active-1 is frozen now; wait for module active's features
                froze = True
                # The caller may answer with the new module's features at once (one process).
            if self.active != self.ref.active and fresh and active_of_features == self.active:
                self.ref.advance(t, float(f[0]))
                self.phase, self.stopped_at = Phase.GROWING, None
            return self._state(t, froze)
        return self._state(t)


#: The image-space IK's settings; reference_tool's preview uses the same ones as the generator.
IK_PARAMETERS: tuple[Param, ...] = (
    Param("ik_margin", 0.08, DIMENSIONLESS, "fraction of the tendon range kept free at each end by the IK",
          low=0.0, high=0.5),
    Param("clearance_px", 0.0, "px", "obstacle clearance kept by the IK", low=0.0),
    *params_of(TendonGeometry),
    Param("image_width_px", 1280.0, "px", "camera image width (goals are checked against it)", low=1.0),
    Param("image_height_px", 720.0, "px", "camera image height (goals are checked against it)", low=1.0),
)

#: reference_generator's parameters.
GENERATOR_PARAMETERS: tuple[Param, ...] = (
    N_MODULES,
    Param("control_rate_hz", 10.0, "Hz", "reference rate", low=0.1, high=1000.0),
    Param("auto_start", True, NOT_A_NUMBER, "start growing as soon as a goal is accepted"),
    *params_of(ReferenceConfig),
    *params_of(SequencerConfig),
    *IK_PARAMETERS,
    OBSTACLES,
    parameter(params_of(ShrinkRule), "shrink_tol_mm"),
    TENDON_STATE_TIMEOUT,
    Param("stall_time_s", 3.0, "s", "held at a tendon limit this long while settling: re-plan", low=0.0),
    Param("replan_margin_step", 0.05, DIMENSIONLESS, "IK margin added to a stalled module per re-plan", low=0.0),
    Param("max_replans", 3, DIMENSIONLESS, "re-plans per module", low=0),
    *MOUNTS,
)
