"""``python -m origami_arm_vs.evaluation.graph_bench``: latency and CPU of the real node graph (a benchmark that
prints numbers, not a test).

Starts the launcher's ``sim`` profile (separate processes, Fast DDS on loopback, a private domain)
with the control rate overridden, sends the S-shape goal, and for ``--seconds`` records every
``controller_state``: the latency of a command is its stamp minus the capture stamp of the
frames it used (``measurement_stamp``) — this includes the simulated camera delivery latency
(``latency_min_s``/``latency_max_s``), which is reported separately so the graph's own share is
visible. CPU share per node is read from /proc (user + system time over the run).

``--source images`` (the sim profile's default) runs the image path: arm_simulator renders
1280x720 frames stamped when rendered, marker_tracker detects the markers, so the latency is render
stamp → tendon command (no simulated delivery latency). ``--source markers`` publishes the marker
poses directly (render_images false, marker_tracker skipped) with the simulated camera latency.
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _node_pids(marker: str) -> dict[str, int]:
    out = {}
    for d in pathlib.Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        text = b" ".join(cmd).decode(errors="ignore")
        if marker in text and "origami_arm_vs.nodes." in text:
            out[text.split("origami_arm_vs.nodes.")[1].split()[0]] = int(d.name)
    return out


def _cpu_s(pid: int) -> float:
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run(rate_hz: float, seconds: float, domain: int, source: str = "images") -> dict:
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from origami_arm_vs_msgs.msg import ControllerState, Features, GoalStatus

    from origami_arm_vs.tool.gesture import yaw_quaternion
    from origami_arm_vs.nodes.common import RELIABLE_QOS, decode
    from origami_arm_vs.parameters import parameter
    from origami_arm_vs.sim.simulator import SIMULATOR_PARAMETERS

    params = yaml.safe_load((ROOT / "config" / "params.yaml").read_text())
    section = {node: params.setdefault(node, {}).setdefault("ros__parameters", {})
               for node in ("servo_controller", "reference_generator", "arm_simulator")}
    for node in ("servo_controller", "reference_generator"):
        section[node]["control_rate_hz"] = float(rate_hz)
    images = source == "images"
    section["arm_simulator"]["render_images"] = images
    latency = [section["arm_simulator"].get(n, parameter(SIMULATOR_PARAMETERS, n).default)
               for n in ("latency_min_s", "latency_max_s")]
    cam_latency = 0.0 if images else 0.5 * sum(latency)
    tmp = tempfile.NamedTemporaryFile("w", suffix=f"_bench_{rate_hz:g}hz.yaml", delete=False)
    yaml.safe_dump(params, tmp)
    tmp.close()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain),
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    skip = [] if images else ["--skip", "marker_tracker"]
    proc = subprocess.Popen([sys.executable, "-m", "origami_arm_vs.runtime.launch", "--params", tmp.name,
                             "--domain-id", str(domain)] + skip, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("graph_bench", context=ctx)
    lat = []
    feats = []
    node.create_subscription(ControllerState, "controller_state",
                             lambda m: lat.append(decode("ControllerState", m)), RELIABLE_QOS)
    from origami_arm_vs.nodes.common import SENSOR_QOS
    node.create_subscription(Features, "features", lambda m: feats.append(1), SENSOR_QOS)
    pub = node.create_publisher(PoseStamped, "goal_pose", RELIABLE_QOS)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        end = time.monotonic() + 60
        while not feats and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        while pub.get_subscription_count() == 0 and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        goal = PoseStamped()
        goal.pose.position.x, goal.pose.position.y = 726.0, 450.0
        q = goal.pose.orientation
        q.x, q.y, q.z, q.w = yaw_quaternion(math.radians(112.0))
        pub.publish(goal)
        status = []
        node.create_subscription(GoalStatus, "goal_status", lambda m: status.append(decode("GoalStatus", m)),
                                 RELIABLE_QOS)
        pids = _node_pids(tmp.name)
        cpu0 = {k: _cpu_s(p) for k, p in pids.items()}
        t0 = time.monotonic()
        lat.clear()
        while time.monotonic() - t0 < seconds:
            ex.spin_once(timeout_sec=0.05)
        wall = time.monotonic() - t0
        print(f"goal status: {status[-1] if status else 'none received'}", flush=True)
        cpu = {k: 100.0 * (_cpu_s(p) - cpu0[k]) / wall for k, p in pids.items()}
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
        os.unlink(tmp.name)
    d = np.array([s["stamp"] - s["measurement_stamp"] for s in lat if s["measurement_stamp"] > 0])
    return {"source": source, "rate_hz": rate_hz, "commands": len(lat), "with_measurement": int(d.size),
            "latency_median_ms": 1000 * float(np.median(d)), "latency_p99_ms": 1000 * float(np.percentile(d, 99)),
            "camera_latency_ms": 1000 * cam_latency,
            "graph_median_ms": 1000 * (float(np.median(d)) - cam_latency),
            "graph_p99_ms": 1000 * (float(np.percentile(d, 99)) - cam_latency),
            "cpu_percent": {k: round(v, 1) for k, v in sorted(cpu.items())}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m origami_arm_vs.evaluation.graph_bench",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--rates", default="10,30", help="control rates to measure (Hz), comma separated")
    ap.add_argument("--seconds", type=float, default=30.0, help="measurement time per rate (s)")
    ap.add_argument("--domain-id", type=int, default=77)
    ap.add_argument("--source", choices=("images", "markers"), default="images",
                    help="rendered images through marker_tracker (default) or direct marker poses")
    ap.add_argument("--json", metavar="FILE", help="also write the results (a list, one per rate) to FILE")
    args = ap.parse_args(argv)
    results = []
    for k, rate in enumerate(float(r) for r in args.rates.split(",")):
        r = run(rate, args.seconds, args.domain_id + k, args.source)
        results.append(r)
        print(f"{r['source']}, {r['rate_hz']:g} Hz: {r['commands']} commands; measurement stamp -> command "
              f"median {r['latency_median_ms']:.1f} ms, p99 {r['latency_p99_ms']:.1f} ms "
              f"(of which simulated camera delivery {r['camera_latency_ms']:.0f} ms: graph median "
              f"{r['graph_median_ms']:.1f} ms, p99 {r['graph_p99_ms']:.1f} ms); CPU % of one core: {r['cpu_percent']}",
              flush=True)
    if args.json:
        import json

        pathlib.Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
