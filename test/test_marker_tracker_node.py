"""marker_tracker as users run it (separate processes, real rclpy + Fast DDS, real OpenCV): the debug
image on request, and the external profile fed by another image source (camera_capture on a file)."""
import pathlib

import numpy as np
import pytest

import cv2  # noqa: F401

from rosgraph import Observer, claim_domain, run_to_exit, start_launcher, start_node, stop_group  # noqa: E402
from test_capture import write_rendered_video  # noqa: E402

pytestmark = pytest.mark.ros

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOMAIN = claim_domain()


def start(node, overrides: dict, tmp, log):
    """One node with config/params.yaml plus ``overrides``, on this module\'s domain."""
    return start_node(node, overrides, tmp, log, DOMAIN)


def test_debug_image_on_request(tmp_path):
    from sensor_msgs.msg import Image
    from origami_arm_vs_msgs.msg import MarkerPoses

    from origami_arm_vs.vision.image import ImageFields, to_array
    from origami_arm_vs.nodes.common import SENSOR_QOS, decode, stamp_to_s

    log_path = tmp_path / "nodes.log"
    log = open(log_path, "w")
    obs = Observer(DOMAIN, "debug_probe")
    debug, markers = [], []
    obs.node.create_subscription(Image, "markers/debug_image", debug.append, SENSOR_QOS)
    obs.node.create_subscription(MarkerPoses, "markers", lambda m: markers.append(decode("MarkerPoses", m)),
                                 SENSOR_QOS)
    procs = [start("arm_simulator", {"auto_tip_click": False}, tmp_path, log),
             start("marker_tracker", {"publish_debug_image": True}, tmp_path, log)]
    try:
        obs.spin_for(40.0, lambda: len(debug) >= 3 and len(markers) >= 3)
    finally:
        for p in procs:
            stop_group(p)
        obs.close()
        log.close()
    assert len(debug) >= 3, log_path.read_text()[-3000:]
    assert "(end effector) on camera/image_raw in windows" in log_path.read_text()   # window_tracking's default
    # The newest debug image whose frame's markers message also arrived (both are sensor-data
    # QoS: either may be dropped, and the last image may come before its markers message).
    by_stamp = {m["stamp"]: m for m in markers}
    paired = [d for d in debug if stamp_to_s(d.header.stamp) in by_stamp]
    assert paired, (len(debug), len(markers))
    msg = paired[-1]
    img = to_array(ImageFields(msg.height, msg.width, msg.encoding, msg.is_bigendian, msg.step, bytes(msg.data)))
    assert msg.encoding == "bgr8" and img.shape == (720, 1280, 3)
    # The detections are drawn: the outline colour (0, 200, 0) lies on the detected marker corners.
    m = by_stamp[stamp_to_s(msg.header.stamp)]
    assert m["base_detected"] and m["ee_detected"]
    green = np.all(img == (0, 200, 0), axis=2)
    for key in ("base_corners", "ee_corners"):
        for u, v in np.reshape(m[key], (4, 2)):
            r, c = int(round(v)), int(round(u))
            assert green[r - 2:r + 3, c - 2:c + 3].any(), (key, u, v)
    assert green.sum() < 0.01 * green.size            # outlines, not a painted frame


@pytest.mark.parametrize("overrides, message", [
    ({"window_full_frame_every_n": 0}, "window_full_frame_every_n"),
    ({"window_margin_ratio": 0.0}, "window_margin_ratio must be in (0, 10]"),
    ({"base_marker_id": 1, "ee_marker_id": 1}, "give the two markers different ids"),
    ({"base_marker_id": 1, "ee_marker_id": 1, "window_tracking": False}, "give the two markers different ids"),
])
def test_bad_window_parameters_end_the_node_with_one_line(tmp_path, overrides, message):
    rc, text = run_to_exit("marker_tracker", overrides, tmp_path, DOMAIN)
    assert rc == 2 and message in text and "Traceback" not in text, text


