# The paper's four-joint planar arm (Table 1), written for this project.
description: "Four-joint planar arm of the paper's crank experiment (Table 1), vertical joint axes"
urdf: planar4.urdf
source:
  package: this project
  file: planar4.urdf
  upstream: written from the paper's Table 1 (link lengths, masses, centres of mass, inertias)
licence:
  name: BSD-3-Clause                 # the project's licence
  file: ../../../pyproject.toml
  says: 'license = { text = "BSD-3-Clause" }'
frames:
  base: base_link
  tip: ee
controlled_joints: []                # every revolute joint: joint1 .. joint4
posture_deg:                         # the paper's initial posture (config/scenarios/paper.yaml)
  joint1: 90.0
  joint2: 30.0
  joint3: -110.0
  joint4: -40.0
# The paper's joint impedance and weights (config/scenarios/paper.yaml): the outer joints 1
# and 4 ten times stiffer and weighted 50, the inner 2 and 3 weighted 1; its friction.
joints:
  joint1: {friction: 10.0, M_j_des: 0.001, B_j_des: 2.0, K_j_des: 1000.0, weight: 50.0}
  joint2: {friction: 10.0, M_j_des: 0.0001, B_j_des: 0.2, K_j_des: 100.0, weight: 1.0}
  joint3: {friction: 10.0, M_j_des: 0.0001, B_j_des: 0.2, K_j_des: 100.0, weight: 1.0}
  joint4: {friction: 10.0, M_j_des: 0.001, B_j_des: 2.0, K_j_des: 1000.0, weight: 50.0}
