"""``make bench-scenario`` / ``python -m origami_arm_vs.evaluation.bench``: the paper's experiments side by side with
baselines, obstacle collisions and pipeline timings, in one run (a benchmark: it prints and writes
numbers, it is not a timed test).

Writes into ``--out`` (default ``doc/bench``): ``report.md`` (the tables), ``results.json`` (every
number behind them, per goal and variant), ``fig8_steady_state.png`` (box plot of the steady-state
errors per module, like the paper's Fig. 8), ``speed.png`` (overshoot and deviation against the
growth speed), ``obstacles.png`` (one obstacle goal, (b) against (c)). With ``--update-readme
FILE`` the headline table between the ``<!-- bench:headline -->`` markers of FILE is replaced by
the one of this run (``make bench-scenario`` does not: the README's table is the headline of
:mod:`origami_arm_vs.evaluation.headline`, ``make bench``).

* **Control quality** — the realistic settings of ``config/scenario_acceptance.yaml`` (camera tilt
  15°, σ 0.5 px, 100 ms latency, 0.2 mm/s dead band, J0 50 % off, tendon offsets 20 % off) on
  ``--goals`` random reachable goals (fixed seed), each run with the variants of
  :mod:`origami_arm_vs.evaluation.baselines` at growth speed ×1, ×1.5 and ×2 (paper §V-C). Metrics:
  :mod:`origami_arm_vs.evaluation.metrics` (ground truth).
* **Obstacles** — per goal, two discs placed beside the desired curve that ours planned without
  them (outer side of each module at 80 % of its length, ``OBSTACLE_GAP_PX`` from the curve; the IK
  then keeps ``OBSTACLE_CLEARANCE_PX``), then (b) and (c) are run with them: whole-body contacts of
  the true body (:func:`origami_arm_vs.evaluation.metrics.collision_metrics`).
* **Pipeline speed** — in-process time per call of each stage (render and tracking, full frame
  and in windows, from :mod:`origami_arm_vs.evaluation.vision_bench`, the two ArUco medians also as
  ``pipeline.aruco_720p_ms``; marker views, arc fit, IK, reference, servo step timed inside
  closed-loop runs), the node graph's latency and CPU per node at 10 and 30 Hz
  (:mod:`origami_arm_vs.evaluation.graph_bench`, run as a child process: it is the only part that needs ROS),
  and simulated seconds per wall second of the one-process loop.

The closed-loop runs are spread over ``--workers`` processes; one line per goal is printed as it
finishes. The figures, ``report.md`` and the README table are drawn by
:mod:`origami_arm_vs.evaluation.report` from the numbers this module computes.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import pathlib
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace

import numpy as np

from origami_arm_vs.model.arc import Arc
from origami_arm_vs.evaluation.baselines import LABELS, SPEED_INDEPENDENT, VARIANTS, variant_config
from origami_arm_vs.model.limits import ModuleLimits
from origami_arm_vs.model.obstacles import CircleObstacle
from origami_arm_vs.model.sweep import sweep_points
from origami_arm_vs.model.tendon import TendonGeometry
from origami_arm_vs.sim.loop import LoopConfig, run_closed_loop
from origami_arm_vs.evaluation.metrics import BODY_RADIUS_PX, collision_metrics, summarize
from origami_arm_vs.evaluation.user_metrics import judge
from origami_arm_vs.evaluation.report import (ObstacleLayout, graph_table, plot_fig8, plot_obstacle_example,
                                             plot_speed, update_readme, write_report)
from origami_arm_vs.evaluation.scenario import load_scenario, random_reachable_goals
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "config" / "scenario_acceptance.yaml"

OBSTACLE_RADIUS_PX = 18.0     #: radius of each disc (px)
OBSTACLE_GAP_PX = 16.0        #: disc surface to the desired curve (px)
OBSTACLE_CLEARANCE_PX = 8.0   #: clearance the IK keeps from the discs (px)
OBSTACLE_AT = (0.5, 0.8)      #: where along each module's desired arc discs sit (fractions of s*)
OBSTACLE_START_MARGIN_PX = 6.0  #: a disc this close to the shrunk arm at the start (beyond the body radius) is left out
#: the obstacle layout as the report states it
OBSTACLE_LAYOUT = ObstacleLayout(OBSTACLE_RADIUS_PX, OBSTACLE_GAP_PX, OBSTACLE_CLEARANCE_PX, OBSTACLE_AT)

SUMMARY_OF_INTEREST = ("steady_state_error_s_pct", "steady_state_error_theta_rad", "overshoot_s_pct",
                       "overshoot_kappa_pct", "settling_time_s", "deviation_max_pct",
                       "deviation_phase_max_pct")


@dataclass(frozen=True)
class BenchConfig:
    goals: int = 50
    seed: int = 2024
    speeds: tuple[float, ...] = (1.0, 1.5, 2.0)
    workers: int = 2
    obstacle_goals: int = 30          #: how many of the goals (the first ones) also get the obstacle runs
    timing_goals: int = 10            #: closed-loop runs timed stage by stage in the main process
    vision_frames: int = 150
    graph_seconds: float = 20.0       #: per control rate; 0 skips the node-graph measurement
    graph_rates: tuple[float, ...] = (10.0, 30.0)
    domain_id: int = 220 + os.getpid() % 11


# --------------------------------------------------------------------------- obstacles
def ideal_sweep_px(desired: tuple[Arc, ...], sim: SimConfig, start_modules_px, scales) -> np.ndarray:
    """The growth sweep (:mod:`origami_arm_vs.model.sweep`) of the *true* arm along ``desired``:
    each module bends as far as its true tendons allow (true offset, no margin, at the plan's
    px/mm ``scales`` per module), later modules straight at their true shrunk image length (the
    polyline length of each module's points in ``start_modules_px``, one (k, 2) px array per
    module: the shrunk arm after the settle). A controller that tracked its reference exactly
    would trace these points, (k, 2) px."""
    parts = [np.asarray(p, dtype=float) for p in start_modules_px]
    shrunk = [float(np.sum(np.hypot(*np.diff(p, axis=0).T))) for p in parts]
    g = sim.geometry
    limits = [ModuleLimits.from_tendon_geometry(TendonGeometry(float(d), g.length_min_mm, g.length_max_mm),
                                                float(k), 0.0) for d, k in zip(sim.true_offsets_mm, scales)]
    return sweep_points(desired, limits, shrunk)


def obstacles_beside_curve(desired: tuple[Arc, ...], start_body_px=None, radius_px: float = OBSTACLE_RADIUS_PX,
                           gap_px: float = OBSTACLE_GAP_PX, at=OBSTACLE_AT, sweep_px=None) -> tuple:
    """A corridor of discs along the desired shape: for each module, at each fraction ``at`` of its
    s*, one disc on either side of the arc with its surface ``gap_px`` from the curve. With
    ``sweep_px`` (the ideal growth sweep, :func:`ideal_sweep_px`) a disc is moved out along its
    side until its surface is also ``gap_px`` from every body of the ideal growth: the free
    clearance is then the same for the growing arm, shrunk modules carried at the tip included,
    as for the final shape. Discs that the shrunk arm at the start (``start_body_px``, (k, 2) px)
    already touches — within ``BODY_RADIUS_PX + OBSTACLE_START_MARGIN_PX`` — are left out: no
    controller could avoid them. The placement does not look at any controller's path."""
    out = []
    body = None if start_body_px is None else np.asarray(start_body_px, dtype=float)
    sweep = None if sweep_px is None else np.asarray(sweep_px, dtype=float)
    for a in desired:
        for frac in at:
            sigma = frac * a.s
            p = a.point(sigma)
            heading = a.base.psi + a.kappa * sigma
            left = np.array([-math.sin(heading), math.cos(heading)])
            for side in (left, -left):
                c = p + side * (gap_px + radius_px)
                # Moving out along the normal gains at most 1 px of clearance per px moved: a few
                # steps of the deficit converge to within rounding.
                for _ in range(20 if sweep is not None else 0):
                    short = gap_px + radius_px - float(np.min(np.hypot(*(sweep - c).T)))
                    if short <= 1e-3:
                        break
                    c = c + side * short
                ob = CircleObstacle((float(c[0]), float(c[1])), float(radius_px))
                if body is not None and float(np.min(ob.distance(body))) < BODY_RADIUS_PX + OBSTACLE_START_MARGIN_PX:
                    continue
                out.append(ob)
    return tuple(out)


