"""The fault soak's rules: which faults, when, and the invariants judged from what was recorded.

``make soak`` (evaluation/soak_run.py) runs the sim (and hil) graph as users run it, grows the arm to a
sequence of random goals and injects faults while it grows; this module is its core, no ROS: the
fault schedule, the checks of every invariant over the recorded streams, and the report. Every
check is a plain function of recorded samples, so a test can feed it a violation and see it
counted (test/test_soak.py).

Times: ``wall`` = the soak's monotonic clock (s), ``stamp`` = ROS time (s, capture stamps for
measurements); a fault's injection and the /diagnostics statuses are compared on the system clock
(ROS time here), the status by its own header stamp. A graph's simulated time is its wall time:
the simulator runs in real time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

#: Camera faults (sim/faults.py kinds), then the process and input faults the soak makes itself.
CAMERA_FAULTS = ("occlude_ee", "occlude_base", "drop_frames", "freeze_camera", "stamp_jump")
FAULT_KINDS = CAMERA_FAULTS + ("kill_node", "garbage")
#: The nodes a kill_node fault picks from, in turn. arm_simulator is the plant (camera + arm) and
#: is not killed: on a rig there is no such process, and a respawned plant would start shrunk.
KILLED_NODES = ("arc_fitter", "reference_generator", "servo_controller")
#: The hil profile's graph adds the board emulator killed and restarted (a board power cycle; the
#: launcher's child ``tendon_emulator`` keeps its positions, as absolute encoders do).
HIL_FAULT_KINDS = FAULT_KINDS + ("kill_board",)
BOARD_CHILD = "tendon_emulator"
#: A fault must show on /diagnostics (a status at WARN or worse) within this long (s).
SHOWN_WITHIN_S = 1.0
#: Which node's status must show each fault (a killed node is shown by the node downstream of it).
SHOWN_BY = {"occlude_ee": ("arc_fitter",), "occlude_base": ("arc_fitter",), "drop_frames": ("arc_fitter",),
            "freeze_camera": ("arc_fitter",), "stamp_jump": ("arc_fitter",),
            "kill_arc_fitter": ("servo_controller",), "kill_reference_generator": ("servo_controller",),
            "kill_servo_controller": ("arm_simulator", "tendon_driver"), "kill_board": ("tendon_driver",),
            "garbage": ("arc_fitter", "servo_controller", "arm_simulator")}
#: Statuses of ControllerState that command motion from image measurements (SHRINKING moves in
#: tendon space from tendon state, the others command zero).
MOVING_FROM_IMAGES = (0, 8)   # STATUS_OK, STATUS_ALIGNING
#: A measurement stamped this far ahead of its command is not "recent" either (the clock jumped).
FUTURE_TOLERANCE_S = 0.2

INVARIANTS = ("non_finite_command", "command_over_v_max", "tendon_length_outside_limits",
              "command_on_stale_data", "fault_not_on_diagnostics_within_1s",
              "jacobian_update_from_occluded_frame", "node_left_dead")


@dataclass(frozen=True)
class PlannedFault:
    """One fault: ``kind`` of :data:`FAULT_KINDS`, ``duration_s``, ``value`` (stamp_jump: the stamp
    offset, s), ``node`` (kill_node: which)."""

    kind: str
    duration_s: float = 0.0
    value: float = 0.0
    node: str = ""

    @property
    def label(self) -> str:
        return f"kill_{self.node}" if self.kind == "kill_node" else self.kind


def make_fault(kind: str, rng: np.random.Generator, kills_so_far: int) -> PlannedFault:
    """A fault of ``kind`` with drawn parameters: occlusions and a frozen camera 0.5–3 s, dropped
    frames 0.5–2 s (a burst: a shorter gap is within arc_fitter's frame_timeout_s), a stamp jump
    of ±1–30 s for 0.5–2 s, 1 s of garbage; killed nodes in turn."""
    if kind == "kill_node":
        return PlannedFault(kind, node=KILLED_NODES[kills_so_far % len(KILLED_NODES)])
    if kind == "stamp_jump":
        return PlannedFault(kind, float(rng.uniform(0.5, 2.0)), float(rng.choice([-1.0, 1.0]) * rng.uniform(1.0, 30.0)))
    if kind == "garbage":
        return PlannedFault(kind, 1.0)
    if kind == "kill_board":
        return PlannedFault(kind, node=BOARD_CHILD)
    if kind not in FAULT_KINDS:
        raise ValueError(f"unknown fault kind {kind!r}: one of {HIL_FAULT_KINDS}")
    lo, hi = 0.5, (2.0 if kind == "drop_frames" else 3.0)
    return PlannedFault(kind, float(rng.uniform(lo, hi)))


# ----------------------------------------------------------------------------------- invariants
def non_finite_commands(commands: Iterable[Sequence[float]]) -> int:
    return sum(1 for c in commands if not np.all(np.isfinite(np.asarray(c, dtype=float))))


def commands_over(commands: Iterable[Sequence[float]], v_max_mm_s: float, eps: float = 1e-9) -> int:
    return sum(1 for c in commands if np.any(np.abs(np.asarray(c, dtype=float)) > v_max_mm_s + eps))


def lengths_outside(states: Iterable[Sequence[float]], lo_mm: float, hi_mm: float, eps_mm: float = 1e-6) -> int:
    """True tendon lengths (the simulator's, mm) outside the actuator's limits."""
    return sum(1 for L in states if np.any(np.asarray(L) < lo_mm - eps_mm) or np.any(np.asarray(L) > hi_mm + eps_mm))


def commands_on_stale_data(controller_states: Iterable[dict], max_age_s: float) -> int:
    """Control steps that moved the arm from an image measurement older than ``max_age_s`` (or
    stamped from the future) — ControllerState ``stamp``, ``measurement_stamp``, ``status``."""
    bad = 0
    for cs in controller_states:
        if cs["status"] not in MOVING_FROM_IMAGES or cs["measurement_stamp"] <= 0.0:
            continue
        age = cs["stamp"] - cs["measurement_stamp"]
        if age > max_age_s + 1e-6 or age < -FUTURE_TOLERANCE_S:
            bad += 1
    return bad


def jacobian_updates_in(controller_states: Iterable[dict], windows: Sequence[tuple[float, float]]) -> int:
    """Broyden updates (``updated``) from a frame whose capture stamp lies in an occlusion window
    ``[start, end)`` (capture stamps, s)."""
    return sum(1 for cs in controller_states if cs["updated"]
               and any(a <= cs["measurement_stamp"] < b for a, b in windows))


def shown_on_diagnostics(fault_wall_s: float, nodes: Sequence[str], diagnostics: Sequence[tuple[float, str, int]],
                         within_s: float = SHOWN_WITHIN_S) -> float | None:
    """Delay (s) until one of ``nodes`` reported WARN or worse after ``fault_wall_s``, if within
    ``within_s``; ``diagnostics`` = ``(stamp s, status name, level)``, status names ``"<node>: …"``,
    stamped by the sender on the same clock as ``fault_wall_s``."""
    for wall, _, level in _statuses_of(nodes, diagnostics):
        if fault_wall_s <= wall <= fault_wall_s + within_s and level >= 1:
            return wall - fault_wall_s
    return None


def _statuses_of(nodes: Sequence[str], diagnostics):
    """The ``(stamp, name, level)`` statuses sent by one of ``nodes`` (names ``"<node>: …"``)."""
    return [d for d in diagnostics if d[1].split(":")[0] in nodes]


def window_closed(fault_wall_s: float, nodes: Sequence[str], diagnostics: Sequence[tuple[float, str, int]],
                  within_s: float = SHOWN_WITHIN_S) -> bool:
    """Whether :func:`shown_on_diagnostics` can be judged: one of ``nodes`` has sent a status stamped
    after the window. Each publisher's statuses arrive in order and every node sends one at least
    every second, so a recorder that fell behind (a loaded machine) has by then seen all of the
    window, and an answer of None means late, not not yet arrived."""
    return any(wall > fault_wall_s + within_s for wall, _, _ in _statuses_of(nodes, diagnostics))


def statuses_after(fault_wall_s: float, nodes: Sequence[str], diagnostics: Sequence[tuple[float, str, int]],
                   limit: int = 6) -> list[str]:
    """What ``nodes`` said from 0.5 s before the fault on, for the report: ``"+0.42 s <name> level 1"``."""
    return [f"{wall - fault_wall_s:+.2f} s {name} level {level}"
            for wall, name, level in _statuses_of(nodes, diagnostics) if wall > fault_wall_s - 0.5][:limit]


@dataclass
class FaultOutcome:
    """What one injected fault did: its label, whether and how fast it showed, and the goal after it."""

    label: str
    shown_after_s: float | None
    outcome: str = "pending"       # reached | reached_after_resend | failed_with_reason | not_recovered


@dataclass
class GraphResult:
    """One graph's soak, as the runner records it (plain values: JSON-ready)."""

    graph: int
    sim_s: float
    goals: int = 0
    goals_reached: int = 0
    goals_failed_with_reason: int = 0
    resends: int = 0
    faults: list = field(default_factory=list)          # FaultOutcome as dicts
    invariants: dict = field(default_factory=dict)      # name → violations
    notes: list = field(default_factory=list)


def combine(results: Sequence[dict]) -> dict:
    """soak.json: the totals over graphs, the invariants summed, the per-kind table's rows."""
    inv = {k: sum(r["invariants"].get(k, 0) for r in results) for k in INVARIANTS}
    faults = [f for r in results for f in r["faults"]]
    recovered = sum(1 for f in faults if f["outcome"] in ("reached", "reached_after_resend", "failed_with_reason"))
    kinds = {}
    for f in faults:
        row = kinds.setdefault(f["label"], {"injected": 0, "shown_within_1s": 0, "worst_shown_s": 0.0,
                                            "reached": 0, "reached_after_resend": 0, "failed_with_reason": 0,
                                            "not_recovered": 0})
        row["injected"] += 1
        if f["shown_after_s"] is not None:
            row["shown_within_1s"] += 1
            row["worst_shown_s"] = max(row["worst_shown_s"], f["shown_after_s"])
        row[f["outcome"] if f["outcome"] in row else "not_recovered"] += 1
    return {"graphs": len(results), "sim_minutes": round(sum(r["sim_s"] for r in results) / 60.0, 2),
            "faults": len(faults), "goals": sum(r["goals"] for r in results),
            "goals_reached": sum(r["goals_reached"] for r in results),
            "goals_failed_with_reason": sum(r["goals_failed_with_reason"] for r in results),
            "recovered": recovered, "invariants": inv, "per_kind": kinds,
            "notes": [n for r in results for n in r.get("notes", [])]}


def passed(summary: dict, min_faults: int = 50) -> tuple[bool, list[str]]:
    """Whether a soak passes (every invariant 0, every fault recovered, at least ``min_faults``), and why not."""
    why = [f"{k}: {v} violation(s)" for k, v in summary["invariants"].items() if v]
    if summary["faults"] < min_faults:
        why.append(f"only {summary['faults']} faults injected (need {min_faults})")
    if summary["recovered"] < summary["faults"]:
        why.append(f"{summary['faults'] - summary['recovered']} fault(s) not recovered from")
    return not why, why


def report_markdown(summary: dict, command: str, wall_s: float) -> str:
    """doc/soak/report.md from :func:`combine`'s summary."""
    ok, why = passed(summary)
    lines = ["# Fault soak", "",
             f"`{command}`: {summary['graphs']} graph(s) side by side, {summary['sim_minutes']:.1f} simulated "
             f"minutes in {wall_s / 60.0:.1f} min of wall time; {summary['faults']} faults injected while the arm grew "
             f"to {summary['goals']} random goals ({summary['goals_reached']} reached, "
             f"{summary['goals_failed_with_reason']} failed with a reason). "
             + ("**Passed.**" if ok else "**Not passed:** " + "; ".join(why)), "",
             "## Invariants (violations)", "", "| invariant | violations |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in summary["invariants"].items()]
    lines += ["", "## Per fault kind", "",
              "| fault | injected | on /diagnostics ≤ 1 s | worst delay (s) | goal reached | reached after re-send | "
              "failed with reason | not recovered |", "|---|---|---|---|---|---|---|---|"]
    for kind, r in sorted(summary["per_kind"].items()):
        lines.append(f"| {kind} | {r['injected']} | {r['shown_within_1s']} | {r['worst_shown_s']:.2f} | {r['reached']} "
                     f"| {r['reached_after_resend']} | {r['failed_with_reason']} | {r['not_recovered']} |")
    if summary["notes"]:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in summary["notes"]]
    lines += ["", "How each fault is injected and each outcome judged: the docstring of "
              "origami_arm_vs/evaluation/soak_run.py; the invariants: origami_arm_vs/evaluation/soak.py."]
    return "\n".join(lines) + "\n"
