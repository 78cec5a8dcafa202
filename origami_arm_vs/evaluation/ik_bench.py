"""``python -m origami_arm_vs.evaluation.ik_bench``: IK solve times for N = 2..5 modules (issue 16).
A benchmark that prints numbers, not a timed test.

What is timed: :func:`origami_arm_vs.model.ik_chain.solve_ik_chain` (N = 2 is the closed form of
:func:`~origami_arm_vs.model.ik.solve_ik`) on ``--goals`` random feasible goals per N: each module
of the nominal rig (tendons 80-200 mm, offset 40 mm, at 1.4 px/mm, no margin) gets a uniformly
random length in its range and a uniformly random central angle in the range its tendons allow
there; the goal is that chain's tip pose from a random base pose. The same seed gives the same
goals. Times are CPU ms per solve (``time.process_time``: this process's CPU time, so a busy
machine inflates them less than wall time would; the solver is single-threaded). The round trip
is checked on the way: the worst tip position (px) and heading (deg) error of FK(IK(goal)), and
how many goals were refused (each should be 0: every goal is reachable by construction).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from origami_arm_vs.errors import UnreachableGoalError
from origami_arm_vs.model.arc import Pose, wrap_angle
from origami_arm_vs.model.ik import forward
from origami_arm_vs.model.ik_chain import solve_ik_chain
from origami_arm_vs.model.limits import ModuleLimits
from origami_arm_vs.model.tendon import TendonGeometry

#: The nominal rig in px: 80-200 mm at 1.4 px/mm -> 112-280 px, tendon offset 56 px.
RIG_LIMITS = ModuleLimits.from_tendon_geometry(TendonGeometry(40.0, 80.0, 200.0), 1.4, margin=0.0)
BENCH_GOALS = 50


def random_goal(rng: np.random.Generator, limits) -> tuple[Pose, Pose, list[tuple[float, float]]]:
    """``(base, goal, shapes)``: a random feasible chain inside ``limits`` and its tip pose (px, rad)."""
    shapes = []
    for lim in limits:
        s = float(rng.uniform(lim.s_min, lim.s_max))
        lo, hi = lim.theta_range(s)
        shapes.append((s, float(rng.uniform(lo, hi)) / s))
    base = Pose(float(rng.uniform(-500, 500)), float(rng.uniform(-500, 500)), float(rng.uniform(-math.pi, math.pi)))
    return base, forward(base, shapes), shapes


def bench_ik(modules=(2, 3, 4, 5), goals: int = BENCH_GOALS, seed: int = 0) -> list[dict]:
    """One row per N: ``modules``, ``goals``, ``median_ms``, ``p90_ms``, ``max_ms`` (CPU per solve),
    ``refused``, ``worst_px``, ``worst_deg``."""
    rows = []
    for n in modules:
        rng = np.random.default_rng([seed, n])
        limits = [RIG_LIMITS] * n
        times, refused, worst_px, worst_deg = [], 0, 0.0, 0.0
        for _ in range(int(goals)):
            base, goal, _ = random_goal(rng, limits)
            c0 = time.process_time()
            try:
                result = solve_ik_chain(base, goal, limits)
            except UnreachableGoalError:
                refused += 1
                continue
            finally:
                times.append(time.process_time() - c0)
            tip = forward(base, result.best.shapes)
            worst_px = max(worst_px, math.hypot(tip.u - goal.u, tip.v - goal.v))
            worst_deg = max(worst_deg, math.degrees(abs(float(wrap_angle(tip.psi - goal.psi)))))
        ms = 1e3 * np.array(times)
        rows.append({"modules": n, "goals": int(goals), "median_ms": float(np.median(ms)),
                     "p90_ms": float(np.percentile(ms, 90)), "max_ms": float(np.max(ms)), "refused": refused,
                     "worst_px": worst_px, "worst_deg": worst_deg})
    return rows


def table(rows: list[dict]) -> str:
    """The rows as a Markdown table."""
    out = ["| N | goals | median ms | p90 ms | max ms | refused | worst tip px | worst tip deg |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['modules']} | {r['goals']} | {r['median_ms']:.1f} | {r['p90_ms']:.1f} | {r['max_ms']:.1f} | "
                   f"{r['refused']} | {r['worst_px']:.1e} | {r['worst_deg']:.1e} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--goals", type=int, default=BENCH_GOALS, help="random feasible goals per N")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--modules", type=int, nargs="+", default=[2, 3, 4, 5])
    args = ap.parse_args(argv)
    print(table(bench_ik(tuple(args.modules), args.goals, args.seed)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