# --------------------------------------------------------------------------- one goal (worker)
def _variant_runs(speeds):
    """(variant, speed factor) pairs to run per goal; a speed-independent variant once."""
    runs = []
    for v in VARIANTS:
        for f in (speeds[:1] if v in SPEED_INDEPENDENT else speeds):
            runs.append((v, f))
    return runs


def _metrics_of(record, sim_cfg) -> dict:
    m = judge(record, sim_cfg)
    m["replans"] = len(record.replans)
    return m


def run_goal(job: tuple) -> dict:
    """Every variant on one goal (and the obstacle runs); JSON-ready, no records kept except the
    snapshots of the obstacle runs, for the figure."""
    k, goal, sim_cfg, loop_cfg, speeds, with_obstacles = job
    sim_cfg = replace(sim_cfg, seed=sim_cfg.seed + 1000 * k)   # as scenario_cli: one noise stream per goal
    out = {"goal_index": k, "goal": {"u_px": goal.u, "v_px": goal.v, "heading_rad": goal.psi}, "runs": {}}
    ours_record = None
    for variant, f in _variant_runs(speeds):
        rec = run_closed_loop(ArmSimulator(sim_cfg), goal, variant_config(loop_cfg, variant, f))
        out["runs"][f"{variant}@{f:g}"] = _metrics_of(rec, sim_cfg)
        if variant == "ours" and f == speeds[0]:
            ours_record = rec
    if with_obstacles and ours_record is not None and ours_record.desired:
        start_body = np.vstack([np.asarray(m) for m in ours_record.snapshots[0][1]])
        sweep = ideal_sweep_px(ours_record.desired, sim_cfg, ours_record.snapshots[0][1],
                               [ours_record.px_per_mm] * len(ours_record.desired))
        obstacles = obstacles_beside_curve(ours_record.desired, start_body, sweep_px=sweep)
        out["obstacles"] = {"discs": [[*o.centre, o.radius] for o in obstacles], "runs": {}}
        for variant in ("ours", "direct"):
            rec = run_closed_loop(ArmSimulator(sim_cfg), goal, variant_config(loop_cfg, variant, speeds[0]),
                                  obstacles=obstacles, clearance_px=OBSTACLE_CLEARANCE_PX)
            m = _metrics_of(rec, sim_cfg)
            m["collision"] = collision_metrics(rec)
            m["initial_clearance_px"] = (float(rec.clearance_px[0]) if rec.clearance_px is not None
                                         and len(rec.clearance_px) else None)
            m["snapshots"] = [[t, mods] for t, mods in rec.snapshots]
            m["desired"] = [[a.base.u, a.base.v, a.base.psi, a.s, a.kappa] for a in rec.desired]
            out["obstacles"]["runs"][variant] = m
    return out


