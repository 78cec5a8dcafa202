# Features: the servo's feature vector f = [s, kappa] of the active module (doc/design.md §3), and
# the measured end-effector pose the final tip alignment servos and the goal is judged against.
# Topic: features (sensor-data QoS), one message per control period, from arc_fitter.
# Frame: image pixels. Time: ROS time, s. Only valid measurements are published: s > 0, all finite.

std_msgs/Header header   # stamp: mean capture time of the frames averaged; frame_id: camera optical frame
uint8 active     # index of the module these features belong to, 0-based
float64 s        # px, arc length of the active module
float64 kappa    # 1/px, signed curvature of the active module
uint8 frames     # number of camera frames averaged (>= 1)
bool ee_valid    # true = the end-effector pose below was measured in these frames; false = unknown (all 0)
float64 ee_u     # px, measured end-effector backbone point u (EE marker through its mount)
float64 ee_v     # px, measured end-effector backbone point v
float64 ee_psi   # rad, measured end-effector backbone heading, atan2(dv, du), away from the base
