"""The ``ric_controller`` node's parameters: the table (:func:`controller_params`, the
shared ones of :func:`shared_params`), the robot model built from them
(:func:`model_from_params`), and a change at run time: a request validated as a whole
(:func:`check_request`) before the accepted values (:func:`request_values`) reach the
core, which blends the law toward them (core.ControllerCore.prepare and apply).

Plain Python: no rclpy (the node, :mod:`ric_controller.node`, registers the callbacks).
"""

from __future__ import annotations

import dataclasses
import functools
import xml.etree.ElementTree as ET
from pathlib import Path

from rcl_interfaces.msg import SetParametersResult

import ric_msgs_py as contract
from ric_msgs_py.params import ParameterConfigError, ParamSpec, check_choices, load_schema

from .core import TASK_GAINS, TASKS, TRAJECTORIES, check_params
from .force_filter import FRAMES
from .ft_sensor import GRAVITY
from .guard import REACTIONS
from .law import MODES
from .model import RobotModel
from .setup_checks import posture_refusal

ERR_INITIAL_LENGTH = "needs one angle per controlled joint: {m} ({joints}), got {n}"


def _gain_default(name: str) -> str:
    return "per task: " + "; ".join(
        f"{task} [{', '.join(f'{v:g}' for v in gains[name])}]" for task, gains in TASK_GAINS.items()
    )


# The controller's own parameters as data: name, type, default (or its rule), meaning, bounds.
SCHEMA = Path(__file__).with_name("parameters.yaml")


def _robot_joints(
    name: str,
    m: int,
    otherwise: float,
    robot: str | None = None,
    joints: tuple[str, ...] = (),
) -> dict:
    """The default of a per-joint diagonal (m,) (M_j_des, B_j_des, K_j_des, weight): for
    each controlled joint the per-joint default of its robot folder (``robot.yaml``'s
    ``joints.<joint>.<name>``, :mod:`ric_msgs_py.robot_folders`), ``otherwise`` for a
    joint it gives none (or an arm of no robot folder: ``robot`` "").

    ``robot`` None (no arm named: the tables, ``--help``): the default robot's (an empty
    ``urdf_path``), its joints those of its posture, where it has m of them; else
    ``otherwise`` for every joint. The paper's outer/inner joints come from planar4's
    robot.yaml, not from here."""
    from ric_msgs_py import robot_folders

    if robot == "":  # a URDF of no robot folder
        return {"default": [float(otherwise)] * m}
    folder = robot_folders.load_robot(robot_folders.DEFAULT_ROBOT if robot is None else robot)
    if robot is None:
        named = tuple(folder.posture_deg)
        joints = named if len(named) == m else ()
    if not joints:
        return {"default": [float(otherwise)] * m}
    given = folder.joints
    default = [float(given.get(j, {}).get(name, otherwise)) for j in joints]
    named = sum(name in given.get(j, {}) for j in joints)
    if not named:
        return {"default": default}
    source = f"robot {folder.name}'s joints.<joint>.{name}"
    if named < len(joints):
        source += f", else {otherwise:g}"
    return {"default": default, "source": source}


def _task_gains(name: str, m: int) -> dict:
    """A target end-effector gain (M_e, B_e, K_e): [] in the file, the task's default
    (core.TASK_GAINS) in use, as the node computes it at start."""
    return {"default": [], "computed": _gain_default(name)}


def _rules(robot: str | None, joints: tuple[str, ...]) -> dict:
    """default_rule of the schema -> the function that gives the default for m controlled
    joints (``joints`` of the robot folder ``robot``: :func:`_robot_joints`)."""
    return {
        "robot_joints": functools.partial(_robot_joints, robot=robot, joints=joints),
        "task_gains": _task_gains,
    }


# The rules the schema names (for the arm of no robot given).
DEFAULT_RULES = _rules(None, ())


# The choices the schema lists are the code's: parameter -> the values the code knows.
CHOICES = {
    "task": TASKS,
    "mode": MODES,
    "trajectory.kind": TRAJECTORIES,
    "force_filter_frame": FRAMES,
    "guard.reaction": REACTIONS,
    "command_interface": contract.COMMAND_INTERFACES,
}


