"""arc_fitter keeps its tip-offset calibration across a restart and refuses to servo without one
(real processes, private domain, LOCALHOST)."""
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

if os.environ.get("CI"):
    import rclpy
else:
    rclpy = pytest.importorskip("rclpy")

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOMAIN = 100 + os.getpid() % 20


def start(node, overrides: dict, log, tmp):
    """Start a node with config/params.yaml plus node-specific overrides (a ``-p`` override counts
    as a wildcard and loses against the file's node section, so the overrides go into a file)."""
    import yaml

    params = yaml.safe_load((ROOT / "config" / "params.yaml").read_text())
    params.setdefault(node, {"ros__parameters": {}})["ros__parameters"].update(overrides)
    path = tmp / f"{node}_{len(list(tmp.glob(node + '_*')))}.yaml"
    path.write_text(yaml.safe_dump(params))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(DOMAIN),
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-m", f"origami_arm_vs.nodes.{node}", "--ros-args",
                             "--params-file", str(path)], env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def stop(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)


def features_within(seconds):
    from std_msgs.msg import Float64MultiArray

    from origami_arm_vs.nodes.common import SENSOR_QOS

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    node = rclpy.create_node("calibration_probe", context=ctx)
    got = []
    node.create_subscription(Float64MultiArray, "features", got.append, SENSOR_QOS)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end and len(got) < 5:
            ex.spin_once(timeout_sec=0.05)
        return len(got)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_written_reloaded_after_restart_and_missing_refused(tmp_path):
    calib = tmp_path / "tip_offset.yaml"
    log = open(tmp_path / "nodes.log", "w")
    procs = []
    try:
        # 1. Missing file, no click: refused (no features) and said so.
        sim = start("arm_simulator", {"auto_tip_click": False}, log, tmp_path)
        fit = start("arc_fitter", {"tip_offset_file": str(calib)}, log, tmp_path)
        procs += [sim, fit]
        assert features_within(8.0) == 0
        stop(fit)
        # 2. With the simulated click: features flow and the file is written.
        stop(sim)
        sim = start("arm_simulator", {"auto_tip_click": True, "tip_click_delay_s": 2.0}, log, tmp_path)
        fit = start("arc_fitter", {"tip_offset_file": str(calib)}, log, tmp_path)
        procs += [sim, fit]
        assert features_within(20.0) >= 5
        assert calib.exists() and "tip_offsets" in calib.read_text()
        # 3. Restart without a click: the saved calibration is reloaded.
        stop(fit)
        stop(sim)
        sim = start("arm_simulator", {"auto_tip_click": False}, log, tmp_path)
        fit = start("arc_fitter", {"tip_offset_file": str(calib)}, log, tmp_path)
        procs += [sim, fit]
        assert features_within(15.0) >= 5
    finally:
        for p in procs:
            stop(p)
        log.close()
    text = (tmp_path / "nodes.log").read_text()
    assert "no tip-offset calibration at" in text
    assert "tip-offset calibration saved to" in text and "tip offset reloaded from" in text
    assert "Traceback" not in text
