"""camera_capture as users run it (separate processes, real rclpy + Fast DDS, real OpenCV VideoCapture):
a video file written from the simulator's rendered camera, its end, a missing device, a missing file."""
import time

import pytest


from rosgraph import Observer, claim_domain, start_node, stop_group  # noqa: E402
from test_capture import write_rendered_video  # noqa: E402

pytestmark = pytest.mark.ros

DOMAIN = claim_domain()


def start(node, overrides: dict, tmp, log):
    """One node with config/params.yaml plus ``overrides``, on this module's domain."""
    return start_node(node, overrides, tmp, log, DOMAIN)


def test_video_file_to_tracker_then_end_of_file(tmp_path):
    """30 rendered frames at 1280x720 through camera_capture → marker_tracker; the node ends at EOF."""
    from sensor_msgs.msg import CameraInfo, Image
    from origami_arm_vs_msgs.msg import MarkerPoses

    from origami_arm_vs.nodes.common import SENSOR_QOS, decode, stamp_to_s

    video = write_rendered_video(tmp_path / "arm.avi", n_frames=30, fps=10.0, size=(1280, 720))
    log_path = tmp_path / "nodes.log"
    log = open(log_path, "w")
    obs = Observer(DOMAIN, "capture_probe")
    images, infos, markers = [], [], []
    obs.node.create_subscription(Image, "camera/image_raw", lambda m: images.append(
        (m.width, m.height, m.encoding, stamp_to_s(m.header.stamp), m.header.frame_id)), SENSOR_QOS)
    obs.node.create_subscription(CameraInfo, "camera/camera_info", lambda m: infos.append(
        (m.width, m.height, stamp_to_s(m.header.stamp), m.k[0])), SENSOR_QOS)
    markers_sub = obs.node.create_subscription(MarkerPoses, "markers",
                                               lambda m: markers.append(decode("MarkerPoses", m)), SENSOR_QOS)
    tracker = start("marker_tracker", {}, tmp_path, log)
    cap = None
    try:
        # The clip lasts 3 s and waits only for its own subscribers; the tracker's markers must reach
        # this observer too (a CI run once lost all 30: that pair's discovery came after the clip).
        obs.spin_for(30.0, stop=lambda: markers_sub.get_publisher_count() > 0)
        assert markers_sub.get_publisher_count() > 0, "marker_tracker's markers publisher not matched in 30 s"
        # The clip starts once both subscribers (tracker, this observer) are matched.
        cap = start("camera_capture", {"video_device": str(video), "framerate": 10.0,
                                       "file_wait_subscribers": 2}, tmp_path, log)
        obs.spin_for(30.0, stop=lambda: cap.poll() is not None)
        obs.spin_for(1.0)                                    # the last frames' markers
        rc = cap.wait(timeout=10.0)
    finally:
        for p in (tracker, cap):
            if p is not None:
                stop_group(p)
        obs.close()
        log.close()
    text = log_path.read_text()
    assert rc == 0, text                                     # ended by itself, cleanly
    assert "end of file" in text and "after 30 frames" in text and "Traceback" not in text, text
    # Reliable keep-last-1 publisher, best-effort subscriber: a few may drop, never queue up.
    assert 20 <= len(images) <= 30, len(images)
    assert all(i[:3] == (1280, 720, "bgr8") and i[4] == "camera_color_optical_frame" for i in images)
    stamps = [i[3] for i in images]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert 0.07 < (stamps[-1] - stamps[0]) / (len(stamps) - 1) < 0.2    # paced at 10 fps
    # camera_info with each image: uncalibrated by default (K zero), same stamps.
    assert {(w, h, k0) for w, h, _, k0 in infos} == {(1280, 720, 0.0)}
    assert set(stamps) & {s for _, _, s, _ in infos}
    # The file's frames are usable camera images: the tracker finds both markers in them.
    both = [m for m in markers if m["base_detected"] and m["ee_detected"]]
    assert len(both) >= 0.9 * len(markers) and len(markers) >= 15, (len(both), len(markers))


def test_missing_device_retries_without_crashing(tmp_path):
    log_path = tmp_path / "cap.log"
    log = open(log_path, "w")
    cap = start("camera_capture", {"video_device": "/dev/video_missing", "reconnect_initial_s": 0.2,
                                   "reconnect_max_s": 0.8}, tmp_path, log)
    try:
        time.sleep(4.0)
        alive = cap.poll() is None
    finally:
        stop_group(cap)
        log.close()
    text = log_path.read_text()
    attempts = text.count("cannot open device /dev/video_missing")
    assert alive, text
    # Back-off 0.2, 0.4, 0.8, 0.8 ... s: a handful of attempts in 4 s (process start-up ~1 s), not a spin.
    assert 2 <= attempts <= 8, text
    assert "Traceback" not in text, text
    assert cap.returncode in (0, -2, 130), text              # Ctrl-C (SIGINT) ends it cleanly


def test_missing_file_is_one_clear_error(tmp_path):
    log_path = tmp_path / "cap.log"
    with open(log_path, "w") as log:
        cap = start("camera_capture", {"video_device": str(tmp_path / "none.avi")}, tmp_path, log)
        try:
            rc = cap.wait(timeout=30.0)
        finally:
            stop_group(cap)
    text = log_path.read_text()
    assert rc == 2, text
    assert "neither a device" in text and "Traceback" not in text, text


def test_bad_calibration_file_is_one_clear_error(tmp_path):
    video = write_rendered_video(tmp_path / "arm.avi", n_frames=3)
    log_path = tmp_path / "cap.log"
    with open(log_path, "w") as log:
        cap = start("camera_capture", {"video_device": str(video), "camera_info_url": f"file://{tmp_path}/no.yaml"},
                    tmp_path, log)
        try:
            rc = cap.wait(timeout=30.0)
        finally:
            stop_group(cap)
    text = log_path.read_text()
    assert rc == 2 and "does not exist" in text and "Traceback" not in text, text
