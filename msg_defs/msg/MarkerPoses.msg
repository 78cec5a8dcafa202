# MarkerPoses: the base and end-effector (EE) ArUco markers as seen in one camera image.
# Topic: markers (sensor-data QoS), one message per processed frame, from marker_tracker.
# Frame: image pixels of camera/image_raw as OpenCV reports them (u to the right, v down,
# origin at the top-left pixel). Headings psi = atan2(dv, du) of the marker's x-axis
# (corner 0 -> corner 1), rad in (-pi, pi]. Time: ROS time of the node's clock, s.
# A marker that was not detected has its flag false and all its numbers 0; values are never NaN.

std_msgs/Header header   # stamp and frame_id of the camera image the markers were found in
bool base_detected       # true = base marker found in this image, false = not found
bool ee_detected         # true = end-effector marker found in this image, false = not found
float64[8] base_corners  # px, ArUco order c0..c3 as u0, v0, u1, v1, u2, v2, u3, v3
float64[8] ee_corners    # px, ArUco order c0..c3 as u0, v0, u1, v1, u2, v2, u3, v3
float64 base_u           # px, base marker centre u
float64 base_v           # px, base marker centre v
float64 base_psi         # rad, heading of the base marker's x-axis in the image
float64 base_px_per_mm   # px/mm, base marker mean side length in px / marker_side_mm
float64 ee_u             # px, EE marker centre u
float64 ee_v             # px, EE marker centre v
float64 ee_psi           # rad, heading of the EE marker's x-axis in the image
float64 ee_px_per_mm     # px/mm, EE marker mean side length in px / marker_side_mm
float64 marker_side_mm   # mm, printed side length of both markers (the tracker's parameter)
