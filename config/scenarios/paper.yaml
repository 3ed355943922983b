# The paper's crank (section 4): the planar 4-joint arm turns a crank once in 2 s, then rests 1 s (the default).
# Identical in effect to config/crank_task.yaml (a test compares every parameter both nodes get).
# Load with:  ric run --scenario paper  (or --ros-args --params-file config/scenarios/paper.yaml)
# Floating-point parameters must be written with a decimal point (90.0, not 90): ROS 2
# types a YAML integer as an integer parameter and the node would refuse it.

# Read by both nodes, so the crank geometry and the arm are written once.
/**:
  ros__parameters:
    urdf_path: ""                      # empty: the robot planar4 (config/robots/planar4/)
    initial_joint_angles_deg: [90.0, 30.0, -110.0, -40.0]
    friction: 10.0                     # viscous friction of every arm joint [Nms/rad]
    crank:
      radius: 0.15                     # [m]
      # centre: [0.5023, 0.4461]       # [m]; unset: initial end-effector + (radius, 0)

ric_sim:
  ros__parameters:
    mode: lockstep                     # lockstep | realtime
    rate_hz: 1000.0
    substeps: 1
    deadline_s: 2.0                    # lockstep: wall-clock wait for each command [s]
    watchdog_s: 0.05                   # realtime: stale-command timeout [s]
    fallback: zero                     # zero | hold
    crank:
      inertia: 0.001                   # [kg m^2]
      friction: 0.0                    # [Nms/rad]

ric_controller:
  ros__parameters:
    use_sim_time: true
    mode: ric                          # conventional | ric | consistent
    # Target end-effector impedance, diagonals in polar coordinates (phi, r).
    M_e: [0.00225, 0.1]                # [kg m^2, kg]
    B_e: [0.45, 2.0]                   # [Nms/rad, Ns/m]
    K_e: [22.5, 10.0]                  # [Nm/rad, N/m]
    # Desired joint impedance (diagonals) and the weighting of eq. (13).
    M_j_des: [0.001, 0.0001, 0.0001, 0.001]   # [kg m^2]
    B_j_des: [2.0, 0.2, 0.2, 2.0]             # [Nms/rad]
    K_j_des: [1000.0, 100.0, 100.0, 1000.0]   # [Nm/rad]
    weight: [50.0, 1.0, 1.0, 50.0]
    # q_d_deg: [90.0, 30.0, -110.0, -40.0]    # theta_d [deg]; unset: the initial posture
    trajectory:
      t_f: 2.0                         # one turn in 2 s, eq. (19)
      turns: 1.0
      start_s: 0.0
    force_filter_tau_s: 0.05           # low-pass on the measured force [s]
    force_filter_frame: task           # world | task: the coordinates it is low-passed in
    max_wrench_age_s: 0.05             # a state takes the newest wrench at most this old [s]
    wrench_tolerance_s: 0.0005         # ... or at most this much newer [s]
    gain_blend_tau_s: 0.05             # blend time constant after a parameter change [s]
    singularity_damping: 1.0e-6
    # torque_limits: [100.0, 100.0, 100.0, 100.0]   # [Nm]; unset: the URDF's limits
    input_timeout_s: 0.1
    publish_internals: true
