"""The reference tool's tip click until arc_fitter answers it: re-sends, pairing, the page's message.

A ``tip_click`` is one reliable, volatile message: published before DDS has matched arc_fitter's
reader, it is lost without a trace. So the tool sends each click with a stamp of its own, sends
the very same message again every ``resend_s`` until a ``tip_offset_status`` echoing that stamp
arrives, at most ``resends`` times, and then tells the user what came of it. arc_fitter answers a
repeat (same stamp and point) with its first answer and does not apply it twice, so a re-send
that crossed the answer is harmless.

No ROS here (test/test_core_imports.py): the node (``nodes/reference_tool.py``) calls
:meth:`PendingTipClick.due` from a timer, :meth:`PendingTipClick.answer` from the status
subscription, and waits in the HTTP thread (:meth:`PendingTipClick.wait`).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Optional

#: What the page says for each refusal (``TipOffsetStatus.REASON_*`` without the prefix, lower case).
REASON_TEXT = {
    "no_ee_marker": "arc_fitter has not seen the end-effector marker yet",
    "already_grown": "module 1 has already grown; reset the growth and click while the arm is fully shrunk",
    "invalid_click": "arc_fitter could not use the click (not a point in the end-effector marker's plane)",
}
NO_ANSWER = "no answer from arc_fitter: is it running?"
SUPERSEDED = "superseded by a newer tip click"


@dataclass(frozen=True)
class TipAnswer:
    """arc_fitter's answer (a decoded ``TipOffsetStatus``) to one click, as the page needs it."""

    accepted: bool
    reason: str                      # REASON_* name without the prefix, lower case ("none" when accepted)
    module: int                      # 0-based
    offset_mm: tuple[float, float]   # mm, in the end-effector marker frame
    saved: bool                      # written to arc_fitter's tip_offset_file


def all_tips_set(answer: Optional[TipAnswer], n_modules: int) -> bool:
    """Whether an accepted click for ``answer.module`` was the last of the ``n_modules - 1`` tips
    (arc_fitter sets them in order from module 1's, vision/shape.py ``next_tip_module``)."""
    return answer is not None and answer.accepted and answer.module + 1 >= n_modules - 1


def next_step(answer: TipAnswer, n_modules: int) -> str:
    """What an accepted click set and what the user clicks next, in words (modules 1-based)."""
    tips, k = n_modules - 1, answer.module + 1
    if all_tips_set(answer, n_modules):
        return f"module {k}'s tip set; all {tips} tips set" if tips > 1 else f"module {k}'s tip set; all tips set"
    return f"module {k}'s tip set; now click module {k + 1}'s tip"


def message(answer: Optional[TipAnswer], superseded: bool = False, n_modules: int = 2) -> str:
    """The page's one line for the outcome of a click (``None``: no answer after every re-send);
    ``n_modules``: the arm's, for what to click next."""
    if superseded:
        return SUPERSEDED
    if answer is None:
        return NO_ANSWER
    if answer.accepted:
        where = "saved" if answer.saved else "not saved to a file"
        return (f"tip offset set: {answer.offset_mm[0]:.1f}, {answer.offset_mm[1]:.1f} mm "
                f"(end-effector marker frame; {where}) — {next_step(answer, n_modules)}")
    return "tip click refused: " + REASON_TEXT.get(answer.reason, answer.reason.replace("_", " "))


class PendingTipClick:
    """One click sent and not yet settled. ``stamp`` is its ``(sec, nanosec)``, the pairing key;
    times are monotonic seconds. Thread-safe: the timer, the subscription and the HTTP thread
    share it."""

    def __init__(self, stamp: tuple[int, int], now: float, resend_s: float, resends: int, n_modules: int = 2):
        if not resend_s > 0 or resends < 0:
            raise ValueError(f"resend_s must be > 0 and resends >= 0, got {resend_s}, {resends}")
        self.n_modules = int(n_modules)      # the arm's: what the message says to click next
        self.stamp = (int(stamp[0]), int(stamp[1]))
        self.resend_s = float(resend_s)
        self.resends = int(resends)
        self.sends = 1                       # the first publication is the caller's
        self._next = now + self.resend_s
        self._lock = threading.Lock()
        self._done = threading.Event()
        self.answer_: Optional[TipAnswer] = None
        self.superseded = False

    @property
    def settled(self) -> bool:
        return self._done.is_set()

    def due(self, now: float) -> bool:
        """Whether to publish the click again now; after the last re-send's wait it settles with
        no answer. Call it periodically (more often than ``resend_s``)."""
        with self._lock:
            if self._done.is_set() or now < self._next:
                return False
            if self.sends > self.resends:
                self._done.set()
                return False
            self.sends += 1
            # On the original cadence (a late timer tick must not push every later re-send back),
            # but never two sends in a row after a long stall.
            self._next += self.resend_s
            if self._next <= now:
                self._next = now + self.resend_s
            return True

    def answer(self, click_stamp: tuple[int, int], answer: TipAnswer) -> bool:
        """Take an answer if it is for this click (and the first one); return whether it was."""
        with self._lock:
            if self._done.is_set() or (int(click_stamp[0]), int(click_stamp[1])) != self.stamp:
                return False
            self.answer_ = answer
            self._done.set()
            return True

    def supersede(self) -> None:
        """A newer click replaces this one: stop re-sending, settle without an answer."""
        self._give_up(superseded=True)

    def expire(self) -> None:
        """Stop re-sending and settle with no answer (the waiter's own bound ran out first)."""
        self._give_up(superseded=False)

    def _give_up(self, superseded: bool) -> None:
        with self._lock:
            if not self._done.is_set():
                self.superseded = superseded
                self._done.set()

    @property
    def longest_wait_s(self) -> float:
        """From the first publication to the no-answer verdict (s), timer jitter aside."""
        return (self.resends + 1) * self.resend_s

    @property
    def wait_bound_s(self) -> float:
        """How long a waiter waits at most before it gives up itself (:meth:`expire`): the longest
        wait with room for a timer that runs late on a loaded machine."""
        return 1.5 * self.longest_wait_s + 2.0

    def wait(self, timeout_s: float) -> bool:
        """Block (an HTTP thread, never a ROS callback) until settled or ``timeout_s``; whether settled."""
        return self._done.wait(max(0.0, timeout_s))

    def message(self) -> str:
        return message(self.answer_, self.superseded, self.n_modules)

    @property
    def all_set(self) -> bool:
        """Answered, accepted, and that was the last module tip (the page leaves tip mode)."""
        return all_tips_set(self.answer_, self.n_modules)
