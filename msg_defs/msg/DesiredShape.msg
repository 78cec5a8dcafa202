# DesiredShape: the whole-body shape the image-space IK chose for the current goal
# (one constant-curvature arc per module, doc/design.md §2).
# Topic: desired_shape (reliable, transient-local QoS: a late subscriber gets the last one),
# published by reference_generator once per accepted goal.
# Frame: image pixels (u right, v down); headings psi = atan2(dv, du), rad. Time: ROS time, s.
# Every variable-length array has exactly n_modules elements, module 0 (at the base) first.

std_msgs/Header header   # stamp: time the shape was computed; frame_id: camera optical frame
uint8 n_modules        # number of modules = length of each array below
float64 goal_u         # px, goal end-effector position u
float64 goal_v         # px, goal end-effector position v
float64 goal_psi       # rad, goal end-effector heading (backbone tangent, away from the base)
float64[] base_u       # px, base point u of each module's desired arc
float64[] base_v       # px, base point v of each module's desired arc
float64[] base_psi     # rad, base tangent heading of each module's desired arc
float64[] s_star       # px, desired arc length s* of each module
float64[] kappa_star   # 1/px, desired signed curvature kappa* of each module
float64[] px_per_mm    # px/mm, image scale estimated where each module lies (limits, initial Jacobian)
float64 cost           # rad^2, IK cost of this shape (total bending plus balance term; smaller is better)
