# Parameters of the node graph, in the standard ros__parameters form. Units are in the names;
# each parameter's descriptor (ros2 param describe) says what it does. "/**" applies to all nodes.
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

arm_simulator:
  ros__parameters:
    step_rate_hz: 100.0
    state_rate_hz: 20.0
    command_timeout_s: 0.5
    auto_tip_click: true
    tip_click_delay_s: 1.5
    frame_id: camera_color_optical_frame
    render_images: true
    # command: simulated actuators integrate tendons/command; state: follow tendons/state (hil)
    tendon_source: command
    image_noise_sigma: 0.0
    image_blur_sigma_px: 0.0
    camera_tilt_deg: 15.0
    camera_distance_mm: 650.0
    pixel_noise_px: 0.5
    drop_probability: 0.0
    latency_min_s: 0.1
    latency_max_s: 0.1
    camera_rate_hz: 30.0
    dead_band_mm_s: 0.2
    offset_error: [0.2, -0.2]
    actuator_gain_error: [0.0, 0.0]
    actuator_tau_s: 0.08
    actuator_vmax_mm_s: 12.0
    marker_side_mm: 30.0
    seed: 1

camera_capture:
  ros__parameters:
    # usb_cam's names. A RealSense D435i colour stream: its /dev/video* RGB node, 1280x720 @ 30.
    video_device: "0"
    image_width: 1280
    image_height: 720
    framerate: 30.0
    pixel_format: ""
    frame_id: camera_color_optical_frame
    camera_name: camera
    camera_info_url: ""
    loop_file: false
    reconnect_initial_s: 0.5
    reconnect_max_s: 8.0
    file_wait_subscribers: 1
    file_wait_timeout_s: 10.0

marker_tracker:
  ros__parameters:
    image_topic: camera/image_raw
    aruco_dictionary_id: DICT_4X4_50
    marker_size: 0.030
    base_marker_id: 0
    ee_marker_id: 1
    corner_refinement: SUBPIX
    edge_refinement: true
    publish_debug_image: false

arc_fitter:
  ros__parameters:
    coast_s: 0.4
    calibration_frames: 30
    # Memory (frames) of the fit of the EE marker's map shape (scale, shear from the tilt) over the
    # image; each frame fits only its rotation and position. 0 = fit all of it per frame (noisier tip).
    ee_metric_frames: 100
    # '' keeps the calibration in memory (the simulator clicks for you every run); on a rig set a
    # path such as ~/.ros/origami_arm_vs/tip_offset.yaml so it survives restarts.
    tip_offset_file: ""

reference_generator:
  ros__parameters:
    control_rate_hz: 10.0
    auto_start: true
    growth_speed_px_s: 6.0
    switch_tol_s: 0.004
    switch_tol_theta_rad: 0.008
    switch_window: 10
    switch_settle_s: 2.0
    ik_margin: 0.08
    clearance_px: 0.0
    tendon_offset_mm: 40.0
    tendon_length_min_mm: 80.0
    tendon_length_max_mm: 200.0
    image_width_px: 1280.0
    image_height_px: 720.0
    stall_time_s: 3.0
    replan_margin_step: 0.05
    max_replans: 3

servo_controller:
  ros__parameters:
    control_rate_hz: 10.0
    gain: 1.0
    integral_gain: 0.4
    integral_limit: 0.02
    eta: 0.3
    mu: 2.0
    damping: 0.05
    v_max_mm_s: 8.0
    tendon_min_mm: 80.0
    tendon_max_mm: 200.0
    limit_margin_mm: 0.5
    max_measurement_age_s: 0.5
    observer_gain: 0.35
    # The curvature of a short module is measured poorly (tip scatter / s^2): its gain is scaled
    # by (s_ref / s*)^this, full at the final length; 4 holds the noise-driven wander of kappa
    # constant. 0 = the plain eq. 4 gain throughout (bends sooner, overshoots more).
    kappa_gain_length_exponent: 4.0
    tendon_offset_mm: 40.0
    initial_jacobian_gain: 1.0
    tendon_state_timeout_s: 0.5

tendon_driver:
  ros__parameters:
    # A stable name (udev rule, /dev/serial/by-id/...): a bare /dev/ttyACMn can change on replug.
    port: /dev/ttyACM0
    baud: 115200
    telemetry_period_ms: 20
    telemetry_timeout_s: 0.3
    command_timeout_s: 0.15
    keepalive_s: 0.05
    handshake_timeout_s: 0.5
    retry_min_s: 0.25
    retry_max_s: 2.0
    poll_rate_hz: 100.0
    diagnostics_rate_hz: 5.0
    # Per channel, order [m1 tendon 1, m1 tendons 2+3, m2 tendon 1, m2 tendons 2+3].
    channel_gain: [1.0, 1.0, 1.0, 1.0]
    channel_sign: [1, 1, 1, 1]
    zero_length_mm: [80.0, 80.0, 80.0, 80.0]
    tendon_min_mm: [80.0, 80.0, 80.0, 80.0]
    tendon_max_mm: [200.0, 200.0, 200.0, 200.0]
    limit_lookahead_s: 0.3
    joint_names: [m1_tendon1, m1_tendons23, m2_tendon1, m2_tendons23]

reference_tool:
  ros__parameters:
    # The page: http://127.0.0.1:8080/ (loopback only; bind 0.0.0.0 and list allowed_hosts to reach it
    # from elsewhere, e.g. through an SSH tunnel you need neither).
    address: 127.0.0.1
    port: 8080
    allowed_hosts: ""
    image_topic: camera/image_raw
    annotated_topic: camera/image_annotated
    jpeg_quality: 80
    image_width_px: 1280.0
    image_height_px: 720.0
    service_timeout_s: 2.0
    plot_window_s: 300.0
    # The IK preview: keep these equal to reference_generator's.
    ik_margin: 0.08
    clearance_px: 0.0
    tendon_offset_mm: 40.0
    tendon_length_min_mm: 80.0
    tendon_length_max_mm: 200.0
