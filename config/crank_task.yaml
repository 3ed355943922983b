# The crank experiment of the paper (section 4), as a standard ROS 2 params file.
# Load with:  --ros-args --params-file config/crank_task.yaml
# Floating-point parameters must be written with a decimal point (90.0, not 90): ROS 2
# types a YAML integer as an integer parameter and the node would refuse it.

# Read by both nodes, so the crank geometry and the arm are written once.
/**:
  ros__parameters:
    urdf_path: ""                      # empty: config/robots/planar4.urdf of this package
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
    deadline_s: 0.25                   # lockstep: wall-clock wait for each command [s]
    watchdog_s: 0.05                   # realtime: stale-command timeout [s]
    fallback: zero                     # zero | hold
    crank:
      inertia: 0.001                   # [kg m^2]
      friction: 0.0                    # [Nms/rad]
