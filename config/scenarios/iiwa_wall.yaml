# KUKA LBR iiwa with a probe: moves to a rigid wall and presses, target 10 mm behind its surface (F = K_e x 10 mm).
# Pose task at the probe's centre (ric_probe: a 20 mm sphere of 0.1 kg fixed 70 mm in front
# of the flange, lbr_iiwa_link_7); its fixed joint carries the simulator's F/T sensor
# (/ft_sensor/wrench, frame ric_probe).
#
# Posture (Pinocchio, see docs/scenarios.md): (0, 45, 0, -90, 0, -45, 0) deg, the probe
# pointing horizontally forward (+x), its centre at (0.7308, 0, 0.3741) m; smallest
# singular value of the Jacobian 0.24. Pressing horizontally keeps the probe's weight
# (0.98 N, along -z) out of the normal force.
# The wall: its surface at x = 0.7808 m, normal -x (toward the arm): the probe's front is
# 30 mm from it at the start. The target (ric_run section below, sent on
# /ric_controller/target_pose at 0.5 s, reached along a quintic in 2 s): the probe's centre
# at x = 0.7708 m, i.e. its front 10 mm behind the surface (x_d = wall.point +
# (probe.radius - 0.010) normal). At rest the probe's centre stops at 0.7608 m (touching),
# 10 mm short of x_d: the normal force is K_e,x x 0.010 m = 1000 N/m x 0.010 m = 10 N.
# Floating-point parameters need a decimal point (ROS 2 types 90 as an integer).

/**:
  ros__parameters:
    urdf_path: iiwa                    # config/robots/iiwa: pybullet_data/kuka_iiwa/model.urdf
    ee_link: ric_probe
    controlled_joints: []
    initial_joint_angles_deg: [0.0, 45.0, 0.0, -90.0, 0.0, -45.0, 0.0]
    friction: 0.1                      # [Nms/rad]: dt λ_max(M⁻¹B) = 0.10 (1.0 gives 1.03, past the simulator's stability warning)
    probe:
      parent_link: lbr_iiwa_link_7
      offset: [0.0, 0.0, 0.07]         # [m], flange frame
      radius: 0.02
      mass: 0.1

ric_sim:
  ros__parameters:
    mode: lockstep
    rate_hz: 1000.0
    substeps: 1
    deadline_s: 2.0
    environment: wall
    wall:
      point: [0.7808, 0.0, 0.3741]     # a point of the surface, world [m]
      normal: [-1.0, 0.0, 0.0]         # outward, toward the arm

ric_controller:
  ros__parameters:
    use_sim_time: true
    mode: ric
    task: pose
    gravity_compensation: true
    # iiwa_circle's target impedance: K_e,x = 1000 N/m makes the 10 mm a 10 N press, well
    # above the F/T noise and far below what the probe or the arm would notice. Damped
    # critically with M_e = 2 kg (89.4 Ns/m): the press settles without overshoot, so the
    # probe does not bounce off the wall (no loss of contact).
    M_e: [2.0, 2.0, 2.0, 0.02, 0.02, 0.02]
    B_e: [89.4, 89.4, 89.4, 2.0, 2.0, 2.0]
    K_e: [1000.0, 1000.0, 1000.0, 50.0, 50.0, 50.0]
    M_j_des: [0.005, 0.005, 0.05, 0.005, 0.005, 0.005, 0.005]
    B_j_des: [1.0, 1.0, 10.0, 1.0, 1.0, 1.0, 1.0]
    K_j_des: [50.0, 50.0, 500.0, 50.0, 50.0, 50.0, 50.0]
    weight: [1.0, 1.0, 50.0, 1.0, 1.0, 1.0, 1.0]
    # The probe's weight as the F/T sensor reads it is taken out of the reading (its centre
    # of mass is the sensor frame's origin).
    tool:
      mass: 0.1
      com: [0.0, 0.0, 0.0]
    trajectory:
      kind: hold                       # hold the initial pose until the target comes
    target:
      duration_s: 2.0
    publish_internals: true

# Read by ric run only (the nodes ignore a section that names no node of theirs).
ric_run:
  ros__parameters:
    duration_s: 4.0                    # 0.5 s + 2 s approach + 1.5 s pressing at rest
    target_pose:
      at_s: 0.5
      position: [0.7708, 0.0, 0.3741]  # world [m]
      orientation: [0.0, 0.7071068, 0.0, 0.7071068]   # quaternion (x, y, z, w): probe along +x
