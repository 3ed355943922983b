"""The world's parameters (:class:`WorldConfig`) and the checks that need no physics
(:func:`validate`). Plain data: no pybullet, no ROS.

Every error is a ValueError ``world parameter <field>: <reason>`` (:data:`ERR_CONFIG`),
which the node maps back to the ROS parameter the user set."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from .environment import ENVIRONMENTS

ERR_CONFIG = "world parameter {name}: {reason}"


@dataclass(frozen=True)
class WorldConfig:
    """Parameters of the world.

    Attributes:
        urdf_path: arm description (revolute joints, an end-effector link ``ee_link``);
            with ``urdf_text`` only the file it came from (perturbation, logs).
        urdf_text: the URDF to load (mesh paths absolute); "": the file ``urdf_path``.
        controlled_joints: names of the torque-controlled joints, in their order (q's);
            (): every revolute joint in the URDF's order. Every other movable joint is held.
        ee_link: name of the end-effector link; "": the ``frames.tip`` of the robot
            folder whose URDF ``urdf_path`` is.
        time_step: physics time step [s].
        friction: viscous friction of each arm joint [Nms/rad] (one for all, or (m,)),
            applied explicitly; None: the per-joint ``friction`` of the robot folder whose
            URDF ``urdf_path`` is (``joints.<name>.friction``).
        q0: (m,) initial joint angles [rad], relative as in the URDF; None: the posture of
            the robot folder whose URDF ``urdf_path`` is (``posture_deg`` of its
            ``config/robots/<name>/robot.yaml``, by joint name; :mod:`ric_sim.arm`).
        crank_radius: crank radius [m]; None: the one the environment folder's crank URDF
            is written for (its handle's offset).
        crank_inertia: crank inertia about its axis [kg m²]; None: the folder URDF's.
        crank_friction: viscous friction of the crank axis [Nms/rad].
        crank_centre: (x, y) of the crank axis [m]; None → initial end-effector position
            + (crank_radius, 0), so the end-effector starts at crank angle π.
        with_crank: False with environment ``crank`` gives the free arm alone.
        environment: ``crank`` | ``free`` | ``wall``.
        wall_point: (3,) a point of the wall's surface, world frame [m] (``wall``).
        wall_normal: (3,) its outward normal (toward the arm), world frame.
        ft_joint: the fixed joint whose force/torque sensor gives the state's wrench (the
            probe's ``ric_probe_joint``); "": none.
        disturbance_link: the link pushed by ``disturbance_force`` (3,) [N], world frame, at
            its (URDF) origin, at every physics step from ``disturbance_start`` [s] for
            ``disturbance_duration`` [s]; "": none.
        drive_gravity_compensation: add g(q) (pybullet's inverse dynamics at dq = ddq = 0)
            to the clamped command, as Franka's drives do.
        effort_limits: (m,) torque limits [Nm]; None → the URDF's effort limits.
        held_positions: ((name, position), ...) where each held joint is held
            (ric_msgs_py.robot.held_positions: the controller's model locks them there);
            (): 0 clipped into its limits.
        solver_iterations: pybullet constraint-solver iterations per step.
        perturb_seed: model error the controller does not know: != 0 loads the URDF with
            each massive link's mass, inertia and centre of mass perturbed as
            :func:`ric_sim.perturb.sample` draws them from this seed; 0: the URDF as it is.
        perturb_mass_rel, perturb_inertia_rel: half-width of the uniform factor on each
            link's mass and inertia (factor in [1 − rel, 1 + rel]).
        perturb_com_shift_m: half-side of the cube each centre-of-mass shift is drawn in [m].
        friction_scale: the simulated joint friction is ``friction`` times this (the
            controller's model keeps ``friction``).
        initial_posture_std: with ``perturb_seed``: standard deviation of a normal noise
            on the initial joint angles [rad], taken along the arm's self-motion: the
            end-effector starts where ``q0`` puts it (the closed chain and the crank
            geometry the controller computes from ``q0`` hold).
    """

    urdf_path: str
    urdf_text: str = ""
    controlled_joints: tuple = ()
    ee_link: str = ""
    time_step: float = 0.001
    friction: float | tuple | None = None
    q0: tuple | None = None
    crank_radius: float | None = None
    crank_inertia: float | None = None
    crank_friction: float = 0.0
    crank_centre: tuple | None = None
    with_crank: bool = True
    effort_limits: tuple | None = None
    solver_iterations: int = 100
    perturb_seed: int = 0
    perturb_mass_rel: float = 0.1
    perturb_inertia_rel: float = 0.1
    perturb_com_shift_m: float = 0.0
    friction_scale: float = 1.0
    initial_posture_std: float = 0.0
    environment: str = "crank"
    wall_point: tuple = (0.6, 0.0, 0.4)
    wall_normal: tuple = (-1.0, 0.0, 0.0)
    ft_joint: str = ""
    disturbance_link: str = ""
    disturbance_force: tuple = (0.0, 0.0, 0.0)
    disturbance_start: float = 0.0
    disturbance_duration: float = 0.0
    drive_gravity_compensation: bool = False
    held_positions: tuple = ()


def check(cond, name: str, reason: str) -> None:  # cond: a Python or numpy bool
    """ValueError ``world parameter <name>: <reason>`` unless ``cond``."""
    if not cond:
        raise ValueError(ERR_CONFIG.format(name=name, reason=reason))


def validate(cfg: WorldConfig) -> None:
    """The checks of ``cfg`` that need no URDF loaded (ValueError naming the field)."""
    if not cfg.urdf_text:
        check(os.path.isfile(cfg.urdf_path), "urdf_path", f"no file {cfg.urdf_path!r}")
    check(
        cfg.environment in ENVIRONMENTS,
        "environment",
        f"must be one of {', '.join(ENVIRONMENTS)}, got {cfg.environment!r}",
    )
    for name in ("wall_point", "wall_normal", "disturbance_force"):
        v = getattr(cfg, name)
        check(len(v) == 3 and all(map(math.isfinite, v)), name, "must be three finite numbers")
    check(np.linalg.norm(cfg.wall_normal) > 1e-9, "wall_normal", "must not be zero")
    for name in ("disturbance_start", "disturbance_duration"):
        v = getattr(cfg, name)
        check(math.isfinite(v) and v >= 0, name, "must be finite and >= 0 s")
    check(
        math.isfinite(cfg.time_step) and 0 < cfg.time_step <= 0.01,
        "time_step",
        "must be in (0, 0.01] s",
    )
    check(
        cfg.crank_radius is None or (math.isfinite(cfg.crank_radius) and cfg.crank_radius > 0),
        "crank_radius",
        "must be > 0 m",
    )
    check(
        cfg.crank_inertia is None or (math.isfinite(cfg.crank_inertia) and cfg.crank_inertia > 0),
        "crank_inertia",
        "must be > 0 kg m²",
    )
    check(
        math.isfinite(cfg.crank_friction) and cfg.crank_friction >= 0,
        "crank_friction",
        "must be >= 0 Nms/rad",
    )
    if cfg.crank_centre is not None:
        check(
            len(cfg.crank_centre) == 2 and all(map(math.isfinite, cfg.crank_centre)),
            "crank_centre",
            "must be two finite numbers (x, y) in metres",
        )
    check(
        isinstance(cfg.perturb_seed, (int, np.integer)) and cfg.perturb_seed >= 0,
        "perturb_seed",
        "must be an integer >= 0",
    )
    for name in ("perturb_mass_rel", "perturb_inertia_rel"):
        v = getattr(cfg, name)
        check(math.isfinite(v) and 0 <= v < 1, name, "must be in [0, 1)")
    check(
        math.isfinite(cfg.perturb_com_shift_m) and cfg.perturb_com_shift_m >= 0,
        "perturb_com_shift_m",
        "must be >= 0 m",
    )
    check(
        math.isfinite(cfg.friction_scale) and cfg.friction_scale >= 0,
        "friction_scale",
        "must be finite and >= 0",
    )
    check(
        math.isfinite(cfg.initial_posture_std) and cfg.initial_posture_std >= 0,
        "initial_posture_std",
        "must be finite and >= 0",
    )
    check(
        cfg.initial_posture_std == 0 or cfg.perturb_seed != 0,
        "initial_posture_std",
        "is drawn from the perturbation seed, which is 0 (none)",
    )
