# A 3-module arm (issue 16): an S that ends curling back, module after module — module 1 bends
# right, module 2 back left, module 3 right again. The same realistic rig as the S-shape
# scenario: tilted camera, pixel noise, camera latency, actuator dead band, tendon offsets off
# nominal (one per module), initial Jacobian 50 % off in gain.
name: three_modules
description: Three modules in series, an S with a hook, realistic plant and camera.
goal:
  # The physical shape to aim at, per module (arc length mm, central angle rad); the simulator
  # projects its tip pose into the image — what a user would click.
  shape: [[140.0, -0.5], [150.0, 0.8], [130.0, -0.6]]
simulator:
  n_modules: 3
  camera: {tilt_deg: 15.0, distance_mm: 650.0}
  pixel_noise_px: 0.5
  latency_s: [0.1, 0.1]
  dead_band_mm_s: 0.2
  offset_error: [0.2, -0.2, 0.15]
  seed: 1
controller:
  jacobian_gain_error: 0.5
