# GoalStatus: whether the last goal pose was accepted, and if not, why.
# Topic: goal_status (reliable QoS), one message per received goal_pose, from reference_generator.
# Frame: image pixels (u right, v down); heading psi = atan2(dv, du), rad. Time: ROS time, s.
# The human-readable reason goes to the log; here it is numeric. REASON_TOO_FAR..REASON_INVALID_GOAL
# match origami_arm_vs.errors.UnreachableGoalError.REASONS.

uint8 REASON_NONE=0                 # accepted
uint8 REASON_TOO_FAR=1              # the goal is beyond the arm's reach
uint8 REASON_TOO_CLOSE=2            # the goal is inside the shortest reachable shape
uint8 REASON_BENDING_LIMIT=3        # reaching the goal's heading needs more bending than allowed
uint8 REASON_BLOCKED_BY_OBSTACLE=4  # every shape reaching the goal hits an obstacle
uint8 REASON_INVALID_GOAL=5         # the goal message itself is unusable (non-finite, wrong frame)
uint8 REASON_NOT_CALIBRATED=6       # a needed calibration (tip offset) is missing
uint8 REASON_CANNOT_SHRINK=7        # the arm is grown and its tendon lengths are unknown: it cannot be shrunk first

std_msgs/Header header   # stamp: time the goal was judged; frame_id: camera optical frame
bool accepted     # true = accepted (growing towards it), false = rejected
uint8 reason      # one of the REASON_* constants above (REASON_NONE when accepted)
float64 goal_u    # px, goal end-effector position u as received
float64 goal_v    # px, goal end-effector position v as received
float64 goal_psi  # rad, goal end-effector heading as received
