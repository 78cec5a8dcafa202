"""``python -m origami_arm_vs.evaluation.headline`` (part of ``make bench``): the headline of issue 12 —
three controllers on rigs drawn from the randomized family, judged as the user sees them.

Rigs: :func:`origami_arm_vs.sim.rig_family.draw_rig` with the default :class:`FamilyRanges`, rig
``k`` of ``--seed`` (default 0) for ``k < --goals`` (default 50): one rig and one goal each, the
goal one the drawn rig itself reaches. Controllers, each at growth speed ×1, ×1.5 and ×2:

* ``ours`` — the growing reference and the adaptive Jacobian (:func:`run_closed_loop` with
  :func:`variant_config` ``"ours"``);
* ``frozen_j`` — baseline (a): the same with the Jacobian frozen at its initial guess (``eta = 0``).
  The guess is the nominal model at the nominal tendon offset and gain, while the rig's true
  offset (±20 %) and actuator gain (±25 %) are drawn per module, so J0 is structurally wrong on
  every rig (see the mirrored-camera study below for a wrong sign);
* ``direct_whole_body`` — baseline (b): :mod:`origami_arm_vs.evaluation.whole_body` (every module
  servoed to its final features at once; inner module boundaries from the simulator's truth,
  which favours it; speed factor = gain and velocity cap, see there).

Metrics: :func:`origami_arm_vs.evaluation.user_metrics.user_metrics` on every run, ground truth.
Corridors: the first ``--corridors`` rigs (default 27) are run a second time by every controller
at every speed among discs beside the desired curve
(:func:`origami_arm_vs.evaluation.bench.obstacles_beside_curve`: radius 18 px, surface 16 px from
the curve and from every body of the true arm's ideal growth, shrunk modules carried at the tip
included (:func:`~origami_arm_vs.evaluation.bench.ideal_sweep_px`), i.e. 11 px of free clearance
beyond the 5 px body radius; discs the shrunk arm touches are left out), the IK keeping
``OBSTACLE_CLEARANCE_PX`` from them. The discs are placed from the plan every controller makes
without obstacles (:func:`whole_body.settle_and_plan`), so all three meet the same discs.

**N-module section** (issue 16; ``--modules-section N``, default 3, and ``--modules-goals``,
default 20; either 0 skips it): the same controllers with the same settings at ×1 only, on rigs
``k < --modules-goals`` of ``draw_rig(ranges, seed, k, n_modules=N)`` — the same seed, but an
N-module draw is a different rig from the 2-module rig ``k``. No corridors and no mirror study.

**IK solve times** (issue 16; ``--ik-goals``, default 50, 0 skips it):
:func:`origami_arm_vs.evaluation.ik_bench.bench_ik` for N = 2..5, measured first with the
pipeline's speeds, written as ``"ik": {"goals", "rows"}`` and tabled in the report. **The loop's
cost against N** (issue 17; ``--loop-modules-goals``, default 2):
:func:`origami_arm_vs.evaluation.sim_speed.speed_by_modules`, ``"loop_by_modules": {"goals", "rows"}``.

Writes into ``--out`` (default ``doc/bench``):

* ``headline.json`` — ``{"family", "seed", "rows", "pipeline", "modules", "ik", "loop_by_modules"}``:
  one row per controller and speed
  (:data:`ROW_KEYS`; ``converged`` counts IK-refused goals as not converged, ``ik_refused`` says
  how many; ``corridor_runs`` the corridor runs judged, ``corridor_contacts`` how many of them had
  a whole-body contact; medians and worsts over the runs where the value is defined), and the
  speed of the pipeline (issue 17): ``sim_speed_x_realtime``, simulated seconds per CPU second of
  the one-process loop without rendering (:mod:`origami_arm_vs.evaluation.sim_speed`, measured
  first, before the workers start; ``--sim-speed-goals 0`` leaves it out) and ``aruco_720p_ms``
  ``{"full", "window"}``, median ms per rendered 1280x720 frame to find both markers (edge
  refinement included) on the whole frame and in windows around their last detections
  (:func:`origami_arm_vs.evaluation.bench.time_vision`; ``--vision-frames 0`` leaves it out),
  and the N-module section ``"modules": {"n_modules", "goals", "rows"}``, one row per controller
  at ×1 with the same :data:`ROW_KEYS` (``corridor_runs`` and ``corridor_contacts`` 0; left out
  when the section is skipped);
* ``headline_results.json`` — every run's numbers (rig draw, metrics, wall and CPU time), the
  per-row extras (failures, final body deviation, broken runs), the mirrored-camera study and,
  under ``"modules": {"n_modules", "goals", "row_extras", "runs"}``, the N-module section's;
* ``headline.md`` with ``headline_tip.png`` and ``headline_body.png`` — the report (the figures
  are of the 2-module runs; the N-module section is a table).

With ``--update-readme FILE`` the table between FILE's ``<!-- bench:headline -->`` markers is
rebuilt from ``headline.json`` (:func:`readme_table`). ``--render-only`` rebuilds the report and
the table from the files of an earlier run.

**Mirrored or rolled camera** (issue 12 item 6a; ``--mirror-rigs``, default 5): the family draws
any camera roll but never a mirrored image (a mirror would need a negative focal length or a
camera behind the plane; the pinhole camera accepts neither). A roll leaves ``s`` and the signed
curvature of an image arc unchanged, so the nominal J0 is the same for every roll; a mirror flips
the curvature's sign. The study runs ours and frozen_j at ×1 on the first rigs (i) with the rig's
camera rolled a further 180° (goal re-imaged), J0 nominal, and (ii) with J0 built for a mirrored
camera — the curvature row of the nominal guess negated, at the mirrored target curvature — on
the drawn (unmirrored) rig. The one-process loop has no hook for another J0, so (ii) swaps the
restart rule's class in :mod:`origami_arm_vs.sim.loop` for the duration of the run, in the worker
process (evaluation only; nothing else is changed).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import multiprocessing
import os
import pathlib
import sys
import time
import traceback

import numpy as np

from origami_arm_vs.control.grow import JacobianRestart
from origami_arm_vs.evaluation.baselines import variant_config
from origami_arm_vs.evaluation.bench import OBSTACLE_CLEARANCE_PX, OBSTACLE_GAP_PX, OBSTACLE_RADIUS_PX, \
    ideal_sweep_px, obstacles_beside_curve
from origami_arm_vs.evaluation.metrics import BODY_RADIUS_PX
from origami_arm_vs.evaluation.report import update_readme
from origami_arm_vs.evaluation.ik_bench import BENCH_GOALS as IK_GOALS, bench_ik, table as ik_table
from origami_arm_vs.evaluation.sim_speed import SPEED_GOALS, measure_sim_speed, speed_by_modules, summary_line
from origami_arm_vs.evaluation.sim_speed import modules_table as loop_table
from origami_arm_vs.evaluation.user_metrics import UserMetricConfig, summarize_user, user_metrics
from origami_arm_vs.evaluation.whole_body import WholeBodyConfig, run_whole_body, settle_and_plan, \
    whole_body_deviation
from origami_arm_vs.sim.loop import LoopConfig, run_closed_loop
from origami_arm_vs.sim.pinhole import PinholeCamera
from origami_arm_vs.sim.rig_family import FamilyRanges, Rig, draw_rig, image_pose, true_chain_mm
from origami_arm_vs.sim.simulator import ArmSimulator

CONTROLLERS = ("ours", "frozen_j", "direct_whole_body")
SPEEDS = (1.0, 1.5, 2.0)
LABELS = {"ours": "(c) ours: growing reference + adaptive J",
          "frozen_j": "(a) frozen J (nominal J0, no adaptation)",
          "direct_whole_body": "(b) whole-body direct shape servo (true inner tips)"}
#: The keys of a ``headline.json`` row, in order (issue 12's schema).
ROW_KEYS = ("controller", "speed", "goals", "converged", "ee_err_px", "heading_err_deg", "body_dev_px",
            "bend_overshoot_pct", "corridor_runs", "corridor_contacts", "ik_refused")
#: Row keys that are ``{"median", "worst"}`` over the runs.
STAT_KEYS = ("ee_err_px", "heading_err_deg", "body_dev_px", "bend_overshoot_pct")
MIRROR_CASES = ("roll_180", "mirror_j0")
#: The growth speed factor of the N-module section (issue 16): ×1 only.
MODULES_SPEED = 1.0
HEADLINE_FILE, RESULTS_FILE, REPORT_FILE = "headline.json", "headline_results.json", "headline.md"


# --------------------------------------------------------------------------- one run (worker)
def run_controller(controller: str, rig: Rig, speed: float, obstacles=(), clearance_px: float = 0.0,
                   loop: LoopConfig | None = None):
    """One run of ``controller`` on ``rig`` at ``speed`` × (a RunRecord)."""
    base = loop or LoopConfig()
    if controller == "direct_whole_body":
        return run_whole_body(ArmSimulator(rig.sim), rig.goal, WholeBodyConfig(base, speed), obstacles, clearance_px)
    variant = {"ours": "ours", "frozen_j": "frozen_jacobian"}.get(controller)
    if variant is None:
        raise ValueError(f"unknown controller {controller!r}; known: {', '.join(CONTROLLERS)}")
    return run_closed_loop(ArmSimulator(rig.sim), rig.goal, variant_config(base, variant, speed),
                           obstacles=obstacles, clearance_px=clearance_px)


def corridor_for(rig: Rig, loop: LoopConfig | None = None) -> tuple:
    """The discs of ``rig``'s corridor: beside the curve planned without obstacles (every
    controller's plan) and clear of the true arm's ideal growth along it, leaving out those the
    shrunk arm touches. Empty if the IK refused."""
    setup = settle_and_plan(ArmSimulator(rig.sim), rig.goal, loop or LoopConfig())
    if setup.ik is None:
        return ()
    modules = np.split(setup.start_body_px, len(setup.ik.best.arcs))   # settle_and_plan: equal points per module
    sweep = ideal_sweep_px(setup.ik.best.arcs, rig.sim, modules, setup.scales)
    return obstacles_beside_curve(setup.ik.best.arcs, setup.start_body_px, sweep_px=sweep)


def _judge(rec, rig: Rig, controller: str) -> dict:
    m = user_metrics(rec, rig.sim)
    bad = [k for k in STAT_KEYS + ("final_body_dev_px",) if m.get(k) is not None and not math.isfinite(m[k])]
    if bad:
        m["error"], m["converged"] = f"non-finite {bad}", False
        m.update({k: None for k in bad})   # undefined, not a number that poisons the medians
    m["sim_time_s"] = float(rec.t[-1]) if rec.t is not None and len(rec.t) else 0.0
    m["replans"] = len(rec.replans)
    if controller == "direct_whole_body":
        m.update(whole_body_deviation(rec, rig.sim))
    return m


def run_job(job: tuple) -> dict:
    """``(ranges, seed, k, controller, speed, corridor, loop, n_modules)`` → the run's numbers,
    JSON-ready, on rig ``k`` drawn with ``n_modules`` modules. A run that raises is reported with
    its error (not converged), never dropped."""
    ranges, seed, k, controller, speed, corridor, loop, n_modules = job
    out: dict = {"index": k, "controller": controller, "speed": speed, "corridor": bool(corridor),
                 "n_modules": int(n_modules)}
    w0, c0 = time.perf_counter(), time.process_time()
    try:
        rig = draw_rig(ranges, seed, k, n_modules=n_modules)
        if corridor:
            discs = corridor_for(rig, loop)
            out["discs"] = [[*o.centre, o.radius] for o in discs]
            rec = run_controller(controller, rig, speed, discs, OBSTACLE_CLEARANCE_PX, loop)
        else:
            out["rig"] = rig.describe()
            rec = run_controller(controller, rig, speed, loop=loop)
        out.update(_judge(rec, rig, controller))
    except Exception as exc:  # noqa: BLE001 - a broken run is a result to report, not a crash of the bench
        out.update({"converged": False, "ik_refused": False, "contacts": None,
                    "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(limit=4)})
    out["wall_time_s"] = time.perf_counter() - w0
    out["cpu_time_s"] = time.process_time() - c0
    return out


def _line(r: dict) -> str:
    def f(key, fmt="{:.2f}"):
        v = r.get(key)
        return "-" if v is None else fmt.format(v)
    state = "ok" if r.get("converged") else ("IK-refused" if r.get("ik_refused") else "NOT converged")
    why = r.get("error") or r.get("failure") or ""
    modules = f" {r['n_modules']}-module" if r.get("n_modules", 2) != 2 else ""
    head = (f"rig {r['index'] + 1}{modules} {r['controller']} x{r['speed']:g}"
            f"{' corridor' if r['corridor'] else ''}: {state}")
    if r["corridor"]:
        body = f"contacts {f('contacts', '{}')}, least clearance {f('min_clearance_px', '{:.1f}')} px"
    else:
        body = (f"tip {f('ee_err_px')} px {f('heading_err_deg')}°, body dev {f('body_dev_px', '{:.1f}')} px, "
                f"bend overshoot {f('bend_overshoot_pct', '{:.1f}')} %")
    return f"{head}; {body}; {r['wall_time_s']:.0f} s" + (f" [{why[:120]}]" if why else "")


# --------------------------------------------------------------------------- the mirror study (worker)
class _MirroredRestart(JacobianRestart):
    """J0 built for a mirrored camera: the nominal guess at the mirrored curvature, curvature row negated."""

    def guess(self, px_per_mm, s_start_px, kappa_star_px):
        return np.diag([1.0, -1.0]) @ super().guess(px_per_mm, s_start_px, -kappa_star_px)


@contextlib.contextmanager
def _mirrored_j0():
    from origami_arm_vs.sim import loop as loop_mod
    saved = loop_mod.JacobianRestart
    loop_mod.JacobianRestart = _MirroredRestart
    try:
        yield
    finally:
        loop_mod.JacobianRestart = saved


def rolled_rig(rig: Rig, extra_roll_deg: float = 180.0) -> Rig:
    """``rig`` with its camera rolled a further ``extra_roll_deg`` about the optical axis, the goal re-imaged."""
    cam = rig.sim.camera_pose
    roll = (cam.roll_deg + extra_roll_deg + 180.0) % 360.0 - 180.0
    sim = dataclasses.replace(rig.sim, camera_pose=dataclasses.replace(cam, roll_deg=roll))
    camera = PinholeCamera(sim.intrinsics, sim.camera_pose)
    goal = image_pose(camera, true_chain_mm(sim, rig.goal_lengths_mm)[-1].tip())
    return dataclasses.replace(rig, name=rig.name + "-rolled", sim=sim, goal=goal)


def run_mirror_job(job: tuple) -> dict:
    """``(ranges, seed, k, case, controller, loop)`` of the mirrored/rolled-camera study at ×1."""
    ranges, seed, k, case, controller, loop = job
    out: dict = {"index": k, "case": case, "controller": controller}
    w0 = time.perf_counter()
    try:
        rig = draw_rig(ranges, seed, k)
        if case == "roll_180":
            rig = rolled_rig(rig)
            rec = run_controller(controller, rig, 1.0, loop=loop)
        else:
            with _mirrored_j0():
                rec = run_controller(controller, rig, 1.0, loop=loop)
        out["roll_deg"] = rig.sim.camera_pose.roll_deg
        out.update(_judge(rec, rig, controller))
    except Exception as exc:  # noqa: BLE001
        out.update({"converged": False, "ik_refused": False, "error": f"{type(exc).__name__}: {exc}"})
    out["wall_time_s"] = time.perf_counter() - w0
    return out


# --------------------------------------------------------------------------- summaries
def _stat(s: dict) -> dict:
    return {"median": s["median"], "worst": s["worst"]}


def headline_row(controller: str, speed: float, runs: list[dict], corridor_runs: list[dict]) -> dict:
    """One ``headline.json`` row from the free runs and the corridor runs of one controller and
    speed: exactly :data:`ROW_KEYS`."""
    s = summarize_user(runs)
    judged = [r["contacts"] for r in corridor_runs if r.get("contacts") is not None]
    row = {"controller": controller, "speed": float(speed), "goals": s["goals"], "converged": s["converged"]}
    row.update({k: _stat(s[k]) for k in STAT_KEYS})
    row.update({"corridor_runs": len(judged), "corridor_contacts": int(sum(c > 0 for c in judged)),
                "ik_refused": s["ik_refused"]})
    return {k: row[k] for k in ROW_KEYS}


def _select(results, controller, speed, corridor):
    return [r for r in results if r["controller"] == controller and r["speed"] == speed
            and r["corridor"] == corridor]


def modules_doc(n_modules: int, goals: int, runs: list[dict], controllers=CONTROLLERS) -> dict:
    """``headline.json``'s ``"modules"``: ``{"n_modules", "goals", "rows"}``, one row per
    controller at ×1 over the section's runs, each exactly :data:`ROW_KEYS` (the section has no
    corridors: ``corridor_runs`` and ``corridor_contacts`` are 0)."""
    rows = [headline_row(c, MODULES_SPEED, _select(runs, c, MODULES_SPEED, False), []) for c in controllers]
    return {"n_modules": int(n_modules), "goals": int(goals), "rows": rows}


def headline_doc(ranges: FamilyRanges, seed: int, results: list[dict], controllers=CONTROLLERS,
                 speeds=SPEEDS, pipeline: dict | None = None, modules: dict | None = None,
                 ik: dict | None = None, loop_by_modules: dict | None = None) -> dict:
    """``headline.json``: the family's ranges, the seed, one row per controller and speed, the
    ``pipeline`` speeds when given, the N-module section (:func:`modules_doc`) when given and the
    IK solve times against N (``{"goals", "rows"}``, :func:`~origami_arm_vs.evaluation.ik_bench.bench_ik`)
    and the loop's cost against N (``{"goals", "rows"}``,
    :func:`~origami_arm_vs.evaluation.sim_speed.speed_by_modules`) when given."""
    rows = [headline_row(c, f, _select(results, c, f, False), _select(results, c, f, True))
            for f in speeds for c in controllers]
    doc = {"family": ranges.to_json(), "seed": int(seed), "rows": rows}
    if pipeline is not None:
        doc["pipeline"] = dict(pipeline)
    if modules is not None:
        doc["modules"] = dict(modules)
    if ik is not None:
        doc["ik"] = dict(ik)
    if loop_by_modules is not None:
        doc["loop_by_modules"] = dict(loop_by_modules)
    return doc


def row_extras(results: list[dict], controllers=CONTROLLERS, speeds=SPEEDS) -> dict:
    """Per ``controller@speed``: what the schema leaves out (failures, broken runs, final body
    deviation, the whole-body deviation readings, corridor convergence, times)."""
    out = {}
    for c in controllers:
        for f in speeds:
            free, cor = _select(results, c, f, False), _select(results, c, f, True)
            s = summarize_user(free)
            kinds: dict[str, int] = {}
            for r in free:
                why = r.get("error") or r.get("failure")
                if why and not r.get("converged"):
                    key = why.split(":")[0][:90]
                    kinds[key] = kinds.get(key, 0) + 1
            extra = {"final_body_dev_px": _stat(s["final_body_dev_px"]), "failures": kinds,
                     "not_converged": [r["index"] for r in free if not r.get("converged")],
                     "broken": [r["index"] for r in free + cor if "error" in r],
                     "corridor_converged": sum(bool(r.get("converged")) for r in cor),
                     "corridor_not_judged": sum(r.get("contacts") is None for r in cor),
                     "corridor_with_contact": [r["index"] for r in cor if (r.get("contacts") or 0) > 0],
                     "wall_time_s": float(sum(r["wall_time_s"] for r in free + cor)),
                     "cpu_time_s": float(sum(r.get("cpu_time_s", 0.0) for r in free + cor)),
                     "sim_time_s": float(sum(r.get("sim_time_s", 0.0) for r in free + cor))}
            for key in ("start_body_dev_px", "chained_body_dev_px"):
                vals = [r[key] for r in free if r.get(key) is not None]
                if vals:
                    extra[key] = {"median": float(np.median(vals)), "worst": float(np.max(vals))}
            out[f"{c}@{f:g}"] = extra
    return out


def mirror_summary(mirror: list[dict]) -> dict:
    """Per ``case/controller``: runs, converged, IK refused, tip error median/worst and failures."""
    out = {}
    for case in MIRROR_CASES:
        for c in ("ours", "frozen_j"):
            rs = [r for r in mirror if r["case"] == case and r["controller"] == c]
            if not rs:
                continue
            s = summarize_user(rs)
            out[f"{case}/{c}"] = {"runs": len(rs), "converged": s["converged"], "ik_refused": s["ik_refused"],
                                  "ee_err_px": _stat(s["ee_err_px"]), "heading_err_deg": _stat(s["heading_err_deg"]),
                                  "body_dev_px": _stat(s["body_dev_px"]),
                                  "failures": sorted({(r.get("error") or r.get("failure") or "").split(":")[0]
                                                      for r in rs if not r.get("converged")})}
    return out


# --------------------------------------------------------------------------- tables and report
def _f(x, spec=".2f"):
    return "—" if x is None else format(x, spec)


def _mw(stat: dict, spec=".2f") -> str:
    return f"{_f(stat['median'], spec)} / {_f(stat['worst'], spec)}"


def readme_table(headline: dict) -> str:
    """The README's headline table, every number from ``headline`` (a ``headline.json``)."""
    lines = ["| speed | controller | converged (IK refused) | tip error median / worst (px) | "
             "heading error median / worst (°) | body deviation while growing median / worst (px) | "
             "bending overshoot median / worst (% of θ*) | corridor runs with a contact |",
             "|---|---|---|---|---|---|---|---|"]
    for r in headline["rows"]:
        lines.append(
            f"| ×{r['speed']:g} | {LABELS.get(r['controller'], r['controller'])} | "
            f"{r['converged']}/{r['goals']} ({r['ik_refused']}) | {_mw(r['ee_err_px'])} | "
            f"{_mw(r['heading_err_deg'])} | {_mw(r['body_dev_px'], '.1f')} | {_mw(r['bend_overshoot_pct'], '.1f')} | "
            f"{r['corridor_contacts']}/{r['corridor_runs']} |")
    lines.append("| paper (published, not computed here) | grow-to-shape, adaptive | 8/8 desired shapes (Fig. 7) | — | "
                 "— | — | < 7 % at ×1, within 10 % at ×1.5 and ×2 (of the curvature step, not of θ*) | — |")
    return "\n".join(lines)


