# A 7-joint arm with shoulder and elbow offsets, a test arm of `ric scenario new`.
description: "Seven-joint arm with offset joints (no spherical shoulder), solid cylinders"
urdf: arm7_offset.urdf
source:
  package: this project
  file: arm7_offset.urdf
  upstream: written for this project (solid cylinders, inertias computed for them)
licence:
  name: BSD-3-Clause                 # the project's licence
  file: ../../../pyproject.toml
  says: 'license = { text = "BSD-3-Clause" }'
frames:
  base: base_link
  tip: tool0
controlled_joints: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]
# The posture `ric scenario new --urdf config/robots/arm7_offset.urdf --ee tool0` (pose
# task, seed 0) chooses.
posture_deg:
  joint1: 7.0
  joint2: -46.5
  joint3: -15.8
  joint4: -60.0
  joint5: 41.5
  joint6: 42.2
  joint7: -63.2
# Its viscous joint friction, the nodes' friction default: dt lambda_max(M^-1 B) = 0.1
# at the posture (dt = 1 ms; ric scenario new's rule: 0.1 M_min / dt, at most 1 Nms/rad,
# two digits), so that the simulator's explicit friction is stable.
joints:
  joint1: {friction: 0.018}
  joint2: {friction: 0.018}
  joint3: {friction: 0.018}
  joint4: {friction: 0.018}
  joint5: {friction: 0.018}
  joint6: {friction: 0.018}
  joint7: {friction: 0.018}
