"""marker_tracker — finds the base and end-effector ArUco markers in camera images.

Subscribes
  ``<image_topic>`` (default ``camera/image_raw``)  sensor_msgs/Image, sensor-data QoS; bgr8, rgb8,
                    bgra8, rgba8, mono8, mono16, yuv422 (UYVY), yuv422_yuy2 (YUYV). Only the newest
                    frame is processed (sensor-data QoS keeps one; a slow detector drops, never queues).
Publishes
  ``markers``       MarkerPoses (origami_arm_vs_msgs), sensor-data QoS, one per image, stamped with the image's
                    capture stamp: both markers' corners (px, ArUco order) and poses, and a detected
                    flag per marker — a lost marker is explicit (flag 0, zeros), never a stale pose.
  ``markers/debug_image``  sensor_msgs/Image bgr8 with the detections drawn, only when
                    ``publish_debug_image`` is true.
Parameters (named like ros2_aruco's where they overlap)
  :data:`origami_arm_vs.vision.aruco.TRACKER_PARAMETERS` (doc/parameters.md). With
  ``window_tracking`` (default) each marker is searched in a window around its last detection and
  the full frame only when one is lost or every ``window_full_frame_every_n`` frames
  (:mod:`origami_arm_vs.vision.window_tracker`: same corners, a fraction of the time).
Frames
  image pixels of the incoming image's frame_id.
"""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import Image
from origami_arm_vs_msgs.msg import MarkerPoses

from origami_arm_vs.vision.aruco import TRACKER_PARAMETERS, make_detector
from origami_arm_vs.errors import ConfigurationError, OrigamiArmError
from origami_arm_vs.parameters import from_parameters
from origami_arm_vs.vision.image import ImageFields, from_array, to_array, to_bgr
from origami_arm_vs.vision.marker import pose_from_corners
from origami_arm_vs.vision.window_tracker import WindowConfig, WindowTracker
from origami_arm_vs.nodes.common import (GraphNode,
                                         SENSOR_QOS, declare_parameters, encode, image_msg, marker_poses_values, spin,
                                         stamp_to_s)


def marker_values(found: dict, base_id: int, ee_id: int, side_mm: float, stamp: float) -> dict:
    """MarkerPoses fields from the detector's {id: corners}; a missing or degenerate marker → flag 0."""
    def det(mid):
        corners = found.get(mid)
        if corners is None:
            return None
        try:
            return pose_from_corners(corners, side_mm), corners
        except OrigamiArmError:
            return None
    return marker_poses_values(stamp, side_mm, det(base_id), det(ee_id))


class MarkerTrackerNode(GraphNode):
    def __init__(self):
        super().__init__("marker_tracker")
        prm = declare_parameters(self, TRACKER_PARAMETERS)
        topic = prm["image_topic"]
        self.side_mm = 1000.0 * prm["marker_size"]
        self.base_id = prm["base_marker_id"]
        self.ee_id = prm["ee_marker_id"]
        self.debug = prm["publish_debug_image"]
        try:
            # One id for both markers would report one marker as base and end effector alike (an
            # arc of zero chord downstream), whichever search runs: refused before any frame.
            if self.base_id == self.ee_id:
                raise ConfigurationError(f"base_marker_id and ee_marker_id are both {self.base_id}; "
                                         "give the two markers different ids")
            self.detector = make_detector(prm["aruco_dictionary_id"], prm["corner_refinement"],
                                          edge_refinement=prm["edge_refinement"])
            if prm["window_tracking"]:
                self.detector = WindowTracker(self.detector, (self.base_id, self.ee_id),
                                              from_parameters(WindowConfig, prm))
        except OrigamiArmError as exc:
            self.get_logger().fatal(f"bad detector parameters: {exc}")
            raise SystemExit(2)
        self.pub = self.create_publisher(MarkerPoses, "markers", SENSOR_QOS)
        self.debug_pub = self.create_publisher(Image, "markers/debug_image", SENSOR_QOS) if self.debug else None
        self.create_subscription(Image, topic, self.on_image, SENSOR_QOS)
        self.lost = {self.base_id: False, self.ee_id: False}
        self.get_logger().info(f"tracking markers {self.base_id} (base) and {self.ee_id} (end effector) on {topic}"
                               + (" in windows" if prm["window_tracking"] else " in full frames"))

    def on_image(self, msg: Image) -> None:
        try:
            fields = ImageFields(msg.height, msg.width, msg.encoding, msg.is_bigendian, msg.step, bytes(msg.data))
            bgr = to_bgr(to_array(fields), msg.encoding)
            found = self.detector.detect(bgr)
        except OrigamiArmError as exc:
            self.get_logger().warn(f"ignored an image: {exc}", throttle_duration_sec=2.0)
            return
        vals = marker_values(found, self.base_id, self.ee_id, self.side_mm, stamp_to_s(msg.header.stamp))
        for mid, key in ((self.base_id, "base"), (self.ee_id, "ee")):
            lost = not vals[f"{key}_detected"]
            if lost != self.lost[mid]:
                (self.get_logger().warn if lost else self.get_logger().info)(
                    f"marker {mid} ({key}) {'lost' if lost else 'found again'}")
                self.lost[mid] = lost
        self.pub.publish(encode("MarkerPoses", {**vals, "frame_id": msg.header.frame_id}))
        if self.debug_pub is not None:
            import cv2

            img = np.ascontiguousarray(bgr.copy())
            for mid, c in found.items():
                cv2.polylines(img, [np.round(c).astype(np.int32)], True, (0, 200, 0), 2)
                cv2.putText(img, str(mid), tuple(int(x) for x in c[0]), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 255), 2)
            self.debug_pub.publish(image_msg(from_array(img, "bgr8"), header=msg.header))


def main(args=None) -> int:
    return spin(MarkerTrackerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
