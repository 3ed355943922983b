# Kinova Jaco 2 j2s6s200 (6 joints: three continuous, three revolute), from example-robot-data.
description: "Kinova Jaco 2 j2s6s200 (6 joints: three continuous, three revolute), from example-robot-data"
urdf: package://example-robot-data/robots/kinova_description/robots/kinova.urdf
source:
  package: example-robot-data        # PyPI; a test dependency of pyproject.toml
  version: 6.0.0
  file: package://example-robot-data/robots/kinova_description/robots/kinova.urdf
  sha256: a9a0a8a1a21b82419b15293fca47b8a35c57e7200eaf1e39dadb6bfd7e44eabb
  upstream: https://github.com/Kinovarobotics/kinova-ros/tree/melodic-devel/kinova_description  # as kinova_description/README.md says
licence:
  name: BSD  # the variant is not given
  file: package://example-robot-data/robots/kinova_description/README.md
  says: "license: BSD"
frames:
  base: base
  tip: j2s6s200_end_effector
controlled_joints: []                # every revolute or continuous joint that mimics none
# A posture inside the limits where the task Jacobian's smallest singular value is above
# 0.1 (test/test_description_packages.py runs iiwa_circle's circle from it).
posture_deg:
  j2s6s200_joint_1: 0.0
  j2s6s200_joint_2: 180.0
  j2s6s200_joint_3: 90.0
  j2s6s200_joint_4: 0.0
  j2s6s200_joint_5: 90.0
  j2s6s200_joint_6: 0.0
# Its viscous joint friction, the nodes' friction default: dt lambda_max(M^-1 B) = 0.1
# at the posture (dt = 1 ms; ric scenario new's rule: 0.1 M_min / dt, at most 1 Nms/rad,
# two digits), so that the simulator's explicit friction is stable.
joints:
  j2s6s200_joint_1: {friction: 0.077}
  j2s6s200_joint_2: {friction: 0.077}
  j2s6s200_joint_3: {friction: 0.077}
  j2s6s200_joint_4: {friction: 0.077}
  j2s6s200_joint_5: {friction: 0.077}
  j2s6s200_joint_6: {friction: 0.077}
