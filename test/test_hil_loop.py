"""The launcher's hil profile as one loop — servo_controller → tendon_driver → serial (pty) →
emulated board → arm_simulator (following the board's tendons/state) → camera → arc_fitter → … —
grows the arm to a goal, seen from a separate rclpy node. Bounded in time; leaves no process behind.

With three modules (``--modules 3``, issue 16): the board has 6 channels, both inner tips are
calibrated by the simulated user's clicks, and the modules grow one after the other. The
2-module graph is grown by test_graph_integration; the board path does not depend on the count."""
import pathlib
import time

import numpy as np
import pytest
import yaml


from rosgraph import Observer, claim_domain, goal_pose, start_launcher, stop_group  # noqa: E402

pytestmark = pytest.mark.ros

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOMAIN = claim_domain()
GROWTH_SPEED_PX_S = 12.0   #: px/s, x2 the default
MODULES = 3
GOAL = (702.0, 531.0, 72.0)   #: make demo MODULES=3's goal (u, v px, yaw deg)


def test_hil_profile_grows_the_arm_to_the_goal_through_the_emulated_board(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    from origami_arm_vs_msgs.msg import Features, GoalStatus, Reference

    from origami_arm_vs.nodes.common import RELIABLE_QOS, SENSOR_QOS, decode

    params = tmp_path / "hil_params_under_test.yaml"
    doc = yaml.safe_load((ROOT / "config" / "params.yaml").read_text())
    # The board path is under test, not the growth: x2 growth (the bench accepts it on the rig
    # family) saves ~20 s of the suite.
    doc.setdefault("reference_generator", {}).setdefault("ros__parameters", {})["growth_speed_px_s"] = GROWTH_SPEED_PX_S
    params.write_text(yaml.safe_dump(doc))
    logfile = tmp_path / "launch.log"
    log = open(logfile, "w")
    proc = start_launcher("hil", DOMAIN, log, "--modules", str(MODULES), "--params", str(params), "--params",
                          str(ROOT / "config" / f"sim_modules_{MODULES}.yaml"))   # last: the per-module errors
    holding = Reference.PHASE_HOLDING
    obs = Observer(DOMAIN, "hil_observer")
    node = obs.node
    seen = {"features": [], "reference": [], "status": [], "state": [], "diag": []}
    node.create_subscription(Features, "features",
                             lambda m: seen["features"].append((time.monotonic(), decode("Features", m))), SENSOR_QOS)
    node.create_subscription(Reference, "reference",
                             lambda m: seen["reference"].append((time.monotonic(), decode("Reference", m))),
                             RELIABLE_QOS)
    node.create_subscription(GoalStatus, "goal_status", lambda m: seen["status"].append(decode("GoalStatus", m)),
                             RELIABLE_QOS)
    node.create_subscription(JointState, "tendons/state", lambda m: seen["state"].append(m), RELIABLE_QOS)
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: seen["diag"].append(m.status[0]), 10)
    goal_pub = node.create_publisher(PoseStamped, "goal_pose", RELIABLE_QOS)

    def spin_for(seconds, stop=lambda: False):
        obs.spin_for(seconds, stop, alive=proc, log=logfile)

    try:
        # The link is up: OK, or the board's latched watchdog from a start-up stall of the host
        # (seen under the full suite's load: 8 processes starting on 2 cores), which stays
        # latched, by design, until the next non-zero command clears it — checked below.
        def link_up():
            d = seen["diag"][-1] if seen["diag"] else None
            return d is not None and (d.level == b"\x00" or d.message.startswith("board watchdog tripped"))

        spin_for(60, lambda: bool(seen["features"]) and link_up())
        assert seen["features"], "no features within 60 s:\n" + logfile.read_text()[-3000:]
        assert link_up(), seen["diag"][-1:]
        # tendons/state has exactly one publisher: the driver (the simulator follows it).
        assert node.count_publishers("tendons/state") == 1
        goal = goal_pose(*GOAL)
        obs.send_until_accepted(goal_pub, goal, seen["status"], 10, alive=proc, log=logfile)
        assert seen["status"] and seen["status"][-1]["accepted"] == 1, seen["status"]
        n_diag = len(seen["diag"])

        def holding_for(seconds):
            refs = [(t, r) for t, r in seen["reference"] if r["phase"] == holding]
            return refs and time.monotonic() - refs[0][0] > seconds

        t0 = time.monotonic()
        spin_for(180, lambda: holding_for(3.0))
        assert holding_for(3.0), "never held the final shape:\n" + logfile.read_text()[-3000:]
        # Driving the arm left (or brought) the link OK: a start-up watchdog latch was cleared.
        assert any(d.level == b"\x00" for d in seen["diag"][n_diag:]), seen["diag"][-1:]
        print(f"\nhil: goal accepted → holding the final shape after {time.monotonic() - t0:.0f} s")
    finally:
        obs.close()
        stop_group(proc)
        log.close()
    rates = [r["s_dot_ref"] for _, r in seen["reference"] if r["phase"] == Reference.PHASE_GROWING]
    assert rates and 1.2 * 6.0 < max(rates) <= GROWTH_SPEED_PX_S * (1 + 1e-9), max(rates)   # the override took effect
    # Grown: every module's features at their final references (mean of the last frames before
    # growth ended; after it the tip alignment trades features for the tip pose).
    t_hold = next(t for t, r in seen["reference"] if r["phase"] == holding)
    refs = {}
    for _, r in seen["reference"]:
        if r["phase"] in (2, 4):
            refs[r["active"]] = (r["s_ref"], r["kappa_ref"])
    feats = {}
    for t, f in seen["features"]:
        if t < t_hold:
            feats.setdefault(f["active"], []).append((f["s"], f["kappa"]))
    assert set(refs) == set(range(MODULES))
    for i in range(MODULES):
        s_star, k_star = refs[i]
        f = np.mean(np.array(feats[i][-10:]), axis=0)
        assert abs(f[0] - s_star) / s_star < 0.02, (i, f, s_star)
        assert abs(f[1] - k_star) * s_star < 0.04, (i, f, k_star)
    # The arm grew through the board: the driver's state shows tendons well beyond the shrunk 80 mm.
    L = np.array(seen["state"][-1].position)
    assert L.shape == (2 * MODULES,), L
    assert list(seen["state"][-1].name) == [f"m{i + 1}_{c}" for i in range(MODULES) for c in ("tendon1", "tendons23")]
    assert L.max() > 100.0 and np.all(L >= 80.0) and np.all(L <= 200.0), L
    text = logfile.read_text()
    assert "[tendon_emulator] emulated tendon device on /dev/pts/" in text
    assert "connected to tendon board" in text and f"{2 * MODULES} channels" in text and "Traceback" not in text
    assert proc.returncode in (0, 130), proc.returncode
