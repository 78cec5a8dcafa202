"""Camera faults through the real nodes: arm_simulator injects them (sim/fault), arc_fitter refuses
the frames they spoil and says so on /diagnostics, and features come back once each ends.

Timing (the 1 s of issue 13) is the soak's to measure (make soak); this checks what is reported and
that no feature is published from a hidden, frozen or mis-stamped frame."""
import pytest
from rosgraph import Observer, claim_domain, start_node, stop_group

pytestmark = pytest.mark.ros

DOMAIN = claim_domain()


def test_faults_are_refused_reported_and_recovered_from(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from origami_arm_vs_msgs.msg import Features, SimFault

    from origami_arm_vs.nodes.common import RELIABLE_QOS, SENSOR_QOS, stamp_to_s

    log = open(tmp_path / "nodes.log", "w")
    procs = [start_node("arm_simulator", {"render_images": False}, tmp_path, log, DOMAIN),
             start_node("arc_fitter", {"frozen_frames": 2}, tmp_path, log, DOMAIN)]
    obs = Observer(DOMAIN, "camera_faults_probe")
    features, diags, events = [], [], []
    obs.node.create_subscription(Features, "features", lambda m: features.append(
        (obs.now(), stamp_to_s(m.header.stamp))), SENSOR_QOS)
    obs.node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diags.extend(
        (obs.now(), s.name, s.level[0], s.message) for s in m.status), 50)
    obs.node.create_subscription(SimFault, "sim/fault_events", lambda m: events.append(
        (int(m.kind), stamp_to_s(m.header.stamp), m.duration_s)), RELIABLE_QOS)
    fault_pub = obs.publisher(SimFault, "sim/fault", RELIABLE_QOS)
    try:
        assert obs.spin_until(lambda: len(features) > 30, 40.0), (tmp_path / "nodes.log").read_text()[-3000:]
        cases = [(SimFault.KIND_OCCLUDE_EE, 0.0, "end-effector marker not seen"),
                 (SimFault.KIND_FREEZE_CAMERA, 0.0, "camera frozen"),
                 (SimFault.KIND_STAMP_JUMP, 20.0, "in the future"),
                 (SimFault.KIND_STAMP_JUMP, -20.0, "went back"),
                 (SimFault.KIND_DROP_FRAMES, 0.0, "no marker frame")]
        for kind, value, words in cases:
            n_ev, n_diag, n_feat0 = len(events), len(diags), len(features)
            obs.spin_until(lambda: fault_pub.get_subscription_count() > 0, 5.0)
            for _ in range(5):   # a reader may not have matched this writer yet (discovery is asymmetric)
                fault_pub.publish(SimFault(kind=kind, duration_s=1.5, value=value))
                if obs.spin_until(lambda: len(events) > n_ev, 1.0):
                    break
            assert len(events) > n_ev, f"fault {kind} was not echoed"
            _, start, dur = events[-1]
            assert obs.spin_until(lambda: any(d[1] == "arc_fitter: markers" and d[2] == 1 and words in d[3]
                                              for d in diags[n_diag:]), 5.0), \
                f"no WARN with {words!r}: {[d[1:] for d in diags[n_diag:]][-5:]}"
            n_feat = len(features)
            assert obs.spin_until(lambda: len(features) > n_feat + 10, 10.0), f"features did not resume after {kind}"
            # From a hidden, frozen or dropped frame, or stamped off the clock (a jump): spoiled.
            spoiled = [s for recv, s in features[n_feat0:] if start <= s < start + dur or abs(s - recv) > 1.0]
            assert not spoiled, f"fault {kind}: {len(spoiled)} feature(s) published from spoiled frames: " \
                f"{[round(s - start, 3) for s in spoiled]} s after its start ({dur} s)"
            assert obs.spin_until(lambda: diags and diags[-1][2] == 0, 5.0), \
                f"status did not go back to OK after {kind}"
    finally:
        obs.close()
        for p in procs:
            stop_group(p)
        log.close()
