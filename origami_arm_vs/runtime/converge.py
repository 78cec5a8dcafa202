"""When a launch counts as converged: growth is done, the tip alignment has finished, and the
measured tip is on the goal.

:class:`HoldDetector` is the rule the ``--watch`` helper (:mod:`origami_arm_vs.nodes.watcher`)
applies to what it receives (:func:`settled`: the reference holds its final shape and the servo is
no longer aligning the tip); :func:`tip_verdict` then judges the measured tip against the goal,
and :func:`convergence_summary` is the line it prints. Wall-clock seconds, px, degrees.
"""

from __future__ import annotations

from typing import Mapping, Optional

HOLD_S = 2.0                 #: how long the settled state must last to count as converged
TIP_TOL_PX = 3.0             #: converged: measured tip within this of the goal point (px)
TIP_TOL_DEG = 1.0            #: ... and its heading within this of the goal heading (deg)
#: ControllerState.STATUS_ALIGNING (msg_defs/msg/ControllerState.msg), kept here to stay ROS-free.
STATUS_ALIGNING = 8
#: Reference.PHASE_HOLDING (msg_defs/msg/Reference.msg).
PHASE_HOLDING = 4


def settled(ref: Optional[Mapping], state: Optional[Mapping]) -> bool:
    """Whether decoded Reference and ControllerState say the arm is in its final state: every
    module grown (PHASE_HOLDING) and the servo not aligning the tip any more. Without a controller
    state nothing is known of the tip, so it is not settled."""
    return (ref is not None and state is not None and ref["phase"] == PHASE_HOLDING
            and state["status"] != STATUS_ALIGNING)


def tip_verdict(state: Optional[Mapping], tol_px: float = TIP_TOL_PX, tol_deg: float = TIP_TOL_DEG) -> tuple[bool, str]:
    """(on the goal?, a phrase) from the controller state's measured tip error."""
    if state is None or not state.get("tip_valid"):
        return False, "tip error unknown (no end-effector measurement)"
    e, h = state["tip_error_px"], state["tip_error_deg"]
    ok = e <= tol_px and h <= tol_deg
    return ok, (f"tip {e:.2f} px, {h:.2f} deg from the goal"
                + ("" if ok else f" (OFF the goal: tolerance {tol_px:g} px, {tol_deg:g} deg)"))


class HoldDetector:
    """Converged once the phase has been 'holding' for ``hold_s`` without a contrary sample."""

    def __init__(self, hold_s: float = HOLD_S):
        self.hold_s = float(hold_s)
        self.since: Optional[float] = None

    def update(self, now: float, holding: bool) -> None:
        if not holding:
            self.since = None
        elif self.since is None:
            self.since = now

    def converged(self, now: float) -> bool:
        return self.since is not None and now - self.since >= self.hold_s


def convergence_summary(ref: Optional[Mapping], state: Optional[Mapping], hold_s: float,
                        since_s: float) -> str:
    """The one line ``--watch`` prints (decoded Reference and ControllerState, as dicts)."""
    ok, tip = tip_verdict(state)
    head = "converged" if ok else "NOT converged"
    parts = [f"{head}: {tip}; final shape held for {hold_s:g} s (from {since_s:.1f} s after the "
             "watch started)"]
    if ref is not None:
        parts.append(f"modules={ref['n_modules']} s_ref={ref['s_ref']:.1f} px "
                     f"kappa_ref={ref['kappa_ref']:.5f} 1/px")
    if state is not None:
        parts.append(f"error_s={state['error_s']:.2f} px error_kappa={state['error_kappa']:.2e} 1/px "
                     f"status={state['status']}")
    else:
        parts.append("no controller_state received")
    return "; ".join(parts)