def test_external_profile_tracks_another_image_source(tmp_path):
    """`--profile external --params config/external.yaml`: only the processing nodes; the images
    come from camera_capture replaying a file the simulator rendered; no debug image by default."""
    from origami_arm_vs_msgs.msg import MarkerPoses

    from origami_arm_vs.nodes.common import SENSOR_QOS, decode

    video = write_rendered_video(tmp_path / "arm.avi", n_frames=20, fps=10.0, size=(1280, 720))
    overlay = tmp_path / "my_rig.yaml"
    overlay.write_text((ROOT / "config" / "external.yaml").read_text().replace(
        "~/.ros/origami_arm_vs/tip_offset.yaml", str(tmp_path / "tip_offset.yaml")))
    log_path = tmp_path / "launch.log"
    log = open(log_path, "w")
    launcher = start_launcher("external", DOMAIN, log, "--params", str(overlay))
    obs = Observer(DOMAIN, "external_probe")
    markers = []
    obs.node.create_subscription(MarkerPoses, "markers", lambda m: markers.append(decode("MarkerPoses", m)),
                                 SENSOR_QOS)
    cap = None
    try:
        obs.spin_for(30.0, lambda: obs.node.count_subscribers("camera/image_raw") >= 1, alive=launcher, log=log_path)
        cap = start("camera_capture", {"video_device": str(video), "framerate": 10.0, "loop_file": True}, tmp_path, log)
        obs.spin_for(30.0, lambda: len(markers) >= 15, alive=launcher, log=log_path)
        # The observer's own view of the graph may trail the tracker's by a moment.
        obs.spin_for(10.0, lambda: obs.node.count_publishers("camera/image_raw") >= 1, alive=launcher, log=log_path)
        debug_publishers = obs.node.count_publishers("markers/debug_image")
        image_publishers = obs.node.count_publishers("camera/image_raw")
    finally:
        for p in (cap, launcher):
            if p is not None:
                stop_group(p)
        obs.close()
        log.close()
    text = log_path.read_text()
    assert "profile external: marker_tracker, arc_fitter, reference_generator, servo_controller" in text, text[:2000]
    assert "external.yaml" not in text or str(overlay) in text
    assert len(markers) >= 15, text[-3000:]
    assert np.mean([m["base_detected"] and m["ee_detected"] for m in markers]) > 0.9
    assert debug_publishers == 0 and image_publishers == 1    # no debug image unless asked; no simulator
    # Without a tip-offset file the fitter says what to do instead of servoing.
    assert "tip" in text and "click" in text, text[-3000:]
    assert "Traceback" not in text, text[-3000:]


def test_a_lost_marker_is_explicit_never_a_stale_pose():
    """The tracker's message fields: a marker missing from this image (or degenerate) has flag 0
    and zeros, stamped with this image's stamp — the other marker is still reported."""
    from origami_arm_vs.vision import aruco
    from origami_arm_vs.nodes.marker_tracker import marker_values
    from origami_arm_vs.sim.render import RenderConfig, render_frame
    from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig

    sim = ArmSimulator(SimConfig())
    found = aruco.make_detector().detect(render_frame(sim, RenderConfig()))
    assert set(found) == {0, 1}
    both = marker_values(found, 0, 1, 30.0, 12.5)
    assert both["base_detected"] == 1 and both["ee_detected"] == 1 and both["ee_px_per_mm"] > 0
    only_base = marker_values({0: found[0]}, 0, 1, 30.0, 13.0)
    assert only_base["stamp"] == 13.0 and only_base["base_detected"] == 1 and only_base["ee_detected"] == 0
    assert only_base["ee_corners"] == (0.0,) * 8 and only_base["ee_u"] == only_base["ee_psi"] == 0.0
    assert only_base["base_u"] == both["base_u"]
    collapsed = {0: found[0], 1: np.repeat(found[1][:1], 4, axis=0)}
    assert marker_values(collapsed, 0, 1, 30.0, 14.0)["ee_detected"] == 0
    assert marker_values({}, 0, 1, 30.0, 15.0)["base_detected"] == 0
