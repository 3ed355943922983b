"""The ``ric_sim`` node's parameters: the table (:data:`SIM_PARAMS`, the shared ones
first), the world built from them (:func:`world_from_params`) and its commands' joint
order (:func:`command_order`), what the node logs of them at start-up
(:func:`describe_world`, :func:`friction_warning`), and the check of a change at run
time (:func:`check_request`).

Plain Python: no rclpy (the node, :mod:`ric_sim.node`, registers the callback).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from rcl_interfaces.msg import SetParametersResult

import ric_msgs_py as contract
from ric_msgs_py import robot, robot_folders
from ric_msgs_py.params import ParameterConfigError, check_choices, load_schema

from .world import (
    ENVIRONMENTS,
    HOLD_FORCE,
    HOLD_POSITION_GAIN,
    HOLD_VELOCITY_GAIN,
    ArmWorld,
    WorldConfig,
)

SHARED_PARAMS = robot.SHARED_PARAMS

# The simulator's own parameters as data (name, type, default, meaning, bounds).
SCHEMA = Path(__file__).with_name("parameters.yaml")
SIM_OWN_PARAMS = load_schema(
    SCHEMA, rules={"crank_folder": lambda name, m, key: robot_folders.crank_default(key)}
)
check_choices(
    SIM_OWN_PARAMS,
    {
        "mode": ("lockstep", "realtime"),
        "fallback": ("zero", "hold"),
        "environment": ENVIRONMENTS,
        "command_interface": contract.COMMAND_INTERFACES,
    },
    SCHEMA,
)
SIM_PARAMS = SHARED_PARAMS + SIM_OWN_PARAMS


def sim_values(declare_specs) -> dict:
    """{name: value} of :data:`SIM_PARAMS` as the simulator declares them
    (``declare_specs(specs)`` -> {name: value}): the shared ones with the defaults of the
    arm's robot folder (:func:`ric_msgs_py.robot.shared_values`: the same rule as the
    controller's), then its own. Raises ParameterConfigError naming a parameter at fault."""
    values = robot.shared_values(declare_specs)
    values.update(declare_specs(SIM_OWN_PARAMS))
    return values


# WorldConfig field -> the ROS parameter a user sets for it.
WORLD_TO_PARAM = {
    "urdf_path": "urdf_path",
    "q0": "initial_joint_angles_deg",
    "friction": "friction",
    "time_step": "rate_hz",
    "crank_radius": "crank.radius",
    "crank_inertia": "crank.inertia",
    "crank_friction": "crank.friction",
    "crank_centre": "crank.centre",
    "effort_limits": "effort_limits",
    "ee_link": "ee_link",
    "perturb_seed": "perturb.seed",
    "perturb_mass_rel": "perturb.mass_rel",
    "perturb_inertia_rel": "perturb.inertia_rel",
    "perturb_com_shift_m": "perturb.com_shift_m",
    "friction_scale": "perturb.friction_scale",
    "initial_posture_std": "perturb.initial_posture_std_deg",
    "controlled_joints": "controlled_joints",
    "environment": "environment",
    "wall_point": "wall.point",
    "wall_normal": "wall.normal",
    "ft_joint": "probe.parent_link",
    "disturbance_link": "disturbance.link",
    "disturbance_force": "disturbance.force",
    "disturbance_start": "disturbance.start_s",
    "disturbance_duration": "disturbance.duration_s",
}


def _robot(p: dict) -> tuple[str, str, tuple, dict]:
    """(resolved URDF path, the URDF text both nodes load, the controlled joints, where
    the others are held) of the shared parameters ``p``; ParameterConfigError naming the
    parameter at fault."""
    try:
        path = robot.resolve_urdf_path(p["urdf_path"])
    except ValueError as exc:
        raise ParameterConfigError("urdf_path", str(exc)) from None
    try:
        text = robot.robot_text(p)
    except ValueError as exc:
        name = "probe.parent_link" if "probe.parent_link" in str(exc) else "urdf_path"
        raise ParameterConfigError(name, str(exc)) from None
    try:
        joints = robot.controlled_joints(text, p["controlled_joints"])
        held = robot.held_positions(text, joints)
    except ValueError as exc:
        raise ParameterConfigError("controlled_joints", str(exc)) from None
    return path, text, joints, held


