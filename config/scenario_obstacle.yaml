# Paper §V-D proof of concept: a goal next to an obstacle. The IK keeps the whole desired body
# clearance_px away from the obstacle; the growing reference keeps the arm on that body.
name: obstacle_right
description: Goal beside a circular obstacle (px), realistic plant and camera.
goal:
  shape: [[150.0, -0.5], [170.0, 0.9]]
obstacles:
  - {circle: [650.0, 300.0, 25.0]}
clearance_px: 12.0
simulator:
  camera: {tilt_deg: 15.0}
  pixel_noise_px: 0.5
  latency_s: [0.06, 0.14]
  dead_band_mm_s: 0.2
  offset_error: [0.2, -0.2]
  seed: 3
controller:
  jacobian_gain_error: 0.5
