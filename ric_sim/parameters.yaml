# The ric_sim node's own parameters (the shared ones: ric_msgs_py/shared_parameters.yaml), in
# the format of ric_controller/parameters.yaml (ric_msgs_py/params.py load_schema). The rule
# crank_folder: the crank environment folder's (ric_msgs_py/robot_folders.py crank_default).
mode:
  type: string
  default: lockstep
  description: >-
    How the simulation advances: lockstep waits for the command answering each state; realtime
    steps on a wall-clock timer.
  read_only: true
  validation:
    choices: [lockstep, realtime]
rate_hz:
  type: double
  default: 1000.0
  description: >-
    Control rate: states published per simulated second [Hz]; rate_hz x substeps at least
    100 (a physics step of at most 0.01 s).
  read_only: true
  validation:
    bounds: {lower: 10.0, upper: 20000.0}
substeps:
  type: int
  default: 1
  description: >-
    Physics steps per control step.
  read_only: true
  validation:
    bounds: {lower: 1, upper: 100}
clock_rate_hz:
  type: double
  default: 100.0
  description: >-
    Rate of /clock in simulated time [Hz] (at most rate_hz). /clock serves the ROS time of nodes
    and tools; the control loop runs on the states' own stamps, so a message per step would only
    cost time.
  read_only: true
  validation:
    bounds: {lower: 20.0, upper: 20000.0}
deadline_s:
  type: double
  default: 2.0
  description: >-
    Lockstep: wall-clock time to wait for the answering command before the step applies the fallback
    [s]. A safety net against a controller that hangs, generous so that a loaded machine does
    not change the result of a deterministic run.
  validation:
    bounds: {lower: 0.0001, upper: 60.0}
watchdog_s:
  type: double
  default: 0.05
  description: >-
    Realtime: a command answering a state older than this (simulation time) is dropped and zero
    torque applied [s].
  validation:
    bounds: {lower: 0.0001, upper: 10.0}
wait_for_start:
  type: bool
  default: false
  description: >-
    Hold at t = 0, re-publishing the initial state, until ~/start is called (the orchestrator
    uses this to start a run only once every topic reaches its recorder).
  read_only: true
stop_at_s:
  type: double
  default: 0.0
  description: >-
    Simulation time at which to stop stepping and hold the final state [s]; 0: never.
  validation:
    bounds: {lower: 0.0, upper: 1000000000.0}
fallback:
  type: string
  default: zero
  description: >-
    Torque applied on a missed lockstep deadline: zero, or hold the last valid command.
  validation:
    choices: [zero, hold]
