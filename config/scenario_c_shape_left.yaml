# A C-shape bending to the left: both modules curve the same way, ideal camera (no tilt, no
# noise), exact initial Jacobian gain — the easy case, to compare against the realistic ones.
name: c_shape_left
description: C-shape to the left, ideal camera and plant.
goal:
  shape: [[150.0, 0.6], [170.0, 0.7]]
simulator:
  camera: {tilt_deg: 0.0}
  latency_s: [0.0, 0.0]
  seed: 2