def _progress_line(r: dict, total: int) -> str:
    cells = []
    for key, m in r["runs"].items():
        worst_os = max([mm.get("overshoot_kappa_pct") or 0.0 for mm in m["modules"]] + [0.0])
        cells.append(f"{key} {'ok' if m['converged'] else 'FAIL'} κos {worst_os:.1f}%")
    ob = r.get("obstacles")
    if ob:
        cells.append("obstacles " + ", ".join(
            f"{v}: {'HIT' if m['collision']['collided'] else ('clear' if m['collision']['judged'] else 'n/a')}"
            for v, m in ob["runs"].items()))
    g = r["goal"]
    return f"goal {r['goal_index'] + 1}/{total} ({g['u_px']:.0f}, {g['v_px']:.0f}) px: " + "; ".join(cells)


# --------------------------------------------------------------------------- summaries
def _overshoot_count(results: list[dict], key: str, limit: float) -> tuple[int, int]:
    vals = [mm.get(key) for m in results for mm in m["modules"] if mm.get("reached")]
    judged = [v for v in vals if v is not None]
    return sum(v > limit for v in judged), len(judged)


def control_summary(goal_results: list[dict], speeds) -> dict:
    """Per variant and speed: :func:`metrics.summarize` plus the count of overshoots above the
    paper's 7 % and 10 % and the sum of simulated and wall time."""
    out = {}
    for variant in VARIANTS:
        for f in speeds:
            run_f = speeds[0] if variant in SPEED_INDEPENDENT else f
            ms = [r["runs"][f"{variant}@{run_f:g}"] for r in goal_results]
            s = summarize(ms)
            for key in ("overshoot_s_pct", "overshoot_kappa_pct"):
                s[key]["above_7pct"], s[key]["judged"] = _overshoot_count(ms, key, 7.0)
                s[key]["above_10pct"], _ = _overshoot_count(ms, key, 10.0)
            s["sim_time_s"] = float(sum(m.get("sim_time_s", 0.0) for m in ms))
            s["wall_time_s"] = float(sum(m.get("wall_time_s", 0.0) for m in ms))
            s["failures"] = sorted({m["failure"] for m in ms if m.get("failure")})
            out[f"{variant}@{f:g}"] = s
    return out


