# The simulated rig of `make demo MODULES=3`, laid over params.yaml: its per-module errors for three
# modules (params.yaml gives two; n_modules itself comes from the launcher's --modules).
arm_simulator:
  ros__parameters:
    offset_error: [0.2, -0.2, 0.15]
