"""What a node reports on ``/diagnostics``: one status per node, its level and a message a user can act on.

The levels are those of ``diagnostic_msgs/DiagnosticStatus`` (OK, WARN, ERROR, STALE), so
``rqt_robot_monitor`` or a diagnostic aggregator shows them as they are. :class:`Report` keeps a
node's current status and says when it must go out: at once when the level or message changes
(a fault is seen within one check of its first sign), else every ``period_s`` as a heartbeat (a
status that stops arriving is how a dead node shows). No ROS here; nodes/common publishes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}


@dataclass(frozen=True)
class Status:
    """One node's status: ``level`` (OK..STALE), ``message``, ``values`` (key → text)."""

    level: int
    message: str
    values: tuple[tuple[str, str], ...] = field(default=())


class Report:
    """The newest :class:`Status` of one node and when to send it.

    :meth:`set` returns True when the status must be sent now (it changed, and the last send is at
    least ``min_interval_s`` ago, so a flickering condition cannot flood the topic); :meth:`due`
    says when a heartbeat or a held-back change is due."""

    def __init__(self, period_s: float = 1.0, min_interval_s: float = 0.05):
        self.period_s = period_s
        self.min_interval_s = min_interval_s
        self.status = Status(OK, "starting")
        self.sent_at = -math.inf
        self.sent: Status | None = None

    def set(self, status: Status, now: float) -> bool:
        self.status = status
        return self.due(now)

    def due(self, now: float) -> bool:
        if self.sent is None or now - self.sent_at >= self.period_s:
            return True
        changed = (self.status.level, self.status.message) != (self.sent.level, self.sent.message)
        return changed and now - self.sent_at >= self.min_interval_s

    def mark_sent(self, now: float) -> Status:
        self.sent, self.sent_at = self.status, now
        return self.status