def obstacle_summary(goal_results: list[dict]) -> dict:
    """(b) against (c) with obstacles: runs judged (valid placement: the shrunk arm starts clear),
    runs with a contact, contact episodes, least clearance, converged."""
    out = {}
    for variant in ("direct", "ours"):
        rows = [r["obstacles"]["runs"][variant] for r in goal_results if r.get("obstacles")]
        valid = [m for m in rows if m["collision"]["judged"]]
        blocked = [m for m in rows if not m["collision"]["judged"]]
        hits = [m for m in valid if m["collision"]["collided"]]
        grown_hits = [m for m in valid if m["collision"]["grown"]["collided"]]
        clear = [m["collision"]["min_clearance_px"] for m in valid]
        clear_g = [m["collision"]["grown"]["min_clearance_px"] for m in valid]
        out[variant] = {
            "goals": len(rows), "judged": len(valid), "not_run": len(blocked),
            "not_run_reasons": sorted({m.get("failure") or "" for m in blocked}),
            "discs": int(sum(len(r["obstacles"]["discs"]) for r in goal_results if r.get("obstacles"))),
            "with_contact": len(hits), "episodes": int(sum(m["collision"]["episodes"] for m in valid)),
            "with_contact_grown": len(grown_hits),
            "episodes_grown": int(sum(m["collision"]["grown"]["episodes"] for m in valid)),
            "min_clearance_grown_px": {"median": float(np.median(clear_g)) if clear_g else None,
                                       "worst": float(np.min(clear_g)) if clear_g else None},
            "contact_time_s": float(sum(m["collision"]["contact_time_s"] for m in valid)),
            "min_clearance_px": {"median": float(np.median(clear)) if clear else None,
                                 "worst": float(np.min(clear)) if clear else None},
            "converged": sum(bool(m["converged"]) for m in valid),
        }
    return out


# --------------------------------------------------------------------------- pipeline speed
class _StageTimer:
    """Time every call of a few functions during a run by wrapping them; restored on exit."""

    def __init__(self, targets):
        self.targets = targets          # [(label, owner, attribute)]
        self.samples = {label: [] for label, _, _ in targets}
        self._saved = []

    def __enter__(self):
        for label, owner, name in self.targets:
            orig = getattr(owner, name)
            store = self.samples[label]

            def wrapper(*a, _orig=orig, _store=store, **kw):
                t0 = time.perf_counter()
                try:
                    return _orig(*a, **kw)
                finally:
                    _store.append(time.perf_counter() - t0)
            self._saved.append((owner, name, orig))
            setattr(owner, name, wrapper)
        return self

    def __exit__(self, *exc):
        for owner, name, orig in reversed(self._saved):
            setattr(owner, name, orig)
        self._saved.clear()


