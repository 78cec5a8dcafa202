"""The node graph as a lab runs it: the launcher's sim profile (separate processes, real Fast DDS,
private domain, LOCALHOST discovery), a goal from a separate rclpy node, convergence checked from
that node — the shape grown and the true tip judged on the simulator's ground truth. The package's
topics are typed ``origami_arm_vs_msgs/msg/*`` in the graph, and a plain rclpy process of the venv
(no path or library variables set) receives the features by field name. Bounded in time; leaves no
process behind."""
import os
import pathlib
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest


from rosgraph import Observer, claim_domain, goal_pose, judge_on_truth, start_launcher, stop_and_check_gone  # noqa: E402

pytestmark = pytest.mark.ros

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOMAIN = claim_domain()
#: (u px, v px, yaw deg): the README's S-shape to the right (goal_from_shape of [[150,-0.5],[170,0.9]]
#: mm/rad on the camera of config/params.yaml), grown at the default speed, rendered images, as users
#: run `make demo`.
README_GOAL = (726.0, 450.0, 112.0)
#: What the running graph must advertise, with the types of origami_arm_vs_msgs.
TYPED_TOPICS = {"/features": "Features", "/reference": "Reference", "/desired_shape": "DesiredShape",
                "/controller_state": "ControllerState", "/markers": "MarkerPoses", "/arcs": "ModuleArcs"}
#: A separate subscriber that knows nothing of this package but the message type.
LISTENER = """
import sys, time
import rclpy
from rclpy.qos import qos_profile_sensor_data
from origami_arm_vs_msgs.msg import Features
rclpy.init()
node = rclpy.create_node("typed_features_listener")
got = []
node.create_subscription(Features, "features", got.append, qos_profile_sensor_data)
end = time.monotonic() + 30.0
while len(got) < 3 and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
for m in got:
    print(m.header.stamp.sec, m.header.frame_id, m.active, repr(m.s), repr(m.kappa), m.frames)
sys.exit(0 if len(got) >= 3 else 1)
"""


