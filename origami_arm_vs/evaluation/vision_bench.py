"""``python -m origami_arm_vs.evaluation.vision_bench``: time per frame of the image path's stages in one
process, full-frame ArUco against windowed tracking, and how both grow with the resolution (a
benchmark that prints numbers, not a test).

Stages, each timed over ``--frames`` 1280x720 frames of the simulator growing across the workspace:
``render`` (render.render_frame: body, plate, two warped ArUco markers), ``to_message`` (numpy →
Image fields, the copy a publisher makes), ``from_message`` (Image fields → BGR array, what the
tracker does first), ``detect`` (aruco Detector.detect on the full frame incl. the edge refinement),
``detect_window`` (window_tracker.WindowTracker.detect for both markers: the crops, with the full
frame where it falls back and every ``full_frame_every_n`` frames — so its median and p90 are what
the tracker pays per frame) and ``track`` / ``track_window`` (from_message + detect + marker poses:
the tracker's whole callback minus DDS). Full and window run on the same frames, in alternating
order so neither always finds the frame in the cache.

The resolution table (``--resolutions``, default 720p, 1080p and 4K) renders the same scene with the
intrinsics scaled to each size (the same camera with more pixels: the markers grow with it) and
times full against window over ``--table-frames`` frames. The end-to-end image path through the
node graph (render stamp → tendon command) is measured by
``python -m origami_arm_vs.evaluation.graph_bench --source images``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

from origami_arm_vs.vision.aruco import make_detector
from origami_arm_vs.sim.pinhole import CameraPose
from origami_arm_vs.vision.image import ImageFields, from_array, to_array, to_bgr
from origami_arm_vs.vision.marker import pose_from_corners
from origami_arm_vs.vision.window_tracker import WindowConfig, WindowTracker
from origami_arm_vs.sim.render import RenderConfig, render_frame
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig

#: Name → (width, height) px of the resolutions the table knows.
RESOLUTIONS = {"720p": (1280, 720), "1080p": (1920, 1080), "4k": (3840, 2160)}
STAGES = ("render", "to_message", "from_message", "detect", "detect_window", "track", "track_window")


def _sim(tilt_deg: float, size: tuple[int, int]) -> ArmSimulator:
    """The bench's simulator, its camera scaled from 1280x720 to ``size`` (same field of view)."""
    base = SimConfig().intrinsics
    s = size[0] / base.width
    intr = dataclasses.replace(base, width=size[0], height=size[1], fx=base.fx * s, fy=base.fy * s,
                               cx=base.cx * s, cy=base.cy * s)
    return ArmSimulator(SimConfig(camera_pose=CameraPose(tilt_deg=tilt_deg), intrinsics=intr))


def measure(frames: int = 200, tilt_deg: float = 15.0, seed: int = 3, size: tuple[int, int] = (1280, 720),
            window: WindowConfig = WindowConfig()) -> dict[str, np.ndarray]:
    """Seconds per frame of each stage (module docstring), as arrays of ``frames`` samples, on
    ``size`` (width, height) px frames."""
    sim = _sim(tilt_deg, size)
    g = sim.config.geometry
    rng = np.random.default_rng(seed)
    cfg = RenderConfig(width=size[0], height=size[1])
    det = make_detector()
    tracker = WindowTracker(make_detector(), (cfg.base_id, cfg.ee_id), window)
    side = sim.config.marker_side_mm
    t = {k: [] for k in STAGES}
    target = rng.uniform(g.length_min_mm, g.length_max_mm, 2 * sim.config.n_modules)
    for i in range(frames):
        if i % 40 == 0:                                   # a new pose across the workspace now and then
            target = rng.uniform(g.length_min_mm, g.length_max_mm, 2 * sim.config.n_modules)
        v = np.clip((target - sim.tendon_lengths().ravel()) / 2.0, -10.0, 10.0)
        sim.step(v, 1.0 / 30.0)
        t0 = time.perf_counter()
        img = render_frame(sim, cfg)
        t1 = time.perf_counter()
        f = from_array(img, "bgr8")
        t["render"].append(t1 - t0)
        t["to_message"].append(time.perf_counter() - t1)
        for name in (("", "_window") if i % 2 == 0 else ("_window", "")):
            d = tracker if name else det
            t2 = time.perf_counter()
            back = to_bgr(to_array(ImageFields(f.height, f.width, f.encoding, f.is_bigendian, f.step, f.data)),
                          "bgr8")
            t3 = time.perf_counter()
            found = d.detect(back)
            t4 = time.perf_counter()
            for corners in found.values():
                pose_from_corners(corners, side)
            t5 = time.perf_counter()
            if not name:
                t["from_message"].append(t3 - t2)
            t["detect" + name].append(t4 - t3)
            t["track" + name].append(t5 - t2)
    return {k: np.asarray(v) for k, v in t.items()}


