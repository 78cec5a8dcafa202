"""``python -m origami_arm_vs.evaluation.family_bench``: today's controller on rigs drawn from the
family, judged as the user sees it (issue 12).

One rig and one goal per run (:func:`origami_arm_vs.sim.rig_family.draw_rig`, rig ``k`` of
``--seed``), the one-process loop (:func:`origami_arm_vs.sim.loop.run_closed_loop`, no ROS) with
the default controller settings at ``--speed`` × the growth speed, and the ground-truth metrics of
:mod:`origami_arm_vs.evaluation.user_metrics`. Prints one line per rig as it finishes, then the
table; ``--json FILE`` writes every number (the family's ranges, each rig's draw and metrics, the
summary). With ``--corridors K`` the first K rigs are run a second time in an obstacle corridor
(:func:`origami_arm_vs.evaluation.bench.obstacles_beside_curve` around the curve the first run
planned, the IK keeping ``OBSTACLE_CLEARANCE_PX``): whole-body contacts.
A rig that breaks the loop (an exception, a NaN) is reported with its index and error,
not dropped: it counts as not converged.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import sys
import time
import traceback

import numpy as np

from origami_arm_vs.evaluation.baselines import variant_config
from origami_arm_vs.evaluation.bench import OBSTACLE_CLEARANCE_PX, obstacles_beside_curve
from origami_arm_vs.evaluation.user_metrics import USER_SUMMARY_KEYS, summarize_user, user_metrics
from origami_arm_vs.sim.loop import LoopConfig, run_closed_loop
from origami_arm_vs.sim.rig_family import FamilyRanges, draw_rig
from origami_arm_vs.sim.simulator import ArmSimulator


def run_rig(job: tuple) -> dict:
    """Rig ``k`` of ``seed`` under ``ranges`` at ``speed`` with ``n_modules``: its draw and its user
    metrics (JSON-ready), and with ``corridor`` the metrics of a second run among discs beside the
    planned curve."""
    ranges, seed, k, speed, corridor, n_modules = job
    out: dict = {"index": k}
    try:
        rig = draw_rig(ranges, seed, k, n_modules=n_modules)
        out["rig"] = rig.describe()
        rec = run_closed_loop(ArmSimulator(rig.sim), rig.goal, variant_config(LoopConfig(), "ours", speed))
        m = user_metrics(rec, rig.sim)
        nan = [key for key in USER_SUMMARY_KEYS if m.get(key) is not None and not math.isfinite(m[key])]
        if nan:
            m["error"] = f"non-finite {nan}"
            m["converged"] = False
        m["sim_time_s"] = float(rec.t[-1]) if rec.t is not None and len(rec.t) else 0.0
        m["wall_time_s"] = rec.wall_time_s
        m["replans"] = len(rec.replans)
        if corridor and rec.desired:
            start_body = np.vstack([np.asarray(mod) for mod in rec.snapshots[0][1]])
            discs = obstacles_beside_curve(rec.desired, start_body)
            rec_c = run_closed_loop(ArmSimulator(rig.sim), rig.goal, variant_config(LoopConfig(), "ours", speed),
                                    obstacles=discs, clearance_px=OBSTACLE_CLEARANCE_PX)
            mc = user_metrics(rec_c, rig.sim)
            m["corridor"] = {"discs": [[*o.centre, o.radius] for o in discs], "contacts": mc["contacts"],
                             "min_clearance_px": mc.get("min_clearance_px"), "converged": mc["converged"],
                             "failure": mc["failure"], "ee_err_px": mc["ee_err_px"]}
    except Exception as exc:  # noqa: BLE001 - a broken rig is a result to report, not a crash of the bench
        m = {"converged": False, "ik_refused": False, "error": f"{type(exc).__name__}: {exc}",
             "traceback": traceback.format_exc(limit=4)}
    out.update(m)
    return out


def _line(r: dict, total: int) -> str:
    def f(key, fmt="{:.2f}"):
        v = r.get(key)
        return "-" if v is None else fmt.format(v)
    state = "ok" if r.get("converged") else ("IK-REFUSED" if r.get("ik_refused") else "not converged")
    why = r.get("error") or r.get("failure") or ""
    c = r.get("corridor")
    corridor = "" if not c else f"; corridor: {'-' if c['contacts'] is None else c['contacts']} contact(s)"
    return (f"rig {r['index'] + 1}/{total}: {state}; tip {f('ee_err_px')} px, {f('heading_err_deg')}°, "
            f"body dev {f('body_dev_px')} px (final {f('final_body_dev_px')}), "
            f"bend overshoot {f('bend_overshoot_pct', '{:.1f}')} %{corridor}"
            + (f" [{why}]" if why else ""))


def table(summary: dict, speed: float) -> str:
    """The summary as a text table (one row)."""
    def mw(key, fmt="{:.2f}"):
        s = summary[key]
        return " / ".join("-" if s[x] is None else fmt.format(s[x]) for x in ("median", "worst"))
    head = ("speed", "goals", "converged", "ee_err_px med/worst", "heading_err_deg med/worst",
            "body_dev_px med/worst", "final_body_dev_px med/worst", "bend_overshoot_pct med/worst", "ik_refused",
            "broken")
    row = (f"x{speed:g}", str(summary["goals"]), str(summary["converged"]), mw("ee_err_px"),
           mw("heading_err_deg"), mw("body_dev_px"), mw("final_body_dev_px"), mw("bend_overshoot_pct", "{:.1f}"),
           str(summary["ik_refused"]), str(summary["broken"]))
    widths = [max(len(a), len(b)) for a, b in zip(head, row)]
    return "\n".join(" | ".join(c.ljust(w) for c, w in zip(cells, widths)) for cells in (head, row))


def run_family(goals: int, seed: int, speed: float, workers: int = 2, ranges: FamilyRanges | None = None,
               progress=print, corridors: int = 0, n_modules: int = 2) -> dict:
    """Run ``goals`` rigs of ``n_modules`` modules (the first ``corridors`` of them also in a
    corridor); returns ``{"family", "seed", "speed", "n_modules", "summary", "rigs", "wall_time_s"}``."""
    ranges = ranges or FamilyRanges()
    jobs = [(ranges, seed, k, speed, k < corridors, n_modules) for k in range(goals)]
    t0 = time.perf_counter()
    results = []
    if workers > 1:
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            for r in pool.imap_unordered(run_rig, jobs):
                results.append(r)
                progress(_line(r, goals))
    else:
        for job in jobs:
            results.append(run_rig(job))
            progress(_line(results[-1], goals))
    results.sort(key=lambda r: r["index"])
    summary = summarize_user(results)
    summary["broken"] = sum("error" in r for r in results)
    summary["failures"] = sorted({r["failure"] for r in results if r.get("failure")})
    judged = [r["corridor"]["contacts"] for r in results if r.get("corridor") and r["corridor"]["contacts"] is not None]
    summary["corridor_runs"], summary["corridor_contacts"] = len(judged), int(sum(c > 0 for c in judged))
    return {"family": ranges.to_json(), "seed": seed, "speed": speed, "n_modules": n_modules, "summary": summary,
            "rigs": results,
            "wall_time_s": time.perf_counter() - t0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--goals", type=int, default=50, help="rigs (one goal each) to draw and run (default 50)")
    ap.add_argument("--seed", type=int, default=0, help="family seed (default 0)")
    ap.add_argument("--speed", type=float, default=1.0, help="growth speed factor (default 1.0)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--corridors", type=int, default=0, help="also run the first N rigs in an obstacle corridor")
    ap.add_argument("--modules", type=int, default=2, help="modules of every rig's arm (default 2)")
    ap.add_argument("--json", help="write every number to this file")
    args = ap.parse_args(argv)
    if args.goals < 1 or args.workers < 1 or not args.speed > 0 or not 1 <= args.modules <= 16:
        ap.error("--goals and --workers must be >= 1, --speed > 0 and --modules 1..16")
    out = run_family(args.goals, args.seed, args.speed, args.workers, corridors=args.corridors,
                     n_modules=args.modules)
    print()
    print(f"{args.modules} modules")
    print(table(out["summary"], args.speed))
    if args.corridors:
        s = out["summary"]
        print(f"corridors: {s['corridor_contacts']} of {s['corridor_runs']} runs touched an obstacle (whole body)")
    for r in out["rigs"]:
        if "error" in r:
            print(f"rig {r['index']} broke the loop: {r['error']}")
    print(f"wall time {out['wall_time_s']:.0f} s on {args.workers} process(es)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