def _stats_ms(samples) -> dict:
    a = 1e3 * np.asarray(samples, dtype=float)
    if a.size == 0:
        return {"n": 0, "median_ms": None, "p99_ms": None}
    return {"n": int(a.size), "median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99))}


def time_core_stages(sim_cfg: SimConfig, loop_cfg: LoopConfig, goals) -> dict:
    """Per-call time of the controller's stages inside real closed-loop runs (one process)."""
    from origami_arm_vs.sim import loop as loop_mod
    from origami_arm_vs.model import planner
    from origami_arm_vs.control.sequencer import GrowSequencer
    from origami_arm_vs.control.servo import AdaptiveServo
    from origami_arm_vs.vision.shape import ShapeEstimator

    targets = [("marker views (homography, per frame)", ShapeEstimator, "observe"),
               ("arc fit (per frame)", ShapeEstimator, "fit_active"),
               ("IK solve", planner, "solve_ik"),
               ("IK plan (per goal: 3 solves, per-module scale)", loop_mod, "plan_shape"),
               ("reference (sequencer update)", GrowSequencer, "update"),
               ("servo step", AdaptiveServo, "step"),
               ("plant step (simulator, 0.1 s)", ArmSimulator, "step")]
    with _StageTimer(targets) as timer:
        for k, goal in enumerate(goals):
            run_closed_loop(ArmSimulator(replace(sim_cfg, seed=sim_cfg.seed + 1000 * k)), goal, loop_cfg)
    return {label: _stats_ms(v) for label, v in timer.samples.items()}


def time_vision(frames: int) -> dict:
    from origami_arm_vs.evaluation.vision_bench import measure

    res = measure(frames)
    return {label: _stats_ms(res[k]) for k, label in VISION_STAGES.items()}


#: vision_bench stage -> its label in the pipeline table.
VISION_STAGES = {"render": "render (1280x720)", "track": "ArUco tracking (message → marker poses)",
                 "detect": "ArUco detect + edge refinement",
                 "track_window": "ArUco tracking in windows (message → marker poses)",
                 "detect_window": "ArUco detect in windows + edge refinement (both markers)"}


def aruco_720p_ms(stages: dict) -> dict:
    """Issue 17's ``{"full": ms, "window": ms}``: median ms per 1280x720 frame of detecting both
    markers (edge refinement included) on the full frame and in windows, from :func:`time_vision`."""
    return {"full": stages[VISION_STAGES["detect"]]["median_ms"],
            "window": stages[VISION_STAGES["detect_window"]]["median_ms"]}


def measure_graph(cfg: BenchConfig) -> dict:
    """graph_bench in a child process (it needs rclpy; this module must not)."""
    if cfg.graph_seconds <= 0:
        return {"skipped": "graph_seconds = 0"}
    with tempfile.TemporaryDirectory() as d:
        path = pathlib.Path(d) / "graph.json"
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                   PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(ROOT / "config" / "fastdds_localhost.xml"))
        cmd = [sys.executable, "-m", "origami_arm_vs.evaluation.graph_bench", "--rates",
               ",".join(f"{r:g}" for r in cfg.graph_rates), "--seconds", f"{cfg.graph_seconds:g}",
               "--domain-id", str(cfg.domain_id), "--source", "images", "--json", str(path)]
        try:
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True,
                                  timeout=len(cfg.graph_rates) * (cfg.graph_seconds + 120))
        except subprocess.TimeoutExpired:
            return {"error": "graph_bench timed out"}
        if proc.returncode != 0 or not path.is_file():
            return {"error": f"graph_bench exit {proc.returncode}: {(proc.stderr or proc.stdout)[-800:]}"}
        return {"rates": json.loads(path.read_text())}


