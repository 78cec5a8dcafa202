# The core issue's closed-loop acceptance set: 20 random goals the real (simulated) arm can reach,
# camera tilt 15°, pixel noise σ = 0.5 px, 100 ms latency, dead band 0.2 mm/s, initial Jacobian
# 50 % off in gain, true tendon offsets 20 % off nominal. test/test_loop.py runs this file.
name: acceptance_20_random
description: 20 random reachable goals under the realistic settings of the core issue.
goal:
  random: {count: 20, seed: 7}
simulator:
  camera: {tilt_deg: 15.0}
  pixel_noise_px: 0.5
  latency_s: [0.1, 0.1]
  dead_band_mm_s: 0.2
  offset_error: [0.2, -0.2]
  seed: 100
controller:
  jacobian_gain_error: 0.5
