"""The checks every received package message must pass, and its fields as plain values.

The package's own topics carry the typed messages of ``origami_arm_vs_msgs`` (``msg_defs/msg/``,
doc/design.md §5). Their generated classes already refuse out-of-range integers and wrong fixed
array lengths on assignment, but they accept NaN and infinity, any length of an unbounded array
and any number in an enum field. :func:`problem` adds exactly those checks, written once for every
message type from its field names, so a sender with a bug (or a hand-made ``ros2 topic pub``) is
refused whole instead of reaching an estimator:

* every float (also inside arrays) is finite;
* a field ``x`` with constants ``X_*`` in its message (``phase`` → ``PHASE_*``, ``status`` →
  ``STATUS_*``, ``reason`` → ``REASON_*``) holds one of them;
* in a message with a count field ``n_<things>``, every array has exactly that many elements;
  a fixed array ``T[N]`` has N (checked here too, for objects that did not come from rclpy);
* a stamp's nanoseconds are in [0, 1e9); strings and unbounded arrays have sane lengths.

The functions take message objects duck-typed — rclpy's generated classes, or the dataclasses
rosbags makes for a record — and import no message package, so the core stays free of ROS
(test/test_core_imports.py). :func:`as_dict` gives the fields as plain Python values, the shape
the nodes and plots work with: a ``std_msgs/Header`` becomes ``stamp`` (s) and ``frame_id``, a
``builtin_interfaces/Time`` seconds, arrays tuples.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re

import numpy as np

from origami_arm_vs.errors import ProtocolError

#: No array of these messages is longer (modules, obstacles, corners); a longer one is garbage.
MAX_ARRAY_LEN = 255
#: Longest frame id accepted (ROS frame ids are short names).
MAX_STRING_LEN = 256

_FIXED = re.compile(r"\[(\d+)\]$")


def constants(msg_or_class) -> dict[str, int | float]:
    """The constants (``UPPER_CASE`` class attributes) of a message class or instance, by name."""
    cls = msg_or_class if isinstance(msg_or_class, type) else type(msg_or_class)
    return dict(_constants_of(cls))


# Per class, not per message: ``dir()`` of a generated class and its field table cost more than
# the checks themselves, and every node runs them on every message it receives.
@functools.lru_cache(maxsize=None)
def _constants_of(cls) -> tuple[tuple[str, int | float], ...]:
    return tuple((k, getattr(cls, k)) for k in dir(cls)
                 if k.isupper() and not k.startswith("_") and k != "SLOT_TYPES"
                 and isinstance(getattr(cls, k), (int, float)) and not isinstance(getattr(cls, k), bool))


def message_name(msg) -> str:
    """``pkg/msg/Name`` of a message (rosbags' ``__msgtype__``, else the class's module and name)."""
    name = getattr(msg, "__msgtype__", None)
    if name:
        return str(name)
    cls = type(msg)
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def _fields(msg) -> tuple[tuple[str, str | None], ...]:
    """``(name, ROS type or None)`` of every field, in definition order."""
    return _fields_of(type(msg))


@functools.lru_cache(maxsize=None)
def _fields_of(cls) -> tuple[tuple[str, str | None], ...]:
    get = getattr(cls, "get_fields_and_field_types", None)
    if get is not None:
        return tuple(get().items())
    if dataclasses.is_dataclass(cls):
        # rosbags lists the constants (UPPER_CASE) and __msgtype__ among the dataclass fields
        return tuple((f.name, None) for f in dataclasses.fields(cls) if f.name[:1].islower())
    raise ProtocolError(f"{cls.__name__} is not a ROS message")


@functools.lru_cache(maxsize=None)
def _rules_of(cls) -> tuple[tuple[str, int | None, tuple[tuple[str, int | float], ...]], ...]:
    """Per field of ``cls``: its name, the length of a fixed array ``T[N]`` (else None) and the
    constants ``FIELD_*`` its value must be one of (empty: any)."""
    consts = _constants_of(cls)
    rules = []
    for f, ros_type in _fields_of(cls):
        fixed = _FIXED.search(ros_type or "")
        rules.append((f, int(fixed[1]) if fixed else None,
                      tuple((c, x) for c, x in consts if c.startswith(f.upper() + "_"))))
    return tuple(rules)


def _is_time(v) -> bool:
    return hasattr(v, "sec") and hasattr(v, "nanosec")


def _is_header(v) -> bool:
    return hasattr(v, "stamp") and hasattr(v, "frame_id")


def _is_sequence(v) -> bool:
    return isinstance(v, (list, tuple, np.ndarray)) or type(v).__name__ == "array"


def _time_problem(where: str, t) -> str | None:
    if not 0 <= int(t.nanosec) < 1_000_000_000:
        return f"{where}.nanosec {t.nanosec} is not in [0, 1e9)"
    return None


def _value_problem(where: str, v) -> str | None:
    if _is_header(v):
        return (_time_problem(f"{where}.stamp", v.stamp)
                or (f"{where}.frame_id is longer than {MAX_STRING_LEN} characters"
                    if len(str(v.frame_id)) > MAX_STRING_LEN else None))
    if _is_time(v):
        return _time_problem(where, v)
    if isinstance(v, str):
        return f"{where} is longer than {MAX_STRING_LEN} characters" if len(v) > MAX_STRING_LEN else None
    if _is_sequence(v):
        if len(v) > MAX_ARRAY_LEN:
            return f"{where} has {len(v)} elements, more than {MAX_ARRAY_LEN}"
        if isinstance(v, np.ndarray):
            finite = v.dtype.kind != "f" or bool(np.all(np.isfinite(v)))
        else:   # the few elements of these messages: a Python loop beats building an array
            finite = all(math.isfinite(e) for e in v if isinstance(e, (float, np.floating)))
        if not finite:
            return f"{where} must be finite, got {list(v)}"
        return None
    if isinstance(v, (float, np.floating)) and not math.isfinite(v):
        return f"{where} must be finite, got {v}"
    return None


def problem(msg) -> str | None:
    """Why ``msg`` must be rejected (the first reason found), or ``None`` if it may be used."""
    cls = type(msg)
    name = cls.__name__
    rules = _rules_of(cls)
    values = {f: getattr(msg, f) for f, _, _ in rules}
    for f, fixed, allowed in rules:
        where = f"{name}.{f}"
        v = values[f]
        why = _value_problem(where, v)
        if why:
            return why
        if fixed is not None and len(v) != fixed:
            return f"{where} has {len(v)} elements, the definition {fixed}"
        if allowed and not _is_sequence(v) and v not in (x for _, x in allowed):
            return (f"{where} = {v} is none of "
                    f"{', '.join(f'{c}={x}' for c, x in sorted(allowed, key=lambda i: i[1]))}")
    counts = [f for f, _, _ in rules if f.startswith("n_") and not _is_sequence(values[f])]
    if len(counts) == 1:
        n = int(values[counts[0]])
        wrong = [f"{f} has {len(values[f])}" for f, fixed, _ in rules
                 if _is_sequence(values[f]) and fixed is None and len(values[f]) != n]
        if wrong:
            return f"{name}: {counts[0]} = {n} but " + ", ".join(wrong)
    return None


def check(msg) -> None:
    """Raise :class:`ProtocolError` naming the problem when :func:`problem` finds one."""
    why = problem(msg)
    if why:
        raise ProtocolError(why)


def time_to_s(t) -> float:
    """A ``builtin_interfaces/Time`` in seconds."""
    return int(t.sec) + int(t.nanosec) * 1e-9


def _plain(v):
    if _is_time(v):
        return time_to_s(v)
    if _is_sequence(v):
        return tuple(_plain(e) for e in v)
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, str):
        return v
    return as_dict(v)


def as_dict(msg) -> dict:
    """The fields of ``msg`` as plain values: ``header`` becomes ``stamp`` (s) and ``frame_id``,
    a ``Time`` float seconds, arrays tuples (bools stay bools), nested messages dicts.
    Call :func:`check` first: this does not validate."""
    out = {}
    for f, _ in _fields(msg):
        v = getattr(msg, f)
        if f == "header" and _is_header(v):
            out["stamp"], out["frame_id"] = time_to_s(v.stamp), str(v.frame_id)
        else:
            out[f] = _plain(v)
    return out
