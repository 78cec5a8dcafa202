"""The image path in the loop: arm_simulator renders camera frames, marker_tracker finds the ArUco
markers with OpenCV, and the rest of the graph grows the arm from those detections (separate
processes, private domain, LOCALHOST)."""
import math
import os
import pathlib
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

if os.environ.get("CI"):
    import cv2  # noqa: F401  (CI must never skip the vision tests silently)
    import rclpy
else:
    pytest.importorskip("cv2")
    rclpy = pytest.importorskip("rclpy")

from rosgraph import Observer, stop_group  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOMAIN = 130 + os.getpid() % 40


def test_rendered_images_tracked_and_grown_to_the_goal(tmp_path):
    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import Float64MultiArray

    from origami_arm_vs.codec import codec_for
    from origami_arm_vs.nodes.common import RELIABLE_QOS, SENSOR_QOS, decode

    params = yaml.safe_load((ROOT / "config" / "params.yaml").read_text())
    params["arm_simulator"]["ros__parameters"]["render_images"] = True
    pfile = tmp_path / "params_image_loop.yaml"
    pfile.write_text(yaml.safe_dump(params))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(DOMAIN),
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    log = open(tmp_path / "launch.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "origami_arm_vs.launch", "--params", str(pfile),
                             "--domain-id", str(DOMAIN), "--only",
                             "arm_simulator,marker_tracker,arc_fitter,reference_generator,servo_controller"],
                            cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    holding = codec_for("Reference").constants["PHASE_HOLDING"]
    obs = Observer(DOMAIN, "image_loop_observer")
    node = obs.node
    seen = {"markers": [], "reference": [], "status": [], "truth": []}
    node.create_subscription(Float64MultiArray, "markers", lambda m: seen["markers"].append(decode("MarkerPoses", m)), SENSOR_QOS)
    node.create_subscription(Float64MultiArray, "reference", lambda m: seen["reference"].append((time.monotonic(), decode("Reference", m))), RELIABLE_QOS)
    node.create_subscription(Float64MultiArray, "goal_status", lambda m: seen["status"].append(decode("GoalStatus", m)), RELIABLE_QOS)
    node.create_subscription(Float64MultiArray, "sim/ground_truth", lambda m: seen["truth"].append(decode("ModuleArcs", m)), RELIABLE_QOS)
    goal_pub = node.create_publisher(PoseStamped, "goal_pose", RELIABLE_QOS)

    def spin_for(seconds, stop=lambda: False):
        obs.spin_for(seconds, stop, alive=proc, log=tmp_path / "launch.log")

    def holding_for(seconds):
        refs = [t for t, r in seen["reference"] if r["phase"] == holding]
        return bool(refs) and time.monotonic() - refs[0] > seconds

    try:
        spin_for(40, lambda: len(seen["markers"]) >= 30)
        assert len(seen["markers"]) >= 30, "no markers from the tracker:\n" + (tmp_path / "launch.log").read_text()[-3000:]
        spin_for(20, lambda: goal_pub.get_subscription_count() > 0)
        goal = PoseStamped()
        goal.pose.position.x, goal.pose.position.y = 726.0, 450.0
        goal.pose.orientation.z, goal.pose.orientation.w = math.sin(math.radians(56)), math.cos(math.radians(56))
        obs.send_until_accepted(goal_pub, goal, seen["status"], 15, alive=proc, log=tmp_path / "launch.log")
        assert any(st["accepted"] for st in seen["status"]), seen["status"]
        spin_for(150, lambda: holding_for(4.0))
        assert holding_for(4.0), "never held the final shape:\n" + (tmp_path / "launch.log").read_text()[-3000:]
    finally:
        obs.close()
        stop_group(proc)
        log.close()
    detected = np.mean([m["base_detected"] and m["ee_detected"] for m in seen["markers"]])
    assert detected > 0.95, detected
    # Ground truth of the final shape against the desired targets (the reference while holding).
    final_ref = [r for _, r in seen["reference"] if r["phase"] == holding][-1]
    truth = seen["truth"][-1]
    s_true, k_true = truth["s"][1], truth["kappa"][1]
    assert abs(s_true - final_ref["s_ref"]) / final_ref["s_ref"] < 0.01, (s_true, final_ref)
    assert abs(k_true - final_ref["kappa_ref"]) * final_ref["s_ref"] < 0.02, (k_true, final_ref)
