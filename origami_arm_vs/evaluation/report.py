"""The acceptance-scenario bench's report: figures, ``report.md`` and its headline table
(:mod:`origami_arm_vs.evaluation.bench` runs; the README's table is now the family headline's,
:mod:`origami_arm_vs.evaluation.headline`, which reuses :func:`update_readme`).

Everything here only presents numbers of a bench document (the ``results.json`` the runs write),
so ``--render-only`` can rewrite the report from an earlier run.
"""

from __future__ import annotations

import pathlib
from typing import NamedTuple

import numpy as np

from origami_arm_vs.model.arc import Arc
from origami_arm_vs.evaluation.baselines import LABELS, SPEED_INDEPENDENT, VARIANTS
from origami_arm_vs.evaluation.metrics import BODY_RADIUS_PX
from origami_arm_vs.evaluation.plots import pyplot

#: The paper's published figures (§V-B, §V-C; simulation and rig), not computed here.
PAPER_ROWS = (
    ("overshoot, baseline growth speed", "< 7 % (controller tuned for it)"),
    ("overshoot, growth speed +50 % and +100 %", "within 10 %"),
    ("converged", "8/8 desired shapes (Fig. 7)"),
)



class ObstacleLayout(NamedTuple):
    """How the obstacle runs place their discs (the report describes it beside the numbers)."""

    radius_px: float                 #: radius of each disc (px)
    gap_px: float                    #: disc surface to the desired curve (px)
    clearance_px: float              #: clearance the IK keeps from the discs (px)
    at: tuple[float, ...]            #: where along each module's desired arc discs sit (fractions of s*)