# --------------------------------------------------------------------------- driver
def run_bench(cfg: BenchConfig, out: pathlib.Path, log=print) -> dict:
    wall0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    sc = load_scenario(SCENARIO)
    goals = random_reachable_goals(sc.sim, cfg.goals, cfg.seed)
    speeds = tuple(cfg.speeds)
    doc: dict = {"config": {**{k: (list(v) if isinstance(v, tuple) else v) for k, v in cfg.__dict__.items()},
                            "scenario": str(SCENARIO.relative_to(ROOT)),
                            "base_speed_px_s": sc.loop.reference.speed_px_s,
                            "variants": {v: LABELS[v] for v in VARIANTS}},
                 "host": {"cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M")}}

    # Timings first, while this process has the cores to itself.
    log(f"pipeline: timing the controller stages over {cfg.timing_goals} closed-loop runs ...")
    stages = time_core_stages(sc.sim, sc.loop, goals[:cfg.timing_goals])
    log(f"pipeline: render and tracking over {cfg.vision_frames} frames ...")
    stages = {**time_vision(cfg.vision_frames), **stages}
    log(f"pipeline: node graph at {', '.join(f'{r:g}' for r in cfg.graph_rates)} Hz ({cfg.graph_seconds:g} s each) ...")
    graph = measure_graph(cfg)
    log("pipeline: " + (graph_table(graph).splitlines()[-1] if "rates" in graph else str(graph)))

    jobs = [(k, g, sc.sim, sc.loop, speeds, k < cfg.obstacle_goals) for k, g in enumerate(goals)]
    log(f"control quality: {len(goals)} goals × {len(_variant_runs(speeds))} runs "
        f"(+2 with obstacles on {min(cfg.obstacle_goals, len(goals))}) on {cfg.workers} worker(s)")
    results = []
    if cfg.workers > 1:
        with multiprocessing.get_context("fork").Pool(cfg.workers) as pool:
            for r in pool.imap_unordered(run_goal, jobs):
                results.append(r)
                log(_progress_line(r, len(goals)))
    else:
        for job in jobs:
            results.append(run_goal(job))
            log(_progress_line(results[-1], len(goals)))
    results.sort(key=lambda r: r["goal_index"])

    doc["control"] = control_summary(results, speeds)
    doc["obstacles"] = obstacle_summary(results)
    ours = doc["control"][f"ours@{speeds[0]:g}"]
    doc["pipeline"] = {"stages": stages, "graph": graph, "aruco_720p_ms": aruco_720p_ms(stages),
                       "closed_loop": {"sim_time_s": ours["sim_time_s"], "wall_time_s": ours["wall_time_s"],
                                       "sim_s_per_wall_s": ours["sim_time_s"] / max(ours["wall_time_s"], 1e-9)}}
    figures = [plot_fig8(results, speeds, out), plot_speed(results, speeds, out)]
    p = plot_obstacle_example(results, out)
    if p is not None:
        figures.append(p)
    doc["wall_time_s"] = time.perf_counter() - wall0
    for r in results:   # the snapshots were for the figure only
        for m in (r.get("obstacles") or {}).get("runs", {}).values():
            m.pop("snapshots", None)
    doc["goals"] = results
    doc["headline"] = write_report(doc, out, figures, OBSTACLE_LAYOUT)
    (out / "results.json").write_text(json.dumps(doc, indent=1, allow_nan=False))
    return doc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m origami_arm_vs.evaluation.bench", description=__doc__.split("\n\n")[0])
    d = BenchConfig()
    ap.add_argument("--out", default="doc/bench", help="report folder (default doc/bench)")
    ap.add_argument("--goals", type=int, default=d.goals, help=f"random reachable goals (default {d.goals})")
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--obstacle-goals", type=int, default=d.obstacle_goals,
                    help=f"how many of the goals also get the obstacle runs (default {d.obstacle_goals})")
    ap.add_argument("--workers", type=int, default=d.workers,
                    help=f"processes for the closed-loop runs (default {d.workers})")
    ap.add_argument("--timing-goals", type=int, default=d.timing_goals)
    ap.add_argument("--vision-frames", type=int, default=d.vision_frames)
    ap.add_argument("--graph-seconds", type=float, default=d.graph_seconds,
                    help="node-graph measurement per rate (s); 0 skips it (no ROS needed)")
    ap.add_argument("--domain-id", type=int, default=d.domain_id, help="ROS_DOMAIN_ID of the node-graph run")
    ap.add_argument("--update-readme", metavar="FILE", help="replace the headline table in FILE")
    ap.add_argument("--render-only", action="store_true",
                    help="rewrite report.md (and the README table) from OUT/results.json of an earlier run; "
                         "no run, the numbers are that run's")
    args = ap.parse_args(argv)
    if args.render_only:
        out = pathlib.Path(args.out)
        doc = json.loads((out / "results.json").read_text())
        doc["headline"] = write_report(doc, out, [], OBSTACLE_LAYOUT)
        (out / "results.json").write_text(json.dumps(doc, indent=1, allow_nan=False))
        print(doc["headline"])
        if args.update_readme and not update_readme(pathlib.Path(args.update_readme), doc["headline"]):
            return 1
        return 0
    if args.goals < 1 or args.workers < 1:
        print("bench: --goals and --workers must be >= 1", file=sys.stderr)
        return 2
    cfg = BenchConfig(goals=args.goals, seed=args.seed, workers=args.workers,
                      obstacle_goals=args.obstacle_goals,
                      timing_goals=args.timing_goals, vision_frames=args.vision_frames,
                      graph_seconds=args.graph_seconds, domain_id=args.domain_id)
    out = pathlib.Path(args.out)
    doc = run_bench(cfg, out, log=lambda s: print(s, flush=True))
    print(doc["headline"])
    print(f"report: {(out / 'report.md').resolve()} ({doc['wall_time_s'] / 60:.1f} min)")
    if args.update_readme:
        if not update_readme(pathlib.Path(args.update_readme), doc["headline"]):
            print(f"bench: no <!-- bench:headline --> markers in {args.update_readme}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
