# KUKA LBR iiwa holds a pose while the simulator pushes its elbow (link 4) sideways with 20 N for 1 s.
# Pose task, the posture and gains of iiwa_circle, trajectory hold. The push: 20 N along
# +y (sideways: the arm lies in the x-z plane) at the origin of lbr_iiwa_link_4 (the elbow,
# 0.21 m in front of the base, 0.72 m up) from 1.0 s to 2.0 s, published on
# /ric_sim/disturbance. The run lasts 2.5 s past the release (back at theta_d within 2 s).
# The push is not measured by the F/T sensor (it is not at the end-effector): the hand
# holds only by its impedance, the elbow yields through the null space (joint 3, weighted).
# Floating-point parameters need a decimal point (ROS 2 types 90 as an integer).

/**:
  ros__parameters:
    urdf_path: iiwa                    # config/robots/iiwa: pybullet_data/kuka_iiwa/model.urdf
    ee_link: lbr_iiwa_link_7
    controlled_joints: []
    initial_joint_angles_deg: [0.0, 30.0, 0.0, -90.0, 0.0, 60.0, 0.0]
    friction: 0.1                      # [Nms/rad]: dt λ_max(M⁻¹B) = 0.10 (1.0 gives 1.03, past the simulator's stability warning)

ric_sim:
  ros__parameters:
    mode: lockstep
    rate_hz: 1000.0
    substeps: 1
    deadline_s: 2.0
    environment: free
    disturbance:
      link: lbr_iiwa_link_4
      force: [0.0, 20.0, 0.0]          # world [N]
      start_s: 1.0
      duration_s: 1.0

ric_controller:
  ros__parameters:
    use_sim_time: true
    mode: ric
    task: pose
    gravity_compensation: true
    # iiwa_circle's gains (see there).
    M_e: [2.0, 2.0, 2.0, 0.02, 0.02, 0.02]
    B_e: [89.4, 89.4, 89.4, 2.0, 2.0, 2.0]
    K_e: [1000.0, 1000.0, 1000.0, 50.0, 50.0, 50.0]
    M_j_des: [0.005, 0.005, 0.05, 0.005, 0.005, 0.005, 0.005]
    B_j_des: [1.0, 1.0, 10.0, 1.0, 1.0, 1.0, 1.0]
    K_j_des: [50.0, 50.0, 500.0, 50.0, 50.0, 50.0, 50.0]
    weight: [1.0, 1.0, 50.0, 1.0, 1.0, 1.0, 1.0]
    trajectory:
      kind: hold
    publish_internals: true

ric_run:
  ros__parameters:
    duration_s: 4.5                    # 1 s still, 1 s pushed, 2.5 s after the release