# --------------------------------------------------------------------------- figures
def plot_fig8(goal_results, speeds, out: pathlib.Path) -> pathlib.Path:
    """Box plot of the steady-state errors per module and variant at the baseline speed (Fig. 8)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    colours = {"ours": "tab:green", "frozen_jacobian": "tab:orange", "direct": "tab:blue"}
    f0 = speeds[0]
    for ax, key, title in ((axes[0], "steady_state_error_s_pct", "e_s / s* (%)"),
                           (axes[1], "steady_state_error_theta_rad", "|e_κ|·s* (rad)")):
        data, pos, cols, ticks = [], [], [], []
        for mi in range(2):
            for j, v in enumerate(VARIANTS):
                vals = [mm[key] for r in goal_results for mm in r["runs"][f"{v}@{f0:g}"]["modules"]
                        if mm.get("reached") and mm["module"] == mi + 1 and mm.get(key) is not None]
                data.append(vals or [np.nan])
                pos.append(mi * (len(VARIANTS) + 1) + j)
                cols.append(colours[v])
            ticks.append((mi * (len(VARIANTS) + 1) + (len(VARIANTS) - 1) / 2, f"module {mi + 1}"))
        bp = ax.boxplot(data, positions=pos, widths=0.7, patch_artist=True, showmeans=True)
        for patch, c in zip(bp["boxes"], cols):
            patch.set_facecolor(c)
            patch.set_alpha(0.55)
        ax.set_xticks([p for p, _ in ticks], [t for _, t in ticks])
        ax.set_title(f"steady-state {title}")
        ax.grid(alpha=0.3, axis="y")
    band = {0: 1.0, 1: 0.02}
    axes[0].axhline(band[0], color="grey", ls=":", lw=1)
    axes[0].axhline(-band[0], color="grey", ls=":", lw=1)
    axes[1].axhline(band[1], color="grey", ls=":", lw=1, label="acceptance band")
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours[v], alpha=0.55) for v in VARIANTS]
    fig.legend(handles, [LABELS[v] for v in VARIANTS], loc="lower center", ncol=3, fontsize=8)
    fig.suptitle(f"Steady-state shape-feature errors, {len(goal_results)} goals, growth speed ×{f0:g}")
    fig.tight_layout(rect=(0, 0.08, 1, 0.95))
    p = out / "fig8_steady_state.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_speed(goal_results, speeds, out: pathlib.Path) -> pathlib.Path:
    """Curvature overshoot and whole-body deviation against the growth speed, per variant."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    colours = {"ours": "tab:green", "frozen_jacobian": "tab:orange", "direct": "tab:blue"}
    keys = (("overshoot_s_pct", "arc-length overshoot (%)"), ("overshoot_kappa_pct", "curvature overshoot (%)"),
            ("deviation_phase_max_pct", "max whole-body deviation (% of length)"))
    for ax, (key, title) in zip(axes, keys):
        for j, v in enumerate(VARIANTS):
            data = []
            for f in speeds:
                run_f = speeds[0] if v in SPEED_INDEPENDENT else f
                data.append([mm[key] for r in goal_results for mm in r["runs"][f"{v}@{run_f:g}"]["modules"]
                             if mm.get("reached") and mm.get(key) is not None] or [np.nan])
            pos = [i * (len(VARIANTS) + 1) + j for i in range(len(speeds))]
            bp = ax.boxplot(data, positions=pos, widths=0.7, patch_artist=True, showfliers=True)
            for patch in bp["boxes"]:
                patch.set_facecolor(colours[v])
                patch.set_alpha(0.55)
        ax.set_xticks([i * (len(VARIANTS) + 1) + 1 for i in range(len(speeds))], [f"×{f:g}" for f in speeds])
        ax.set_xlabel("growth speed")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
        if "overshoot" in key:
            ax.axhline(7.0, color="grey", ls=":", lw=1)
            ax.axhline(10.0, color="grey", ls="--", lw=1)
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours[v], alpha=0.55) for v in VARIANTS]
    fig.legend(handles, [LABELS[v] for v in VARIANTS], loc="lower center", ncol=3, fontsize=8)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    p = out / "speed.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_obstacle_example(goal_results, out: pathlib.Path, image_size=(1280, 720)) -> pathlib.Path | None:
    """The first goal where (b) touched an obstacle and (c) did not (else the first goal)."""
    from origami_arm_vs.model.arc import Pose, chain_points

    cands = [r for r in goal_results if r.get("obstacles")]
    if not cands:
        return None
    pick = next((r for r in cands if r["obstacles"]["runs"]["direct"]["collision"]["collided"]
                 and not r["obstacles"]["runs"]["ours"]["collision"]["collided"]), cands[0])
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 6), sharey=True)
    for ax, variant in zip(axes, ("direct", "ours")):
        m = pick["obstacles"]["runs"][variant]
        if m["desired"]:
            arcs = [Arc(Pose(u, v, psi), s, k) for u, v, psi, s, k in m["desired"]]
            d = chain_points(arcs, 2.0)
            ax.plot(d[:, 0], d[:, 1], color="tab:purple", lw=5, alpha=0.35, label="desired shape")
        snaps = m["snapshots"]
        for j, (t, mods) in enumerate(snaps):
            final = j == len(snaps) - 1
            for mi, pts in enumerate(mods):
                pts = np.asarray(pts)
                ax.plot(pts[:, 0], pts[:, 1], color=("tab:orange", "tab:pink")[mi % 2],
                        lw=2.4 if final else 0.9, alpha=1.0 if final else 0.5)
        for u, v, r in pick["obstacles"]["discs"]:
            ax.add_patch(plt.Circle((u, v), r, color="grey", alpha=0.5))
        c = m["collision"]
        ax.set_title(f"{LABELS[variant]}\ncontact: {'yes' if c['collided'] else 'no'}, least clearance "
                     f"{c['min_clearance_px']:.1f} px (body radius {BODY_RADIUS_PX:g} px)", fontsize=9)
        pts = np.vstack([np.asarray(p) for _, mods in snaps for p in mods]
                        + [np.asarray(pick["obstacles"]["discs"])[:, :2]])
        lo, hi = pts.min(axis=0) - 60, pts.max(axis=0) + 60
        ax.set_xlim(max(lo[0], 0), min(hi[0], image_size[0]))
        ax.set_ylim(min(hi[1], image_size[1]), max(lo[1], 0))
        ax.set_aspect("equal")
        ax.grid(alpha=0.2)
        ax.set_xlabel("u (px)")
    axes[0].set_ylabel("v (px)")
    axes[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"Goal {pick['goal_index'] + 1}: true body every 4 s and at the end, "
                 "obstacles beside the desired curve")
    fig.tight_layout()
    p = out / "obstacles.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


# --------------------------------------------------------------------------- report
def _f(x, spec=".2f"):
    return "—" if x is None else format(x, spec)


