# A rigid wall: a fixed box whose face passes through wall.point, facing wall.normal (both
# ric_sim parameters, docs/ros2.md). Its size is fixed here.
kind: wall
parameters:
  half_extents: [0.5, 0.5, 0.025]   # [m]: a 1 m x 1 m face, 0.05 m thick (z along the normal)
