"""``origami_arm_vs_record_plot`` / ``python -m origami_arm_vs.evaluation.record_plot RECORD [--out DIR]``: the
paper-style figures of a run record (a rosbag2 written by ``origami_arm_vs_launch --record``).

Writes into ``--out`` (default ``RECORD/plots``):

* ``features_module<i>.png`` — measured s and κ of each module against its reference over time
  (topics ``features``, ``reference``; like the paper's Figs. 4–5, 9–10);
* ``final_shape.png`` — the last fitted arcs (``arcs``) and the desired shape (``desired_shape``)
  over the last recorded camera frame (``camera/image_raw``, when images were recorded; a blank
  image plane otherwise);
* ``commands.png`` — the four tendon velocity commands (``tendons/command``).

Prints the message count per topic. Exit 0, or 2 when the record cannot be read.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np

from origami_arm_vs.model.arc import Arc, Pose, chain_points
from origami_arm_vs.runtime.record import RecordError, package_message, read_record, topic_counts


def load_streams(path) -> dict:
    """Decoded streams of a record: package messages by name (lists of dicts with the receive
    time ``t`` in s added), ``commands`` ((n, 5): t, 4 channels) and the last image (BGR array)."""
    out: dict = {"Features": [], "Reference": [], "ModuleArcs": [], "DesiredShape": [], "commands": [],
                 "image": None}
    image = None
    for m in read_record(path):
        t = m.stamp_ns * 1e-9
        pkg = package_message(m.msgtype, m.msg)
        if pkg is not None:
            name, fields = pkg
            out.setdefault(name, []).append({**fields, "t": t})
        elif m.msgtype == "std_msgs/msg/Float64MultiArray" and m.topic.endswith("tendons/command"):
            out["commands"].append([t] + [float(x) for x in m.msg.data])
        elif m.msgtype == "sensor_msgs/msg/Image" and m.topic.endswith("camera/image_raw"):
            image = m.msg
    if image is not None:
        from origami_arm_vs.vision.image import ImageFields, to_array, to_bgr

        f = ImageFields(int(image.height), int(image.width), str(image.encoding), int(image.is_bigendian),
                        int(image.step), bytes(np.asarray(image.data, dtype=np.uint8)))
        out["image"] = to_bgr(to_array(f), f.encoding)
    return out



def plot_final_shape(streams: dict, out_dir: pathlib.Path, image_size=(1280, 720)) -> pathlib.Path | None:
    if not streams["ModuleArcs"] and not streams["DesiredShape"]:
        return None
    from origami_arm_vs.evaluation.plots import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.8))
    img = streams.get("image")
    if img is not None:
        ax.imshow(img[:, :, ::-1], alpha=0.85)
        image_size = (img.shape[1], img.shape[0])
    if streams["DesiredShape"]:
        d = streams["DesiredShape"][-1]
        arcs = [Arc(Pose(u, v, psi), s, k) for u, v, psi, s, k in
                zip(d["base_u"], d["base_v"], d["base_psi"], d["s_star"], d["kappa_star"])]
        p = chain_points(arcs, 2.0)
        ax.plot(p[:, 0], p[:, 1], color="tab:purple", lw=5, alpha=0.45, label="desired shape")
        ax.arrow(d["goal_u"], d["goal_v"], 40 * np.cos(d["goal_psi"]), 40 * np.sin(d["goal_psi"]),
                 width=2, color="tab:red", label="goal")
    if streams["ModuleArcs"]:
        a = streams["ModuleArcs"][-1]
        for i, (u, v, psi, s, k) in enumerate(zip(a["base_u"], a["base_v"], a["base_psi"], a["s"], a["kappa"])):
            pts = Arc(Pose(u, v, psi), s, k).points(64)
            ax.plot(pts[:, 0], pts[:, 1], color=("tab:orange", "tab:pink")[i % 2], lw=2.2,
                    label=f"module {i + 1} (last fitted arc)")
    ax.set_xlim(0, image_size[0])
    ax.set_ylim(image_size[1], 0)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_title("Final shape" + (" over the last recorded camera frame" if img is not None
                                  else " (no images recorded)"))
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    p = out_dir / "final_shape.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_commands(streams: dict, out_dir: pathlib.Path) -> pathlib.Path | None:
    from origami_arm_vs.evaluation.plots import plot_command_series

    cmds = [c for c in streams["commands"] if len(c) >= 2]
    if not cmds:
        return None
    n = max(len(c) for c in cmds) - 1
    a = np.array([c + [np.nan] * (n + 1 - len(c)) for c in cmds])
    return plot_command_series(a[:, 0] - a[0, 0], a[:, 1:], out_dir, "time since the first command (s)")


def plot_record(path, out_dir=None) -> list[pathlib.Path]:
    """Every figure of a record; returns their paths."""
    from origami_arm_vs.evaluation.plots import plot_streams

    path = pathlib.Path(path)
    out_dir = pathlib.Path(out_dir) if out_dir is not None else path / "plots"
    out_dir.mkdir(parents=True, exist_ok=True)
    streams = load_streams(path)
    paths = list(plot_streams(streams["Features"], streams["Reference"], out_dir))
    for p in (plot_final_shape(streams, out_dir), plot_commands(streams, out_dir)):
        if p is not None:
            paths.append(p)
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="origami_arm_vs_record_plot", description=__doc__.split("\n\n")[0])
    ap.add_argument("record", help="rosbag2 directory written by origami_arm_vs_launch --record")
    ap.add_argument("--out", help="where the figures go (default RECORD/plots)")
    args = ap.parse_args(argv)
    try:
        counts = topic_counts(args.record)
        paths = plot_record(args.record, args.out)
    except (RecordError, OSError) as exc:
        print(f"origami_arm_vs_record_plot: {exc}", file=sys.stderr)
        return 2
    for topic, n in sorted(counts.items()):
        print(f"{topic}: {n} messages")
    print("figures: " + ", ".join(str(p) for p in paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())
