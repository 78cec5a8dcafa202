"""Vision issue acceptance: the launcher's ``sim`` profile — arm_simulator rendering 1280x720 camera
images, marker_tracker finding the ArUco markers with OpenCV, arc_fitter, reference_generator,
servo_controller as separate processes on a private domain (LOCALHOST) — grows the arm to two
different goals (and test_graph_integration to a third). A separate rclpy node checks, against the
simulator's ground truth, what the user judges — the true tip within 3 px of the goal once the tip
alignment is done, the measured heading within 1° — and the shape the growth reached before that
alignment with the core issue's bounds: |e_s| < 1 % of s* and |e_kappa|·s* < 0.02 rad, both modules."""
import json
import math
import pathlib
import time

import numpy as np
import pytest
import yaml

import cv2  # noqa: F401  (CI must never skip the vision tests silently)

from rosgraph import Observer, claim_domain, growth_end, hold_start, judge_on_truth, start_launcher, stop_group  # noqa: E402

pytestmark = pytest.mark.ros

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOMAIN = claim_domain()

#: (u px, v px, yaw deg) goals of the camera in config/params.yaml (tilt 15°): a C-shape to the left
#: and a C-shape to the right (goal_from_shape of [[150,0.6],[170,0.7]], [[160,-0.4],[150,-0.6]]
#: mm/rad). The README's S-shape to the right at the default growth speed, as users run it, is
#: test_graph_integration's goal, judged there on the same ground truth (judge_on_truth).
GOALS = {"c_left": (385.6, 371.0, 165.2), "c_right": (822.2, 413.9, 31.4)}
#: Growth speed (px/s) per goal: x1.5 (the headline bench: 49 of 50 family rigs converged), which
#: saves wall time. Not x2: there module 2 ends its growth 2.2 % (c_left) long, outside this test's
#: 1 % band, though the tip then lands within 0.5 px. None: the default.
GROWTH_SPEED_PX_S = {"c_left": 9.0, "c_right": 9.0}
DEFAULT_GROWTH_SPEED_PX_S = 6.0
HOLD_S = 4.0          #: the servo must hold the aligned tip this long ...
MEASURE_S = 2.0       #: ... and the ground truth of its last MEASURE_S seconds is judged (and of the
                      #: MEASURE_S before growth ended, for the features)
RUN_TIMEOUT_S = 200.0


@pytest.mark.parametrize("name", sorted(GOALS))
def test_image_based_loop_reaches_goal(name, tmp_path):
    from origami_arm_vs_msgs.msg import ControllerState, DesiredShape, MarkerPoses, ModuleArcs, Reference

    from origami_arm_vs.nodes.common import LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS, decode

    u, v, yaw = GOALS[name]
    domain = DOMAIN                    # the runs are sequential: one private domain serves all
    log_path = tmp_path / "launch.log"
    log = open(log_path, "w")
    args = [f"--goal={u},{v},{yaw}"]
    speed = GROWTH_SPEED_PX_S[name]
    if speed is not None:
        params = tmp_path / "growth_speed.yaml"
        params.write_text(yaml.safe_dump({"reference_generator": {"ros__parameters": {"growth_speed_px_s": speed}}}))
        args += ["--params", str(params)]
    proc = start_launcher("sim", domain, log, *args)
    obs = Observer(domain, f"image_acceptance_{name}")
    seen = {"markers": [], "reference": [], "truth": [], "desired": [], "state": []}
    sub = obs.node.create_subscription
    sub(MarkerPoses, "markers", lambda m: seen["markers"].append(decode("MarkerPoses", m)), SENSOR_QOS)
    sub(Reference, "reference", lambda m: seen["reference"].append((time.monotonic(), decode("Reference", m))),
        RELIABLE_QOS)
    sub(ModuleArcs, "sim/ground_truth", lambda m: seen["truth"].append((time.monotonic(), decode("ModuleArcs", m))),
        RELIABLE_QOS)
    sub(DesiredShape, "desired_shape", lambda m: seen["desired"].append(decode("DesiredShape", m)), LATCHED_QOS)
    sub(ControllerState, "controller_state",
        lambda m: seen["state"].append((time.monotonic(), decode("ControllerState", m))), RELIABLE_QOS)

    def held():
        # The tip alignment is done: the servo holds in phase HOLDING.
        return hold_start(seen["reference"], seen["state"])

    t0 = time.monotonic()
    try:
        obs.spin_for(RUN_TIMEOUT_S, lambda: held() is not None and time.monotonic() - held() > HOLD_S,
                     alive=proc, log=log_path)
    finally:
        obs.close()
        stop_group(proc)
        log.close()
    text = log_path.read_text()
    assert held() is not None, f"{name}: never held the final shape:\n" + text[-4000:]
    assert "Traceback" not in text, text[-4000:]
    # The growth ran at the speed meant: the governor may slow it down, never speed it up, and an
    # override must have taken effect (faster than the default could ever be).
    rates = [r["s_dot_ref"] for _, r in seen["reference"] if r["phase"] == Reference.PHASE_GROWING]
    assert rates and max(rates) <= (speed or DEFAULT_GROWTH_SPEED_PX_S) * (1 + 1e-9), (name, max(rates))
    assert speed is None or max(rates) > 1.2 * DEFAULT_GROWTH_SPEED_PX_S, (name, max(rates))
    detected = np.mean([m["base_detected"] and m["ee_detected"] for m in seen["markers"]])
    assert detected > 0.95, detected
    desired = seen["desired"][-1]
    assert math.hypot(desired["goal_u"] - u, desired["goal_v"] - v) < 1e-6
    rows = judge_on_truth(seen, (u, v), MEASURE_S)
    end = max(t for t, _ in seen["truth"])
    heads = [c["tip_error_deg"] for t, c in seen["state"] if t > end - MEASURE_S and c["tip_valid"]]
    rows["measured_heading_error_deg"] = float(np.mean(heads)) if heads else None
    rows["markers_detected"] = float(detected)
    rows["time_to_grown_s"] = growth_end(seen["reference"]) - t0
    rows["time_to_aligned_s"] = held() - t0
    print(f"\nIMAGE_ACCEPTANCE {name} {json.dumps(rows)}")
    for i in (1, 2):
        r = rows[f"module{i}"]
        assert r["e_s_percent"] < 1.0 and r["e_kappa_s_rad"] < 0.02, (name, rows)
    assert rows["tip_error_px"] <= 3.0 and heads and rows["measured_heading_error_deg"] <= 1.0, (name, rows)
