"""The growth rules, written once (doc/design.md §4): the one-process loop and the nodes both call them.

Three rules decide how module-by-module growth reacts to what the arm does, beside the reference
(:mod:`origami_arm_vs.control.reference`) and the phase machine
(:mod:`origami_arm_vs.control.sequencer`):

- **coast / freeze** (:class:`CoastRule`): a module stopped at a switch still coasts for a moment,
  so frames captured that soon after the stop must not give the pose it is frozen at (that pose
  becomes the next module's base); it is frozen when the sequencer moves on to the next module.
- **stall → re-plan** (:class:`StallRule`): a settling module held at a tendon limit for a while sits
  short of its target because the image-space tendon limits the IK used were optimistic
  (perspective, tendon offset); the module is re-planned with a wider IK margin, a bounded number
  of times, and otherwise the goal is out of reach.
- **Jacobian restart** (:class:`JacobianRestart`): when a module starts being servoed, its Jacobian
  estimate restarts from the nominal model's guess (paper §III-D).
- **lost growth** (:class:`LostGrowthRule`): a fitter that starts (a respawn after a crash) while
  module k > 0 grows never measured modules 1..k, so it has no base for module k + 1 and must fit
  nothing until the arm is shrunk for a new goal.

:func:`origami_arm_vs.sim.loop.run_closed_loop` and the nodes ``arc_fitter``,
``reference_generator`` and ``servo_controller`` hold their own state (timers, counters, the
active module) and ask these rules what to do with it, so the bench and the scenarios measure the
logic the nodes run. Units: s, px, 1/px, mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from origami_arm_vs.control.sequencer import Phase
from origami_arm_vs.model.tendon import nominal_jacobian

#: phases in which the active module is servoed (its reference is live); otherwise it is held still
SERVOING = (Phase.GROWING, Phase.SETTLING, Phase.HOLDING)


@dataclass(frozen=True)
class CoastRule:
    """When a frame may give the pose a finished module is frozen at."""

    coast_s: float = 0.4  #: frames captured this soon after a switch stop are not "at rest" (s)

    def coasting(self, stopped_at: float | None, stamp: float) -> bool:
        """Whether a frame captured at ``stamp`` (s) is still within the coast after the active
        module was stopped at ``stopped_at`` (s; None: not stopped)."""
        return stopped_at is not None and stamp < stopped_at + self.coast_s

    @staticmethod
    def freeze_due(n_frozen: int, active: int) -> bool:
        """Whether the module before ``active`` is finished but not yet frozen (``n_frozen`` frozen)."""
        return active == n_frozen + 1


class LostGrowthRule:
    """Whether a fitter that has just started may fit at all (see the module docstring)."""

    @staticmethod
    def lost_at_start(first_reference: bool, phase: Phase, active: int) -> bool:
        """True when the first reference a fitter hears (``first_reference``) shows module
        ``active`` (0-based) > 0 under way: the arcs of modules 0..active-1 were measured and
        frozen by an earlier run and are gone."""
        return first_reference and active > 0 and phase != Phase.IDLE

    @staticmethod
    def cleared(phase: Phase, active: int) -> bool:
        """True once the arm is back to shrunk (IDLE, module 0): fitting may start again from module 0."""
        return phase == Phase.IDLE and active <= 0


@dataclass(frozen=True)
class StallRule:
    """When a settling module held at a tendon limit is re-planned, and by how much."""

    stall_time_s: float = 3.0        #: held at a tendon limit this long while settling → re-plan (s)
    replan_margin_step: float = 0.05  #: each re-plan widens that module's IK margin by this fraction
    max_replans: int = 3             #: re-plans per module; then the goal is out of reach

    @staticmethod
    def clock(stalled_for: float, phase: Phase, at_limit: bool, dt: float) -> float:
        """The stall timer (s) after one control period of ``dt`` s: it runs only while the module
        settles at a tendon limit and restarts from zero otherwise."""
        return stalled_for + dt if (phase == Phase.SETTLING and at_limit) else 0.0

    def expired(self, stalled_for: float) -> bool:
        """Whether the stall timer (s) has reached the stall time (a re-plan is due)."""
        return stalled_for >= self.stall_time_s - 1e-9

    def may_replan(self, module: int, n_modules: int, replans_done: int) -> bool:
        """Whether a stalled ``module`` (0-based) can be re-planned, ``max_replans`` times at most:
        any but the last. A re-plan solves the IK again for modules ``module``..N-1 from the
        module's base, which needs two of them at least; the last module alone from a frozen base
        has one arc through the goal position and nothing to trade (:meth:`why_not`)."""
        return n_modules - module >= 2 and replans_done < self.max_replans

    def why_not(self, module: int, n_modules: int) -> str:
        """Why a stalled ``module`` is not re-planned (for :attr:`may_replan` False): the failure a
        user reads."""
        if n_modules - module < 2:
            return (f"module {module + 1}, the last, is held at a tendon limit short of its target: from where "
                    "the modules before it ended, the goal needs more than its real tendons allow (its tendon "
                    "offset or gain off the model's; a goal nearer the middle of the workspace is safer)")
        return (f"module {module + 1} is held at a tendon limit short of its target after {self.max_replans} "
                "re-plan(s) with wider margins: the goal is outside what the real arm reaches")

    def widened(self, margin: float) -> float:
        """The stalled module's IK margin (fraction of the tendon range) for its next plan."""
        return margin + self.replan_margin_step


@dataclass(frozen=True)
class JacobianRestart:
    """The Jacobian a module's servo restarts from when the module starts being servoed."""

    offset_mm: float = 40.0  #: nominal tendon offset of the model (mm)
    gain: float = 1.0        #: scale of the guess (1 + the gain error of an experiment)

    @staticmethod
    def due(phase: Phase, module: int, servoed: int) -> bool:
        """Whether ``module`` is to be servoed in ``phase`` but the servo runs another one (``servoed``)."""
        return phase in SERVOING and module != servoed

    def guess(self, px_per_mm: float, s_start_px: float, kappa_star_px: float) -> np.ndarray:
        """J0 (2x2, unscaled image features per mm of tendon): the nominal model at the module's
        length when it starts growing and at its target curvature (the reference holds it). The
        curvature rows scale as 1/s, so a guess taken at a longer length would make the first,
        shortest — most sensitive — seconds the most aggressive."""
        k = px_per_mm
        return self.gain * nominal_jacobian(k, self.offset_mm, s_start_px / k, kappa_star_px * k)
