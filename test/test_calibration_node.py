"""arc_fitter keeps its tip-offset calibration across a restart and refuses to servo without one
(real processes, private domain, LOCALHOST). The simulator publishes marker poses directly
(render_images false): this is about the calibration file, not the image path."""

import pytest


from rosgraph import Observer, claim_domain, start_node, stop_group  # noqa: E402

pytestmark = pytest.mark.ros

DOMAIN = claim_domain()


def start(node, overrides: dict, log, tmp):
    """One node with config/params.yaml plus ``overrides``, on this module's domain."""
    return start_node(node, overrides, tmp, log, DOMAIN)


def features_within(seconds):
    from origami_arm_vs_msgs.msg import Features

    from origami_arm_vs.nodes.common import SENSOR_QOS

    obs = Observer(DOMAIN, "calibration_probe")
    got = []
    obs.node.create_subscription(Features, "features", got.append, SENSOR_QOS)
    try:
        obs.spin_for(seconds, lambda: len(got) >= 5)
        return len(got)
    finally:
        obs.close()


def test_written_reloaded_after_restart_and_missing_refused(tmp_path):
    calib = tmp_path / "tip_offset.yaml"
    log = open(tmp_path / "nodes.log", "w")
    procs = []
    try:
        # 1. Missing file, no click: refused (no features) and said so.
        sim = start("arm_simulator", {"auto_tip_click": False, "render_images": False}, log, tmp_path)
        fit = start("arc_fitter", {"tip_offset_file": str(calib)}, log, tmp_path)
        procs += [sim, fit]
        assert features_within(8.0) == 0
        stop_group(fit)
        # 2. With the simulated click: features flow and the file is written.
        stop_group(sim)
        sim = start("arm_simulator", {"auto_tip_click": True, "tip_click_delay_s": 2.0, "render_images": False},
                    log, tmp_path)
        fit = start("arc_fitter", {"tip_offset_file": str(calib)}, log, tmp_path)
        procs += [sim, fit]
        assert features_within(20.0) >= 5
        assert calib.exists() and "tip_offsets" in calib.read_text()
        # 3. Restart without a click: the saved calibration is reloaded.
        stop_group(fit)
        stop_group(sim)
        sim = start("arm_simulator", {"auto_tip_click": False, "render_images": False}, log, tmp_path)
        fit = start("arc_fitter", {"tip_offset_file": str(calib)}, log, tmp_path)
        procs += [sim, fit]
        assert features_within(15.0) >= 5
    finally:
        for p in procs:
            stop_group(p)
        log.close()
    text = (tmp_path / "nodes.log").read_text()
    assert "no tip-offset calibration at" in text
    assert "tip-offset calibration saved to" in text and "tip offset reloaded from" in text
    assert "Traceback" not in text


def test_simulated_three_module_arm_calibrates_both_boundaries_by_itself(tmp_path):
    """arm_simulator with 3 modules clicks module 1's true tip, then, once arc_fitter has taken it,
    module 2's: arc_fitter accepts both (module 0, then 1), saves both, and features flow."""
    import yaml
    from origami_arm_vs_msgs.msg import Features, TipOffsetStatus

    from origami_arm_vs.nodes.common import LATCHED_QOS, SENSOR_QOS, decode

    calib = tmp_path / "tip_offset.yaml"
    log_path = tmp_path / "nodes.log"
    log = open(log_path, "w")
    three = {"n_modules": 3}
    procs = []
    obs = Observer(DOMAIN, "calibration_probe_3")
    answers, features = [], []

    def accepted():   # one per click: a re-send that crossed the answer is answered again, alike
        return list({a["click_stamp"]: a for a in answers if a["accepted"]}.values())

    status_sub = obs.node.create_subscription(TipOffsetStatus, "tip_offset_status",
                                              lambda m: answers.append(decode("TipOffsetStatus", m)), LATCHED_QOS)
    obs.node.create_subscription(Features, "features", features.append, SENSOR_QOS)
    try:
        procs.append(start("arc_fitter", {**three, "tip_offset_file": str(calib)}, log, tmp_path))
        # The answers are latched only one deep: be matched with arc_fitter's writer before the first
        # click, or the late match delivers the second answer alone. The writer matches the reader on
        # its own discovery, a moment after the reader sees it: hence the extra second.
        assert obs.spin_until(lambda: procs[0].poll() is not None or status_sub.get_publisher_count() > 0, 30.0)
        assert procs[0].poll() is None, log_path.read_text()
        obs.spin_for(1.0)
        procs.append(start("arm_simulator", {**three, "auto_tip_click": True, "tip_click_delay_s": 2.0,
                                             "render_images": False, "offset_error": [0.2, -0.2, 0.1],
                                             "actuator_gain_error": [0.0, 0.0, 0.0]}, log, tmp_path))
        ok = obs.spin_until(lambda: any(p.poll() is not None for p in procs)
                            or (len(accepted()) >= 2 and len(features) >= 5), 40.0)
        assert all(p.poll() is None for p in procs), log_path.read_text()
        assert ok, (answers, len(features), log_path.read_text())
        obs.spin_for(1.5)   # no further click once both are set
    finally:
        obs.close()
        for p in procs:
            stop_group(p)
        log.close()
    assert [a["module"] for a in accepted()] == [0, 1], answers
    assert all(a["saved"] for a in accepted()), answers
    assert [e["module"] for e in yaml.safe_load(calib.read_text())["tip_offsets"]] == [1, 2]
    text = log_path.read_text()
    assert "simulated tip click on module 2's tip" in text and "simulated tip clicks done: all 2" in text, text
    assert "Traceback" not in text, text
