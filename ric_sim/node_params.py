"""The ``ric_sim`` node's parameters: the table (:data:`SIM_PARAMS`, the shared ones
first), the world built from them (:func:`world_from_params`) and its commands' joint
order (:func:`command_order`), what the node logs of them at start-up
(:func:`describe_world`, :func:`friction_warning`), and the check of a change at run
time (:func:`check_request`).

Plain Python: no rclpy (the node, :mod:`ric_sim.node`, registers the callback).
"""

from __future__ import annotations

import math

import numpy as np
from rcl_interfaces.msg import SetParametersResult

import ric_msgs_py as contract
from ric_msgs_py import robot
from ric_msgs_py.params import ParameterConfigError, ParamSpec

from .world import (
    ENVIRONMENTS,
    HOLD_FORCE,
    HOLD_POSITION_GAIN,
    HOLD_VELOCITY_GAIN,
    ArmWorld,
    WorldConfig,
)

SHARED_PARAMS = robot.SHARED_PARAMS

SIM_PARAMS = SHARED_PARAMS + (
    ParamSpec(
        "mode",
        "lockstep",
        "How the simulation advances: lockstep waits for the "
        "command answering each state; realtime steps on a wall-clock timer.",
        choices=("lockstep", "realtime"),
        read_only=True,
    ),
    ParamSpec(
        "rate_hz",
        1000.0,
        "Control rate: states published per simulated second [Hz].",
        10.0,
        20000.0,
        read_only=True,
    ),
    ParamSpec("substeps", 1, "Physics steps per control step.", 1, 100, read_only=True),
    ParamSpec(
        "clock_rate_hz",
        100.0,
        "Rate of /clock in simulated time [Hz] (at most "
        "rate_hz). /clock serves the ROS time of nodes and tools; the control loop "
        "runs on the states' own stamps, so a message per step would only cost time.",
        20.0,
        20000.0,
        read_only=True,
    ),
    ParamSpec(
        "deadline_s",
        2.0,
        "Lockstep: wall-clock time to wait for the answering "
        "command before the step applies the fallback [s]. A safety net against a "
        "controller that hangs, generous so that a loaded machine does not change the "
        "result of a deterministic run.",
        1e-4,
        60.0,
    ),
    ParamSpec(
        "watchdog_s",
        0.05,
        "Realtime: a command answering a state older than this "
        "(simulation time) is dropped and zero torque applied [s].",
        1e-4,
        10.0,
    ),
    ParamSpec(
        "wait_for_start",
        False,
        "Hold at t = 0, re-publishing the initial state, "
        "until ~/start is called (the orchestrator uses this to start a run only once "
        "every topic reaches its recorder).",
        read_only=True,
    ),
    ParamSpec(
        "stop_at_s",
        0.0,
        "Simulation time at which to stop stepping and hold the final state [s]; 0: never.",
        0.0,
        1e9,
    ),
    ParamSpec(
        "fallback",
        "zero",
        "Torque applied on a missed lockstep deadline: zero, or hold the last valid command.",
        choices=("zero", "hold"),
    ),
    ParamSpec(
        "crank.inertia", 1e-3, "Crank inertia about its axis [kg m^2].", 1e-6, 10.0, read_only=True
    ),
    ParamSpec(
        "crank.friction",
        0.0,
        "Viscous friction of the crank axis [Nms/rad].",
        0.0,
        1e3,
        read_only=True,
    ),
    ParamSpec(
        "effort_limits",
        [],
        "Torque limit of each controlled joint [Nm], one per controlled joint.",
        allow_empty=True,
        low=0.0,
        read_only=True,
        computed="the URDF's effort limits",
    ),
    ParamSpec(
        "environment",
        "crank",
        "What the arm is in: crank (the paper's: the "
        "end-effector tied to a free crank), free (nothing) or wall (a fixed box, "
        "wall.point, wall.normal).",
        choices=ENVIRONMENTS,
        read_only=True,
    ),
    ParamSpec(
        "wall.point",
        [0.6, 0.0, 0.4],
        "environment wall: a point of the wall's surface, world frame [m].",
        length=3,
        read_only=True,
    ),
    ParamSpec(
        "wall.normal",
        [-1.0, 0.0, 0.0],
        "environment wall: the surface's outward "
        "normal (toward the arm), world frame; a 1 m x 1 m box 0.05 m thick lies "
        "behind it.",
        length=3,
        read_only=True,
    ),
    ParamSpec(
        "disturbance.link",
        "",
        "A link the simulator pushes with disturbance.force "
        "(at its origin, world frame) at every physics step from disturbance.start_s "
        "for disturbance.duration_s, published on ~/disturbance with every state. "
        "Empty: none.",
        read_only=True,
    ),
    ParamSpec(
        "disturbance.force",
        [0.0, 0.0, 0.0],
        "The disturbance's force, world frame [N].",
        length=3,
        read_only=True,
    ),
    ParamSpec(
        "disturbance.start_s",
        0.0,
        "Simulation time the disturbance starts [s].",
        0.0,
        1e9,
        read_only=True,
    ),
    ParamSpec(
        "disturbance.duration_s",
        0.0,
        "How long the disturbance pushes [s].",
        0.0,
        1e9,
        read_only=True,
    ),
    ParamSpec(
        "drive_gravity_compensation",
        False,
        "The simulated drives add g(q) "
        "(pybullet's inverse dynamics at rest) to the commanded torque after the effort "
        "limits clamp it, as Franka's drives do; the effort published stays the "
        "command.",
        read_only=True,
    ),
    ParamSpec(
        "command_interface",
        "joint_state",
        "How commands come in: joint_state "
        "(sensor_msgs/JointState on /effort_commands, stamped with the state it "
        "answers, matched by name) or forward_effort (std_msgs/Float64MultiArray on "
        "command_topic, one value per joint of command_joints in that order, as a "
        "ros2_control JointGroupEffortController takes them; realtime only: such a "
        "command carries no stamp to match a state).",
        choices=contract.COMMAND_INTERFACES,
        read_only=True,
    ),
    ParamSpec(
        "command_topic",
        contract.FORWARD_COMMANDS,
        "forward_effort: the topic of the commands (relative: moves with the node's namespace).",
        read_only=True,
    ),
    ParamSpec(
        "command_joints",
        [],
        "forward_effort: the joints of a command's values, in "
        "their order; each arm joint exactly once.",
        allow_empty=True,
        read_only=True,
        strings=True,
        computed="the arm joints, in the URDF's order",
    ),
    ParamSpec(
        "command_timeout_s",
        0.05,
        "forward_effort: wall-clock time without a valid "
        "command after which zero torque is applied (a forward command controller "
        "would keep the last one forever) [s].",
        1e-4,
        10.0,
    ),
    ParamSpec(
        "publish_clock",
        True,
        "Publish /clock. Off: no simulation time for the "
        "other nodes, as from a real driver (the states' stamps are the only "
        "time).",
        read_only=True,
    ),
    ParamSpec(
        "timing_log",
        "",
        "File (.npz) written when the node stops: for each of the "
        "last 20000 answered states, when it was published (monotonic clock [s]) and "
        "its state-to-command latency [us], and when each deadline was missed. "
        "Empty: none. ric bench realtime draws its timeline from it.",
        read_only=True,
    ),
    ParamSpec(
        "perturb.seed",
        0,
        "Model error the controller does not know: a seed other "
        "than 0 loads the arm with each link's mass, inertia and centre of mass "
        "perturbed as drawn from it (perturb.mass_rel, perturb.inertia_rel, "
        "perturb.com_shift_m); the controller keeps the URDF as it is. 0: none.",
        0,
        10**9,
        read_only=True,
    ),
    ParamSpec(
        "perturb.mass_rel",
        0.1,
        "With perturb.seed: each link's mass is scaled by a "
        "factor uniform in [1 - mass_rel, 1 + mass_rel].",
        0.0,
        0.99,
        read_only=True,
    ),
    ParamSpec(
        "perturb.inertia_rel",
        0.1,
        "With perturb.seed: each link's rotational "
        "inertia is scaled by a factor uniform in [1 - inertia_rel, 1 + inertia_rel].",
        0.0,
        0.99,
        read_only=True,
    ),
    ParamSpec(
        "perturb.com_shift_m",
        0.0,
        "With perturb.seed: each link's centre of mass "
        "is shifted by a vector uniform in the cube of this half-side [m].",
        0.0,
        1.0,
        read_only=True,
    ),
    ParamSpec(
        "perturb.friction_scale",
        1.0,
        "The simulated joint friction is friction "
        "times this; the controller's model keeps friction.",
        0.0,
        100.0,
        read_only=True,
    ),
    ParamSpec(
        "perturb.initial_posture_std_deg",
        0.0,
        "With perturb.seed: a normal noise "
        "of this standard deviation on the initial joint angles [deg], along the "
        "arm's self-motion (the end-effector starts where initial_joint_angles_deg "
        "puts it, so the crank holds); the controller's desired posture stays "
        "initial_joint_angles_deg. 0: none.",
        0.0,
        30.0,
        read_only=True,
    ),
    ParamSpec(
        "perturb.delay_steps",
        0,
        "An extra measurement delay: the state published at "
        "step k carries q, dq, effort and the wrench of step k - delay_steps (stamped "
        "k). 0: none.",
        0,
        10_000,
        read_only=True,
    ),
    ParamSpec(
        "ft.bias",
        [0.0] * 6,
        "Constant bias added to the F/T output: force [N] then "
        "torque [Nm], in the wrench's frame (the sensor's offset, for ~/tare).",
        length=6,
        read_only=True,
    ),
    ParamSpec(
        "ft.noise_std",
        0.0,
        "Standard deviation of white noise on each component of the F/T output's force [N].",
        0.0,
        1e3,
        read_only=True,
    ),
    ParamSpec(
        "ft.seed",
        0,
        "Seed of the F/T noise (the reading at a stamp is drawn from (seed, stamp): reproducible).",
        0,
        10**9,
        read_only=True,
    ),
)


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
