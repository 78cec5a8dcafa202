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