def _typed_features_listener(tmp_path) -> subprocess.Popen:
    """LISTENER in the venv's Python, outside the checkout, without PYTHONPATH or LD_LIBRARY_PATH."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "LD_LIBRARY_PATH", "AMENT_PREFIX_PATH", "_ROS_WHEELS_BOOTSTRAP_COMPLETE")}
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(DOMAIN),
               ROS_LOG_DIR=str(tmp_path / "ros_log"))
    return subprocess.Popen([sys.executable, "-c", LISTENER], cwd=str(tmp_path), env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)



@pytest.fixture()
def launched(tmp_path):
    params = tmp_path / "params_under_test.yaml"
    shutil.copy(ROOT / "config" / "params.yaml", params)
    log = open(tmp_path / "launch.log", "w")
    proc = start_launcher("sim", DOMAIN, log, "--params", str(params))
    try:
        yield proc, tmp_path / "launch.log"
    finally:
        log.close()
        stop_and_check_gone(proc, str(params))


def test_sim_profile_grows_both_modules_to_the_goal(launched):
    from geometry_msgs.msg import PoseStamped
    from origami_arm_vs_msgs.msg import ControllerState, DesiredShape, Features, GoalStatus, MarkerPoses, ModuleArcs
    from origami_arm_vs_msgs.msg import Reference
    from std_msgs.msg import Float64MultiArray

    from origami_arm_vs.nodes.common import LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS, decode

    proc, logfile = launched
    holding = Reference.PHASE_HOLDING
    obs = Observer(DOMAIN, "integration_observer")
    node = obs.node
    seen = {"features": [], "reference": [], "command": [], "status": [], "state": [], "truth": [], "desired": [],
            "markers": []}
    # What the user judges comes from the simulator's ground truth (rosgraph.judge_on_truth).
    node.create_subscription(ModuleArcs, "sim/ground_truth",
                             lambda m: seen["truth"].append((time.monotonic(), decode("ModuleArcs", m))), RELIABLE_QOS)
    node.create_subscription(DesiredShape, "desired_shape", lambda m: seen["desired"].append(decode("DesiredShape", m)),
                             LATCHED_QOS)
    node.create_subscription(MarkerPoses, "markers", lambda m: seen["markers"].append(decode("MarkerPoses", m)),
                             SENSOR_QOS)
    node.create_subscription(ControllerState, "controller_state",
                             lambda m: seen["state"].append((time.monotonic(), decode("ControllerState", m))),
                             RELIABLE_QOS)
    node.create_subscription(Features, "features",
                             lambda m: seen["features"].append((time.monotonic(), decode("Features", m))),
                             SENSOR_QOS)
    node.create_subscription(Reference, "reference",
                             lambda m: seen["reference"].append((time.monotonic(), decode("Reference", m))),
                             RELIABLE_QOS)
    node.create_subscription(Float64MultiArray, "tendons/command",
                             lambda m: seen["command"].append((time.monotonic(), list(m.data))), RELIABLE_QOS)
    node.create_subscription(GoalStatus, "goal_status", lambda m: seen["status"].append(decode("GoalStatus", m)),
                             RELIABLE_QOS)
    goal_pub = node.create_publisher(PoseStamped, "goal_pose", RELIABLE_QOS)

    def spin_for(seconds, stop=lambda: False):
        obs.spin_for(seconds, stop, alive=proc, log=logfile)

    try:
        # The graph is up and calibrated once module 1's features flow (simulated tip click).
        spin_for(40, lambda: bool(seen["features"]))
        assert seen["features"], "no features within 40 s:\n" + logfile.read_text()[-3000:]
        # Discovery is asynchronous: a publisher may be seen a moment after data flowed elsewhere.
        def typed():
            return {name: t for name, t in node.get_topic_names_and_types() if name in TYPED_TOPICS}
        spin_for(10, lambda: len(typed()) == len(TYPED_TOPICS))
        types = typed()
        assert types == {name: [f"origami_arm_vs_msgs/msg/{t}"] for name, t in TYPED_TOPICS.items()}, types
        listener = _typed_features_listener(logfile.parent)
        try:
            spin_for(45, lambda: listener.poll() is not None)
            out, err = listener.communicate(timeout=15)
        finally:
            if listener.poll() is None:
                listener.kill()
                listener.wait(timeout=5)
        assert listener.returncode == 0, f"the separate listener got no features:\n{out}\n{err}"
        rows = [line.split() for line in out.splitlines()]
        assert len(rows) >= 3 and all(r[1] == "camera_color_optical_frame" and r[2] == "0" and float(r[3]) > 0
                                      and int(r[5]) >= 1 for r in rows), out
        goal = goal_pose(*README_GOAL)
        obs.send_until_accepted(goal_pub, goal, seen["status"], 10, alive=proc, log=logfile)
        assert seen["status"] and seen["status"][-1]["accepted"] == 1, seen["status"]

        def settled_for(seconds):
            # Growth done and the tip alignment finished: the servo holds (STATUS_HOLD) in phase HOLDING.
            refs = [t for t, r in seen["reference"] if r["phase"] == holding]
            held = [t for t, c in seen["state"] if c["status"] == ControllerState.STATUS_HOLD and refs and t > refs[0]]
            return bool(held) and time.monotonic() - held[0] > seconds

        spin_for(150, lambda: settled_for(4.0))
        assert settled_for(4.0), "never settled on the final shape:\n" + logfile.read_text()[-3000:]
        # Module 2 was planned again from module 1's measured tip when it started (doc/design.md §4).
        assert "module 2 planned again from module 1's measured tip" in logfile.read_text()
        aligning = [t for t, c in seen["state"] if c["status"] == ControllerState.STATUS_ALIGNING]
        assert aligning, "the tip alignment never ran"
        # What the user judges: the measured tip on the goal (mean of the last second's states).
        tips = np.array([(c["tip_error_px"], c["tip_error_deg"]) for t, c in seen["state"]
                         if c["tip_valid"] and t > seen["state"][-1][0] - 1.0])
        assert len(tips) >= 5, "no measured tip error in the last second"
        tip = tips.mean(axis=0)
        print(f"\nmeasured tip {tip[0]:.2f} px, {tip[1]:.2f} deg from the goal; "
              f"aligned in {aligning[-1] - aligning[0]:.1f} s")
        assert tip[0] <= 3.0 and tip[1] <= 1.0, tip
        # An infeasible goal now is rejected with a reason, and the grown shape stays.
        n_status, n_ref = len(seen["status"]), len(seen["reference"])
        far = PoseStamped()
        far.pose.position.x, far.pose.position.y, far.pose.orientation.w = 640.0, 715.0, 1.0
        goal_pub.publish(far)
        spin_for(5, lambda: len(seen["status"]) > n_status)
        rejected = seen["status"][n_status:]
        too_far = GoalStatus.REASON_TOO_FAR
        assert rejected and rejected[-1]["accepted"] == 0 and rejected[-1]["reason"] == too_far, rejected
        spin_for(2)
        assert all(r["phase"] == holding for _, r in seen["reference"][n_ref:])
    finally:
        obs.close()

    # Features converged to the reference for both modules just before each one's switch rule
    # fired (afterwards the tip alignment trades module 2's features for the tip pose): mean of the
    # last 10 frames before then within the acceptance bands.
    t_hold = next(t for t, r in seen["reference"] if r["phase"] == holding)
    by_module = {}
    ref_by_module = {}
    for _, r in seen["reference"]:
        if r["phase"] in (2, 4):  # SETTLING / HOLDING: the reference stands at the target
            ref_by_module[r["active"]] = (r["s_ref"], r["kappa_ref"])
    for t, f in seen["features"]:
        if t < t_hold:
            by_module.setdefault(f["active"], []).append((f["s"], f["kappa"]))
    assert set(ref_by_module) == {0, 1} and {0, 1} <= set(by_module)
    for i in (0, 1):
        s_star, k_star = ref_by_module[i]
        f = np.mean(np.array(by_module[i][-10:]), axis=0)
        assert abs(f[0] - s_star) / s_star < 0.01, (i, f, s_star)
        assert abs(f[1] - k_star) * s_star < 0.02, (i, f, k_star)
    # The shape grown and the tip, on the simulator's ground truth; every frame's markers found.
    rows = judge_on_truth(seen, README_GOAL[:2])
    detected = np.mean([m["base_detected"] and m["ee_detected"] for m in seen["markers"]])
    print(f"\nREADME_GOAL on the ground truth: {rows}; markers found in {100 * detected:.1f} % of the frames")
    for i in (1, 2):
        r = rows[f"module{i}"]
        assert r["e_s_percent"] < 1.0 and r["e_kappa_s_rad"] < 0.02, rows
    assert rows["tip_error_px"] <= 3.0, rows
    assert detected > 0.95, detected
    # The command goes to zero: over the last 2 s of holding, tiny (dead band ±0.2 mm/s).
    t_end = seen["command"][-1][0]
    last = np.array([c for t, c in seen["command"] if t > t_end - 2.0])
    assert last.shape[0] >= 10 and np.all(np.isfinite(last))
    assert np.max(np.abs(last)) < 0.6 and np.mean(np.abs(last)) < 0.2, last
    # Module 1's channels are held while module 2 grows.
    t_m2 = next(t for t, r in seen["reference"] if r["active"] == 1)
    growing_2 = np.array([c for t, c in seen["command"] if t_m2 + 0.3 < t < t_hold - 0.3])
    assert growing_2.shape[0] >= 20 and np.all(growing_2[:, :2] == 0.0)


def test_services_pause_resume_stop_and_reset(launched):
    from geometry_msgs.msg import PoseStamped
    from origami_arm_vs_msgs.msg import Features, GoalStatus, Reference
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    from origami_arm_vs.messages import constants
    from origami_arm_vs.nodes.common import RELIABLE_QOS, SENSOR_QOS, decode

    proc, logfile = launched
    phases = constants(Reference)
    obs = Observer(DOMAIN, "service_probe")
    node = obs.node
    seen = {"features": [], "reference": [], "command": [], "status": []}
    node.create_subscription(Features, "features", lambda m: seen["features"].append(m), SENSOR_QOS)
    node.create_subscription(Reference, "reference",
                             lambda m: seen["reference"].append((time.monotonic(), decode("Reference", m))),
                             RELIABLE_QOS)
    node.create_subscription(Float64MultiArray, "tendons/command",
                             lambda m: seen["command"].append((time.monotonic(), list(m.data))), RELIABLE_QOS)
    node.create_subscription(GoalStatus, "goal_status", lambda m: seen["status"].append(decode("GoalStatus", m)),
                             RELIABLE_QOS)
    goal_pub = node.create_publisher(PoseStamped, "goal_pose", RELIABLE_QOS)
    clients = {name: node.create_client(Trigger, name)
               for name in ("grow/start", "grow/pause", "grow/reset", "stop", "resume")}

    def spin_for(seconds, stop=lambda: False):
        obs.spin_for(seconds, stop, alive=proc, log=logfile)

    sent_at = {}

    def call(name):
        assert clients[name].wait_for_service(timeout_sec=20.0), name
        sent_at[name] = time.monotonic()
        fut = clients[name].call_async(Trigger.Request())
        spin_for(10, fut.done)
        assert fut.done(), name
        return fut.result()

    def phase_now():
        return seen["reference"][-1][1]["phase"] if seen["reference"] else None

    try:
        spin_for(40, lambda: bool(seen["features"]))
        assert not call("grow/start").success  # no goal yet: refused with a reason
        goal = goal_pose(726.0, 450.0, 112.0)
        obs.send_until_accepted(goal_pub, goal, seen["status"], 10, alive=proc, log=logfile)
        spin_for(10, lambda: phase_now() == phases["PHASE_GROWING"])
        assert phase_now() == phases["PHASE_GROWING"]
        spin_for(3)

        # Pause: the reference stands still and the commands go to zero.
        assert call("grow/pause").success
        spin_for(1.0)
        t_mark = time.monotonic()
        spin_for(2.0)
        paused = [r for t, r in seen["reference"] if t > t_mark]
        assert paused and all(r["phase"] == phases["PHASE_PAUSED"] for r in paused)
        assert len({round(r["s_ref"], 6) for r in paused}) == 1
        assert all(max(map(abs, c)) == 0.0 for t, c in seen["command"] if t > t_mark)

        # Resume: growing again, the reference moves on.
        assert call("grow/start").success
        spin_for(3.0)
        assert phase_now() == phases["PHASE_GROWING"]
        assert any(max(map(abs, c)) > 0.5 for t, c in seen["command"][-10:])

        # Stop: zero at once, latched until resume. A command the timer published before the
        # service was handled may still be in flight when the call is sent; from the moment the
        # service has answered, every command is zero, and the first zero came within one
        # control period (0.1 s) of the call.
        assert call("stop").success
        t_stop, t_answered = sent_at["stop"], time.monotonic()
        spin_for(2.0)
        after = [(t, c) for t, c in seen["command"] if t > t_stop]
        first_zero = next(t for t, c in after if max(map(abs, c)) == 0.0)
        assert first_zero - t_stop < 0.1
        assert all(max(map(abs, c)) == 0.0 for t, c in after if t > t_answered)
        assert call("resume").success
        spin_for(2.0)
        assert any(max(map(abs, c)) > 0.5 for t, c in seen["command"][-10:])

        # Reset of a partly grown arm: it is shrunk back first (module 1 is the grown one), then
        # IDLE with module 1 next.
        assert call("grow/reset").success
        spin_for(1.5)
        assert phase_now() == phases["PHASE_SHRINKING"] and seen["reference"][-1][1]["active"] == 0
        spin_for(60, lambda: phase_now() == phases["PHASE_IDLE"])
        assert phase_now() == phases["PHASE_IDLE"], "never back to IDLE after the shrink"
        assert all(max(c) <= 0.0 for t, c in seen["command"] if t > sent_at["grow/reset"] + 0.3), \
            "a tendon lengthened while shrinking"
    finally:
        obs.close()