def resolution_table(frames: int = 60, names=tuple(RESOLUTIONS), tilt_deg: float = 15.0) -> dict[str, dict]:
    """Per resolution name: ms per frame of full-frame detection and of windowed tracking
    (``{"size": [w, h], "full": {"median", "p90"}, "window": {...}}``)."""
    out = {}
    for name in names:
        size = RESOLUTIONS[name]
        res = measure(frames, tilt_deg, size=size)
        out[name] = {"size": list(size), **{k: _ms(res[stage]) for k, stage in (("full", "detect"),
                                                                                 ("window", "detect_window"))}}
    return out


def _ms(samples) -> dict:
    a = 1e3 * np.asarray(samples, dtype=float)
    return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m origami_arm_vs.evaluation.vision_bench",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=200, help="720p frames to time the stages on (default 200)")
    ap.add_argument("--tilt-deg", type=float, default=15.0, help="camera tilt (deg)")
    ap.add_argument("--resolutions", default=",".join(RESOLUTIONS),
                    help=f"resolution table, comma separated from {', '.join(RESOLUTIONS)}; '' skips it")
    ap.add_argument("--table-frames", type=int, default=60, help="frames per resolution of the table (default 60)")
    args = ap.parse_args(argv)
    names = [n.strip().lower() for n in args.resolutions.split(",") if n.strip()]
    bad = [n for n in names if n not in RESOLUTIONS]
    if args.frames < 1 or args.table_frames < 1 or bad:
        print(f"vision_bench: --frames and --table-frames must be >= 1 and --resolutions among "
              f"{', '.join(RESOLUTIONS)} (got {', '.join(bad) or 'a frame count < 1'})", file=sys.stderr)
        return 2
    res = measure(args.frames, args.tilt_deg)
    print(f"per 1280x720 frame over {args.frames} frames (ms): stage median p90 p99")
    for k, v in res.items():
        ms = 1e3 * v
        print(f"  {k:13s} {np.median(ms):7.2f} {np.percentile(ms, 90):7.2f} {np.percentile(ms, 99):7.2f}")
    full, win = np.median(res["detect"]), np.median(res["detect_window"])
    print(f"ArUco, both markers, 720p: full frame {1e3 * full:.2f} ms, window {1e3 * win:.2f} ms median "
          f"({full / win:.1f}x)")
    if names:
        table = resolution_table(args.table_frames, names, args.tilt_deg)
        print(f"\nArUco (both markers, edge refinement) against resolution, {args.table_frames} frames each (ms):")
        print(f"  {'resolution':20s} {'full median':>11s} {'p90':>7s} {'window median':>13s} {'p90':>7s} "
              f"{'speed-up':>8s}")
        for name, row in table.items():
            f, w = row["full"], row["window"]
            label = f"{name} ({row['size'][0]}x{row['size'][1]})"
            print(f"  {label:20s} {f['median']:11.2f} {f['p90']:7.2f} {w['median']:13.2f} {w['p90']:7.2f} "
                  f"{f['median'] / w['median']:7.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
