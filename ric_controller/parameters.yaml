# The ric_controller node's own parameters (the shared ones: ric_msgs_py/shared_parameters.yaml).
# One entry per parameter: type, default (or default_rule, or computed_at_start), description,
# read_only, validation (choices, size: N or per_joint, allow_empty, bounds / element_bounds
# with lower, upper, lower_exclusive). ric_msgs_py/params.py load_schema reads it; the rules
# are ric_controller/node_params.py DEFAULT_RULES (robot_joints: a robot folder's per-joint
# defaults, task_gains: the task's); docs/ros2.md's table is generated from it.
task:
  type: string
  default: polar
  description: >-
    Task coordinates X of the end-effector: polar (the paper's crank coordinates phi, r about
    crank.centre; l = 2), position (the end-effector point x, y, z in the world frame; l = 3)
    or pose (point and orientation x, y, z, rx, ry, rz; the orientation error is the rotation
    vector log(R R_d^T) in the world frame; l = 6).
  read_only: true
  validation:
    choices: [polar, position, pose]
gravity_compensation:
  type: bool
  default: true
  description: >-
    The model's bias torque h includes gravity, so the law compensates it; false: gravity left
    out of the model, for drives that compensate gravity themselves (as Franka's do).
  read_only: true
mode:
  type: string
  default: ric
  description: >-
    Control law: conventional (eq. 3-5), ric (eq. 6-7 with the projector of eq. 16) or consistent
    (eq. 6-7 with the dynamically consistent projector).
  validation:
    choices: [conventional, ric, consistent]
M_e:
  type: double_array
  default_rule: task_gains
  description: >-
    Target end-effector inertia, diagonal, one value per task coordinate (polar: phi [kg m^2],
    r [kg]; position: x, y, z [kg]; pose: x, y, z [kg], rx, ry, rz [kg m^2]).
  validation:
    allow_empty: true
    element_bounds: {lower: 0.0, lower_exclusive: true}
B_e:
  type: double_array
  default_rule: task_gains
  description: >-
    Target end-effector damping, diagonal (polar: phi [Nms/rad], r [Ns/m]; position: x, y, z [Ns/m];
    pose: x, y, z [Ns/m], rx, ry, rz [Nms/rad]).
  validation:
    allow_empty: true
    element_bounds: {lower: 0.0}
K_e:
  type: double_array
  default_rule: task_gains
  description: >-
    Target end-effector stiffness, diagonal (polar: phi [Nm/rad], r [N/m]; position: x, y, z [N/m];
    pose: x, y, z [N/m], rx, ry, rz [Nm/rad]).
  validation:
    allow_empty: true
    element_bounds: {lower: 0.0}
M_j_des:
  type: double_array
  default_rule: robot_joints
  rule_args: {otherwise: 0.0001}
  description: >-
    Desired joint inertia M_j*, diagonal [kg m^2]. Default: per joint, the robot folder's
    joints.<joint>.M_j_des (config/robots/<name>/robot.yaml), else 0.0001.
  validation:
    size: per_joint
    element_bounds: {lower: 0.0}
B_j_des:
  type: double_array
  default_rule: robot_joints
  rule_args: {otherwise: 0.2}
  description: >-
    Desired joint damping B_j*, diagonal [Nms/rad]. Default: per joint, the robot folder's
    joints.<joint>.B_j_des (config/robots/<name>/robot.yaml), else 0.2.
  validation:
    size: per_joint
    element_bounds: {lower: 0.0}
K_j_des:
  type: double_array
  default_rule: robot_joints
  rule_args: {otherwise: 100.0}
  description: >-
    Desired joint stiffness K_j*, diagonal [Nm/rad]. Default: per joint, the robot folder's
    joints.<joint>.K_j_des (config/robots/<name>/robot.yaml), else 100.
  validation:
    size: per_joint
    element_bounds: {lower: 0.0}
weight:
  type: double_array
  default_rule: robot_joints
  rule_args: {otherwise: 1.0}
  description: >-
    Weighting W of eq. (13), diagonal, > 0: a larger weight keeps more of that joint's desired
    impedance. Default: per joint, the robot folder's joints.<joint>.weight
    (config/robots/<name>/robot.yaml), else 1.
  validation:
    size: per_joint
    element_bounds: {lower: 0.0, lower_exclusive: true}
q_d_deg:
  type: double_array
  computed_at_start: the initial joint angles
  description: >-
    Desired joint posture theta_d [deg].
  validation: {size: per_joint, allow_empty: true}
trajectory.kind:
  type: string
  default: crank
  description: >-
    The target trajectory X_d(t): crank (task polar: turns of the crank angle, eq. (19)), circle
    (task position or pose: a circle from the initial end-effector point, see circle.*, its angle
    on eq. (19)'s time law; orientation held) or hold (position or pose: the initial pose held
    until a target comes on ~/target_pose).
  read_only: true
  validation:
    choices: [crank, circle, hold]
circle.centre_offset:
  type: double_array
  default: [0.0, 0.1, 0.0]
  description: >-
    trajectory.kind circle: from the initial end-effector point to the circle's centre, world
    frame; its length is the radius [m].
  read_only: true
  validation: {size: 3}
circle.normal:
  type: double_array
  default: [1.0, 0.0, 0.0]
  description: >-
    trajectory.kind circle: the normal of the circle's plane, world frame (perpendicular to circle.centre_offset;
    positive turns go counter-clockwise about it).
  read_only: true
  validation: {size: 3}
