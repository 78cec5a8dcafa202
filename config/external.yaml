# Template for the `external` profile: images from any source on camera/image_raw (a camera node on
# another machine, a bag, Gazebo), commands to any actuator on tendons/command. Laid over
# config/params.yaml, so only what differs from the package defaults needs to be here:
#
#   origami_arm_vs_launch --profile external --params my_rig.yaml
#
# Copy this file, set your markers and mounts, and remove what you keep at the defaults.
/**:
  ros__parameters:
    # Marker → backbone point, in each marker's own frame: mm along the marker's x (corner 0 → 1)
    # and y axes; angle = marker x-axis minus the backbone tangent (rad).
    base_mount_offset_mm: [0.0, 0.0]
    base_mount_angle_rad: 0.0
    ee_mount_offset_mm: [-20.0, 0.0]
    ee_mount_angle_rad: 0.0

marker_tracker:
  ros__parameters:
    image_topic: camera/image_raw
    aruco_dictionary_id: DICT_4X4_50
    marker_size: 0.030          # m, printed side of the black square
    base_marker_id: 0
    ee_marker_id: 1
    corner_refinement: SUBPIX
    edge_refinement: true
    publish_debug_image: false
    window_tracking: true       # search near the last detection; false: the full frame every frame

arc_fitter:
  ros__parameters:
    # Keep the tip-offset click across restarts (the arc fitter refuses to servo without one).
    tip_offset_file: ~/.ros/origami_arm_vs/tip_offset.yaml
