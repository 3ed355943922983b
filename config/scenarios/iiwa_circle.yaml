# KUKA LBR iiwa: a 0.1 m circle in a vertical plane in 4 s, orientation held; joint 3 (the elbow's swivel) weighted.
# Pose task (l = 6) on a 7-joint arm: one redundant degree of freedom, given to the joint
# impedance. Run: ric run --scenario iiwa_circle [--mode conventional|ric|consistent];
# ric compare --scenario iiwa_circle.
#
# Posture (computed with Pinocchio from the URDF, see docs/scenarios.md): flange pointing
# straight down 0.556 m in front of the base, 0.443 m up. The circle hangs below it in the
# y-z plane (centre 0.1 m lower); along the whole circle (inverse kinematics, orientation
# fixed) every joint keeps >= 25 deg from its limit (joint 4 is the closest: -94 of -120
# deg) and the smallest singular value of the 6x7 Jacobian stays 0.23 (0.23 at the start):
# no singularity near (q2, q4, q6 all far from 0).
#
# Which joint the null space is given to: the iiwa has a spherical shoulder and wrist, so
# its self-motion at a fixed pose swings the elbow about the shoulder-wrist line and leaves
# joint 4 (the elbow's flexion) exactly where it is: the null-space direction at this
# posture is (-0.72, 0, 1, 0, -0.58, 0, 0.44), zero on joint 4. A joint impedance on joint 4
# would have no null space to act in; joint 3 (the upper arm's rotation) carries the largest
# share of it and sets the elbow's swivel, so joint 3 (lbr_iiwa_joint_3) is weighted.
# Floating-point parameters need a decimal point (ROS 2 types 90 as an integer).

/**:
  ros__parameters:
    urdf_path: iiwa                    # config/robots/iiwa: pybullet_data/kuka_iiwa/model.urdf
    ee_link: lbr_iiwa_link_7
    controlled_joints: []              # every revolute joint: lbr_iiwa_joint_1 .. _7
    initial_joint_angles_deg: [0.0, 30.0, 0.0, -90.0, 0.0, 60.0, 0.0]
    # viscous friction of every joint [Nms/rad], as iiwa_wall's and iiwa_elbow_push's:
    # ric_sim's explicit friction has dt * max eig(M^-1 B) = 0.10 here (the wrist's 1e-3
    # kg m^2; 1.0 would give 1.03, past its margin of 1). At 1.0, modelled by the controller
    # as the simulator applies it, ric's loop turns unstable (docs/scenarios.md: the law
    # compensates the friction's task part only; what is left, Gamma_c B dq, a task velocity
    # drives into the null space, and eq. (16)'s J M^-1 Gamma != 0 lets it back into the
    # task; stable below 0.57). conventional's null space falls faster with less of it
    # (linearised: +4.78 /s here, +1.86 at 1.0).
    friction: 0.1

ric_sim:
  ros__parameters:
    mode: lockstep
    rate_hz: 1000.0
    substeps: 1
    deadline_s: 2.0
    environment: free

ric_controller:
  ros__parameters:
    use_sim_time: true
    # consistent, not ric: the paper's static projection (eq. (16)) lets the joint
    # impedance into the task (M_e J M^-1 tau_joint): 1.7 mm and 3.1 deg along the circle
    # against consistent's 0.04 mm and 0.004 deg, and its loop is stable only while the
    # friction stays below 0.57 Nms/rad; consistent's task loop is the target impedance
    # whatever the friction (docs/scenarios.md). ric compare runs all three.
    mode: consistent
    task: pose
    gravity_compensation: true
    # Target impedance, (x, y, z, rx, ry, rz), world frame. Translation: 2 kg, 1000 N/m,
    # damped critically (B = 2 sqrt(K M) = 89.4 Ns/m): 22 rad/s (3.6 Hz), well below the
    # 1 kHz loop, stiff enough that a 20 N push moves the hand 20 mm. Rotation: 0.02 kg m^2,
    # 50 Nm/rad, critical (2.0 Nms/rad): 50 rad/s.
    M_e: [2.0, 2.0, 2.0, 0.02, 0.02, 0.02]
    B_e: [89.4, 89.4, 89.4, 2.0, 2.0, 2.0]
    K_e: [1000.0, 1000.0, 1000.0, 50.0, 50.0, 50.0]
    # Joint impedance: every joint 100 rad/s, damped critically (B = 2 sqrt(K M)), as the
    # paper's (its joints 1 and 4 ten times stiffer than 2 and 3); joint 3 ten times stiffer
    # and weighted 50 (the paper's weight), the others weighted 1.
    M_j_des: [0.005, 0.005, 0.05, 0.005, 0.005, 0.005, 0.005]   # [kg m^2]
    B_j_des: [1.0, 1.0, 10.0, 1.0, 1.0, 1.0, 1.0]               # [Nms/rad]
    K_j_des: [50.0, 50.0, 500.0, 50.0, 50.0, 50.0, 50.0]        # [Nm/rad]
    weight: [1.0, 1.0, 50.0, 1.0, 1.0, 1.0, 1.0]
    # q_d_deg unset: theta_d is the initial posture
    trajectory:
      kind: circle
      t_f: 4.0                         # one turn in 4 s, eq. (19)'s quintic time law
      turns: 1.0
      start_s: 0.0
    circle:
      centre_offset: [0.0, 0.0, -0.1]  # centre 0.1 m below the start: radius 0.1 m
      normal: [1.0, 0.0, 0.0]          # the vertical y-z plane
    publish_internals: true
