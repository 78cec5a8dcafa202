"""camera_capture — camera images from a V4L2 device, a video file or a stream URL.

Publishes
  ``camera/image_raw``    sensor_msgs/Image, bgr8 (mono8 for a gray source), reliable, keep last 1
                          (REP-2003: drivers publish reliable, consumers take sensor-data QoS); the
                          newest frame wins, nothing queues. Stamp = capture time (ROS clock read
                          right after the frame arrived).
  ``camera/camera_info``  sensor_msgs/CameraInfo with every image (same stamp and frame): the
                          ``camera_info_url`` calibration, or camera_info_manager's uncalibrated
                          info (size only, K all zero) when the url is empty.
Parameters (named as usb_cam names them)
  :data:`origami_arm_vs.vision.capture.CAPTURE_PARAMETERS` (doc/parameters.md).
Behaviour
  A missing device or URL is reported once per attempt and retried with back-off (no crash
  loop); a device that stops delivering is reported and reopened the same way. A missing or
  unreadable file is a configuration error: one line and exit code 2.
Frames
  image pixels of ``frame_id`` (u right, v down, origin top-left).
"""

from __future__ import annotations

import threading
import time

import numpy as np
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image

from origami_arm_vs.vision.camera_info import load_camera_info, uncalibrated
from origami_arm_vs.vision.capture import CAPTURE_PARAMETERS, Backoff, CaptureLoop, CaptureSettings, parse_source
from origami_arm_vs.errors import CaptureError, OrigamiArmError
from origami_arm_vs.vision.image import from_array
from origami_arm_vs.nodes.common import GraphNode, camera_info_msg, declare_parameters, image_msg, now_s, spin
from origami_arm_vs.parameters import from_parameters

DRIVER_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1)


class CameraCaptureNode(GraphNode):
    def __init__(self):
        super().__init__("camera_capture")
        prm = declare_parameters(self, CAPTURE_PARAMETERS)
        device = prm["video_device"]
        self.frame_id = prm["frame_id"]
        url = prm["camera_info_url"]
        name = prm["camera_name"]
        try:
            self.settings = from_parameters(CaptureSettings, prm)
            self.source = parse_source(device)
            backoff = Backoff(prm["reconnect_initial_s"], prm["reconnect_max_s"])
            self.info = load_camera_info(url, camera_name=name)
            self.wait_subs = prm["file_wait_subscribers"]
            self.wait_timeout = prm["file_wait_timeout_s"]
        except OrigamiArmError as exc:
            self.get_logger().fatal(str(exc))
            raise SystemExit(2)
        if self.info.calibrated:
            self.get_logger().info(f"calibration {self.info.camera_name or name!r} from {url}")
        else:
            self.get_logger().warn("no camera_info_url: publishing uncalibrated camera_info", once=True)
        self.image_pub = self.create_publisher(Image, "camera/image_raw", DRIVER_QOS)
        self.info_pub = self.create_publisher(CameraInfo, "camera/camera_info", DRIVER_QOS)
        self.loop = CaptureLoop(self.source, self.settings, self.on_frame, self.log, clock=lambda: now_s(self),
                                backoff=backoff)
        self.failed = None
        # OpenCV's read() blocks until the device has a frame: it runs in its own thread, which
        # publishes each frame as it arrives (rclpy publishers are thread-safe).
        self.thread = threading.Thread(target=self._run, name="capture", daemon=True)
        self.thread.start()

    def log(self, level: str, text: str) -> None:
        {"info": self.get_logger().info, "warn": self.get_logger().warn,
         "error": self.get_logger().error}[level](text)

    def on_frame(self, img: np.ndarray, t: float) -> None:
        enc = "mono8" if img.ndim == 2 else "bgr8"
        fields = from_array(img, enc)
        h, w = img.shape[:2]
        if (self.info.width, self.info.height) != (w, h):
            if self.info.calibrated:
                self.get_logger().warn(f"calibration is for {self.info.width}x{self.info.height}, frames are "
                                       f"{w}x{h}: camera_info is wrong for these images", throttle_duration_sec=10.0)
            else:
                self.info = uncalibrated(w, h, self.info.camera_name)
        self.image_pub.publish(image_msg(fields, t, self.frame_id))
        self.info_pub.publish(camera_info_msg(self.info, t, self.frame_id))

    def _wait_for_subscribers(self) -> None:
        if self.source.kind != "file" or self.wait_subs <= 0:
            return
        deadline = time.monotonic() + self.wait_timeout
        while self.image_pub.get_subscription_count() < self.wait_subs and time.monotonic() < deadline:
            if self.loop.wait(0.05):
                return
        n = self.image_pub.get_subscription_count()
        if n < self.wait_subs:
            self.get_logger().warn(f"playing the file with {n} of {self.wait_subs} subscribers after "
                                   f"{self.wait_timeout:.0f} s")

    def _run(self) -> None:
        try:
            self._wait_for_subscribers()
            self.loop.run()
        except CaptureError as exc:
            self.failed = exc
            self.get_logger().fatal(str(exc))
        if not self.loop.stopped:
            # The source ended (file, loop off) or failed for good: end the node, as a finished
            # recording would; the exit code says which.
            rclpy.try_shutdown(context=self.context)

    def stop_outputs(self) -> None:
        """Before the context goes down: stop and join the capture thread, so no frame is
        published on a dead context (it raised RCLError: publisher's context is invalid)."""
        self.loop.stop()
        self.thread.join(timeout=2.0)

    def destroy_node(self):
        self.stop_outputs()
        return super().destroy_node()


def main(args=None) -> int:
    holder = {}

    def make():
        holder["node"] = CameraCaptureNode()
        return holder["node"]

    rc = spin(make, args)
    node = holder.get("node")
    if rc == 0 and node is not None and node.failed is not None:
        return 2
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
