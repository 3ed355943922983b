# Rethink Robotics Baxter's left arm (7 joints; the right arm, head and grippers held), from example-robot-data.
description: "Rethink Robotics Baxter's left arm (7 joints; the right arm, head and grippers held), from example-robot-data"
urdf: package://example-robot-data/robots/baxter_description/urdf/baxter.urdf
source:
  package: example-robot-data        # PyPI; a test dependency of pyproject.toml
  version: 6.0.0
  file: package://example-robot-data/robots/baxter_description/urdf/baxter.urdf
  sha256: 90f0d999242caadb1499dfb5f1f1b1525927a825cefe23f00f450860957ddc73
  upstream: https://github.com/RethinkRobotics/baxter_common/tree/master/baxter_description  # as baxter_description/README.md says
licence:
  name: BSD-3-Clause
  file: package://example-robot-data/robots/baxter_description/LICENSE
  says: "Copyright (c) 2013-2015, Rethink Robotics"
frames:
  base: base
  tip: left_gripper
controlled_joints: [left_s0, left_s1, left_e0, left_e1, left_w0, left_w1, left_w2]
# A posture inside the limits where the task Jacobian's smallest singular value is above
# 0.1 (test/test_description_packages.py runs iiwa_circle's circle from it).
posture_deg:
  left_s0: 0.0
  left_s1: -45.0
  left_e0: 0.0
  left_e1: 120.0
  left_w0: 0.0
  left_w1: 30.0
  left_w2: 0.0
# Its viscous joint friction, the nodes' friction default: dt lambda_max(M^-1 B) = 0.1
# at the posture (dt = 1 ms; ric scenario new's rule: 0.1 M_min / dt, at most 1 Nms/rad,
# two digits), so that the simulator's explicit friction is stable.
joints:
  left_s0: {friction: 0.96}
  left_s1: {friction: 0.96}
  left_e0: {friction: 0.96}
  left_e1: {friction: 0.96}
  left_w0: {friction: 0.96}
  left_w1: {friction: 0.96}
  left_w2: {friction: 0.96}
