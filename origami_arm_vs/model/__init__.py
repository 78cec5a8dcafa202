"""The arm's geometry: constant-curvature arcs, the tendon model, image-space IK and the shape planner."""
