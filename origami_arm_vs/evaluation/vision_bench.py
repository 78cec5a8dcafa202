"""``python -m origami_arm_vs.evaluation.vision_bench``: time per 1280x720 frame of the image path's stages in
one process (a benchmark that prints numbers, not a test).

Stages, each timed over ``--frames`` frames of the simulator growing across the workspace:
``render`` (render.render_frame: body, plate, two warped ArUco markers), ``to_message`` (numpy →
Image fields, the copy a publisher makes), ``from_message`` (Image fields → BGR array, what the
tracker does first), ``detect`` (aruco Detector.detect incl. the edge refinement) and ``track``
(from_message + detect + marker poses: the tracker's whole callback minus DDS). The end-to-end
image path through the node graph (render stamp → tendon command) is measured by
``python -m origami_arm_vs.evaluation.graph_bench --source images``.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from origami_arm_vs.vision.aruco import make_detector
from origami_arm_vs.sim.pinhole import CameraPose
from origami_arm_vs.vision.image import ImageFields, from_array, to_array, to_bgr
from origami_arm_vs.vision.marker import pose_from_corners
from origami_arm_vs.sim.render import RenderConfig, render_frame
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig


def measure(frames: int = 200, tilt_deg: float = 15.0, seed: int = 3) -> dict[str, np.ndarray]:
    """Seconds per frame of each stage (module docstring), as arrays of ``frames`` samples."""
    sim = ArmSimulator(SimConfig(camera_pose=CameraPose(tilt_deg=tilt_deg)))
    g = sim.config.geometry
    rng = np.random.default_rng(seed)
    cfg = RenderConfig()
    det = make_detector()
    side = sim.config.marker_side_mm
    t = {k: [] for k in ("render", "to_message", "from_message", "detect", "track")}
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
        t2 = time.perf_counter()
        back = to_bgr(to_array(ImageFields(f.height, f.width, f.encoding, f.is_bigendian, f.step, f.data)), "bgr8")
        t3 = time.perf_counter()
        found = det.detect(back)
        t4 = time.perf_counter()
        for corners in found.values():
            pose_from_corners(corners, side)
        t5 = time.perf_counter()
        t["render"].append(t1 - t0)
        t["to_message"].append(t2 - t1)
        t["from_message"].append(t3 - t2)
        t["detect"].append(t4 - t3)
        t["track"].append(t5 - t2)
    return {k: np.asarray(v) for k, v in t.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m origami_arm_vs.evaluation.vision_bench",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=200, help="frames to time (default 200)")
    ap.add_argument("--tilt-deg", type=float, default=15.0, help="camera tilt (deg)")
    args = ap.parse_args(argv)
    if args.frames < 1:
        print("vision_bench: --frames must be >= 1", file=sys.stderr)
        return 2
    res = measure(args.frames, args.tilt_deg)
    print(f"per 1280x720 frame over {args.frames} frames (ms): stage median p99")
    for k, v in res.items():
        print(f"  {k:13s} {1e3 * np.median(v):7.2f} {1e3 * np.percentile(v, 99):7.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
