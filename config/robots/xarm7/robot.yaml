# UFactory xArm 7 (7 revolute joints), from example-robot-data.
description: "UFactory xArm 7 (7 revolute joints), from example-robot-data"
urdf: package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf
source:
  package: example-robot-data        # PyPI; a test dependency of pyproject.toml
  version: 6.0.0
  file: package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf
  sha256: fa967d080d05b53e2171499fc0a77dc7d51bf5d2992c0334eb0e886faa5a04a1
  upstream: https://github.com/xArm-Developer/xarm_ros2  # as xarm_description/README.md says
licence:
  name: BSD-3-Clause
  file: package://example-robot-data/robots/xarm_description/README.md
  says: "license: BSD-3-Clause"
frames:
  base: link_base
  tip: link_eef
controlled_joints: []                # every revolute or continuous joint that mimics none
# A posture inside the limits where the task Jacobian's smallest singular value is above
# 0.1 (test/test_description_packages.py runs iiwa_circle's circle from it).
posture_deg:
  joint1: 0.0
  joint2: -20.0
  joint3: 0.0
  joint4: 60.0
  joint5: 0.0
  joint6: 80.0
  joint7: 0.0
# Its viscous joint friction, the nodes' friction default: dt lambda_max(M^-1 B) = 0.1
# at the posture (dt = 1 ms; ric scenario new's rule: 0.1 M_min / dt, at most 1 Nms/rad,
# two digits), so that the simulator's explicit friction is stable.
joints:
  joint1: {friction: 0.014}
  joint2: {friction: 0.014}
  joint3: {friction: 0.014}
  joint4: {friction: 0.014}
  joint5: {friction: 0.014}
  joint6: {friction: 0.014}
  joint7: {friction: 0.014}
