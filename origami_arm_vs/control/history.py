"""The commands a servo applied, as a piecewise-constant function of time, and its integral.

Both servos (:mod:`origami_arm_vs.control.servo`, :mod:`origami_arm_vs.control.tip_align`) pair a
measured feature change between two frames with ``∫ v dt`` over the frames' capture stamps. Command
``k`` holds from its time ``t_k`` until ``t_{k+1}`` (the newest one for ever).

Why a class of its own: the integral used to walk the whole history (up to 512 commands) on every
call, a few times per frame; that walk was ~10 % of the one-process loop's time. Commands arrive
in time order, so the first one that can overlap ``[t0, t1]`` is found by bisection and the sum
stops at ``t1``. The terms are the same and summed in the same order, so the result is the same to
the last bit. A history pushed out of time order (a clock that jumped back) falls back to the full
walk, which is what the integral means for any order.

Units: whatever the caller uses (s and mm/s in the servos).
"""

from __future__ import annotations

import bisect
import math

import numpy as np


class CommandHistory:
    """Commands ``v`` (arrays of one length) applied from times ``t`` (s).

    ``max_items``: once there are more, only the newest ``keep_items`` are kept (the servos keep a
    rolling 512; the tip aligner drops to 256 at 512).
    """

    def __init__(self, max_items: int = 512, keep_items: int | None = None):
        self.max_items = int(max_items)
        self.keep_items = self.max_items if keep_items is None else int(keep_items)
        self._times: list[float] = []
        self._values: list[tuple[float, ...]] = []   # as floats: the integral sums them in Python
        self._ordered = True

    def __len__(self) -> int:
        return len(self._times)

    @property
    def items(self) -> list[tuple[float, np.ndarray]]:
        """``[(t, v), ...]`` oldest first (a copy)."""
        return [(t, np.array(v)) for t, v in zip(self._times, self._values)]

    def push(self, t: float, v) -> None:
        """Command ``v`` applies from ``t`` on (a copy of ``v`` is kept)."""
        t = float(t)
        if self._times and t < self._times[-1]:
            self._ordered = False
        self._times.append(t)
        self._values.append(tuple(np.asarray(v, dtype=float).reshape(-1).tolist()))
        if len(self._times) > self.max_items:
            del self._times[:-self.keep_items]
            del self._values[:-self.keep_items]

    def integral(self, t0: float, t1: float, size: int) -> np.ndarray:
        """``∫ v dt`` over ``[t0, t1]`` (zeros of length ``size`` when ``t1 <= t0`` or nothing overlaps)."""
        total = [0.0] * size
        if t1 <= t0:
            return np.array(total)
        times, values = self._times, self._values
        n = len(times)
        # Commands before the last one starting at or before t0 end by t0: they add nothing.
        start = max(bisect.bisect_right(times, t0) - 1, 0) if self._ordered else 0
        for k in range(start, n):
            ts = times[k]
            if self._ordered and ts >= t1:
                break
            te = times[k + 1] if k + 1 < n else math.inf
            a, b = max(ts, t0), min(te, t1)
            if b > a:
                # Elementwise as numpy's total += v * (b - a): same products, same order of sums.
                d = b - a
                total = [x + y * d for x, y in zip(total, values[k])]
        return np.array(total)