def _rigs(indices) -> str:
    """Rig numbers as the progress lines print them (rig n = ``draw_rig(..., index=n - 1)``)."""
    return ", ".join(str(k + 1) for k in indices) or "—"


def _failure_cell(extra: dict) -> str:
    return "; ".join(f"{k} ×{n}" for k, n in sorted(extra["failures"].items())) or "—"


def _detail_table(headline: dict, extras: dict) -> str:
    lines = ["| speed | controller | converged | rigs not converged | final body deviation median / worst "
             "(px) | corridor: converged / judged; rigs with a contact | why not converged | CPU s (all its runs) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in headline["rows"]:
        e = extras[f"{r['controller']}@{r['speed']:g}"]
        lines.append(f"| ×{r['speed']:g} | {r['controller']} | {r['converged']}/{r['goals']} | "
                     f"{_rigs(e['not_converged'])} | {_mw(e['final_body_dev_px'], '.1f')} | "
                     f"{e['corridor_converged']}/{r['corridor_runs']}; {_rigs(e['corridor_with_contact'])} | "
                     f"{_failure_cell(e)} | "
                     f"{e['cpu_time_s']:.0f} |")
    return "\n".join(lines)


def _whole_body_table(headline: dict, extras: dict) -> str:
    lines = ["| speed | body deviation (user metric) median / worst (px) | of it at the first cycle, shrunk arm "
             "median / worst (px) | against a chain of followable arcs median / worst (px) |", "|---|---|---|---|"]
    for r in headline["rows"]:
        if r["controller"] != "direct_whole_body":
            continue
        e = extras[f"{r['controller']}@{r['speed']:g}"]
        none = {"median": None, "worst": None}
        lines.append(f"| ×{r['speed']:g} | {_mw(r['body_dev_px'], '.1f')} | "
                     f"{_mw(e.get('start_body_dev_px', none), '.1f')} | "
                     f"{_mw(e.get('chained_body_dev_px', none), '.1f')} |")
    return "\n".join(lines)


def modules_table(section: dict, extras: dict | None = None) -> str:
    """The N-module section's table (``section`` is ``headline.json``'s ``"modules"``; ``extras``
    its ``row_extras`` from ``headline_results.json``, for the rigs not converged and why)."""
    lines = ["| controller | converged (IK refused) | tip error median / worst (px) | heading error median / worst (°) "
             "| body deviation while growing median / worst (px) | bending overshoot median / worst (% of θ*) | "
             "rigs not converged | why not converged |", "|---|---|---|---|---|---|---|---|"]
    for r in section["rows"]:
        e = (extras or {}).get(f"{r['controller']}@{r['speed']:g}")
        lines.append(
            f"| {LABELS.get(r['controller'], r['controller'])} | {r['converged']}/{r['goals']} ({r['ik_refused']}) | "
            f"{_mw(r['ee_err_px'])} | {_mw(r['heading_err_deg'])} | {_mw(r['body_dev_px'], '.1f')} | "
            f"{_mw(r['bend_overshoot_pct'], '.1f')} | {_rigs(e['not_converged']) if e else '—'} | "
            f"{_failure_cell(e) if e else '—'} |")
    return "\n".join(lines)


def _ik_section(headline: dict) -> str:
    ik = headline.get("ik")
    if ik is None:
        return ""   # not measured (--ik-goals 0), or the files of an older run
    return (f"\n## IK solve time against the number of modules\n\n"
            f"{ik['goals']} random feasible goals per N (each module a random length and bend inside its limits, the "
            "goal its chain's tip pose), CPU ms per solve of `model/ik_chain.solve_ik_chain` (N = 2: the closed "
            "form), and the round trip FK(IK(goal)) against the goal:\n\n" + ik_table(ik["rows"]) + "\n")


def _loop_section(headline: dict) -> str:
    by_n = headline.get("loop_by_modules")
    if by_n is None:
        return ""
    return (f"\n## The loop's cost against the number of modules\n\n"
            f"The one-process loop without rendering on {by_n['goals']} goals per N that the true arm reaches "
            "(the acceptance scenario's rig), CPU ms per simulated second; a run that did not converge counts "
            "its time too:\n\n" + loop_table(by_n["rows"]) + "\n")


def _modules_section(headline: dict, results_doc: dict) -> str:
    section = headline.get("modules")
    if section is None:
        return ""   # not run (--modules-section 0 or --modules-goals 0), or the files of an older run
    n, seed = section["n_modules"], headline["seed"]
    extras = results_doc.get("modules", {}).get("row_extras")
    return f"""
## {n} modules

The same three controllers, the same settings and the same seed at ×1 on {section['goals']} rigs of the
family drawn with {n} modules (rig n is `draw_rig(FamilyRanges(), {seed}, n - 1, n_modules={n})`, a different
arm, camera and goal from rig n above; no corridors): it shows whether each controller carries over,
untuned, from the two-module arm of the headline to a longer one.

{modules_table(section, extras)}
"""


def _mirror_table(summary: dict) -> str:
    if not summary:
        return "(not run: `--mirror-rigs 0`)"
    lines = ["| case | controller | converged | tip error median / worst (px) | heading median / worst (°) | "
             "why not converged |", "|---|---|---|---|---|---|"]
    names = {"roll_180": "camera rolled a further 180°, J0 nominal", "mirror_j0": "J0 built for a mirrored camera"}
    for key, s in summary.items():
        case, c = key.split("/")
        lines.append(f"| {names[case]} | {c} | {s['converged']}/{s['runs']} | {_mw(s['ee_err_px'])} | "
                     f"{_mw(s['heading_err_deg'])} | {'; '.join(s['failures']) or '—'} |")
    return "\n".join(lines)


def plot_headline(results: list[dict], controllers, speeds, out: pathlib.Path) -> list[pathlib.Path]:
    """``headline_tip.png`` (tip position and heading error) and ``headline_body.png`` (body
    deviation and bending overshoot): one box per controller and speed, every run a dot."""
    from origami_arm_vs.evaluation.plots import pyplot

    plt = pyplot()
    colours = {"ours": "tab:green", "frozen_j": "tab:orange", "direct_whole_body": "tab:blue"}
    paths = []
    for name, keys in (("headline_tip.png", (("ee_err_px", "tip position error (px)", 3.0),
                                             ("heading_err_deg", "tip heading error (°)", 1.0))),
                       ("headline_body.png", (("body_dev_px", "body deviation while growing (px)", 8.0),
                                              ("bend_overshoot_pct", "bending overshoot (% of θ*)", None)))):
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
        for ax, (key, title, limit) in zip(axes, keys):
            for j, c in enumerate(controllers):
                for i, f in enumerate(speeds):
                    vals = [r[key] for r in _select(results, c, f, False) if r.get(key) is not None]
                    x = i * (len(controllers) + 1) + j
                    if vals:
                        bp = ax.boxplot([vals], positions=[x], widths=0.7, patch_artist=True, showfliers=False)
                        bp["boxes"][0].set_facecolor(colours.get(c, "grey"))
                        bp["boxes"][0].set_alpha(0.5)
                        ax.plot(np.full(len(vals), x) + np.linspace(-0.2, 0.2, len(vals)), vals, ".",
                                color="k", ms=2.5, alpha=0.6)
            ax.set_xticks([i * (len(controllers) + 1) + (len(controllers) - 1) / 2 for i in range(len(speeds))],
                          [f"×{f:g}" for f in speeds])
            ax.set_xlabel("speed")
            ax.set_title(title, fontsize=10)
            ax.set_yscale("symlog", linthresh=1.0)
            ax.grid(alpha=0.3, axis="y")
            if limit is not None:
                ax.axhline(limit, color="grey", ls=":", lw=1, label="acceptance (ours at ×1)")
                ax.legend(fontsize=7, loc="upper right")
            top = ax.get_ylim()[1]
            ax.set_ylim(0.0, max(top, 1.5 * (limit or 0.0)))   # every value is >= 0
        handles = [plt.Rectangle((0, 0), 1, 1, color=colours.get(c, "grey"), alpha=0.5) for c in controllers]
        fig.legend(handles, [LABELS.get(c, c) for c in controllers], loc="lower center", ncol=3, fontsize=8)
        fig.tight_layout(rect=(0, 0.09, 1, 1))
        p = out / name
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def write_report(headline: dict, results_doc: dict, out: pathlib.Path) -> pathlib.Path:
    """``headline.md`` from ``headline.json`` and ``headline_results.json``'s contents."""
    cfg = results_doc["config"]
    extras = results_doc["row_extras"]
    runs = results_doc["runs"]
    free = [r for r in runs if not r["corridor"]]
    per_run = [r["cpu_time_s"] for r in runs if "cpu_time_s" in r]
    cpu_med = float(np.median(per_run)) if per_run else None
    quick = ("\n**A quick run**: {} rig(s), fewer than the 50 of issue 12's acceptance; `make bench` runs all 50.\n"
             .format(cfg["goals"]) if cfg["goals"] < 50 else "")
    text = f"""# Headline: three controllers on the randomized rig family
{quick}
Generated by `make bench` (`python -m origami_arm_vs.evaluation.headline`) on {results_doc['host']['date']},
{results_doc['host']['cpus']} CPU(s), {cfg['workers']} worker(s): {len(runs)} runs in
**{results_doc['wall_time_s'] / 60:.1f} min** of wall time (CPU per run median {_f(cpu_med, '.1f')} s,
worst {_f(max(per_run) if per_run else None, '.1f')} s). The numbers of the table are those of
[`headline.json`](headline.json); every run's are in [`headline_results.json`](headline_results.json).

Rigs: {cfg['goals']} drawn from the family (`origami_arm_vs/sim/rig_family.py`, default ranges, seed
{headline['seed']}; rig n is `draw_rig(FamilyRanges(), {headline['seed']}, n - 1)`), one goal each that the
drawn rig itself reaches: tendon offsets ±20 %, actuator gains ±25 %, lag, dead band, camera tilt
and pan up to ±20°, any roll, focal length, distance, frame rate, latency, marker size and mounts,
corner noise. Metrics (`origami_arm_vs/evaluation/user_metrics.py`,
ground truth): **tip error** of the true end effector against the goal at the end; **body deviation**
while growing against the curve the body can physically follow from the shrunk state; **bending
overshoot** in % of θ\\* = κ\\*·s\\*; **converged** = tip within 3 px and 1° and the run finished (an
IK-refused goal is not converged). Corridors: the first {cfg['corridors']} rigs again, for every
controller and speed, among discs of radius {OBSTACLE_RADIUS_PX:g} px beside the desired curve, surface
{OBSTACLE_GAP_PX:g} px from it ({OBSTACLE_GAP_PX - BODY_RADIUS_PX:g} px free beyond the {BODY_RADIUS_PX:g} px
body radius; the IK keeps {OBSTACLE_CLEARANCE_PX:g} px); a contact is any cycle with the whole true body
(shrunk modules carried at the tip included) closer than the body radius to a disc.

Controllers:

- **{LABELS['ours']}** at growth speed ×1, ×1.5, ×2 of {cfg['base_speed_px_s']:g} px/s;
- **{LABELS['frozen_j']}**: `eta = 0` in the module servo; J0 is the nominal model at the nominal offset and
  gain, the rig's are drawn, so J0 is structurally wrong on every rig. The final tip alignment is ours
  and still adapts its own Jacobian (`LoopConfig.freeze_jacobian` freezes the module servo only);
- **{LABELS['direct_whole_body']}** (`origami_arm_vs/evaluation/whole_body.py`): every module servoed to its
  final features at once, no growing reference, no module sequencing; module boundaries between modules
  from the simulator's truth with the frames' latency (**this favours the baseline**: no tip estimate,
  no marker noise on them); the same calibration, IK, nominal J0 per module and final tip alignment as
  ours; speed ×f multiplies its servo gain and velocity cap (1/s and 8 mm/s at ×1).

## Headline

{readme_table(headline)}

## Per row

{_detail_table(headline, extras)}

![tip errors](headline_tip.png)

![body deviation and bending overshoot](headline_body.png)
{_modules_section(headline, results_doc)}
{_ik_section(headline)}
{_loop_section(headline)}
## Reading the whole-body baseline's body deviation

The user metric's grown body is, for this baseline, the whole arm from the first cycle (every module
is servoed from the start), so its body deviation includes the straight, shrunk arm of the first
cycle against the drawn curve — a deviation no controller that grows every module at once can avoid,
and the one the paper's growth is designed away. The second column says how much of the maximum that
is; the third measures instead whether every module is bent as far towards its target as its current
length allows, wherever the module is (a chain of followable arcs; a shrunk arm scores 0):

{_whole_body_table(headline, extras)}

## Mirrored or rolled camera (baseline (a), structurally wrong J0)

The family draws any camera roll, but no mirrored image. A roll does not change an image arc's
length or signed curvature, so J0 is the same for every roll; a mirror flips the curvature's sign.
On the first {cfg['mirror_rigs']} rigs, at ×1: the rig's camera rolled a further 180° (goal re-imaged,
J0 nominal), and J0 built for a mirrored camera (the nominal guess's curvature row negated) on the
drawn rig. The same rigs' runs with the nominal J0 are in the headline rows.

{_mirror_table(results_doc.get('mirror_summary', {}))}

Ours and frozen J both keep every Jacobian entry on its initial guess's side of zero
(`control/jacobian.py`, `project_to_bounds`), so a J0 with a wrong sign cannot be learnt away by
ours either: the curvature is driven away from its target until a tendon limit stops it.

## Per-run time

Over the free runs at ×1: {_run_time_line(free)}.
"""
    p = out / REPORT_FILE
    p.write_text(text)
    return p


def _run_time_line(free: list[dict]) -> str:
    parts = []
    for c in CONTROLLERS:
        rs = [r for r in free if r["controller"] == c and r["speed"] == 1.0 and "cpu_time_s" in r]
        if rs:
            cpu = [r["cpu_time_s"] for r in rs]
            parts.append(f"{c} CPU median {np.median(cpu):.1f} s, worst {max(cpu):.1f} s "
                         f"(simulated {np.median([r.get('sim_time_s', 0.0) for r in rs]):.0f} s median)")
    return "; ".join(parts) or "—"


# --------------------------------------------------------------------------- driver
@dataclasses.dataclass(frozen=True)
class HeadlineConfig:
    goals: int = 50
    seed: int = 0
    workers: int = 2
    corridors: int = 27
    mirror_rigs: int = 5
    controllers: tuple = CONTROLLERS
    speeds: tuple = SPEEDS
    loop: LoopConfig = dataclasses.field(default_factory=LoopConfig)
    sim_speed_goals: int = SPEED_GOALS   #: goals timed for ``pipeline.sim_speed_x_realtime`` (0: not measured)
    vision_frames: int = 100    #: rendered 720p frames timed for ``pipeline.aruco_720p_ms`` (0: not measured)
    modules_section: int = 3    #: modules of the arms of the N-module section (issue 16; 0: no section)
    modules_goals: int = 20     #: rigs of the N-module section, one goal each, at ×1 (0: no section)
    ik_goals: int = IK_GOALS    #: random feasible goals per N = 2..5 timed for ``ik`` (0: not measured)
    loop_modules_goals: int = 2  #: goals per N = 2..5 for ``loop_by_modules`` (0: not measured)

    @property
    def modules_on(self) -> bool:
        """Whether the N-module section runs."""
        return self.modules_section > 0 and self.modules_goals > 0


def _run_jobs(jobs, workers, log, label: str = "") -> list[dict]:
    """:func:`run_job` on every job, a numbered progress line per finished run."""
    done = [0]

    def progress(r):
        done[0] += 1
        log(f"[{label}{done[0]}/{len(jobs)}] {_line(r)}")
    return _pool_map(run_job, jobs, workers, progress)


def _pool_map(fn, jobs, workers, log):
    results = []
    if workers > 1 and len(jobs) > 1:
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            for r in pool.imap_unordered(fn, jobs):
                results.append(r)
                log(r)
    else:
        for job in jobs:
            results.append(fn(job))
            log(results[-1])
    return results


def run_modules_section(cfg: HeadlineConfig, ranges: FamilyRanges | None = None, log=print) -> list[dict]:
    """The N-module section's runs (issue 16): every controller of ``cfg`` at ×1 on rigs
    ``k < cfg.modules_goals`` of ``draw_rig(ranges, cfg.seed, k, n_modules=cfg.modules_section)``,
    no corridor; sorted by rig, then controller. :func:`modules_doc` makes the rows."""
    ranges = ranges or FamilyRanges()
    jobs = [(ranges, cfg.seed, k, c, MODULES_SPEED, False, cfg.loop, cfg.modules_section)
            for k in range(cfg.modules_goals) for c in cfg.controllers]
    log(f"{cfg.modules_section}-module section: {cfg.modules_goals} rigs x {len(cfg.controllers)} controllers "
        f"at x{MODULES_SPEED:g} = {len(jobs)} runs")
    runs = _run_jobs(jobs, cfg.workers, log, f"{cfg.modules_section} modules ")
    runs.sort(key=lambda r: (r["index"], cfg.controllers.index(r["controller"])))
    return runs


def run_headline(cfg: HeadlineConfig, out: pathlib.Path, log=print, ranges: FamilyRanges | None = None) -> dict:
    """Every run, then ``headline.json``, ``headline_results.json``, the figures and ``headline.md``
    in ``out``; returns the headline document."""
    wall0 = time.perf_counter()
    ranges = ranges or FamilyRanges()
    out.mkdir(parents=True, exist_ok=True)
    pipeline = {}
    # First, while this process has the machine to itself (the workers come next).
    if cfg.sim_speed_goals > 0:
        speed = measure_sim_speed(cfg.sim_speed_goals)
        log(f"headline: {summary_line(speed)}")
        pipeline["sim_speed_x_realtime"] = speed["sim_speed_x_realtime"]
    if cfg.vision_frames > 0:
        from origami_arm_vs.evaluation.bench import aruco_720p_ms, time_vision  # noqa: PLC0415 (cv2 on use)

        pipeline["aruco_720p_ms"] = aruco_720p_ms(time_vision(cfg.vision_frames))
        log("headline: ArUco on 720p, both markers, median {full:.2f} ms full frame, {window:.2f} ms in "
            "windows".format(**pipeline["aruco_720p_ms"]))
    pipeline = pipeline or None
    ik = None
    if cfg.ik_goals > 0:
        ik = {"goals": cfg.ik_goals, "rows": bench_ik(goals=cfg.ik_goals, seed=cfg.seed)}
        log("headline: IK solve CPU ms, median by N: " + ", ".join(
            f"{r['modules']}: {r['median_ms']:.1f}" for r in ik["rows"]))
    by_n = None
    if cfg.loop_modules_goals > 0:
        by_n = {"goals": cfg.loop_modules_goals, "rows": speed_by_modules(goals=cfg.loop_modules_goals, seed=cfg.seed)}
        log("headline: loop CPU ms per simulated s by N: " + ", ".join(
            f"{r['modules']}: {r['cpu_ms_per_sim_s']:.1f}" for r in by_n["rows"]))
    # Rig by rig, so the lines of one rig come together and a partial run has whole rigs.
    jobs = [(ranges, cfg.seed, k, c, f, cor, cfg.loop, 2)
            for k in range(cfg.goals) for cor in ((False, True) if k < cfg.corridors else (False,))
            for c in cfg.controllers for f in cfg.speeds]
    log(f"headline: {cfg.goals} rigs x {len(cfg.controllers)} controllers x {len(cfg.speeds)} speeds "
        f"(+ corridors on {min(cfg.corridors, cfg.goals)} rigs) = {len(jobs)} runs on {cfg.workers} worker(s)")
    results = _run_jobs(jobs, cfg.workers, log)
    results.sort(key=lambda r: (r["index"], r["corridor"], cfg.controllers.index(r["controller"]), r["speed"]))

    modules_runs = run_modules_section(cfg, ranges, log) if cfg.modules_on else []

    mirror = []
    if cfg.mirror_rigs > 0:
        mjobs = [(ranges, cfg.seed, k, case, c, cfg.loop) for k in range(min(cfg.mirror_rigs, cfg.goals))
                 for case in MIRROR_CASES for c in ("ours", "frozen_j")]
        log(f"mirror study: {len(mjobs)} runs")
        mirror = _pool_map(run_mirror_job, mjobs, cfg.workers, lambda r: log(
            f"mirror {r['case']} rig {r['index'] + 1} {r['controller']}: "
            f"{'ok' if r.get('converged') else 'NOT converged'}, tip {_f(r.get('ee_err_px'))} px "
            f"[{(r.get('error') or r.get('failure') or '')[:100]}]"))
        mirror.sort(key=lambda r: (r["index"], r["case"], r["controller"]))

    section = (modules_doc(cfg.modules_section, cfg.modules_goals, modules_runs, cfg.controllers)
               if cfg.modules_on else None)
    headline = headline_doc(ranges, cfg.seed, results, cfg.controllers, cfg.speeds, pipeline, section, ik, by_n)
    (out / HEADLINE_FILE).write_text(json.dumps(_json_safe(headline), indent=1, allow_nan=False) + "\n")
    doc = {"config": {"goals": cfg.goals, "seed": cfg.seed, "workers": cfg.workers, "corridors": cfg.corridors,
                      "mirror_rigs": cfg.mirror_rigs, "controllers": list(cfg.controllers),
                      "speeds": list(cfg.speeds), "base_speed_px_s": cfg.loop.reference.speed_px_s,
                      "tip_tol_px": UserMetricConfig().tip_tol_px,
                      "heading_tol_deg": UserMetricConfig().heading_tol_deg,
                      "modules_section": cfg.modules_section, "modules_goals": cfg.modules_goals},
           "host": {"cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M")},
           "row_extras": row_extras(results, cfg.controllers, cfg.speeds),
           "mirror_summary": mirror_summary(mirror), "mirror_runs": mirror, "runs": results,
           "wall_time_s": time.perf_counter() - wall0}
    if cfg.modules_on:
        doc["modules"] = {"n_modules": cfg.modules_section, "goals": cfg.modules_goals,
                          "row_extras": row_extras(modules_runs, cfg.controllers, (MODULES_SPEED,)),
                          "runs": modules_runs}
    (out / RESULTS_FILE).write_text(json.dumps(_json_safe(doc), indent=1, allow_nan=False) + "\n")
    plot_headline(results, cfg.controllers, cfg.speeds, out)
    write_report(headline, doc, out)
    return headline


