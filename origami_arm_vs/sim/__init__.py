"""The stand-in for camera + arm: the kinematic plant, the pinhole camera, the renderer and the one-process
closed loop."""