def headline_table(control: dict, speeds, n_goals: int) -> str:
    """The README's table: per growth speed and variant, the worst case over all goals and modules."""
    lines = ["| growth speed | controller | converged | worst \\|e_s\\| (%) | worst \\|e_κ\\|·s* (rad) | "
             "worst overshoot s (%) | overshoot κ median / worst (%) | κ overshoots > 7 % | "
             "worst deviation while growing, after κ matched / whole phase (% of length) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for f in speeds:
        for v in VARIANTS:
            s = control[f"{v}@{f:g}"]
            ok = s["overshoot_kappa_pct"]
            same = " (same runs at every speed)" if v in SPEED_INDEPENDENT else ""
            lines.append(
                f"| ×{f:g} | {LABELS[v]}{same} | {s['converged']}/{n_goals} | "
                f"{_f(s['steady_state_error_s_pct']['worst'])} | "
                f"{_f(s['steady_state_error_theta_rad']['worst'], '.3f')} | "
                f"{_f(s['overshoot_s_pct']['worst'], '.1f')} | {_f(ok['median'], '.1f')} / {_f(ok['worst'], '.1f')} | "
                f"{ok['above_7pct']}/{ok['judged']} | {_f(s['deviation_max_pct']['worst'], '.1f')} / "
                f"{_f(s['deviation_phase_max_pct']['worst'], '.1f')} |")
    lines.append("| paper (published, not computed here) | grow-to-shape, adaptive | 8/8 | — | — | "
                 "< 7 at ×1, within 10 at ×1.5 and ×2 | < 7 at ×1, within 10 faster | — | — |")
    return "\n".join(lines)


def _failure_kinds(goal_results: list[dict], key: str) -> str:
    """'reason ×count' of the failed runs of one variant@speed (the text before the first colon)."""
    kinds: dict[str, int] = {}
    for r in goal_results:
        f = r["runs"][key].get("failure")
        if f:
            kinds[f.split(":")[0]] = kinds.get(f.split(":")[0], 0) + 1
    return "; ".join(f"{k} ×{n}" for k, n in sorted(kinds.items())) or "—"


def _control_detail(control: dict, speeds, n_goals: int, goal_results: list[dict]) -> str:
    lines = ["| speed | controller | converged | e_s % median / worst | e_θ rad median / worst | "
             "overshoot s % median / worst (>7 %) | overshoot κ % median / worst (>7 %, >10 %, judged) | "
             "settling s median / worst | deviation after κ match % median / worst | "
             "deviation whole phase % median / worst | failures |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for f in speeds:
        for v in VARIANTS:
            s = control[f"{v}@{f:g}"]

            def mw(key, spec=".2f"):
                return f"{_f(s[key]['median'], spec)} / {_f(s[key]['worst'], spec)}"
            os_s, os_k = s["overshoot_s_pct"], s["overshoot_kappa_pct"]
            lines.append(
                f"| ×{f:g} | {LABELS[v]} | {s['converged']}/{n_goals} | {mw('steady_state_error_s_pct')} | "
                f"{mw('steady_state_error_theta_rad', '.4f')} | "
                f"{mw('overshoot_s_pct', '.1f')} ({os_s['above_7pct']}) | "
                f"{mw('overshoot_kappa_pct', '.1f')} ({os_k['above_7pct']}, {os_k['above_10pct']}, {os_k['judged']}) | "
                f"{mw('settling_time_s', '.1f')} ({s['settling_time_s']['undefined']} never) | "
                f"{mw('deviation_max_pct')} | {mw('deviation_phase_max_pct')} | "
                f"{_failure_kinds(goal_results, (f'{v}@{speeds[0]:g}' if v in SPEED_INDEPENDENT else f'{v}@{f:g}'))} |")
    return "\n".join(lines)


def _obstacle_table(obst: dict) -> str:
    lines = ["| controller | goals judged (discs) | runs with a whole-body contact | episodes | time in contact (s) | "
             "least clearance median / worst (px) | runs with a contact of the grown part | episodes | "
             "least clearance of the grown part median / worst (px) | converged | not run (IK) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for v in ("direct", "ours"):
        o = obst[v]
        lines.append(f"| {LABELS[v]} | {o['judged']} ({o['discs']}) | {o['with_contact']} | {o['episodes']} | "
                     f"{o['contact_time_s']:.1f} | {_f(o['min_clearance_px']['median'], '.1f')} / "
                     f"{_f(o['min_clearance_px']['worst'], '.1f')} | {o['with_contact_grown']} | "
                     f"{o['episodes_grown']} | "
                     f"{_f(o['min_clearance_grown_px']['median'], '.1f')} / "
                     f"{_f(o['min_clearance_grown_px']['worst'], '.1f')} | "
                     f"{o['converged']}/{o['judged']} | {o['not_run']} |")
    return "\n".join(lines)


def _pipeline_table(stages: dict) -> str:
    lines = ["| stage | calls | median (ms) | p99 (ms) |", "|---|---|---|---|"]
    for label, s in stages.items():
        lines.append(f"| {label} | {s['n']} | {_f(s['median_ms'], '.3f')} | {_f(s['p99_ms'], '.3f')} |")
    return "\n".join(lines)


def graph_table(graph: dict) -> str:
    if "rates" not in graph:
        return f"not measured: {graph.get('error') or graph.get('skipped')}"
    lines = ["| control rate | commands | render stamp → tendon command median / p99 (ms) | "
             "CPU % of one core per node |",
             "|---|---|---|---|"]
    for r in graph["rates"]:
        cpu = ", ".join(f"{k} {v:g}" for k, v in r["cpu_percent"].items())
        lines.append(f"| {r['rate_hz']:g} Hz | {r['commands']} | {r['latency_median_ms']:.1f} / "
                     f"{r['latency_p99_ms']:.1f} | {cpu} |")
    return "\n".join(lines)


def write_report(doc: dict, out: pathlib.Path, figures: list, layout: ObstacleLayout) -> str:
    cfg = doc["config"]
    speeds = cfg["speeds"]
    n = cfg["goals"]
    ctl = doc["control"]
    loop_rate = doc["pipeline"]["closed_loop"]
    head = headline_table(ctl, speeds, n)
    text = f"""# Benchmark report

Generated by `make bench-scenario` (`python -m origami_arm_vs.evaluation.bench`) on {doc['host']['date']}, \
{doc['host']['cpus']} CPU(s);
the whole run took **{doc['wall_time_s'] / 60:.1f} min** of wall time. Every number below was computed in
this run except the rows marked *paper*, which are the published figures of Gandhi et al. (§V-B, §V-C).
`results.json` holds every number, per goal and variant.

Settings: `config/scenario_acceptance.yaml` (camera tilt 15°, pixel noise σ 0.5 px, 100 ms latency,
0.2 mm/s dead band, initial Jacobian 50 % off in gain, tendon offsets 20 % off nominal), {n} random
reachable goals across the workspace (seed {cfg['seed']}), growth speed ×{', ×'.join(f'{f:g}' for f in speeds)}
of {cfg['base_speed_px_s']:g} px/s. Metrics as defined in `origami_arm_vs/metrics.py` (README "Metrics"), all of
the ground-truth features. Controllers (`origami_arm_vs/baselines.py`), all with the same plant, IK,
module sequencing and switch rule:

- **{LABELS['frozen_jacobian']}**: the servo with `eta = 0`, J stays its 50 %-off initial guess;
- **{LABELS['direct']}**: the reference stands at the final features from each module's activation;
- **{LABELS['ours']}**.

## Headline

Worst case over all goals and both modules (a κ overshoot is judged only where the bending step is
above 5× its noise, see the metric definition; the count is of judged features):

{head}

## Control quality in detail

{_control_detail(ctl, speeds, n, doc['goals'])}

A goal the IK cannot plan (the random goals are reachable by the *true* arm; the IK plans with the
nominal geometry and an 8 % margin from the estimated px limits) fails for every controller alike;
those are the failures listed.

![steady-state errors](fig8_steady_state.png)

![overshoot and deviation against growth speed](speed.png)

## Obstacles (paper §V-D made quantitative)

Per goal, a corridor of discs (radius {layout.radius_px:g} px) along the desired curve that (c)
planned without them: on both sides of each module at {', '.join(f'{a:.0%}' for a in layout.at)} of its
length, surface {layout.gap_px:g} px from the curve, leaving out the discs the shrunk arm touches at the
start; the IK keeps {layout.clearance_px:g} px from them. A contact is the true backbone closer than the
body radius ({BODY_RADIUS_PX:g} px) to a disc in a control cycle: of the whole body (every module, also
the still-shrunk one carried straight at the tip of the growing one) and of the grown part only
(modules 1..active).

{_obstacle_table(doc['obstacles'])}

![obstacle example](obstacles.png)

## Pipeline speed

Per call, in one process (render and tracking on {cfg['vision_frames']} 1280×720 frames,
`vision_bench`; the controller stages timed inside {cfg['timing_goals']} closed-loop runs):

{_pipeline_table(doc['pipeline']['stages'])}

Through the real node graph (`graph_bench --source images`: launcher sim profile, one process per
node, Fast DDS on loopback, {cfg['graph_seconds']:g} s per rate), render stamp → tendon command:

{graph_table(doc['pipeline']['graph'])}

One-process closed loop (ours, ×1, summed over the {n} goals, one run per core):
**{loop_rate['sim_s_per_wall_s']:.0f} simulated seconds per wall second**
({1e3 / loop_rate['sim_s_per_wall_s']:.1f} ms of wall time per simulated second).

## Paper reference rows (published, not computed here)

| quantity | paper |
|---|---|
""" + "\n".join(f"| {a} | {b} |" for a, b in PAPER_ROWS) + "\n"
    (out / "report.md").write_text(text)
    return head


def update_readme(path: pathlib.Path, table: str, report_rel: str = "doc/bench/report.md") -> bool:
    """Replace the text between ``<!-- bench:headline -->`` and ``<!-- /bench:headline -->``."""
    text = path.read_text()
    a, b = "<!-- bench:headline -->", "<!-- /bench:headline -->"
    if a not in text or b not in text:
        return False
    pre, rest = text.split(a, 1)
    _, post = rest.split(b, 1)
    path.write_text(f"{pre}{a}\n{table}\n\n(From [`{report_rel}`]({report_rel}), written by `make bench`.)\n{b}{post}")
    return True
