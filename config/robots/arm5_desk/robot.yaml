# A small 5-joint desk arm, a test arm of `ric scenario new` (position task).
description: "Five-joint desk arm (base yaw, three pitch joints, wrist roll), solid cylinders"
urdf: arm5_desk.urdf
source:
  package: this project
  file: arm5_desk.urdf
  upstream: written for this project (solid cylinders, inertias computed for them)
licence:
  name: BSD-3-Clause                 # the project's licence
  file: ../../../pyproject.toml
  says: 'license = { text = "BSD-3-Clause" }'
frames:
  base: base_link
  tip: tool0
controlled_joints: [joint1, joint2, joint3, joint4, joint5]
# The posture `ric scenario new --urdf config/robots/arm5_desk.urdf --ee tool0 --task
# position` chooses (seed 0): its circle is reached away from limits and singularities.
posture_deg:
  joint1: -21.5
  joint2: -28.8
  joint3: -64.4
  joint4: -51.4
  joint5: 83.3
# Its viscous joint friction, the nodes' friction default: dt lambda_max(M^-1 B) = 0.1
# at the posture (dt = 1 ms; ric scenario new's rule: 0.1 M_min / dt, at most 1 Nms/rad,
# two digits), so that the simulator's explicit friction is stable.
joints:
  joint1: {friction: 0.0017}
  joint2: {friction: 0.0017}
  joint3: {friction: 0.0017}
  joint4: {friction: 0.0017}
  joint5: {friction: 0.0017}