trajectory.t_f:
  type: double
  default: 2.0
  description: >-
    Duration of one crank turn, eq. (19), or of one trajectory of circle turns [s]; used from
    the next turn on.
  validation:
    bounds: {lower: 0.05, upper: 600.0}
trajectory.turns:
  type: double
  default: 1.0
  description: >-
    Turns per trajectory (negative: clockwise); used from the next turn on.
  validation:
    bounds: {lower: -100.0, upper: 100.0}
trajectory.start_s:
  type: double
  default: 0.0
  description: >-
    Simulation time at which the first turn starts [s]; with use_sim_time false (a driver's clock),
    the time after the first state.
  read_only: true
  validation:
    bounds: {lower: 0.0, upper: 1000000.0}
target.duration_s:
  type: double
  default: 2.0
  description: >-
    ~/target_pose: shortest duration of the quintic move of X_d to a target pose (rest at its
    end, no jump at its start) [s].
  validation:
    bounds: {lower: 0.001, upper: 600.0}
target.max_linear_speed:
  type: double
  default: 0.25
  description: >-
    ~/target_pose: a move lasts long enough that the target point's speed stays below this [m/s].
  validation:
    bounds: {lower: 0.0001, upper: 100.0}
target.max_angular_speed:
  type: double
  default: 1.0
  description: >-
    ~/target_pose: a move lasts long enough that the target orientation turns slower than this
    [rad/s].
  validation:
    bounds: {lower: 0.0001, upper: 100.0}
target.reach_radius:
  type: double
  default: 0.0
  description: >-
    ~/target_pose: a target point farther than this from the first joint's origin is refused [m];
    0: the chain's length from the first joint to the end-effector.
  read_only: true
  validation:
    bounds: {lower: 0.0, upper: 100.0}
force_filter_tau_s:
  type: double
  default: 0.05
  description: >-
    Time constant of the first-order low-pass on the measured force [s] (0: unfiltered; docs/paper.md
    explains why an unfiltered force destabilises this loop).
  validation:
    bounds: {lower: 0.0, upper: 10.0}
force_filter_frame:
  type: string
  default: task
  description: >-
    Coordinates the force is low-passed in: world (then converted to task coordinates at each
    step's posture) or task (converted first, so the filter does not turn the radial force of
    a crank that turns into a tangential one).
  validation:
    choices: [world, task]
max_wrench_age_s:
  type: double
  default: 0.05
  description: >-
    Each state is answered with the newest wrench stamped at most this long before it (and at
    most wrench_tolerance_s after it): a sensor on its own clock, at any rate. With no such wrench,
    or when it was refused, the step takes zero force (the filtered force decays to zero with
    force_filter_tau_s) and counts it in force_fallback_steps [s].
  validation:
    bounds: {lower: 0.0, upper: 10.0}
wrench_tolerance_s:
  type: double
  default: 0.0005
  description: >-
    How far a wrench's stamp may lie after the state's and still be paired with it (a sensor clock
    a little ahead) [s].
  validation:
    bounds: {lower: 0.0, upper: 1.0}
tool.mass:
  type: double
  default: 0.0
  description: >-
    Mass of the tool behind the F/T sensor [kg]: its weight, turned into the sensor's frame at
    each step's posture, is taken off every reading (0: none).
  validation:
    bounds: {lower: 0.0, upper: 1000.0}
tool.com:
  type: double_array
  default: [0.0, 0.0, 0.0]
  description: >-
    The tool's centre of mass, sensor frame [m].
  validation:
    size: 3
    element_bounds: {lower: -10.0, upper: 10.0}
ft.tare_window_s:
  type: double
  default: 0.1
  description: >-
    ~/tare averages the readings (tool weight removed) over this much state time and takes the
    mean off every later reading [s].
  validation:
    bounds: {lower: 0.001, upper: 10.0}
ft.tare_max_joint_speed:
  type: double
  default: 0.01
  description: >-
    ~/tare is refused while any joint moves faster than this [rad/s].
  validation:
    bounds: {lower: 0.0, upper: 100.0}
ft.tare_max_force:
  type: double
  default: 20.0
  description: >-
    ~/tare is refused while the force (tool weight removed) is above this: the arm is in contact
    [N].
  validation:
    bounds: {lower: 0.0, upper: 10000.0}
ft.use_torque:
  type: bool
  default: false
  description: >-
    The law takes the measured torque too (task pose only): the wrench's torque, less the tool's
    and the tared offset's, carried to the end-effector point, as the moment F_ext's rotational
    part. False: the moment is taken as zero.
  read_only: true
ft.wait_for_tare:
  type: bool
  default: false
  description: >-
    The law takes no measured force until a ~/tare has succeeded (tare a real arm before its force
    loop closes: in a held contact the force feedback turns a sensor's offset into a real contact
    force, which the sensor then reads as no force).
  read_only: true
gain_blend_tau_s:
  type: double
  default: 0.05
  description: >-
    Time constant of the blend from old to new gains and mode after a parameter change [s] (0:
    immediate).
  validation:
    bounds: {lower: 0.0, upper: 10.0}
singularity_damping:
  type: double
  default: 1.0e-06
  description: >-
    Damped least squares: lambda^2 added to every task-space matrix that is inverted.
  validation:
    bounds: {lower: 0.0, upper: 1.0}
torque_limits:
  type: double_array
  computed_at_start: the URDF's effort limits
  description: >-
    Limit of each commanded torque [Nm].
  validation:
    size: per_joint
    allow_empty: true
    element_bounds: {lower: 0.0}
max_torque_step:
  type: double
  default: 20.0
  description: >-
    Largest change of a commanded torque from one control step to the next [Nm]; 0 turns the rate
    limit off.
  validation:
    bounds: {lower: 0.0, upper: 10000.0}
guard.enabled:
  type: bool
  default: true
  description: >-
    The guard watches every step and, when the loop fails, latches guard.reaction until ~/recover
    (false: no guard; a non-finite torque is then not sent).
guard.reaction:
  type: string
  default: hold
  description: >-
    What the guard commands once tripped: hold (gravity compensation and joint damping, tau =
    g(q) - guard.hold_damping_per_s M(q) dq) or zero (zero torque, for drives that brake and compensate
    gravity themselves); ramped in from the last command over guard.ramp_s, then limited as any
    command.
  validation:
    choices: [hold, zero]
guard.max_position_error_m:
  type: double
  default: 0.5
  description: >-
    The guard trips when a translation coordinate of the task error dX (r of the polar task, x,
    y, z) exceeds this [m].
  validation:
    bounds: {lower: 0.0001, upper: 100.0}
guard.max_rotation_error_deg:
  type: double
  default: 90.0
  description: >-
    The guard trips when a rotation coordinate of the task error dX (phi of the polar task, the
    pose task's rotation vector) exceeds this [deg].
  validation:
    bounds: {lower: 0.01, upper: 3600.0}
guard.saturation_window_s:
  type: double
  default: 0.05
  description: >-
    The guard trips when the law's torque has been held at a torque limit or the rate limit for
    longer than this (time at a limit counts up, time off it down) [s]; 0: never for that.
  validation:
    bounds: {lower: 0.0, upper: 10.0}
guard.ripple_window_s:
  type: double
  default: 0.02
  description: >-
    Window of the guard's torque ripple: the rms, worst joint, of the law's torque's second difference
    over this much state time [s].
  validation:
    bounds: {lower: 0.001, upper: 1.0}
guard.ripple_floor_nm:
  type: double
  default: 5.0
  description: >-
    The ripple trips the guard only once a window's rms is at least this loud [Nm].
  validation:
    bounds: {lower: 0.0, upper: 1000000.0}
guard.ripple_growth:
  type: double
  default: 2.0
  description: >-
    The guard trips when the ripple grew by this factor or more over each of the last three windows
    (and is loud: guard.ripple_floor_nm).
  validation:
    bounds: {lower: 1.01, upper: 1000000.0}
guard.hold_damping_per_s:
  type: double
  default: 20.0
  description: >-
    guard.reaction hold: the damping rate zeta of the hold, tau = g(q) - zeta M(q) dq: every joint's
    velocity decays as exp(-zeta t) [1/s].
  validation:
    bounds: {lower: 0.0, upper: 1000.0}
guard.ramp_s:
  type: double
  default: 0.01
  description: >-
    The reaction is ramped in linearly from the last command over this [s] (0: at once).
  validation:
    bounds: {lower: 0.0, upper: 10.0}
guard.recover_max_joint_speed:
  type: double
  default: 0.05
  description: >-
    ~/recover is refused while a joint moves faster than this [rad/s] (and while the cause of
    the trip is still there).
  validation:
    bounds: {lower: 0.0, upper: 100.0}
input_timeout_s:
  type: double
  default: 0.1
  description: >-
    Wall-clock time without a valid state after which the controller reports a stale state in
    /diagnostics [s].
  validation:
    bounds: {lower: 0.001, upper: 60.0}
max_state_lag_s:
  type: double
  default: 0.001
  description: >-
    A state older than the newest simulation time on /clock (with use_sim_time false: than the
    newest state) by more than this is skipped, not answered: in realtime a controller that fell
    behind catches up instead of answering old states [s].
  validation:
    bounds: {lower: 0.0, upper: 10.0}
command_interface:
  type: string
  default: joint_state
  description: >-
    How torques go out: joint_state (sensor_msgs/JointState on /effort_commands, stamped with
    the state it answers, matched by name: the simulator's contract) or forward_effort (std_msgs/Float64MultiArray
    on command_topic, one value per joint of command_joints in that order: a ros2_control effort_controllers/JointGroupEffortController).
  read_only: true
  validation:
    choices: [joint_state, forward_effort]
command_topic:
  type: string
  default: effort_controller/commands
  description: >-
    forward_effort: the topic of the effort controller's commands (/<controller name>/commands;
    a relative name moves with the node's namespace).
  read_only: true
command_joints:
  type: string_array
  computed_at_start: the URDF's controlled joints, in their order
  description: >-
    forward_effort: the joints of the effort controller, in its order (its joints parameter);
    each controlled joint exactly once.
  read_only: true
  validation: {allow_empty: true}
publish_internals:
  type: bool
  default: true
  description: >-
    Publish the computed quantities on /ric_controller/* (task state, force, torque parts, compute
    time); a topic nobody subscribes to is skipped.