@functools.cache
def schema_params(
    m: int = 4, robot: str | None = None, joints: tuple[str, ...] = ()
) -> tuple[ParamSpec, ...]:
    """The controller's own parameters for an arm of m joints, as :data:`SCHEMA` says
    (SchemaError where its choices are not the code's :data:`CHOICES`); the per-joint
    defaults of the robot folder ``robot`` for its controlled ``joints``
    (:func:`_robot_joints`; None: the default robot's)."""
    specs = load_schema(SCHEMA, m, _rules(robot, tuple(joints)))
    check_choices(specs, CHOICES, SCHEMA)
    return specs


# The model's gravity switch: the controller's own, but one of the parameters its model is
# built from (:func:`shared_params`).
GRAVITY_COMPENSATION = next(s for s in schema_params(4) if s.name == "gravity_compensation")


def shared_params():
    """The parameters the controller's model is built from (:func:`model_from_params`):
    those both nodes share and the controller's ``gravity_compensation``; the shared
    ones' defaults the default robot's (:func:`shared_values` gives an arm's)."""
    from ric_msgs_py.robot import SHARED_PARAMS

    return (*SHARED_PARAMS, GRAVITY_COMPENSATION)


def shared_values(declare_specs) -> dict:
    """{name: value} of :func:`shared_params` as the controller declares them
    (``declare_specs(specs)`` -> {name: value}): the shared ones with the defaults of the
    arm's robot folder (:func:`ric_msgs_py.robot.shared_values`), then
    ``gravity_compensation``. Raises ParameterConfigError naming a parameter at fault."""
    from ric_msgs_py import robot

    values = robot.shared_values(declare_specs)
    values.update(declare_specs([GRAVITY_COMPENSATION]))
    return values


def guard_params() -> tuple[ParamSpec, ...]:
    """The guard's parameters (:mod:`ric_controller.guard`): its detectors' thresholds and
    its reaction. The defaults trip on none of the shipped scenarios in any mode and on a
    diverging loop within tens of milliseconds (docs/safety.md)."""
    return tuple(s for s in controller_params() if s.name.startswith("guard."))


def controller_params(
    m: int = 4, robot: str | None = None, joints: tuple[str, ...] = ()
) -> tuple[ParamSpec, ...]:
    """The controller's own parameters for an arm of m joints (M_e, B_e, K_e: one value per
    coordinate of the task, checked by core.check_params), as :data:`SCHEMA` says; the
    per-joint diagonals' defaults those the robot folder ``robot`` gives its controlled
    ``joints`` (:func:`arm_params` for a model; None: the default robot's). Each call has
    lists of its own (a caller may change a default it took), the other specs are the
    same objects every time."""
    return tuple(
        dataclasses.replace(s, default=list(s.default)) if isinstance(s.default, list) else s
        for s in schema_params(m, robot, tuple(joints))
    )


def robot_of(urdf_path: str) -> str:
    """The robot folder a ``urdf_path`` names: the default robot for '', the folder's name
    for a robot's name or for its URDF's file, "" for a URDF of no folder (the one rule
    of both nodes, :func:`ric_msgs_py.robot_folders.folder_of`)."""
    from ric_msgs_py import robot_folders

    return robot_folders.robot_of(urdf_path)


def arm_params(shared: dict, model: RobotModel) -> tuple[ParamSpec, ...]:
    """The controller's own parameters for the arm the shared parameters ``shared`` name
    and ``model`` is built from: its joint count, its robot folder's per-joint defaults
    for its controlled joints."""
    return controller_params(model.m, robot_of(shared["urdf_path"]), tuple(model.joint_names))


def task_gains_of(ctl: dict) -> dict[str, list[float]]:
    """M_e, B_e, K_e (each (l,), one value per task coordinate) as the controller takes
    them from ``ctl``, a params file's (or a run's) values of its parameters: the value
    given, or where unset or [] the task's default (the schema's rule ``task_gains``,
    core.TASK_GAINS), for the task ``ctl`` names (unset: the schema's default task).
    Why: a params file may say ``K_e: []`` (the default), which no array broadcasts."""
    task = ctl.get("task") or next(s.default for s in schema_params() if s.name == "task")
    return {n: [float(v) for v in ctl.get(n) or TASK_GAINS[task][n]] for n in ("M_e", "B_e", "K_e")}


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