def _json_safe(x):
    """NaN and inf (a broken run's numbers) as None: the files stay strict JSON."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def main(argv=None) -> int:
    d = HeadlineConfig()
    ap = argparse.ArgumentParser(prog="python -m origami_arm_vs.evaluation.headline",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="doc/bench", help="folder of headline.json and the report (default doc/bench)")
    ap.add_argument("--goals", type=int, default=d.goals, help=f"rigs of the family, one goal each (default {d.goals})")
    ap.add_argument("--seed", type=int, default=d.seed, help=f"family seed (default {d.seed})")
    ap.add_argument("--workers", type=int, default=d.workers, help=f"processes (default {d.workers})")
    ap.add_argument("--corridors", type=int, default=d.corridors,
                    help=f"the first N rigs are also run in an obstacle corridor (default {d.corridors})")
    ap.add_argument("--mirror-rigs", type=int, default=d.mirror_rigs,
                    help=f"rigs of the mirrored/rolled-camera study (default {d.mirror_rigs}; 0 skips it)")
    ap.add_argument("--controllers", default=",".join(d.controllers),
                    help=f"comma-separated subset of {','.join(CONTROLLERS)}")
    ap.add_argument("--speeds", default=",".join(f"{f:g}" for f in d.speeds), help="comma-separated speed factors")
    ap.add_argument("--sim-speed-goals", type=int, default=d.sim_speed_goals,
                    help=f"goals timed for pipeline.sim_speed_x_realtime (default {d.sim_speed_goals}; 0 skips it)")
    ap.add_argument("--vision-frames", type=int, default=d.vision_frames,
                    help=f"rendered frames timed for pipeline.aruco_720p_ms (default {d.vision_frames}; 0 skips it)")
    ap.add_argument("--modules-section", type=int, default=d.modules_section,
                    help=f"modules of the arms of the N-module section at x1 (default {d.modules_section}; 0 skips it)")
    ap.add_argument("--modules-goals", type=int, default=d.modules_goals,
                    help=f"rigs of the N-module section (default {d.modules_goals}; 0 skips it)")
    ap.add_argument("--ik-goals", type=int, default=d.ik_goals,
                    help=f"random feasible goals per N = 2..5 for the IK solve-time table (default {d.ik_goals}; "
                         "0 skips it)")
    ap.add_argument("--loop-modules-goals", type=int, default=d.loop_modules_goals,
                    help=f"goals per N = 2..5 for the loop's cost against N (default {d.loop_modules_goals}; "
                         "0 skips it)")
    ap.add_argument("--update-readme", metavar="FILE", help="rebuild the headline table in FILE from headline.json")
    ap.add_argument("--render-only", action="store_true",
                    help="rebuild headline.md, the figures and the README table from OUT's files of an earlier run")
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    if args.render_only:
        headline = json.loads((out / HEADLINE_FILE).read_text())
        doc = json.loads((out / RESULTS_FILE).read_text())
        plot_headline(doc["runs"], tuple(doc["config"]["controllers"]), tuple(doc["config"]["speeds"]), out)
        write_report(headline, doc, out)
    else:
        controllers = tuple(c for c in args.controllers.split(",") if c)
        try:
            speeds = tuple(float(x) for x in args.speeds.split(",") if x)
        except ValueError:
            ap.error(f"--speeds must be numbers, got {args.speeds!r}")
        bad = [c for c in controllers if c not in CONTROLLERS]
        if bad or not controllers:
            ap.error(f"unknown controller(s) {bad}; known: {', '.join(CONTROLLERS)}")
        if args.goals < 1 or args.workers < 1 or args.corridors < 0 or args.mirror_rigs < 0 \
                or args.sim_speed_goals < 0 or args.vision_frames < 0 or not speeds or not all(f > 0 for f in speeds) \
                or not 0 <= args.modules_section <= 16 or args.modules_goals < 0 or args.ik_goals < 0 \
                or args.loop_modules_goals < 0:
            ap.error("--goals and --workers must be >= 1, --corridors, --mirror-rigs, --sim-speed-goals, "
                     "--vision-frames, --modules-goals, --ik-goals and --loop-modules-goals >= 0, --modules-section "
                     "0..16, speeds > 0")
        cfg = HeadlineConfig(goals=args.goals, seed=args.seed, workers=args.workers, corridors=args.corridors,
                             mirror_rigs=args.mirror_rigs, controllers=controllers, speeds=speeds,
                             sim_speed_goals=args.sim_speed_goals, vision_frames=args.vision_frames,
                             modules_section=args.modules_section, modules_goals=args.modules_goals,
                             ik_goals=args.ik_goals, loop_modules_goals=args.loop_modules_goals)
        t0 = time.perf_counter()
        headline = run_headline(cfg, out, log=lambda s: print(s, flush=True))
        print(f"headline: {(out / HEADLINE_FILE).resolve()} ({(time.perf_counter() - t0) / 60:.1f} min)")
    table = readme_table(headline)
    print(table)
    if args.update_readme and not update_readme(pathlib.Path(args.update_readme), table,
                                                report_rel=f"{out.as_posix()}/{HEADLINE_FILE}"):
        print(f"headline: no <!-- bench:headline --> markers in {args.update_readme}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
