# DOC-ONLY: not a message type of this package; skipped by origami_arm_vs.codec.
#
# GoalPose: the convention for the goal end-effector pose, sent as a standard
# geometry_msgs/PoseStamped on topic goal_pose (reliable QoS), e.g. by reference_tool or
# by a lab's own tool. All values are in the image of camera/image_raw:
#
#   header.stamp          ROS time of the click (s)
#   header.frame_id       the camera's optical frame id (camera/camera_info header.frame_id)
#   pose.position.x       px, goal position u (to the right)
#   pose.position.y       px, goal position v (down)
#   pose.position.z       0
#   pose.orientation      unit quaternion of a rotation about z by the goal heading psi:
#                         (x, y, z, w) = (0, 0, sin(psi/2), cos(psi/2)), where
#                         psi = atan2(dv, du) (rad) of the backbone tangent at the tip,
#                         pointing away from the base
#
# A receiver takes psi = 2 atan2(z, w) and should reject a non-finite pose or a quaternion with
# x or y not ~0 (GoalStatus reason REASON_INVALID_GOAL).
