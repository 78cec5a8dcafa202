"""goal_sender — the launcher's ``--send-goal`` helper: one goal on ``goal_pose``, until it is accepted.

Run by ``origami_arm_vs_launch --send-goal=U,V,YAW_DEG`` (a child of a launch with ``--goal``, or
on its own against a running graph); the launcher imports this module only in that mode, so the
launcher itself needs no ROS.

Publishes
  ``goal_pose``    geometry_msgs/PoseStamped, reliable: the goal (position.x, .y = pixel u, v;
                   orientation = rotation about z by the heading), see msg_defs/GoalPose.msg.
Subscribes
  ``goal_status``  GoalStatus, reliable: the reference generator's verdict on each goal.
Frames
  image pixels; the heading is given in degrees on the command line, sent as a quaternion.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import time

import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from origami_arm_vs_msgs.msg import GoalStatus

from origami_arm_vs.errors import ProtocolError
from origami_arm_vs.messages import constants
from origami_arm_vs.nodes.common import GraphNode, RELIABLE_QOS, decode
from origami_arm_vs.runtime.lifeline import watch_parent
from origami_arm_vs.runtime.profiles import GOAL_ACK_S, GOAL_WAIT_S
from origami_arm_vs.tool.gesture import yaw_quaternion


class GoalSenderNode(GraphNode):
    """Publishes goals on ``goal_pose`` and keeps the ``goal_status`` verdicts it receives."""

    def __init__(self):
        super().__init__("origami_arm_vs_send_goal")
        self.statuses: list[dict] = []
        self.pub = self.create_publisher(PoseStamped, "goal_pose", RELIABLE_QOS)
        self.sub = self.create_subscription(GoalStatus, "goal_status", self.on_status, RELIABLE_QOS)

    def on_status(self, msg) -> None:
        try:
            self.statuses.append(decode("GoalStatus", msg))
        except ProtocolError:
            pass

    def spin_for(self, seconds: float, until=lambda: False) -> None:
        end = time.monotonic() + seconds
        while rclpy.ok() and not until() and time.monotonic() < end:
            rclpy.spin_once(self, timeout_sec=0.05)
        if not rclpy.ok():  # rclpy's own SIGINT handler shut the context down
            raise KeyboardInterrupt

    def send(self, goal: tuple[float, float, float], wait_s: float) -> int:
        """The exit code of sending ``goal`` (u px, v px, yaw deg): see :func:`send_goal_main`."""
        consts = constants(GoalStatus)
        reason_names = {v: k for k, v in consts.items() if k.startswith("REASON_")}
        not_ready = consts["REASON_NOT_CALIBRATED"]
        u, v, yaw = goal
        said = f"goal (u={u:g}, v={v:g}, yaw={yaw:g} deg)"
        pub, sub, statuses = self.pub, self.sub, self.statuses
        deadline = time.monotonic() + wait_s
        self.spin_for(wait_s, lambda: pub.get_subscription_count() > 0)
        if pub.get_subscription_count() == 0:
            print(f"no subscriber on {pub.topic_name} after {wait_s:g} s; {said} not sent",
                  file=sys.stderr)
            return 1
        self.spin_for(2.0, lambda: sub.get_publisher_count() > 0)  # be matched before the verdict
        msg = PoseStamped()
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = float(u), float(v), 0.0
        (msg.pose.orientation.x, msg.pose.orientation.y,
         msg.pose.orientation.z, msg.pose.orientation.w) = yaw_quaternion(math.radians(yaw))
        waiting_said = False
        while time.monotonic() < deadline:
            statuses.clear()
            msg.header.stamp = self.get_clock().now().to_msg()
            pub.publish(msg)
            acked = pub.wait_for_all_acked(Duration(seconds=GOAL_ACK_S))
            if sub.get_publisher_count() == 0:
                if acked:
                    print(f"{said} delivered on {pub.topic_name} (no goal_status to confirm)")
                    return 0
                continue
            self.spin_for(GOAL_ACK_S, lambda: bool(statuses))
            if not statuses:
                continue
            st = statuses[-1]
            if st["accepted"]:
                print(f"{said} accepted by the reference generator", flush=True)
                return 0
            if st["reason"] != not_ready:
                print(f"{said} rejected: {reason_names.get(st['reason'], st['reason'])}",
                      file=sys.stderr)
                return 1
            if not waiting_said:
                print(f"{said}: the reference generator is not ready yet (REASON_NOT_CALIBRATED);"
                      " sending again every 0.5 s", flush=True)
                waiting_said = True
            self.spin_for(0.5)
        print(f"{said} not accepted within {wait_s:g} s", file=sys.stderr)
        return 1


def send_goal_main(goal: tuple[float, float, float], wait_s: float = GOAL_WAIT_S) -> int:
    """Publish one goal on ``goal_pose`` once the reference generator can take it.

    Waits (at most ``wait_s`` in all) for a subscriber, publishes, and reads the verdict on
    ``goal_status``: accepted → exit 0; rejected because the generator has not seen both markers
    yet (REASON_NOT_CALIBRATED) → publish again every 0.5 s; rejected for any other reason
    (unreachable, invalid) → exit 1 naming the reason. Without a ``goal_status`` publisher the
    acknowledged reliable delivery counts as success. Ctrl-C → 130."""
    rclpy.init(args=None)
    # A launch killed outright takes this helper with it (SIGTERM: rclpy shuts the context down).
    watch_parent(lambda: os.kill(os.getpid(), signal.SIGTERM))
    node = None
    try:
        node = GoalSenderNode()
        return node.send(goal, wait_s)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    except Exception:
        if not rclpy.ok():  # SIGINT/SIGTERM invalidated the context mid-call
            return 130
        raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
