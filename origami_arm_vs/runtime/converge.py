"""When a launch counts as converged: the reference has held its final shape for a while.

:class:`HoldDetector` is the rule the ``--watch`` helper (:mod:`origami_arm_vs.nodes.watcher`)
applies to the reference phase it receives; :func:`convergence_summary` is the line it prints.
Wall-clock seconds.
"""

from __future__ import annotations

from typing import Mapping, Optional

HOLD_S = 2.0                 #: how long PHASE_HOLDING must last to count as converged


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
    parts = [f"converged: reference holding for {hold_s:g} s (from {since_s:.1f} s after the "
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
