# The paper's simulation experiment (§IV-B, Fig. 3): an S-shape on the right of the workspace —
# module 1 bends right, module 2 bends back. Realistic rig: tilted camera, pixel noise, camera
# latency, actuator dead band, tendon offsets off nominal, initial Jacobian 50 % off in gain.
name: s_shape_right
description: Paper Fig. 3 S-shape on the right, realistic plant and camera.
goal:
  # The physical shape to aim at, per module (arc length mm, central angle rad); the simulator
  # projects its tip pose into the image — what a user would click.
  shape: [[150.0, -0.6], [160.0, 1.0]]
simulator:
  camera: {tilt_deg: 15.0}
  pixel_noise_px: 0.5
  latency_s: [0.1, 0.1]
  dead_band_mm_s: 0.2
  offset_error: [0.2, -0.2]
  seed: 1
controller:
  jacobian_gain_error: 0.5
