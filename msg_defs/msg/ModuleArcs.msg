# ModuleArcs: the fitted constant-curvature arc of every module (doc/design.md §2).
# Topic: arcs (sensor-data QoS), one message per processed frame, from arc_fitter.
# Frame: image pixels (u right, v down); headings psi = atan2(dv, du), rad. Time: ROS time, s.
# Every variable-length array has exactly n_modules elements, module 0 (at the base) first.
# Modules before the active one are frozen at their last fit; modules after it are still shrunk.

std_msgs/Header header   # stamp: capture time of the image the arcs were fitted in; frame_id: camera optical frame
uint8 n_modules      # number of modules = length of each array below
uint8 active         # index of the active (growing) module, 0-based
float64[] base_u     # px, base point u of each module's arc
float64[] base_v     # px, base point v of each module's arc
float64[] base_psi   # rad, base tangent heading of each module's arc
float64[] s          # px, arc length of each module
float64[] kappa      # 1/px, signed curvature of each module (positive = psi increases along the arc)
bool[] frozen        # true = frozen at its last fit (not observed any more), false = fitted this frame
