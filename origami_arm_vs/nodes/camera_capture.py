"""camera_capture — camera images from a V4L2 device, a video file or a stream URL.

Publishes
  ``camera/image_raw``    sensor_msgs/Image, bgr8 (mono8 for a gray source), reliable, keep last 1
                          (REP-2003: drivers publish reliable, consumers take sensor-data QoS); the
                          newest frame wins, nothing queues. Stamp = capture time (ROS clock read
                          right after the frame arrived).
  ``camera/camera_info``  sensor_msgs/CameraInfo with every image (same stamp and frame): the
                          ``camera_info_url`` calibration, or camera_info_manager's uncalibrated
                          info (size only, K all zero) when the url is empty.
Parameters (named as usb_cam names them; defaults in config/params.yaml)
  video_device   device index ("0"), "/dev/video4", a video file path or a stream URL (rtsp://, http://).
  image_width, image_height   px asked of a device (0 = the device's default).
  framerate      frames/s asked of a device; the replay rate of a file.
  pixel_format   usb_cam name (yuyv, uyvy, mjpeg, rgb24, grey …; "" = device default).
  frame_id       optical frame of the images.
  camera_name, camera_info_url   file:///path.yaml, a path, package://pkg/path or "".
  loop_file      a file source rewinds at its end; when false the node ends (exit 0) after the last frame.
  reconnect_initial_s, reconnect_max_s   back-off between attempts to (re)open a device or URL (s).
  file_wait_subscribers, file_wait_timeout_s   a file starts playing once ``camera/image_raw`` has
                 that many subscribers (or after the timeout, s): a replayed clip is not spent
                 before the processing nodes have been discovered. 0 = play at once.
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
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image

from origami_arm_vs.vision.camera_info import load_camera_info, uncalibrated
from origami_arm_vs.vision.capture import Backoff, CaptureLoop, CaptureSettings, parse_source
from origami_arm_vs.errors import CaptureError, OrigamiArmError
from origami_arm_vs.vision.image import from_array
from origami_arm_vs.nodes.common import camera_info_msg, declare, image_msg, now_s, spin

DRIVER_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1)


class CameraCaptureNode(Node):
    def __init__(self):
        super().__init__("camera_capture")
        p = lambda name, default, doc: declare(self, name, default, doc)  # noqa: E731
        device = p("video_device", "0", "device index, /dev/video*, video file or stream URL")
        self.frame_id = p("frame_id", "camera_color_optical_frame", "optical frame of the images")
        url = p("camera_info_url", "", "camera calibration YAML (file:///..., path, package://...; '' = uncalibrated)")
        name = p("camera_name", "camera", "camera name (for the calibration file)")
        try:
            self.settings = CaptureSettings(
                image_width=int(p("image_width", 1280, "image width asked of the device (px, 0 = default)")),
                image_height=int(p("image_height", 720, "image height asked of the device (px, 0 = default)")),
                framerate=float(p("framerate", 30.0, "frames/s asked of the device; replay rate of a file")),
                pixel_format=p("pixel_format", "", "usb_cam pixel format (yuyv, mjpeg, ...; '' = default)"),
                loop=bool(p("loop_file", False, "rewind a video file at its end instead of ending")))
            self.source = parse_source(device)
            backoff = Backoff(float(p("reconnect_initial_s", 0.5, "first delay before reopening a source (s)")),
                              float(p("reconnect_max_s", 8.0, "longest delay between reopen attempts (s)")))
            self.info = load_camera_info(url, camera_name=name)
            self.wait_subs = int(p("file_wait_subscribers", 1, "subscribers a file source waits for before playing"))
            self.wait_timeout = float(p("file_wait_timeout_s", 10.0, "longest wait for those subscribers (s)"))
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
