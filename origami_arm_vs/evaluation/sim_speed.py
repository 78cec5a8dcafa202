"""``python -m origami_arm_vs.evaluation.sim_speed``: how fast the one-process closed loop runs
without rendering (issue 17: at least 100x real time on one core). A benchmark that prints
numbers, not a timed test.

What is timed: :func:`origami_arm_vs.sim.loop.run_closed_loop` on the first ``--goals`` goals of
``config/scenario_acceptance.yaml`` (camera 30 Hz with 100 ms latency, control 10 Hz, plant
substeps of 2 ms), each with the simulator seeded as the acceptance test seeds it, one after the
other in this process. ``sim_speed_x_realtime`` is the simulated seconds over the CPU seconds
(``time.process_time``: this process's CPU time, so a busy machine inflates it less than wall
time would, and the loop is single-threaded: CPU seconds are seconds on one core). The per-goal
rates show how the cost scales: CPU time per simulated second is about constant across goals of
different lengths, since the loop's work is per camera frame and per control cycle. The recorded
ground truth is part of what is timed: the body deviation of every cycle is evaluated in one batch
at the end of :func:`~origami_arm_vs.sim.loop.run_closed_loop`, inside the timed call.

Where the time goes (issue 17, py-spy on a shared 2-core machine, ~10 ms CPU per simulated s):
the shape estimate from the two markers (~30 %, per frame), the simulated camera and tracker
(~20 %, per frame), the servos and the sequencer (~20 %, per cycle), the ground truth and its
recording (~15 %), the plant (~5 %). Each is a few dozen float operations on a handful of numbers, so the
core keeps them in plain floats where numpy's per-call cost would be most of the work.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time
from dataclasses import replace

from origami_arm_vs.evaluation.scenario import load_scenario
from origami_arm_vs.sim.loop import run_closed_loop
from origami_arm_vs.sim.simulator import ArmSimulator

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "config" / "scenario_acceptance.yaml"
#: Goals timed by default: ~5 min of simulated time, a few seconds of CPU.
SPEED_GOALS = 5


def measure_sim_speed(goals: int = SPEED_GOALS, scenario: pathlib.Path = SCENARIO) -> dict:
    """Simulated s per CPU s of the one-process loop over the scenario's first ``goals`` goals.

    Returns ``sim_speed_x_realtime`` and what it is made of: ``sim_time_s``, ``cpu_time_s``,
    ``cpu_ms_per_sim_s``, the scenario's ``camera_rate_hz`` and ``control_rate_hz``, and per goal
    ``[sim s, cpu s]`` (``per_goal``).
    """
    sc = load_scenario(pathlib.Path(scenario))
    per_goal = []
    for k, goal in enumerate(sc.goals[:max(int(goals), 1)]):
        sim = ArmSimulator(replace(sc.sim, seed=sc.sim.seed + 1000 * k))   # as test_loop and scenario_cli
        c0 = time.process_time()
        run_closed_loop(sim, goal, sc.loop)
        per_goal.append([sim.t, time.process_time() - c0])
    sim_s = sum(s for s, _ in per_goal)
    cpu_s = max(sum(c for _, c in per_goal), 1e-9)
    return {"goals": len(per_goal), "sim_time_s": sim_s, "cpu_time_s": cpu_s,
            "sim_speed_x_realtime": sim_s / cpu_s, "cpu_ms_per_sim_s": 1e3 * cpu_s / max(sim_s, 1e-9),
            "camera_rate_hz": sc.sim.camera_rate_hz, "control_rate_hz": sc.loop.control_rate_hz,
            "per_goal": per_goal}


def speed_by_modules(modules=(2, 3, 4, 5), goals: int = 2, seed: int = 0) -> list[dict]:
    """How the loop's cost grows with the arm (issue 17, "growth of cost"): per N, the one-process
    loop on ``goals`` goals the true N-module arm reaches
    (:func:`~origami_arm_vs.evaluation.scenario.random_reachable_goals`; the acceptance scenario's
    realistic rig with one tendon offset error for every module and the loop's time limit raised
    for the longer arms), one row ``{"modules", "goals", "converged", "sim_time_s", "cpu_time_s",
    "cpu_ms_per_sim_s", "failures"}``; a run that does not converge still counts its time (held or
    stalled at the limit: cheaper per simulated second than growing). CPU per simulated second is
    the figure that should grow with N no faster than the per-module work does (a frame's fit and
    servo step are per module)."""
    from origami_arm_vs.evaluation.scenario import random_reachable_goals  # noqa: PLC0415
    from origami_arm_vs.evaluation.user_metrics import user_metrics  # noqa: PLC0415

    sc = load_scenario(SCENARIO)
    rows = []
    for n in modules:
        sim_cfg = replace(sc.sim, n_modules=n, offset_error=(sc.sim.offset_error[0],), actuator_gain_error=(0.0,))
        loop = replace(sc.loop, max_time_s=max(sc.loop.max_time_s, 90.0 * n))   # ~75 s of growth per module
        sim_s = cpu_s = 0.0
        converged, failures = 0, []
        for k, goal in enumerate(random_reachable_goals(sim_cfg, int(goals), seed + n)):
            sim = ArmSimulator(replace(sim_cfg, seed=sim_cfg.seed + 1000 * k))
            c0 = time.process_time()
            rec = run_closed_loop(sim, goal, loop)
            cpu_s += time.process_time() - c0
            sim_s += sim.t
            m = user_metrics(rec, sim_cfg)
            converged += bool(m["converged"])
            if not m["converged"]:
                failures.append(str(m.get("failure") or "not converged"))
        rows.append({"modules": n, "goals": int(goals), "converged": converged, "sim_time_s": sim_s,
                     "cpu_time_s": cpu_s, "cpu_ms_per_sim_s": 1e3 * cpu_s / max(sim_s, 1e-9), "failures": failures})
    return rows


def modules_table(rows: list[dict]) -> str:
    """:func:`speed_by_modules`'s rows as a Markdown table."""
    out = ["| N | goals | converged | simulated s | CPU s | CPU ms per simulated s | x real time |",
           "|---|---|---|---|---|---|---|"]
    for r in rows:
        ms = r["cpu_ms_per_sim_s"]
        out.append(f"| {r['modules']} | {r['goals']} | {r['converged']} | {r['sim_time_s']:.0f} | "
                   f"{r['cpu_time_s']:.2f} | {ms:.1f} | {1e3 / max(ms, 1e-9):.0f} |")
    return "\n".join(out)