crank.inertia:
  type: double
  default_rule: crank_folder
  rule_args: {key: inertia}
  description: >-
    Crank inertia about its axis [kg m^2]. Default: the one the crank of config/environments/crank/
    is written for (its crank.urdf's crank_link izz).
  read_only: true
  validation:
    bounds: {lower: 1.0e-06, upper: 10.0}
crank.friction:
  type: double
  default: 0.0
  description: >-
    Viscous friction of the crank axis [Nms/rad].
  read_only: true
  validation:
    bounds: {lower: 0.0, upper: 1000.0}
effort_limits:
  type: double_array
  computed_at_start: the URDF's effort limits
  description: >-
    Torque limit of each controlled joint [Nm], one per controlled joint.
  read_only: true
  validation:
    allow_empty: true
    element_bounds: {lower: 0.0, lower_exclusive: true}
environment:
  type: string
  default: crank
  description: >-
    What the arm is in: crank (the paper's: the end-effector tied to a free crank), free (nothing),
    wall (a fixed box, wall.point, wall.normal) or wall_high (the same wall, twice as high).
  read_only: true
  validation:
    choices: [crank, free, wall, wall_high]
wall.point:
  type: double_array
  default: [0.6, 0.0, 0.4]
  description: >-
    environment wall: a point of the wall's surface, world frame [m].
  read_only: true
  validation: {size: 3}
wall.normal:
  type: double_array
  default: [-1.0, 0.0, 0.0]
  description: >-
    environment wall: the surface's outward normal (toward the arm), world frame; a 1 m x 1 m
    box 0.05 m thick lies behind it (wall_high's: 2 m x 1 m).
  read_only: true
  validation: {size: 3}
disturbance.link:
  type: string
  default: ''
  description: >-
    A link the simulator pushes with disturbance.force (at its origin, world frame) at every physics
    step from disturbance.start_s for disturbance.duration_s, published on ~/disturbance with
    every state. Empty: none.
  read_only: true
disturbance.force:
  type: double_array
  default: [0.0, 0.0, 0.0]
  description: >-
    The disturbance's force, world frame [N].
  read_only: true
  validation: {size: 3}
disturbance.start_s:
  type: double
  default: 0.0
  description: >-
    Simulation time the disturbance starts [s].
  read_only: true
  validation:
    bounds: {lower: 0.0, upper: 1000000000.0}
disturbance.duration_s:
  type: double
  default: 0.0
  description: >-
    How long the disturbance pushes [s].
  read_only: true
  validation:
    bounds: {lower: 0.0, upper: 1000000000.0}
drive_gravity_compensation:
  type: bool
  default: false
  description: >-
    The simulated drives add g(q) (pybullet's inverse dynamics at rest) to the commanded torque
    after the effort limits clamp it, as Franka's drives do; the effort published stays the command.
  read_only: true
command_interface:
  type: string
  default: joint_state
  description: >-
    How commands come in: joint_state (sensor_msgs/JointState on /effort_commands, stamped with
    the state it answers, matched by name) or forward_effort (std_msgs/Float64MultiArray on command_topic,
    one value per joint of command_joints in that order, as a ros2_control JointGroupEffortController
    takes them; realtime only: such a command carries no stamp to match a state).
  read_only: true
  validation:
    choices: [joint_state, forward_effort]
command_topic:
  type: string
  default: effort_controller/commands
  description: >-
    forward_effort: the topic of the commands (relative: moves with the node's namespace).
  read_only: true
command_joints:
  type: string_array
  computed_at_start: the arm joints, in the URDF's order
  description: >-
    forward_effort: the joints of a command's values, in their order; each arm joint exactly once.
  read_only: true
  validation: {allow_empty: true}
command_timeout_s:
  type: double
  default: 0.05
  description: >-
    forward_effort: wall-clock time without a valid command after which zero torque is applied
    (a forward command controller would keep the last one forever) [s].
  validation:
    bounds: {lower: 0.0001, upper: 10.0}
publish_clock:
  type: bool
  default: true
  description: >-
    Publish /clock. Off: no simulation time for the other nodes, as from a real driver (the states'
    stamps are the only time).
  read_only: true
timing_log:
  type: string
  default: ''
  description: >-
    File (.npz) written when the node stops: for each of the last 20000 answered states, when
    it was published (monotonic clock [s]) and its state-to-command latency [us], and when each
    deadline was missed. Empty: none. ric bench realtime draws its timeline from it.
  read_only: true
perturb.seed:
  type: int
  default: 0
  description: >-
    Model error the controller does not know: a seed other than 0 loads the arm with each link's
    mass, inertia and centre of mass perturbed as drawn from it (perturb.mass_rel, perturb.inertia_rel,
    perturb.com_shift_m); the controller keeps the URDF as it is. 0: none.
  read_only: true
  validation:
    bounds: {lower: 0, upper: 1000000000}
perturb.mass_rel:
  type: double
  default: 0.1
  description: >-
    With perturb.seed: each link's mass is scaled by a factor uniform in [1 - mass_rel, 1 + mass_rel].
  read_only: true
  validation:
    bounds: {lower: 0.0, upper: 0.99}
perturb.inertia_rel:
  type: double
  default: 0.1
  description: >-
    With perturb.seed: each link's rotational inertia is scaled by a factor uniform in [1 - inertia_rel,
    1 + inertia_rel].
  read_only: true
  validation:
    bounds: {lower: 0.0, upper: 0.99}
perturb.com_shift_m:
  type: double
  default: 0.0
  description: >-
    With perturb.seed: each link's centre of mass is shifted by a vector uniform in the cube of
    this half-side [m].
  read_only: true
  validation:
    bounds: {lower: 0.0, upper: 1.0}
perturb.friction_scale:
  type: double
  default: 1.0
  description: >-
    The simulated joint friction is friction times this; the controller's model keeps friction.
  read_only: true
  validation:
    bounds: {lower: 0.0, upper: 100.0}
perturb.initial_posture_std_deg:
  type: double
  default: 0.0
  description: >-
    With perturb.seed: a normal noise of this standard deviation on the initial joint angles [deg],
    along the arm's self-motion (the end-effector starts where initial_joint_angles_deg puts it,
    so the crank holds); the controller's desired posture stays initial_joint_angles_deg. 0: none.
  read_only: true
  validation:
    bounds: {lower: 0.0, upper: 30.0}
perturb.delay_steps:
  type: int
  default: 0
  description: >-
    An extra measurement delay: the state published at step k carries q, dq, effort and the wrench
    of step k - delay_steps (stamped k). 0: none.
  read_only: true
  validation:
    bounds: {lower: 0, upper: 10000}
ft.bias:
  type: double_array
  default: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  description: >-
    Constant bias added to the F/T output: force [N] then torque [Nm], in the wrench's frame (the
    sensor's offset, for ~/tare).
  read_only: true
  validation: {size: 6}
ft.noise_std:
  type: double
  default: 0.0
  description: >-
    Standard deviation of white noise on each component of the F/T output's force [N].
  read_only: true
  validation:
    bounds: {lower: 0.0, upper: 1000.0}
ft.seed:
  type: int
  default: 0
  description: >-
    Seed of the F/T noise (the reading at a stamp is drawn from (seed, stamp): reproducible).
  read_only: true
  validation:
    bounds: {lower: 0, upper: 1000000000}
