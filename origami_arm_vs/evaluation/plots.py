"""Paper-style figures of a run (matplotlib, no display needed).

* ``features_module<i>.png`` — s and kappa of module i against the growing reference over time,
  measured (what the servo saw) and true (ground truth), like the paper's Figs. 4–5;
* ``shapes.png`` — the true body at intermediate instants and at the end over the desired shape,
  in image coordinates (v down), like Fig. 3;
* ``commands.png`` — the four tendon velocity commands.
"""

from __future__ import annotations

import pathlib

import numpy as np

from origami_arm_vs.model.arc import chain_points
from origami_arm_vs.sim.loop import RunRecord


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only: no display here or on a headless rig)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_features(record: RunRecord, out_dir: pathlib.Path) -> list[pathlib.Path]:
    plt = pyplot()
    paths = []
    t = record.t
    for i in range(record.targets.shape[0]):
        if i >= len(record.switch_times):
            continue
        sel = t >= record.switch_times[i]
        act = sel & (record.active == i)
        fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
        for k, (ax, label, unit) in enumerate(zip(axes, ("s", "κ"), ("px", "1/px"))):
            ax.plot(t[sel], record.true_features[sel, i, k], color="tab:blue", lw=1.6, label=f"{label} (true)")
            ax.plot(t[act], record.f_meas[act, k], color="tab:orange", lw=0.8, alpha=0.8,
                    label=f"{label} (measured)")
            ax.plot(t[act], record.f_ref[act, k], "k--", lw=1.2, label=f"{label}* (growing reference)")
            ax.axhline(record.targets[i, k], color="tab:green", lw=0.8, ls=":", label=f"{label}* final")
            ax.set_ylabel(f"{label} ({unit})")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="best")
        paths.append(_save_feature_figure(plt, fig, axes, out_dir, i, "features against the growing reference"))
    return paths


def _save_feature_figure(plt, fig, axes, out_dir, i, title) -> pathlib.Path:
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"Module {i + 1}: {title}")
    fig.tight_layout()
    p = pathlib.Path(out_dir) / f"features_module{i + 1}.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_shapes(record: RunRecord, out_dir: pathlib.Path, image_size=(1280, 720),
                obstacles=()) -> pathlib.Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.8))
    if record.desired:
        d = chain_points(record.desired, 2.0)
        ax.plot(d[:, 0], d[:, 1], color="tab:purple", lw=5, alpha=0.35, label="desired shape")
    colours = ("tab:orange", "tab:pink", "tab:cyan", "tab:olive")
    snaps = record.snapshots
    for k, (ts, modules) in enumerate(snaps):
        final = k == len(snaps) - 1
        for m, pts in enumerate(modules):
            pts = np.asarray(pts)
            ax.plot(pts[:, 0], pts[:, 1], color=colours[m % len(colours)], lw=2.4 if final else 1.0,
                    alpha=1.0 if final else 0.45,
                    label=(f"module {m + 1} (final)" if final else None))
        if not final:
            tip = np.asarray(modules[-1])[-1]
            ax.annotate(f"{ts:.0f}s", tip, fontsize=6, alpha=0.6)
    for ob in obstacles:
        if hasattr(ob, "radius"):
            ax.add_patch(plt.Circle(ob.centre, ob.radius, color="grey", alpha=0.4))
        else:
            ax.add_patch(plt.Polygon(np.asarray(ob.vertices), color="grey", alpha=0.4))
    g = record.goal
    ax.arrow(g.u, g.v, 40 * np.cos(g.psi), 40 * np.sin(g.psi), width=2, color="tab:red", label="goal")
    ax.set_xlim(0, image_size[0])
    ax.set_ylim(image_size[1], 0)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_title("Ground-truth body in the image while growing, over the desired shape")
    ax.legend(fontsize=7, loc="lower left")
    ax.grid(alpha=0.2)
    fig.tight_layout()
    p = out_dir / "shapes.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_command_series(t, v, out_dir: pathlib.Path, xlabel: str = "time (s)") -> pathlib.Path:
    """``commands.png``: each tendon channel's velocity command (mm/s, columns of ``v``) over ``t`` (s)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 3))
    names = ("m1 tendon 1", "m1 tendons 2+3", "m2 tendon 1", "m2 tendons 2+3")
    for j in range(v.shape[1]):
        ax.plot(t, v[:, j], lw=0.9, label=names[j] if j < len(names) else f"ch {j}")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("tendon velocity (mm/s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    p = pathlib.Path(out_dir) / "commands.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_commands(record: RunRecord, out_dir: pathlib.Path) -> pathlib.Path:
    return plot_command_series(record.t, record.v, out_dir)


def plot_run(record: RunRecord, out_dir, image_size=(1280, 720), obstacles=()) -> list[pathlib.Path]:
    """Write every figure of one run into ``out_dir``; returns their paths."""
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if record.t is None:
        return []
    paths = plot_features(record, out_dir)
    paths.append(plot_shapes(record, out_dir, image_size, obstacles))
    paths.append(plot_commands(record, out_dir))
    return paths


def plot_streams(features: list, references: list, out_dir) -> list[pathlib.Path]:
    """Features against the reference per module from the topic streams of a node-graph run
    (decoded Features and Reference dicts, stamps in ROS seconds)."""
    plt = pyplot()
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if not features or not references:
        return []
    t0 = min(features[0]["stamp"], references[0]["stamp"])
    paths = []
    for i in sorted({f["active"] for f in features}):
        fs = [f for f in features if f["active"] == i]
        rs = [r for r in references if r["active"] == i and r["phase"] in (1, 2, 4)]
        fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
        for ax, key, rkey, label, unit in ((axes[0], "s", "s_ref", "s", "px"),
                                           (axes[1], "kappa", "kappa_ref", "κ", "1/px")):
            ax.plot([f["stamp"] - t0 for f in fs], [f[key] for f in fs], color="tab:orange", lw=0.8,
                    label=f"{label} (measured)")
            ax.plot([r["stamp"] - t0 for r in rs], [r[rkey] for r in rs], "k--", lw=1.2, label=f"{label}* (reference)")
            ax.set_ylabel(f"{label} ({unit})")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        paths.append(_save_feature_figure(plt, fig, axes, out_dir, i,
                                          "features against the growing reference (node graph)"))
    return paths