def summary_line(res: dict) -> str:
    rates = [1e3 * c / s for s, c in res["per_goal"] if s > 0]
    return (f"one-process loop, no rendering: {res['sim_time_s']:.1f} simulated s in {res['cpu_time_s']:.2f} CPU s "
            f"over {res['goals']} goals = {res['sim_speed_x_realtime']:.1f}x real time "
            f"({res['cpu_ms_per_sim_s']:.1f} ms CPU per simulated s, per goal {min(rates):.1f}..{max(rates):.1f}; "
            f"camera {res['camera_rate_hz']:g} Hz, control {res['control_rate_hz']:g} Hz)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m origami_arm_vs.evaluation.sim_speed",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--goals", type=int, default=SPEED_GOALS, help=f"goals to run (default {SPEED_GOALS})")
    ap.add_argument("--by-modules", metavar="GOALS", type=int, default=0,
                    help="also time the loop for N = 2..5 modules on GOALS goals each (the growth-of-cost table)")
    args = ap.parse_args(argv)
    if args.goals < 1 or args.by_modules < 0:
        print("sim_speed: --goals must be >= 1 and --by-modules >= 0", file=sys.stderr)
        return 2
    print(summary_line(measure_sim_speed(args.goals)))
    if args.by_modules:
        print(modules_table(speed_by_modules(goals=args.by_modules)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
