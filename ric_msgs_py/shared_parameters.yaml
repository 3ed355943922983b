# The parameters both nodes declare with the same values (a params file's /** section, or both
# nodes' sections): the arm and its place in the world. Format: ric_controller/parameters.yaml
# (ric_msgs_py/params.py load_schema). The rules (ric_msgs_py/robot.py shared_specs):
# robot_folder, the default the arm's robot folder gives (ric_msgs_py/robot_folders.py
# folder_default: the folder urdf_path names); crank_folder, the crank environment's.
urdf_path:
  type: string
  default: ''
  description: >-
    Arm description: a robot of the package's config/robots/ by name (iiwa, panda, planar4, ...:
    the URDF its robot.yaml names). Empty: the robot planar4, the paper's arm; package://<pkg>/<path>:
    in the description package <pkg>, found through AMENT_PREFIX_PATH (<prefix>/share/<pkg>),
    ROS_PACKAGE_PATH or Python's cmeel prefix (its meshes so too); pybullet_data/<path>: a robot
    of the pybullet_data package (pybullet_data/kuka_iiwa/model.urdf, pybullet_data/franka_panda/panda.urdf);
    a relative path: from the working directory, else from the package root.
  read_only: true
ee_link:
  type: string
  default_rule: robot_folder
  rule_args: {key: tip}
  description: >-
    The end-effector: the URDF link (or ric_probe, the probe) whose origin the task controls.
    Default: the robot folder's frames.tip (config/robots/<name>/robot.yaml); a URDF of no
    robot folder must be given one.
  read_only: true
controlled_joints:
  type: string_array
  computed_at_start: the robot folder's controlled_joints (config/robots/<name>/robot.yaml), else
    every revolute or continuous joint of the URDF that mimics none, in its order
  description: >-
    The joints the controller drives, in this order; every other movable joint (a gripper's fingers,
    another arm) is held: at 0 clipped into its limits (a mimic joint where its master puts it),
    locked there in the controller's model and held there by the simulator's stiff position motors
    (metrics: held_joint_excursion_deg).
  read_only: true
  validation: {allow_empty: true}
initial_joint_angles_deg:
  type: double_array
  default_rule: robot_folder
  rule_args: {key: posture_deg}
  description: >-
    Initial angles of the controlled joints [deg], relative as in the URDF; one per controlled
    joint. Default: the robot folder's posture_deg, by joint name (config/robots/<name>/robot.yaml);
    a URDF of no robot folder must be given them.
  read_only: true
friction:
  type: double
  default_rule: robot_folder
  rule_args: {key: friction}
  description: >-
    Viscous friction of every controlled joint [Nms/rad]. Default: the robot folder's
    joints.<joint>.friction (config/robots/<name>/robot.yaml), one value for every controlled
    joint; a URDF of no robot folder must be given one.
  read_only: true
  validation:
    bounds: {lower: 0.0, upper: 1000.0}
probe.parent_link:
  type: string
  default: ''
  description: >-
    A spherical probe (a tool tip, link ric_probe) is fixed behind this link; its fixed joint
    carries the simulator's F/T sensor. Empty: no probe.
  read_only: true
probe.offset:
  type: double_array
  default: [0.0, 0.0, 0.05]
  description: >-
    The probe's centre in its parent link's frame [m].
  read_only: true
  validation: {size: 3}
probe.radius:
  type: double
  default: 0.02
  description: >-
    The probe's radius [m].
  read_only: true
  validation:
    bounds: {lower: 0.001, upper: 0.5}
probe.mass:
  type: double
  default: 0.1
  description: >-
    The probe's mass [kg] (both nodes' models carry it).
  read_only: true
  validation:
    bounds: {lower: 0.001, upper: 100.0}
crank.radius:
  type: double
  default_rule: crank_folder
  rule_args: {key: radius}
  description: >-
    Crank radius [m]. Default: the one the crank of config/environments/crank/ is written for
    (its crank.urdf's handle offset).
  read_only: true
  validation:
    bounds: {lower: 0.001, upper: 2.0}
crank.centre:
  type: double_array
  computed_at_start: the initial end-effector position + (radius, 0), so the end-effector starts at crank
    angle pi
  description: >-
    Crank centre (x, y) in the world frame [m].
  read_only: true
  validation: {size: 2, allow_empty: true}
rt_priority:
  type: int
  default: 0
  description: >-
    SCHED_FIFO priority (1-98) of the node's control path and its DDS threads, as real-time control
    loops run; 0: the normal scheduler. Needs CAP_SYS_NICE; if the kernel refuses, the node says
    so and runs on.
  read_only: true
  validation:
    bounds: {lower: 0, upper: 98}
cpu:
  type: int
  default: -1
  description: >-
    CPU the node's process runs on (its control path and DDS threads); -1: any, as the kernel
    chooses. Give each node a CPU of its own (ric bench does: ric_controller on the first it may
    use, ric_sim on the second): a node kept on one CPU keeps its caches warm and is never woken
    where the other is working. If the kernel refuses, the node says so and runs on any CPU.
  read_only: true
  validation:
    bounds: {lower: -1, upper: 4095}
