"""The ``ric_controller`` node's parameters: the table (:func:`controller_params`, the
shared ones of :func:`shared_params`), the robot model built from them
(:func:`model_from_params`), and a change at run time: a request validated as a whole
(:func:`check_request`) before the accepted values (:func:`request_values`) reach the
core, which blends the law toward them (core.ControllerCore.prepare and apply).

Plain Python: no rclpy (the node, :mod:`ric_controller.node`, registers the callbacks).
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from pathlib import Path

from rcl_interfaces.msg import SetParametersResult

import ric_msgs_py as contract
from ric_msgs_py.params import ParameterConfigError, ParamSpec, load_schema

from .core import TASK_GAINS, TASKS, TRAJECTORIES, check_params
from .force_filter import FRAMES
from .ft_sensor import GRAVITY
from .guard import REACTIONS
from .law import MODES
from .model import RobotModel
from .setup_checks import posture_refusal

ERR_INITIAL_LENGTH = "needs one angle per controlled joint: {m} ({joints}), got {n}"

# The controller's own parameters as data: name, type, default (or its rule), meaning, bounds.
SCHEMA = Path(__file__).with_name("parameters.yaml")


def _outer_inner(name: str, m: int, outer: float, inner: float) -> dict:
    """The default of a per-joint diagonal (m,): ``outer`` for the first and fourth joints
    (the paper's arm: its first and last), ``inner`` for every other."""
    return {"default": [outer, inner, inner, outer][:m] + [inner] * (m - 4)}


def _task_gains(name: str, m: int) -> dict:
    """A target end-effector gain (M_e, B_e, K_e): [] in the file, the task's default
    (core.TASK_GAINS) in use, as the node computes it at start."""
    return {"default": [], "computed": _gain_default(name)}


# default_rule of the schema -> the function that gives the default for m controlled joints
DEFAULT_RULES = {"outer_inner": _outer_inner, "task_gains": _task_gains}


@functools.cache
def schema_params(m: int = 4) -> tuple[ParamSpec, ...]:
    """The controller's own parameters for an arm of m joints, as :data:`SCHEMA` says."""
    return load_schema(SCHEMA, m, DEFAULT_RULES)


GRAVITY_COMPENSATION = ParamSpec(
    "gravity_compensation",
    True,
    "The model's bias torque h includes gravity, so the law "
    "compensates it; false: gravity left out of the model, for drives that compensate "
    "gravity themselves (as Franka's do).",
    read_only=True,
)


def shared_params():
    """The parameters the controller's model is built from (:func:`model_from_params`):
    those both nodes share and the controller's ``gravity_compensation``."""
    from ric_msgs_py.robot import SHARED_PARAMS

    return (*SHARED_PARAMS, GRAVITY_COMPENSATION)


def _gain_default(name: str) -> str:
    return "per task: " + "; ".join(
        f"{task} [{', '.join(f'{v:g}' for v in gains[name])}]" for task, gains in TASK_GAINS.items()
    )


TASK_PARAM = ParamSpec(
    "task",
    "polar",
    "Task coordinates X of the end-effector: polar (the paper's crank "
    "coordinates phi, r about crank.centre; l = 2), position (the end-effector point x, y, "
    "z in the world frame; l = 3) or pose (point and orientation x, y, z, rx, ry, rz; the "
    "orientation error is the rotation vector log(R R_d^T) in the world frame; l = 6).",
    choices=TASKS,
    read_only=True,
)


def _task_gain(name: str, what: str, rot: str, trans: str) -> ParamSpec:
    """The target end-effector gain ``name`` (M_e, B_e, K_e): diagonal, one value per
    coordinate of the task, of ``what``; in units ``rot`` for a rotation coordinate,
    ``trans`` for a translation; empty: the task's default."""
    units = (
        f"polar: phi [{rot}], r [{trans}]; position: x, y, z [{trans}]; "
        f"pose: x, y, z [{trans}], rx, ry, rz [{rot}]"
    )
    return ParamSpec(
        name,
        [],
        f"Target end-effector {what} ({units}).",
        low=0.0,
        allow_empty=True,
        computed=_gain_default(name),
    )


def _joint_diagonal(name: str, m: int, outer: float, inner: float, description: str) -> ParamSpec:
    """The per-joint diagonal ``name`` (m,) of the joint-space impedance or its weight:
    ``outer`` for the first and fourth joints (the paper's arm: its first and last) and
    ``inner`` for every other."""
    return ParamSpec(
        name,
        [outer, inner, inner, outer][:m] + [inner] * (m - 4),
        description,
        length=m,
        low=0.0,
    )


def guard_params() -> tuple[ParamSpec, ...]:
    """The guard's parameters (:mod:`ric_controller.guard`): its detectors' thresholds and
    its reaction. The defaults trip on none of the shipped scenarios in any mode and on a
    diverging loop within tens of milliseconds (docs/safety.md)."""
    return (
        ParamSpec(
            "guard.enabled",
            True,
            "The guard watches every step and, when the loop fails, latches "
            "guard.reaction until ~/recover (false: no guard; a non-finite torque is then "
            "not sent).",
        ),
        ParamSpec(
            "guard.reaction",
            "hold",
            "What the guard commands once tripped: hold (gravity compensation and "
            "joint damping, tau = g(q) - guard.hold_damping_per_s M(q) dq) or zero "
            "(zero torque, for drives that brake and compensate gravity themselves); "
            "ramped in from the last command over guard.ramp_s, then limited as any "
            "command.",
            choices=REACTIONS,
        ),
        ParamSpec(
            "guard.max_position_error_m",
            0.5,
            "The guard trips when a translation coordinate of the task error "
            "dX (r of the polar task, x, y, z) exceeds this [m].",
            1e-4,
            100.0,
        ),
        ParamSpec(
            "guard.max_rotation_error_deg",
            90.0,
            "The guard trips when a rotation coordinate of the task error dX (phi "
            "of the polar task, the pose task's rotation vector) exceeds this [deg].",
            0.01,
            3600.0,
        ),
        ParamSpec(
            "guard.saturation_window_s",
            0.05,
            "The guard trips when the law's torque has been held at a torque "
            "limit or the rate limit for longer than this (time at a limit counts "
            "up, time off it down) [s]; 0: never for that.",
            0.0,
            10.0,
        ),
        ParamSpec(
            "guard.ripple_window_s",
            0.02,
            "Window of the guard's torque ripple: the rms, worst joint, of the "
            "law's torque's second difference over this much state time [s].",
            1e-3,
            1.0,
        ),
        ParamSpec(
            "guard.ripple_floor_nm",
            5.0,
            "The ripple trips the guard only once a window's rms is at least this loud [Nm].",
            0.0,
            1e6,
        ),
        ParamSpec(
            "guard.ripple_growth",
            2.0,
            "The guard trips when the ripple grew by this factor or more over "
            "each of the last three windows (and is loud: guard.ripple_floor_nm).",
            1.01,
            1e6,
        ),
        ParamSpec(
            "guard.hold_damping_per_s",
            20.0,
            "guard.reaction hold: the damping rate zeta of the hold, tau = g(q) - "
            "zeta M(q) dq: every joint's velocity decays as exp(-zeta t) [1/s].",
            0.0,
            1e3,
        ),
        ParamSpec(
            "guard.ramp_s",
            0.01,
            "The reaction is ramped in linearly from the last command over this [s] (0: at once).",
            0.0,
            10.0,
        ),
        ParamSpec(
            "guard.recover_max_joint_speed",
            0.05,
            "~/recover is refused while a joint moves faster than this [rad/s] "
            "(and while the cause of the trip is still there).",
            0.0,
            100.0,
        ),
    )


def controller_params(m: int = 4) -> tuple[ParamSpec, ...]:
    """The controller's own parameters for an arm of m joints (M_e, B_e, K_e: one value per
    coordinate of the task, checked by core.check_params)."""
    return (
        TASK_PARAM,
        GRAVITY_COMPENSATION,
        ParamSpec(
            "mode",
            "ric",
            "Control law: conventional (eq. 3-5), ric (eq. 6-7 with the "
            "projector of eq. 16) or consistent (eq. 6-7 with the dynamically "
            "consistent projector).",
            choices=MODES,
        ),
        _task_gain("M_e", "inertia, diagonal, one value per task coordinate", "kg m^2", "kg"),
        _task_gain("B_e", "damping, diagonal", "Nms/rad", "Ns/m"),
        _task_gain("K_e", "stiffness, diagonal", "Nm/rad", "N/m"),
        _joint_diagonal(
            "M_j_des", m, 0.001, 0.0001, "Desired joint inertia M_j*, diagonal [kg m^2]."
        ),
        _joint_diagonal("B_j_des", m, 2.0, 0.2, "Desired joint damping B_j*, diagonal [Nms/rad]."),
        _joint_diagonal(
            "K_j_des", m, 1000.0, 100.0, "Desired joint stiffness K_j*, diagonal [Nm/rad]."
        ),
        _joint_diagonal(
            "weight",
            m,
            50.0,
            1.0,
            "Weighting W of eq. (13), diagonal, > 0: a larger weight keeps more of that "
            "joint's desired impedance.",
        ),
        ParamSpec(
            "q_d_deg",
            [],
            "Desired joint posture theta_d [deg].",
            length=m,
            allow_empty=True,
            computed="the initial joint angles",
        ),
        ParamSpec(
            "trajectory.kind",
            "crank",
            "The target trajectory X_d(t): crank (task "
            "polar: turns of the crank angle, eq. (19)), circle (task position or "
            "pose: a circle from the initial end-effector point, see circle.*, its "
            "angle on eq. (19)'s time law; orientation held) or hold (position or "
            "pose: the initial pose held until a target comes on ~/target_pose).",
            choices=TRAJECTORIES,
            read_only=True,
        ),
        ParamSpec(
            "circle.centre_offset",
            [0.0, 0.1, 0.0],
            "trajectory.kind circle: from "
            "the initial end-effector point to the circle's centre, world frame; its "
            "length is the radius [m].",
            length=3,
            read_only=True,
        ),
        ParamSpec(
            "circle.normal",
            [1.0, 0.0, 0.0],
            "trajectory.kind circle: the normal "
            "of the circle's plane, world frame (perpendicular to circle.centre_offset;"
            " positive turns go counter-clockwise about it).",
            length=3,
            read_only=True,
        ),
        ParamSpec(
            "trajectory.t_f",
            2.0,
            "Duration of one crank turn, eq. (19), or of one "
            "trajectory of circle turns [s]; used from the next turn on.",
            0.05,
            600.0,
        ),
        ParamSpec(
            "trajectory.turns",
            1.0,
            "Turns per trajectory (negative: clockwise); used from the next turn on.",
            -100.0,
            100.0,
        ),
        ParamSpec(
            "trajectory.start_s",
            0.0,
            "Simulation time at which the first turn "
            "starts [s]; with use_sim_time false (a driver's clock), the time after "
            "the first state.",
            0.0,
            1e6,
            read_only=True,
        ),
        ParamSpec(
            "target.duration_s",
            2.0,
            "~/target_pose: shortest duration of the "
            "quintic move of X_d to a target pose (rest at its end, no jump at its "
            "start) [s].",
            1e-3,
            600.0,
        ),
        ParamSpec(
            "target.max_linear_speed",
            0.25,
            "~/target_pose: a move lasts long enough "
            "that the target point's speed stays below this [m/s].",
            1e-4,
            100.0,
        ),
        ParamSpec(
            "target.max_angular_speed",
            1.0,
            "~/target_pose: a move lasts long enough "
            "that the target orientation turns slower than this [rad/s].",
            1e-4,
            100.0,
        ),
        ParamSpec(
            "target.reach_radius",
            0.0,
            "~/target_pose: a target point farther than "
            "this from the first joint's origin is refused [m]; 0: the chain's length "
            "from the first joint to the end-effector.",
            0.0,
            100.0,
            read_only=True,
        ),
        ParamSpec(
            "force_filter_tau_s",
            0.05,
            "Time constant of the first-order low-pass on "
            "the measured force [s] (0: unfiltered; docs/paper.md explains why an "
            "unfiltered force destabilises this loop).",
            0.0,
            10.0,
        ),
        ParamSpec(
            "force_filter_frame",
            "task",
            "Coordinates the force is low-passed in: "
            "world (then converted to task coordinates at each step's posture) or "
            "task (converted first, so the filter does not turn the radial force of "
            "a crank that turns into a tangential one).",
            choices=FRAMES,
        ),
        ParamSpec(
            "max_wrench_age_s",
            0.05,
            "Each state is answered with the newest wrench "
            "stamped at most this long before it (and at most wrench_tolerance_s "
            "after it): a sensor on its own clock, at any rate. With no such wrench, "
            "or when it was refused, the step takes zero force (the filtered force "
            "decays to zero with force_filter_tau_s) and counts it in "
            "force_fallback_steps [s].",
            0.0,
            10.0,
        ),
        ParamSpec(
            "wrench_tolerance_s",
            0.0005,
            "How far a wrench's stamp may lie after the "
            "state's and still be paired with it (a sensor clock a little ahead) "
            "[s].",
            0.0,
            1.0,
        ),
        ParamSpec(
            "tool.mass",
            0.0,
            "Mass of the tool behind the F/T sensor [kg]: its "
            "weight, turned into the sensor's frame at each step's posture, is taken "
            "off every reading (0: none).",
            0.0,
            1000.0,
        ),
        ParamSpec(
            "tool.com",
            [0.0, 0.0, 0.0],
            "The tool's centre of mass, sensor frame [m].",
            -10.0,
            10.0,
            length=3,
        ),
        ParamSpec(
            "ft.tare_window_s",
            0.1,
            "~/tare averages the readings (tool weight "
            "removed) over this much state time and takes the mean off every later "
            "reading [s].",
            1e-3,
            10.0,
        ),
        ParamSpec(
            "ft.tare_max_joint_speed",
            0.01,
            "~/tare is refused while any joint moves faster than this [rad/s].",
            0.0,
            100.0,
        ),
        ParamSpec(
            "ft.tare_max_force",
            20.0,
            "~/tare is refused while the force (tool "
            "weight removed) is above this: the arm is in contact [N].",
            0.0,
            1e4,
        ),
        ParamSpec(
            "ft.use_torque",
            False,
            "The law takes the measured torque too (task pose only): the wrench's torque, "
            "less the tool's and the tared offset's, carried to the end-effector point, as "
            "the moment F_ext's rotational part. False: the moment is taken as zero.",
            read_only=True,
        ),
        ParamSpec(
            "ft.wait_for_tare",
            False,
            "The law takes no measured force until a "
            "~/tare has succeeded (tare a real arm before its force loop closes: in a "
            "held contact the force feedback turns a sensor's offset into a real "
            "contact force, which the sensor then reads as no force).",
            read_only=True,
        ),
        ParamSpec(
            "gain_blend_tau_s",
            0.05,
            "Time constant of the blend from old to new gains "
            "and mode after a parameter change [s] (0: immediate).",
            0.0,
            10.0,
        ),
        ParamSpec(
            "singularity_damping",
            1e-6,
            "Damped least squares: lambda^2 added to every task-space matrix that is inverted.",
            0.0,
            1.0,
        ),
        ParamSpec(
            "torque_limits",
            [],
            "Limit of each commanded torque [Nm].",
            length=m,
            allow_empty=True,
            low=0.0,
            computed="the URDF's effort limits",
        ),
        ParamSpec(
            "max_torque_step",
            20.0,
            "Largest change of a commanded torque from one "
            "control step to the next [Nm]; 0 turns the rate limit off.",
            0.0,
            1e4,
        ),
        *guard_params(),
        ParamSpec(
            "input_timeout_s",
            0.1,
            "Wall-clock time without a valid state after which "
            "the controller reports a stale state in /diagnostics [s].",
            1e-3,
            60.0,
        ),
        ParamSpec(
            "max_state_lag_s",
            0.001,
            "A state older than the newest simulation time "
            "on /clock (with use_sim_time false: than the newest state) by more than "
            "this is skipped, not answered: in realtime a controller that fell behind "
            "catches up instead of answering old states [s].",
            0.0,
            10.0,
        ),
        ParamSpec(
            "command_interface",
            "joint_state",
            "How torques go out: joint_state "
            "(sensor_msgs/JointState on /effort_commands, stamped with the state it "
            "answers, matched by name: the simulator's contract) or forward_effort "
            "(std_msgs/Float64MultiArray on command_topic, one value per joint of "
            "command_joints in that order: a ros2_control "
            "effort_controllers/JointGroupEffortController).",
            choices=contract.COMMAND_INTERFACES,
            read_only=True,
        ),
        ParamSpec(
            "command_topic",
            contract.FORWARD_COMMANDS,
            "forward_effort: the topic "
            "of the effort controller's commands (/<controller name>/commands; a "
            "relative name moves with the node's namespace).",
            read_only=True,
        ),
        ParamSpec(
            "command_joints",
            [],
            "forward_effort: the joints of the effort "
            "controller, in its order (its joints parameter); each controlled joint "
            "exactly once.",
            allow_empty=True,
            read_only=True,
            strings=True,
            computed="the URDF's controlled joints, in their order",
        ),
        ParamSpec(
            "publish_internals",
            True,
            "Publish the computed quantities on "
            "/ric_controller/* (task state, force, torque parts, compute time); a "
            "topic nobody subscribes to is skipped.",
        ),
    )


def model_from_params(p: dict) -> RobotModel:
    """The controller's robot model from the parameters ``p`` (:func:`shared_params`): the
    URDF as ``robot_text`` gives it, ``ee_link`` its end-effector frame, reduced to the
    ``controlled_joints``, gravity left out with ``gravity_compensation`` false (default
    true). ``initial_joint_angles_deg`` is checked against its joints: one angle each,
    within its limits.
    Raises :class:`ParameterConfigError` naming the parameter at fault."""
    from ric_msgs_py import robot

    try:
        text = robot.robot_text(p)
        joints = robot.controlled_joints(text, p["controlled_joints"])
        held = robot.held_positions(text, joints)
    except (ValueError, OSError, ET.ParseError) as exc:
        name = (
            "controlled_joints"
            if "controlled_joints" in str(exc) or "mimics" in str(exc)
            else "urdf_path"
        )
        name = "probe.parent_link" if "probe.parent_link" in str(exc) else name
        raise ParameterConfigError(name, str(exc)) from None
    gravity = GRAVITY if p.get("gravity_compensation", True) else (0.0, 0.0, 0.0)
    try:
        model = RobotModel(
            text,
            p["ee_link"],
            friction=p["friction"],
            gravity=gravity,
            controlled_joints=joints,
            locked_positions=held,
        )
    except (ValueError, RuntimeError) as exc:
        name = (
            "ee_link"
            if "no frame named" in str(exc)
            else ("controlled_joints" if "controlled joints" in str(exc) else "urdf_path")
        )
        raise ParameterConfigError(name, str(exc)) from None
    n = len(p["initial_joint_angles_deg"])
    if n != model.m:
        raise ParameterConfigError(
            "initial_joint_angles_deg",
            ERR_INITIAL_LENGTH.format(n=n, m=model.m, joints=list(model.joint_names)),
        )
    why = posture_refusal(model, p["initial_joint_angles_deg"])
    if why is not None:
        raise ParameterConfigError("initial_joint_angles_deg", why)
    return model


def format_errors(errors: list[tuple[str, str]]) -> str:
    """One reason of every (parameter, reason) of ``errors``: the gains' own reason as it
    is, the others after their parameter's name."""
    return "; ".join(r if n == "gains" else f"{n}: {r}" for n, r in errors)


def check_request(
    specs: dict[str, ParamSpec], params: dict, use_sim_time: bool, request
) -> SetParametersResult:
    """Validate a parameter request (rclpy Parameters) as a whole against the values in
    use ``params`` and the node's own ``specs`` (core.check_params); no side effects.
    ``use_sim_time``: the node's time source now, which a request may not change."""
    candidate = dict(params)
    for prm in request:
        if prm.name == "use_sim_time":
            if prm.value != use_sim_time:
                # The law's time and the lag check run on /clock: on the wall clock
                # every state would look old and be skipped, and the arm left to the
                # simulator's watchdog.
                return SetParametersResult(
                    successful=False,
                    reason="use_sim_time: the time source cannot "
                    "change while the controller runs (its states are stamped in "
                    "simulation time); set it at start-up",
                )
            continue
        if prm.name not in specs:
            if prm.name in candidate:  # shared, read-only by descriptor
                return SetParametersResult(successful=False, reason=f"{prm.name}: read-only")
            continue
        value = prm.value
        if specs[prm.name].kind == "float[]" and value is not None:
            value = list(value)
        candidate[prm.name] = [] if value is None else value
    errors = check_params(specs, candidate)
    if errors:
        return SetParametersResult(successful=False, reason=format_errors(errors))
    return SetParametersResult(successful=True)


def request_values(specs: dict[str, ParamSpec], params: dict, request) -> tuple[dict, set[str]]:
    """An accepted request's outcome: every parameter value (``params`` with the request's
    values of the node's own ``specs``) and the names it changed, for
    core.ControllerCore.prepare."""
    changed, new_params = set(), dict(params)
    for prm in request:
        if prm.name in specs:
            value = prm.value
            if specs[prm.name].kind == "float[]":
                value = [] if value is None else list(value)
            new_params[prm.name] = value
            changed.add(prm.name)
    return new_params, changed
