# Parameters of the node graph, in the standard ros__parameters form: only what differs from the
# defaults, plus the geometry every node shares ("/**" applies to all nodes). Every parameter, its
# default, unit and range: doc/parameters.md (or ros2 param describe <node> <name>).
/**:
  ros__parameters:
    n_modules: 2
    # Marker → backbone point, in each marker's own frame (doc/design.md §5).
    base_mount_offset_mm: [0.0, 0.0]
    base_mount_angle_rad: 0.0
    ee_mount_offset_mm: [-20.0, 0.0]
    ee_mount_angle_rad: 0.0
    # Obstacles in the image as u, v, r triples (px, floats): rendered by arm_simulator, kept
    # clear of (clearance_px) by the reference generator's IK. None by default:
    # obstacle_circles_px: [650.0, 300.0, 25.0]

# The simulated rig is an imperfect one: a tilted camera, noisy corners, a dead band and tendon
# offsets the controller does not know (the simulator's own defaults are an ideal rig).
arm_simulator:
  ros__parameters:
    camera_tilt_deg: 15.0
    pixel_noise_px: 0.5
    dead_band_mm_s: 0.2
    offset_error: [0.2, -0.2]
    seed: 1

# On a rig, keep the tip-offset click across restarts, and refuse a frozen camera (any exact repeat
# of the marker corners: a real camera's noise never repeats them; the noise-free simulated camera
# does while the arm rests, so it is off here), e.g.:
# arc_fitter:
#   ros__parameters:
#     tip_offset_file: ~/.ros/origami_arm_vs/tip_offset.yaml
#     frozen_frames: 2
# and give the tendon board a stable name (udev rule, /dev/serial/by-id/...):
# tendon_driver:
#   ros__parameters:
#     serial_port: /dev/ttyACM0
# The IK limits (tendon_offset_mm, tendon_min_mm, tendon_max_mm, ik_margin, clearance_px) are read
# by reference_generator and reference_tool's preview: set them in both sections.
