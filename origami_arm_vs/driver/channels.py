"""Logical tendon channels ↔ motor channels: gain, sign, zero and software limits (no I/O, no ROS).

Logical channel ``i`` (doc/design.md §5 order: m1 tendon 1, m1 tendons 2+3, m2 tendon 1, m2 tendons 2+3)
drives motor ``i``. With ``c`` encoder counts per mm (from the board's INFO)::

    motor velocity (counts/s) = sign_i · gain_i · c · v_i (mm/s)
    tendon length (mm)        = zero_i + sign_i · counts_i / (gain_i · c)

``gain`` is the motor travel per mm of tendon (pulley/gear calibration, 1 = direct), ``sign`` is
+1 or −1 (motor wired the other way round), ``zero`` the tendon length at count 0. Each of these
and the limits is one value per channel, or one value for every channel (:meth:`ChannelMap.for_channels`):
an arm of N modules has 2·N channels, named by :func:`channel_names`.

Software limits: a command that would drive a tendon past ``[min_mm, max_mm]`` is refused (that
channel is set to 0) when the tendon, moving at the larger of the commanded and the measured
speed in that direction, would reach the limit within ``lookahead_s``. The look-ahead must cover
the motor lag (≈ τ), the telemetry period and the command period, so that a refused channel
stops inside its limits; motion back into the range is always allowed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.parameters import DIMENSIONLESS, param


def channel_names(n_modules: int) -> list[str]:
    """The logical channels' names in order: ``m<i>_tendon1``, ``m<i>_tendons23`` for module i = 1..N
    (the JointState names of ``tendons/state``)."""
    return [f"m{i + 1}_{c}" for i in range(int(n_modules)) for c in ("tendon1", "tendons23")]


#: The per-channel fields and their parameter names (for messages a user can act on).
PER_CHANNEL = {"gain": "channel_gain", "sign": "channel_sign", "zero_length_mm": "zero_length_mm",
               "min_mm": "tendon_min_mm", "max_mm": "tendon_max_mm"}


@dataclass(frozen=True)
class ChannelMap:
    """Per-channel fields: one value per channel, or one value for every channel."""

    gain: tuple[float, ...] = param((1.0,), DIMENSIONLESS, "motor mm per tendon mm: one per channel, or one for all",
                                    gt=0.0, name="channel_gain")
    sign: tuple[int, ...] = param((1,), DIMENSIONLESS, "+1 or -1 (motor direction): one per channel, or one for all",
                                  low=-1, high=1, name="channel_sign")
    zero_length_mm: tuple[float, ...] = param((80.0,), "mm", "tendon length at encoder count 0: one per channel, "
                                              "or one for all")
    min_mm: tuple[float, ...] = param((80.0,), "mm", "software lower limit, inside the hard stops: one per channel, "
                                      "or one for all", name="tendon_min_mm")
    max_mm: tuple[float, ...] = param((200.0,), "mm", "software upper limit, inside the hard stops: one per "
                                      "channel, or one for all", name="tendon_max_mm")
    lookahead_s: float = param(0.3, "s", "refuse a command that reaches a limit within this", low=0.0,
                               name="limit_lookahead_s")

    def __post_init__(self):
        n = max(len(getattr(self, f)) for f in PER_CHANNEL)
        for f, name in PER_CHANNEL.items():
            if len(getattr(self, f)) not in (1, n):
                raise ConfigurationError(f"{name} needs 1 value (every channel) or {n} (one per channel, like the "
                                         f"longest of them), got {list(getattr(self, f))}")
        object.__setattr__(self, "gain", tuple(float(g) for g in self.gain))
        object.__setattr__(self, "sign", tuple(int(s) for s in self.sign))
        if not all(math.isfinite(g) and g > 0 for g in self.gain):
            raise ConfigurationError(f"channel gains must be finite and > 0, got {list(self.gain)}")
        if not all(s in (-1, 1) for s in self.sign):
            raise ConfigurationError(f"channel signs must be +1 or -1, got {list(self.sign)}")
        lows, highs = (v * (n // len(v)) for v in (self.min_mm, self.max_mm))   # one for all → each channel
        for lo, hi in zip(lows, highs):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ConfigurationError(f"need finite min_mm < max_mm per channel, "
                                         f"got {list(self.min_mm)}, {list(self.max_mm)}")
        if not all(math.isfinite(z) for z in self.zero_length_mm):
            raise ConfigurationError(f"zero_length_mm must be finite, got {list(self.zero_length_mm)}")
        if not (math.isfinite(self.lookahead_s) and self.lookahead_s >= 0):
            raise ConfigurationError(f"limit look-ahead must be >= 0 s, got {self.lookahead_s}")

    @property
    def n(self) -> int:
        """Channels this map covers (1 while every field still holds one value for all)."""
        return max(len(getattr(self, f)) for f in PER_CHANNEL)

    def for_channels(self, n: int) -> "ChannelMap":
        """This map on ``n`` channels (2 per module): a field of one value applies to every channel,
        a field of ``n`` values is kept; raises :class:`ConfigurationError` for any other count."""
        wrong = {name: list(getattr(self, f)) for f, name in PER_CHANNEL.items() if len(getattr(self, f)) not in (1, n)}
        if wrong:
            raise ConfigurationError(f"the arm has {n} tendon channels (2 per module): give 1 value (every channel) "
                                     f"or {n}, got " + "; ".join(f"{k} = {v}" for k, v in wrong.items()))
        return replace(self, **{f: tuple(getattr(self, f)) * n if len(getattr(self, f)) == 1 else getattr(self, f)
                                for f in PER_CHANNEL})

    def _scale(self, counts_per_mm: float) -> np.ndarray:
        return np.asarray(self.sign, dtype=float) * np.asarray(self.gain) * float(counts_per_mm)

    def to_counts_per_s(self, v_mm_s, counts_per_mm: float) -> tuple[int, ...]:
        v = np.asarray(v_mm_s, dtype=float) * self._scale(counts_per_mm)
        return tuple(int(x) for x in np.clip(np.round(v), -2**31, 2**31 - 1))

    def lengths_mm(self, counts, counts_per_mm: float) -> np.ndarray:
        return np.asarray(self.zero_length_mm) + np.asarray(counts, dtype=float) / self._scale(counts_per_mm)

    def velocities_mm_s(self, counts_s, counts_per_mm: float) -> np.ndarray:
        return np.asarray(counts_s, dtype=float) / self._scale(counts_per_mm)

    def check_command(self, v_mm_s) -> np.ndarray:
        v = np.asarray(v_mm_s, dtype=float)
        if v.shape != (self.n,) or not np.all(np.isfinite(v)):
            raise InvalidInputError(f"tendon command needs {self.n} finite velocities (mm/s), got "
                                    f"{np.asarray(v_mm_s).ravel().tolist()[:8]}")
        return v

    def limit(self, v_mm_s, lengths_mm, velocities_mm_s) -> tuple[np.ndarray, np.ndarray]:
        """``(allowed command, refused mask)``: refused channels are set to 0 (see module doc)."""
        v = self.check_command(v_mm_s)
        L = np.asarray(lengths_mm, dtype=float)
        vm = np.asarray(velocities_mm_s, dtype=float)
        h = self.lookahead_s
        up = (v > 0) & (L + np.maximum(v, vm) * h >= np.asarray(self.max_mm))
        down = (v < 0) & (L + np.minimum(v, vm) * h <= np.asarray(self.min_mm))
        refused = up | down
        return np.where(refused, 0.0, v), refused
