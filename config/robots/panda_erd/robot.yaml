# Franka Emika Panda (7 arm joints, a mimic finger), from example-robot-data.
description: "Franka Emika Panda (7 arm joints, a mimic finger), from example-robot-data"
urdf: package://example-robot-data/robots/panda_description/urdf/panda.urdf
source:
  package: example-robot-data        # PyPI; a test dependency of pyproject.toml
  version: 6.0.0
  file: package://example-robot-data/robots/panda_description/urdf/panda.urdf
  sha256: 63792d2679f22c4e41cda2c4d9d903644e628970ad0656b9eec8485113941555
  upstream: https://github.com/frankaemika/franka_ros/tree/noetic-devel/franka_description  # as panda_description/README.md says
licence:
  name: Apache-2.0
  file: package://example-robot-data/robots/panda_description/LICENSE
  says: "Apache License"
frames:
  base: panda_link0
  tip: panda_hand
controlled_joints: []                # every revolute or continuous joint that mimics none
# A posture inside the limits where the task Jacobian's smallest singular value is above
# 0.1 (test/test_description_packages.py runs iiwa_circle's circle from it).
posture_deg:
  panda_joint1: 0.0
  panda_joint2: -30.0
  panda_joint3: 0.0
  panda_joint4: -120.0
  panda_joint5: 0.0
  panda_joint6: 90.0
  panda_joint7: 45.0
# Its viscous joint friction, the nodes' friction default: dt lambda_max(M^-1 B) = 0.1
# at the posture (dt = 1 ms; ric scenario new's rule: 0.1 M_min / dt, at most 1 Nms/rad,
# two digits), so that the simulator's explicit friction is stable.
joints:
  panda_joint1: {friction: 0.65}
  panda_joint2: {friction: 0.65}
  panda_joint3: {friction: 0.65}
  panda_joint4: {friction: 0.65}
  panda_joint5: {friction: 0.65}
  panda_joint6: {friction: 0.65}
  panda_joint7: {friction: 0.65}
