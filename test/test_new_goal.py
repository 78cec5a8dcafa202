"""A new goal while the arm is grown (issue 12 item 5): the sim graph shrinks the arm back, the last
module first, then grows to the new goal and puts the tip on it — for a goal changed mid-growth
and for a second goal after the first one was reached. Real launcher, real node processes, real
Fast DDS on loopback; the tip is judged against the simulator's ground truth."""
import math
import pathlib
import time

import numpy as np
import pytest
import yaml
from rosgraph import Observer, claim_domain, goal_pose, start_launcher, stop_and_check_gone

pytestmark = pytest.mark.ros

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOMAIN = claim_domain()
#: (u px, v px, yaw deg): goals of config/params.yaml's camera (tilt 15°), goal_from_shape of
#: [[110,-0.4],[150,-0.6]], [[110,-0.4],[115,0.6]], [[115,0.4],[120,0.4]] (mm, rad). What is judged
#: here — shrink first, the last module first, then the tip on the new goal — does not need long
#: modules, so the changed and the second goal are compact shapes (an S to the right, a C to the
#: left, each module ~115 mm: short to grow and short to shrink back); the first goal's module 2
#: is long enough to be still growing when the goal changes. test_image_acceptance grows long
#: modules (150-170 mm) at the default speed.
FIRST, CHANGED, SECOND = (804.8, 346.5, 31.0), (686.5, 346.1, 101.2), (513.6, 333.3, 138.0)
#: Growth ×2 (the bench's fastest "ours" speed: 49 of 50 family rigs converged, tip worst 2.3 px) and
#: shrinking at the actuator's speed limit (arm_simulator's actuator_vmax_mm_s), to keep the test short.
#: What is judged here is the tip after the tip alignment, not the shape the growth ended on (that
#: is test_image_acceptance's, at ×1.5).
GROWTH_SPEED_PX_S = 12.0
SHRINK_V_MAX_MM_S = 12.0
TIP_TOL_PX, TIP_TOL_DEG = 3.0, 1.0


def test_a_changed_goal_and_a_second_goal_shrink_back_then_land_on_the_new_goal(tmp_path):
    from origami_arm_vs_msgs.msg import ControllerState, GoalStatus, ModuleArcs, Reference
    from geometry_msgs.msg import PoseStamped

    from origami_arm_vs.model.arc import Arc, Pose
    from origami_arm_vs.nodes.common import RELIABLE_QOS, decode

    params = tmp_path / "params_new_goal.yaml"
    doc = yaml.safe_load((ROOT / "config" / "params.yaml").read_text())
    for node, values in {"reference_generator": {"growth_speed_px_s": GROWTH_SPEED_PX_S,
                                                 "shrink_v_max_mm_s": SHRINK_V_MAX_MM_S},
                         "servo_controller": {"shrink_v_max_mm_s": SHRINK_V_MAX_MM_S}}.items():
        doc.setdefault(node, {}).setdefault("ros__parameters", {}).update(values)
    params.write_text(yaml.safe_dump(doc))
    logfile = tmp_path / "launch.log"
    log = open(logfile, "w")
    proc = start_launcher("sim", DOMAIN, log, "--params", str(params), "--skip", "reference_tool")
    obs = Observer(DOMAIN, "new_goal_probe")
    seen = {"reference": [], "state": [], "truth": []}

    def keep(key, name):
        return lambda m: seen[key].append((time.monotonic(), decode(name, m)))

    obs.node.create_subscription(Reference, "reference", keep("reference", "Reference"), RELIABLE_QOS)
    obs.node.create_subscription(ControllerState, "controller_state", keep("state", "ControllerState"), RELIABLE_QOS)
    answers: list = []   # the goal statuses since the last send
    obs.node.create_subscription(GoalStatus, "goal_status", lambda m: answers.append(decode("GoalStatus", m)),
                                 RELIABLE_QOS)
    obs.node.create_subscription(ModuleArcs, "sim/ground_truth", keep("truth", "ModuleArcs"), RELIABLE_QOS)
    goal_pub = obs.node.create_publisher(PoseStamped, "goal_pose", RELIABLE_QOS)

    def spin_for(seconds, stop=lambda: False):
        obs.spin_for(seconds, stop, alive=proc, log=logfile)

    def send(goal):
        answers.clear()
        obs.send_until_accepted(goal_pub, goal_pose(*goal), answers, 10, alive=proc, log=logfile)
        assert answers and answers[-1]["accepted"] == 1, (goal, answers, logfile.read_text()[-3000:])
        return time.monotonic()

    def since(t0, key):
        return [(t, x) for t, x in seen[key] if t > t0]

    def settled_for(t0, seconds):
        held = [t for t, r in since(t0, "reference") if r["phase"] == Reference.PHASE_HOLDING]
        ok = [t for t, c in since(t0, "state") if held and t > held[0] and c["status"] == ControllerState.STATUS_HOLD]
        return bool(ok) and time.monotonic() - ok[0] > seconds

    def judge(t0, goal, what):
        spin_for(200, lambda: settled_for(t0, 2.0))
        assert settled_for(t0, 2.0), f"{what}: never settled:\n" + logfile.read_text()[-3000:]
        shrinking = [r["active"] for _, r in since(t0, "reference") if r["phase"] == Reference.PHASE_SHRINKING]
        assert shrinking, f"{what}: the arm was not shrunk back first"
        order = [k for i, k in enumerate(shrinking) if i == 0 or shrinking[i - 1] != k]
        assert order == [1, 0], f"{what}: shrink order {order} (the last module first)"
        end = seen["truth"][-1][0]
        tips = [Arc(Pose(tr["base_u"][-1], tr["base_v"][-1], tr["base_psi"][-1]), tr["s"][-1], tr["kappa"][-1]).tip()
                for t, tr in seen["truth"] if t > end - 1.0]
        err = float(np.mean([math.hypot(p.u - goal[0], p.v - goal[1]) for p in tips]))
        heads = [c["tip_error_deg"] for t, c in seen["state"] if t > end - 1.0 and c["tip_valid"]]
        print(f"\n{what}: true tip {err:.2f} px from the goal, measured heading {np.mean(heads):.2f} deg; "
              f"settled {time.monotonic() - t0:.0f} s after the goal")
        assert err <= TIP_TOL_PX and heads and np.mean(heads) <= TIP_TOL_DEG, (what, err, heads)

    try:
        t_first = send(FIRST)
        # Mid-growth: module 2 has been growing for a few seconds.
        spin_for(150, lambda: any(r["active"] == 1 and r["phase"] == Reference.PHASE_GROWING
                                  and t > t_first for t, r in seen["reference"][-1:]))
        spin_for(3.0)
        assert seen["reference"][-1][1]["phase"] == Reference.PHASE_GROWING, seen["reference"][-1]
        # The override reached the node (a misspelt parameter name is silently ignored by rclpy).
        assert seen["reference"][-1][1]["s_dot_ref"] == pytest.approx(GROWTH_SPEED_PX_S), seen["reference"][-1]
        t_changed = send(CHANGED)
        judge(t_changed, CHANGED, "goal changed mid-growth")
        t_second = send(SECOND)
        judge(t_second, SECOND, "second goal after the first was reached")
        assert "Traceback" not in logfile.read_text()
    finally:
        obs.close()
        log.close()
        stop_and_check_gone(proc, str(params))