def world_from_params(p: dict) -> ArmWorld:
    """The world of the simulator's parameters ``p``; a bad value raises
    :class:`ParameterConfigError` naming the parameter."""
    path, text, joints, held = _robot(p)
    try:
        return ArmWorld(
            WorldConfig(
                urdf_path=path,
                urdf_text=text,
                controlled_joints=joints,
                ee_link=p["ee_link"],
                time_step=1.0 / (p["rate_hz"] * p["substeps"]),
                friction=p["friction"],
                q0=tuple(np.deg2rad(p["initial_joint_angles_deg"])),
                crank_radius=p["crank.radius"],
                crank_inertia=p["crank.inertia"],
                crank_friction=p["crank.friction"],
                crank_centre=tuple(p["crank.centre"]) or None,
                effort_limits=tuple(p["effort_limits"]) or None,
                perturb_seed=p["perturb.seed"],
                perturb_mass_rel=p["perturb.mass_rel"],
                perturb_inertia_rel=p["perturb.inertia_rel"],
                perturb_com_shift_m=p["perturb.com_shift_m"],
                friction_scale=p["perturb.friction_scale"],
                initial_posture_std=math.radians(p["perturb.initial_posture_std_deg"]),
                environment=p["environment"],
                wall_point=tuple(p["wall.point"]),
                wall_normal=tuple(p["wall.normal"]),
                ft_joint=robot.PROBE_JOINT if p["probe.parent_link"] else "",
                disturbance_link=p["disturbance.link"],
                disturbance_force=tuple(p["disturbance.force"]),
                disturbance_start=p["disturbance.start_s"],
                disturbance_duration=p["disturbance.duration_s"],
                drive_gravity_compensation=p["drive_gravity_compensation"],
                held_positions=tuple(held.items()),
            )
        )
    except ValueError as exc:
        field, _, reason = str(exc).replace("world parameter ", "", 1).partition(": ")
        raise ParameterConfigError(WORLD_TO_PARAM.get(field, field), reason) from None


def command_order(p: dict, joints) -> np.ndarray:
    """The commands' joint order (:func:`ric_msgs_py.contract.command_order` of
    ``command_joints`` against the arm's ``joints``); forward_effort only in realtime.
    Raises :class:`ParameterConfigError` naming the parameter at fault."""
    if p["command_interface"] == "forward_effort" and p["mode"] != "realtime":
        raise ParameterConfigError(
            "command_interface",
            "forward_effort needs mode "
            "realtime: its commands carry no stamp, so none can "
            "be matched to a lockstep state",
        )
    try:
        return contract.command_order(p["command_joints"], joints)
    except ValueError as exc:
        raise ParameterConfigError("command_joints", str(exc)) from None


def describe_world(world: ArmWorld, p: dict) -> str:
    """The start-up line of the world built from ``p``: mode, rate, joints, environment."""
    where = world.environment
    centre = world.crank_centre
    if centre is not None:
        where += f": centre {np.round(centre, 4).tolist()} m, radius {p['crank.radius']} m"
    held = ""
    if world.held_names:
        held = (
            f"; {len(world.held_names)} held joints ({', '.join(world.held_names)}) kept "
            f"where the controller's model locks them by position motors (gains "
            f"{HOLD_POSITION_GAIN:g}, {HOLD_VELOCITY_GAIN:g}, up to {HOLD_FORCE:g} Nm or N)"
        )
    return (
        f"{p['mode']} at {p['rate_hz']:g} Hz x {p['substeps']} substeps, "
        f"{world.m} controlled joints, {where}{held}"
    )


def friction_warning(world: ArmWorld, p: dict) -> str | None:
    """Why ``friction`` is too much for the physics step of ``world``, or None."""
    if not world.friction_step_factor > 1.0:
        return None
    return (
        f"friction {p['friction']} Nms/rad is too much for an explicit friction at a "
        f"physics step of {world.config.time_step:g} s with this arm: dt * max "
        f"eig(M^-1 B) = {world.friction_step_factor:.2f} (unstable above 2); "
        "lower friction or raise substeps"
    )


def check_request(request) -> SetParametersResult:
    """Check each value of a parameter request (rclpy Parameters) against its spec in
    :data:`SIM_PARAMS`; a name not in the table is let through (rclpy's own)."""
    specs = {s.name: s for s in SIM_PARAMS}
    for prm in request:
        spec = specs.get(prm.name)
        if spec is None:
            continue
        reason = spec.check(prm.value)
        if reason:
            return SetParametersResult(successful=False, reason=f"{prm.name}: {reason}")
    return SetParametersResult(successful=True)
