# Franka Panda: the circle of panda_circle with gravity compensated by the drives (the simulator), not the controller.
# Pose task (l = 6) at panda_grasptarget (the hand's grasp point); the two finger joints
# are held at 0.0 (their lower limit) by the simulator, and locked there in the
# controller's model. panda_circle and panda_circle_drives differ only in who compensates
# gravity: in panda_circle the controller's model (gravity_compensation true, the
# simulator's drive_gravity_compensation false); in panda_circle_drives the simulated
# drives, as Franka's own drives do it (drive_gravity_compensation true,
# gravity_compensation false).
#
# Posture (Pinocchio, see docs/scenarios.md): (0, -15, 0, -120, 0, 105, 45) deg, the hand
# pointing straight down 0.478 m in front of the base, 0.428 m up. Along the circle (centre
# 0.1 m below, y-z plane; inverse kinematics, orientation fixed) every joint keeps >= 41 deg
# from its limit and the smallest singular value of the Jacobian stays 0.20.
# The null-space direction here is (1, 0, -0.89, 0, -0.24, 0, 0.20): again zero on the
# elbow (joint 4); joint 3 (panda_joint3, the upper arm's rotation, the elbow's swivel) is
# weighted, as on the iiwa, so the two arms' tables compare.
# Floating-point parameters need a decimal point (ROS 2 types 90 as an integer).

/**:
  ros__parameters:
    urdf_path: panda                   # config/robots/panda: pybullet_data/franka_panda/panda.urdf
    ee_link: panda_grasptarget
    controlled_joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4,
                        panda_joint5, panda_joint6, panda_joint7]
    initial_joint_angles_deg: [0.0, -15.0, 0.0, -120.0, 0.0, 105.0, 45.0]
    friction: 1.0                      # viscous friction of every controlled joint [Nms/rad]

ric_sim:
  ros__parameters:
    mode: lockstep
    rate_hz: 1000.0
    substeps: 1
    deadline_s: 2.0
    environment: free
    drive_gravity_compensation: true   # g(q) added to every torque, as Franka's drives do

ric_controller:
  ros__parameters:
    use_sim_time: true
    mode: ric
    task: pose
    gravity_compensation: false        # the drives do it: the model leaves g(q) out of h
    # The gains of iiwa_circle (the same target impedance on a lighter arm: its torques
    # stay far inside the Panda's 87 / 12 Nm limits along the circle).
    M_e: [2.0, 2.0, 2.0, 0.02, 0.02, 0.02]
    B_e: [89.4, 89.4, 89.4, 2.0, 2.0, 2.0]
    K_e: [1000.0, 1000.0, 1000.0, 50.0, 50.0, 50.0]
    M_j_des: [0.005, 0.005, 0.05, 0.005, 0.005, 0.005, 0.005]   # [kg m^2]
    B_j_des: [1.0, 1.0, 10.0, 1.0, 1.0, 1.0, 1.0]               # [Nms/rad]
    K_j_des: [50.0, 50.0, 500.0, 50.0, 50.0, 50.0, 50.0]        # [Nm/rad]
    weight: [1.0, 1.0, 50.0, 1.0, 1.0, 1.0, 1.0]
    trajectory:
      kind: circle
      t_f: 4.0
      turns: 1.0
      start_s: 0.0
    circle:
      centre_offset: [0.0, 0.0, -0.1]
      normal: [1.0, 0.0, 0.0]
    publish_internals: true
