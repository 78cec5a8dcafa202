"""``origami_arm_vs_scenario``: run a scenario file on the simulator, in one process, no ROS.

    origami_arm_vs_scenario config/scenario_s_shape.yaml [--out DIR] [--max-goals N] [--no-plots]

Writes into a run folder (printed at the end; default ``runs/<scenario>_<time>``):
``metrics.json`` (every goal's metrics and a median/worst summary) and, per goal, PNG plots
(``goal_<k>/features_module<i>.png``, ``shapes.png``, ``commands.png``). Exit code 0 when every
goal converged (its true tip within tolerance of the goal, growth done), 1 when any did not, 2
when the scenario itself is unusable.
"""

from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import sys
from dataclasses import replace

from origami_arm_vs.errors import OrigamiArmError
from origami_arm_vs.sim.loop import run_closed_loop
from origami_arm_vs.evaluation.metrics import summarize
from origami_arm_vs.evaluation.user_metrics import judge, summarize_user
from origami_arm_vs.evaluation.scenario import load_scenario
from origami_arm_vs.sim.simulator import ArmSimulator


def _fmt(x, spec=".2f"):
    return "—" if x is None else format(x, spec)


def run_scenario(path, out_dir=None, max_goals=None, plots=True, log=print) -> tuple[pathlib.Path, dict]:
    """Run every goal of a scenario; returns the run folder and the metrics document."""
    sc = load_scenario(path)
    goals = sc.goals[:max_goals] if max_goals else sc.goals
    if out_dir is None:
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        out_dir = pathlib.Path("runs") / f"{sc.name}_{stamp}"
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    results = []
    for k, goal in enumerate(goals):
        # Each goal gets its own noise stream, reproducible from the scenario's seed.
        sim = ArmSimulator(replace(sc.sim, seed=sc.sim.seed + 1000 * k))
        record = run_closed_loop(sim, goal, sc.loop, obstacles=sc.obstacles, clearance_px=sc.clearance_px)
        m = judge(record, sim.config)
        m["goal"] = {"u_px": goal.u, "v_px": goal.v, "heading_rad": goal.psi}
        m["replans"] = len(record.replans)
        results.append(m)
        if plots:
            from origami_arm_vs.evaluation.plots import plot_run

            img = (sc.sim.intrinsics.width, sc.sim.intrinsics.height)
            plot_run(record, out_dir / f"goal_{k:02d}", image_size=img, obstacles=sc.obstacles)
        mods = m["modules"]
        cells = " | ".join(
            f"m{mm['module']}: e_s {_fmt(mm.get('steady_state_error_s_pct'))}% "
            f"e_θ {_fmt(mm.get('steady_state_error_theta_rad'), '.3f')} rad "
            f"os {_fmt(mm.get('overshoot_s_pct'), '.1f')}/{_fmt(mm.get('overshoot_kappa_pct'), '.1f')}% "
            f"dev {_fmt(mm.get('deviation_max_pct'), '.1f')}%" for mm in mods)
        u = m["user"]
        status = "converged" if m["converged"] else f"NOT converged ({m['failure'] or 'tip off the goal'})"
        status += (f"; tip {_fmt(u['ee_err_px'])} px {_fmt(u['heading_err_deg'])} deg, "
                   f"body {_fmt(u['body_dev_px'], '.1f')} px off the curve")
        log(f"goal {k + 1}/{len(goals)} ({goal.u:.0f}, {goal.v:.0f}) px: {status}; {cells}")
    doc = {"scenario": sc.name, "source": str(path), "goals": results, "summary": summarize(results),
           "user_summary": summarize_user([m["user"] for m in results])}
    (out_dir / "metrics.json").write_text(json.dumps(doc, indent=2, allow_nan=False))
    return out_dir, doc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="origami_arm_vs_scenario", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", help="scenario YAML file (see config/scenario_*.yaml)")
    ap.add_argument("--out", help="run folder (default runs/<scenario>_<time>)")
    ap.add_argument("--max-goals", type=int, help="run only the first N goals")
    ap.add_argument("--no-plots", action="store_true", help="metrics only")
    args = ap.parse_args(argv)
    try:
        out, doc = run_scenario(args.scenario, args.out, args.max_goals, plots=not args.no_plots)
    except OrigamiArmError as exc:
        print(f"origami_arm_vs_scenario: {exc}", file=sys.stderr)
        return 2
    s, us = doc["summary"], doc["user_summary"]
    print(f"{s['converged']}/{s['goals']} goals converged (tip within tolerance of the goal); "
          f"tip error median {_fmt(us['ee_err_px']['median'])} worst {_fmt(us['ee_err_px']['worst'])} px, "
          f"heading median {_fmt(us['heading_err_deg']['median'])} worst {_fmt(us['heading_err_deg']['worst'])} deg, "
          f"body off the curve median {_fmt(us['body_dev_px']['median'], '.1f')} "
          f"worst {_fmt(us['body_dev_px']['worst'], '.1f')} px; in features: "
          f"steady-state |e_s| median {_fmt(s['steady_state_error_s_pct']['median'])}% "
          f"worst {_fmt(s['steady_state_error_s_pct']['worst'])}%, "
          f"|e_κ|·s* median {_fmt(s['steady_state_error_theta_rad']['median'], '.4f')} "
          f"worst {_fmt(s['steady_state_error_theta_rad']['worst'], '.4f')} rad")
    print(f"run folder: {out.resolve()}")
    return 0 if s["converged"] == s["goals"] else 1


if __name__ == "__main__":
    sys.exit(main())
