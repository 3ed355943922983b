# A second rigid wall, of the same kind as wall/ and twice as high: a fixed box whose face
# passes through wall.point, facing wall.normal (both ric_sim parameters, docs/ros2.md).
kind: wall
parameters:
  # [m]: a 2 m x 1 m face, 0.05 m thick (z along the normal; x upward for a wall facing
  # along x, as iiwa_wall's)
  half_extents: [1.0, 0.5, 0.025]
