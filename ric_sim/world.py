"""The pybullet world: a fixed-base serial arm loaded from URDF text (the paper's planar
arm, a KUKA iiwa, a Franka Panda, ...) in one environment of ``config/environments/``, a
folder each (:mod:`ric_sim.environment`: its kind, fixed parameters and files):
``crank`` (a free crank and the closed chain between it and the end-effector, the paper's
experiment), ``free`` (nothing else) or ``wall`` (a fixed box). An environment is built by
its ``kind`` (:attr:`ArmWorld._ADD`), so a new folder of a known kind (another wall) needs
no code. Pure pybullet; no rclpy and nothing of the control law.

Joints: the controlled joints are torque-controlled with an explicit viscous friction; every
other movable joint (a gripper's fingers) is held at 0 clipped into its limits by a
position motor. Gravity acts along −z of the world frame (the planar arm moves in the
horizontal x-y plane: no joint torque from it).

Crank: it turns about a fixed vertical axis through ``crank_centre``; its joint angle is the
polar angle φ of the handle about the centre, so the end-effector starts at crank angle π
when the centre is the initial end-effector position + (radius, 0).

Wrench of a state (``force``, ``torque``, frame :attr:`ArmWorld.wrench_frame`): with an F/T
joint (``ft_joint``, the probe's), what the joint's parent side (the flange) exerts on its
child (the probe), in the child link's frame, torque about its origin; else, in the crank,
the force the end-effector exerts on the handle, world frame; else zero, world frame.
"""

from __future__ import annotations

import functools
import math
import os
import tempfile
from dataclasses import dataclass, field

import numpy as np

from ric_msgs_py import robot, urdf_files

from ._quiet import quiet_stdout

# ENVIRONMENTS (the folders on disk: the node's choices), WALL_HALF_EXTENTS: here too
from .environment import (  # noqa: F401
    ENVIRONMENTS,
    WALL_HALF_EXTENTS,
    Environment,
    crank_urdf,
    load_environment,
)
from .perturb import Perturbation, perturbed_urdf, sample

with quiet_stdout():  # pybullet prints its build time on import
    import pybullet
    from pybullet_utils import bullet_client

ERR_CONFIG = "world parameter {name}: {reason}"
WORLD_FRAME = "world"
GRAVITY = (0.0, 0.0, -9.81)
# The hold of a joint the controller does not control (its model has it locked): a
# pybullet position motor solved with the contact constraints, asked to cancel the whole
# position error in one step (gain 1) and the whole velocity (gain 1), with up to this
# force [Nm] or [N] whatever the URDF's effort limit: a drive holds a locked joint, its
# limit is the controlled joints'. The run's held_joint_excursion_deg says how well.
HOLD_POSITION_GAIN = 1.0
HOLD_VELOCITY_GAIN = 1.0
HOLD_FORCE = 1e5
# Read-only zeros: the default of a state's wrench parts, shared (no allocation per step).
ZERO3 = np.zeros(3)
ZERO3.flags.writeable = False


@dataclass(frozen=True)
class WorldConfig:
    """Parameters of the world.

    Attributes:
        urdf_path: arm description (revolute joints, an end-effector link ``ee_link``);
            with ``urdf_text`` only the file it came from (perturbation, logs).
        urdf_text: the URDF to load (mesh paths absolute); "": the file ``urdf_path``.
        controlled_joints: names of the torque-controlled joints, in their order (q's);
            (): every revolute joint in the URDF's order. Every other movable joint is held.
        ee_link: name of the end-effector link.
        time_step: physics time step [s].
        friction: viscous friction of each arm joint [Nms/rad], applied explicitly.
        q0: (m,) initial joint angles [rad], relative as in the URDF.
        crank_radius: crank radius [m].
        crank_inertia: crank inertia about its axis [kg m²].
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
    ee_link: str = "ee"
    time_step: float = 0.001
    friction: float | tuple = 10.0
    q0: tuple = tuple(np.deg2rad([90.0, 30.0, -110.0, -40.0]))
    crank_radius: float = 0.15
    crank_inertia: float = 1e-3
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


def _bound(client: int, *functions) -> tuple:
    """pybullet's ``functions`` with ``physicsClientId=client`` bound."""
    return tuple(functools.partial(f, physicsClientId=client) for f in functions)


def _check(cond, name: str, reason: str) -> None:  # cond: a Python or numpy bool
    if not cond:
        raise ValueError(ERR_CONFIG.format(name=name, reason=reason))


@dataclass
class WorldState:
    """Simulated state after a step.

    Attributes:
        t: simulation time [s].
        q, dq: (m,) arm joint positions [rad] and velocities [rad/s].
        tau: (m,) torque the motors applied (clamped command, friction excluded) [Nm].
        crank_angle, crank_velocity: crank joint angle φ [rad] (continuous) and rate.
        force, torque: (3,) the wrench of the state (module docstring) [N], [Nm], in the
            world's ``wrench_frame``: in the crank without a probe, the force the
            end-effector exerts on the crank, world frame.
        disturbance: (3,) the force the disturbance applies from this state on, world
            frame [N] (zero outside its window).
        held_q, held_dq, held_tau: the held joints' positions, velocities and motor forces
            (lists, in the world's ``held_names`` order).
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    crank_angle: float = 0.0
    crank_velocity: float = 0.0
    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    torque: np.ndarray = field(default_factory=lambda: ZERO3)
    disturbance: np.ndarray = field(default_factory=lambda: ZERO3)
    held_q: list | tuple = ()
    held_dq: list | tuple = ()
    held_tau: list | tuple = ()


class ArmWorld:
    """One pybullet DIRECT client holding the arm and its environment (the crank and
    their closed chain, a wall, or nothing)."""

    def __init__(self, config: WorldConfig) -> None:
        self.config = config
        self._validate_basic(config)
        with quiet_stdout():  # and argv[0] on connect
            self.client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        c = self.client
        # The per-step calls, bound once: BulletClient builds a new partial on every
        # attribute access.
        self._calls = _bound(
            c._client,
            pybullet.getJointStates,
            pybullet.getJointState,
            pybullet.setJointMotorControlArray,
            pybullet.setJointMotorControl2,
            pybullet.stepSimulation,
            pybullet.getConstraintState,
        )
        # those of the features (disturbance, drives' gravity, the probe's reading)
        self._feature_calls = _bound(
            c._client,
            pybullet.applyExternalForce,
            pybullet.getLinkState,
            pybullet.calculateInverseDynamics,
        )
        c.setGravity(*GRAVITY)
        c.setTimeStep(config.time_step)
        c.setPhysicsEngineParameter(numSolverIterations=config.solver_iterations)
        self.perturbation: Perturbation | None = None
        self.environment = config.environment
        if self.environment == "crank" and not config.with_crank:
            self.environment = "free"
        self.arm = self._load_arm(config)
        self._find_joints(config)
        self.m = len(self.joints)
        self.effort_limits = np.array(
            config.effort_limits if config.effort_limits is not None else self._urdf_efforts,
            dtype=float,
        )
        _check(
            self.effort_limits.shape == (self.m,) and np.all(self.effort_limits > 0),
            "effort_limits",
            f"need {self.m} positive values (one per controlled joint), "
            f"got {self.effort_limits.size}",
        )
        self.friction = config.friction_scale * np.broadcast_to(
            np.asarray(config.friction, float), (self.m,)
        )
        _check(
            np.all(np.isfinite(self.friction)) and np.all(self.friction >= 0),
            "friction",
            "must be finite and >= 0",
        )
        self.q0 = np.asarray(config.q0, dtype=float)
        _check(
            self.q0.shape == (self.m,) and np.all(np.isfinite(self.q0)),
            "q0",
            f"need {self.m} finite joint angles (one per controlled joint: "
            f"{', '.join(self.joint_names)}), got {self.q0.size}",
        )
        lo, hi = self.joint_limits[:, 0], self.joint_limits[:, 1]
        limited = lo <= hi  # pybullet gives lower > upper for a continuous joint
        outside = limited & ((self.q0 < lo - 1e-9) | (self.q0 > hi + 1e-9))
        for i in np.flatnonzero(outside)[:1]:
            _check(
                False,
                "q0",
                f"joint {self.joint_names[i]!r} starts at {math.degrees(self.q0[i]):.3f} deg, "
                f"outside its limits [{math.degrees(lo[i]):.3f}, {math.degrees(hi[i]):.3f}] "
                "deg; choose an angle within them",
            )
        self._free_dynamics(self.arm)
        self._hold_joints()
        for j, q in zip(self.joints, self.q0):
            c.resetJointState(self.arm, j, float(q), 0.0)
        self.friction_step_factor = self._friction_step_factor(config)
        self._p_start = self.ee_position()  # where q0 puts the end-effector
        if config.initial_posture_std > 0:
            self.q0 = self._noisy_start(config)
        self.crank: int | None = None  # the crank body
        self.constraint = None
        self.crank_centre: np.ndarray | None = None
        self.wall = None
        try:
            env = load_environment(self.environment)
        except ValueError as exc:
            raise ValueError(ERR_CONFIG.format(name="environment", reason=exc)) from None
        self._ADD[env.kind](self, env)
        self._setup_ft(config)
        self._setup_disturbance(config)
        self._drive_gravity = bool(config.drive_gravity_compensation)
        self.t = 0.0
        self.tau = np.zeros(self.m)
        self.steps = 0

    def _find_joints(self, cfg: WorldConfig) -> None:
        """Controlled joints (indices ``joints``, names ``joint_names``), held joints
        (``held``, ``held_names``, their values ``held_q``), every movable joint in
        pybullet's order (``dofs``; ``_dof_of``: each controlled joint's place among
        them), the end-effector link ``ee_index`` and every link's index by name."""
        c = self.client
        movable, revolute, info_of = [], [], {}
        self.link_index = {}  # the links a joint moves (not the fixed base)
        for j in range(c.getNumJoints(self.arm)):
            info = c.getJointInfo(self.arm, j)
            name = info[1].decode()
            info_of[name] = info
            self.link_index[info[12].decode()] = j
            if info[2] in (pybullet.JOINT_REVOLUTE, pybullet.JOINT_PRISMATIC):
                movable.append(name)
                if info[2] == pybullet.JOINT_REVOLUTE:
                    revolute.append(name)
        # the joints both nodes select (ric_msgs_py.robot: every revolute or continuous
        # joint that mimics none, by default) and where the others are held
        try:
            names = list(robot.controlled_joints(self.urdf, cfg.controlled_joints))
            given = dict(cfg.held_positions) or robot.held_positions(self.urdf, names)
        except ValueError as exc:
            _check(False, "controlled_joints", str(exc).removeprefix("controlled_joints: "))
        for name in names:
            _check(
                name in revolute,
                "controlled_joints",
                f"{name!r} is no revolute joint of the URDF; revolute: {revolute}",
            )
        _check(len(set(names)) == len(names), "controlled_joints", "names a joint twice")
        self.joint_names = list(names)
        self.joints = [info_of[n][0] for n in names]
        self._urdf_efforts = [info_of[n][10] for n in names]
        self.held_names = [n for n in movable if n not in names]
        self.held = [info_of[n][0] for n in self.held_names]
        self.held_q = [float(given[n]) for n in self.held_names]
        self.dofs = [info_of[n][0] for n in movable]
        self._dof_of = [movable.index(n) for n in names]
        self.joint_limits = np.array([info_of[n][8:10] for n in names], dtype=float)
        _check(
            cfg.ee_link in self.link_index, "ee_link", f"the URDF has no link named {cfg.ee_link!r}"
        )
        self.ee_index = self.link_index[cfg.ee_link]

    def _friction_step_factor(self, cfg: WorldConfig) -> float:
        """dt λ_max(M(q0)⁻¹ B): the explicit friction −b dq of a physics step (pybullet's
        semi-implicit Euler) scales the velocity by I − dt M⁻¹ B, stable only while this
        is < 2; a light wrist (the iiwa's last link) breaks that with the planar arm's
        10 Nms/rad at 1 ms. Above 1 (a margin: M changes with q) the node warns."""
        if not np.count_nonzero(self.friction):
            return 0.0
        M = np.array(self.client.calculateMassMatrix(self.arm, self.all_positions(self.q0)))
        M = M[np.ix_(self._dof_of, self._dof_of)]
        return float(
            np.linalg.eigvals(np.linalg.solve(M, np.diag(self.friction))).real.max() * cfg.time_step
        )

    def _hold_joints(self) -> None:
        """Held joints at their values, kept there by stiff position motors (gains
        HOLD_POSITION_GAIN, HOLD_VELOCITY_GAIN, up to HOLD_FORCE; set once: pybullet
        keeps a motor's setting until it is changed)."""
        if not self.held:
            return
        c = self.client
        for j, q in zip(self.held, self.held_q):
            c.resetJointState(self.arm, j, q, 0.0)
        c.setJointMotorControlArray(
            self.arm,
            self.held,
            pybullet.POSITION_CONTROL,
            targetPositions=self.held_q,
            targetVelocities=[0.0] * len(self.held),
            forces=[HOLD_FORCE] * len(self.held),
            positionGains=[HOLD_POSITION_GAIN] * len(self.held),
            velocityGains=[HOLD_VELOCITY_GAIN] * len(self.held),
        )

    def all_positions(self, q) -> list:
        """Positions of every movable joint (pybullet's order, as its dynamics calls take
        them) with the controlled joints at ``q`` (m,) and the held at their values."""
        out = [0.0] * len(self.dofs)
        for j, v in zip(self.held, self.held_q):
            out[self.dofs.index(j)] = v
        for i, v in zip(self._dof_of, q):
            out[i] = float(v)
        return out

    @staticmethod
    def _validate_basic(cfg: WorldConfig) -> None:
        if not cfg.urdf_text:
            _check(os.path.isfile(cfg.urdf_path), "urdf_path", f"no file {cfg.urdf_path!r}")
        _check(
            cfg.environment in ENVIRONMENTS,
            "environment",
            f"must be one of {', '.join(ENVIRONMENTS)}, got {cfg.environment!r}",
        )
        for name in ("wall_point", "wall_normal", "disturbance_force"):
            v = getattr(cfg, name)
            _check(len(v) == 3 and all(map(math.isfinite, v)), name, "must be three finite numbers")
        _check(np.linalg.norm(cfg.wall_normal) > 1e-9, "wall_normal", "must not be zero")
        for name in ("disturbance_start", "disturbance_duration"):
            v = getattr(cfg, name)
            _check(math.isfinite(v) and v >= 0, name, "must be finite and >= 0 s")
        _check(
            math.isfinite(cfg.time_step) and 0 < cfg.time_step <= 0.01,
            "time_step",
            "must be in (0, 0.01] s",
        )
        _check(
            math.isfinite(cfg.crank_radius) and cfg.crank_radius > 0,
            "crank_radius",
            "must be > 0 m",
        )
        _check(
            math.isfinite(cfg.crank_inertia) and cfg.crank_inertia > 0,
            "crank_inertia",
            "must be > 0 kg m²",
        )
        _check(
            math.isfinite(cfg.crank_friction) and cfg.crank_friction >= 0,
            "crank_friction",
            "must be >= 0 Nms/rad",
        )
        if cfg.crank_centre is not None:
            _check(
                len(cfg.crank_centre) == 2 and all(map(math.isfinite, cfg.crank_centre)),
                "crank_centre",
                "must be two finite numbers (x, y) in metres",
            )
        _check(
            isinstance(cfg.perturb_seed, (int, np.integer)) and cfg.perturb_seed >= 0,
            "perturb_seed",
            "must be an integer >= 0",
        )
        for name in ("perturb_mass_rel", "perturb_inertia_rel"):
            v = getattr(cfg, name)
            _check(math.isfinite(v) and 0 <= v < 1, name, "must be in [0, 1)")
        _check(
            math.isfinite(cfg.perturb_com_shift_m) and cfg.perturb_com_shift_m >= 0,
            "perturb_com_shift_m",
            "must be >= 0 m",
        )
        _check(
            math.isfinite(cfg.friction_scale) and cfg.friction_scale >= 0,
            "friction_scale",
            "must be finite and >= 0",
        )
        _check(
            math.isfinite(cfg.initial_posture_std) and cfg.initial_posture_std >= 0,
            "initial_posture_std",
            "must be finite and >= 0",
        )
        _check(
            cfg.initial_posture_std == 0 or cfg.perturb_seed != 0,
            "initial_posture_std",
            "is drawn from the perturbation seed, which is 0 (none)",
        )

    @staticmethod
    def _text(cfg: WorldConfig) -> str:
        """The URDF as both nodes load it: ``urdf_text``, or the file made so
        (ric_msgs_py.robot.urdf_text does this for the nodes: its meshes found as ROS
        finds them, a link without inertia massless)."""
        if cfg.urdf_text:
            return cfg.urdf_text
        with open(cfg.urdf_path) as f:
            text = f.read()
        base = os.path.dirname(os.path.abspath(cfg.urdf_path))
        return urdf_files.explicit_inertials(urdf_files.absolute_meshes(text, base))

    def _load_arm(self, cfg: WorldConfig) -> int:
        """The arm's body: the URDF (``urdf_text``, else the file) as it is, or perturbed as
        drawn from ``perturb_seed``."""
        flags = pybullet.URDF_USE_INERTIA_FROM_FILE
        self.urdf = text = self._text(cfg)  # as loaded, unperturbed (its joints)
        if cfg.perturb_seed != 0:
            self.perturbation = perturbation = sample(
                text,
                cfg.perturb_seed,
                cfg.perturb_mass_rel,
                cfg.perturb_inertia_rel,
                cfg.perturb_com_shift_m,
            )
            text = perturbed_urdf(text, perturbation)
        fd, path = tempfile.mkstemp(prefix="ric-arm-", suffix=".urdf")
        with os.fdopen(fd, "w") as f:
            f.write(text)
        try:
            return self.client.loadURDF(path, useFixedBase=True, flags=flags)
        finally:
            os.unlink(path)

    def _noisy_start(self, cfg: WorldConfig) -> np.ndarray:
        """q0 (m,) plus a normal noise drawn from ``perturb_seed`` (a stream apart from the
        inertial draws), then moved back along the self-motion until the end-effector is at
        its nominal start (Newton steps on the position Jacobian's pseudo-inverse)."""
        c = self.client
        rng = np.random.default_rng((cfg.perturb_seed, 1))
        q = self.q0 + rng.normal(0.0, cfg.initial_posture_std, self.m)
        zeros = [0.0] * len(self.dofs)
        for _ in range(50):
            for j, qj in zip(self.joints, q):
                c.resetJointState(self.arm, j, float(qj), 0.0)
            e = self._p_start - self.ee_position()
            if np.linalg.norm(e) < 1e-12:
                return q
            J = np.array(
                c.calculateJacobian(
                    self.arm, self.ee_index, [0.0, 0.0, 0.0], self.all_positions(q), zeros, zeros
                )[0]
            )
            J = J[:, self._dof_of]
            q = q + np.linalg.pinv(J) @ e
        raise ValueError(
            ERR_CONFIG.format(
                name="initial_posture_std",
                reason="the noisy posture cannot keep the "
                "end-effector at its start (noise too large?)",
            )
        )

    def _free_dynamics(self, body: int) -> None:
        """No hidden damping, no velocity motors: torque control only."""
        c = self.client
        n = c.getNumJoints(body)
        for link in range(-1, n):
            c.changeDynamics(body, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)
        c.setJointMotorControlArray(
            body, list(range(n)), pybullet.VELOCITY_CONTROL, forces=[0.0] * n
        )

    def ee_position(self) -> np.ndarray:
        """End-effector position (3,), world frame [m]."""
        return np.array(
            self.client.getLinkState(self.arm, self.ee_index, computeForwardKinematics=True)[4]
        )

    def handle_position(self) -> np.ndarray:
        """Crank handle position (3,), world frame [m]."""
        return np.array(self.client.getLinkState(self.crank, 1, computeForwardKinematics=True)[4])

    def _add_crank(self, env: Environment) -> None:
        cfg, c = self.config, self.client
        p0 = self.ee_position()
        centre = (
            np.asarray(cfg.crank_centre, float)
            if cfg.crank_centre is not None
            else self._p_start[:2] + np.array([cfg.crank_radius, 0.0])
        )
        self.crank_centre = centre
        to_ee = p0[:2] - centre
        # The crank joint angle is the handle's polar angle about the centre.
        phi0 = math.atan2(to_ee[1], to_ee[0])
        gap = abs(math.hypot(*to_ee) - cfg.crank_radius)
        _check(
            gap < 1e-6,
            "crank_centre",
            f"the initial end-effector is {math.hypot(*to_ee):.4f} m from the centre, "
            f"not the crank radius {cfg.crank_radius} m",
        )
        fd, path = tempfile.mkstemp(prefix="ric-crank-", suffix=".urdf")
        with os.fdopen(fd, "w") as f:
            f.write(crank_urdf(env, cfg.crank_radius, cfg.crank_inertia))
        try:
            self.crank = crank = c.loadURDF(
                path,
                basePosition=[centre[0], centre[1], p0[2]],
                useFixedBase=True,
                flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
            )
        finally:
            os.unlink(path)
        self._free_dynamics(crank)
        c.resetJointState(crank, 0, phi0, 0.0)
        # Closed chain: end-effector point tied to the handle.
        self.constraint = c.createConstraint(
            self.arm,
            self.ee_index,
            self.crank,
            1,
            pybullet.JOINT_POINT2POINT,
            [0, 0, 0],
            [0, 0, 0],
            [0, 0, 0],
        )
        c.changeConstraint(self.constraint, maxForce=float(env.parameters["constraint_max_force"]))

    def _add_free(self, env: Environment) -> None:
        """Nothing besides the arm."""

    def _add_wall(self, env: Environment) -> None:
        """A fixed box (half extents: the folder's) whose face through ``wall_point`` faces
        ``wall_normal``."""
        cfg, c = self.config, self.client
        n = np.asarray(cfg.wall_normal, float)
        n = n / np.linalg.norm(n)
        self.wall_normal = n
        self.wall_point = np.asarray(cfg.wall_point, float)
        # the box's z axis along the normal: a rotation about z × n by the angle between
        axis = np.cross([0.0, 0.0, 1.0], n)
        angle = math.atan2(np.linalg.norm(axis), n[2])
        axis = (
            axis / np.linalg.norm(axis)
            if np.linalg.norm(axis) > 1e-12
            else np.array([1.0, 0.0, 0.0])
        )
        quat = c.getQuaternionFromAxisAngle(axis.tolist(), angle)
        half = tuple(float(v) for v in env.parameters["half_extents"])
        shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half)
        visual = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=half)
        self.wall = c.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=shape,
            baseVisualShapeIndex=visual,
            basePosition=(self.wall_point - half[2] * n).tolist(),
            baseOrientation=quat,
        )
        # an arm that starts inside the wall would be flung out of it at the first step
        c.performCollisionDetection()
        inside = [
            (p[3], p[8]) for p in c.getClosestPoints(self.arm, self.wall, 0.0) if p[8] < -1e-4
        ]
        if inside:
            names = {j: n for n, j in self.link_index.items()}
            link, depth = min(inside, key=lambda x: x[1])
            _check(
                False,
                "wall_point",
                f"the arm at its initial posture is inside the wall "
                f"(link {names.get(link, link)!r} by {-depth * 1e3:.1f} mm)",
            )

    def _setup_ft(self, cfg: WorldConfig) -> None:
        """The F/T sensor of ``ft_joint`` (a fixed joint): ``ft_index``, -1 without."""
        self.ft_index = -1
        self.wrench_frame = WORLD_FRAME
        if not cfg.ft_joint:
            return
        c = self.client
        for j in range(c.getNumJoints(self.arm)):
            info = c.getJointInfo(self.arm, j)
            if info[1].decode() == cfg.ft_joint:
                self.ft_index = j
                self.wrench_frame = info[12].decode()
        _check(self.ft_index >= 0, "ft_joint", f"the URDF has no joint {cfg.ft_joint!r}")
        c.enableJointForceTorqueSensor(self.arm, self.ft_index, True)
        self._ft_mass = c.getDynamicsInfo(self.arm, self.ft_index)[0]

    def _setup_disturbance(self, cfg: WorldConfig) -> None:
        """``_disturbance``: None, or (link index, force (3,), first step, end step): the
        physics steps k with first <= k < end push the link."""
        self._disturbance = None
        if not cfg.disturbance_link:
            return
        _check(
            cfg.disturbance_link in self.link_index,
            "disturbance_link",
            f"the URDF has no movable link {cfg.disturbance_link!r}; links: "
            f"{sorted(self.link_index)}",
        )
        first = round(cfg.disturbance_start / cfg.time_step)
        self._disturbance = (
            self.link_index[cfg.disturbance_link],
            np.asarray(cfg.disturbance_force, float),
            first,
            first + round(cfg.disturbance_duration / cfg.time_step),
        )

    def disturbance_now(self) -> np.ndarray:
        """The disturbance force (3,) [N], world frame, the next physics step applies."""
        d = self._disturbance
        if d is None or not d[2] <= self.steps < d[3]:
            return ZERO3
        return d[1]

    def gravity_torque(self) -> np.ndarray:
        """g(q) (m,) [Nm] of the controlled joints at the current posture (every movable
        joint where it is), from pybullet's inverse dynamics at dq = ddq = 0."""
        q = [s[0] for s in self._calls[0](self.arm, self.dofs)]
        zeros = [0.0] * len(q)
        g = self._feature_calls[2](self.arm, q, zeros, zeros)
        return np.array([g[i] for i in self._dof_of])

    def reset(self) -> WorldState:
        """Back to the initial posture, at rest, time 0."""
        c = self.client
        for j, q in zip(self.held, self.held_q):
            c.resetJointState(self.arm, j, q, 0.0)
        for j, q in zip(self.joints, self.q0):
            c.resetJointState(self.arm, j, float(q), 0.0)
        if self.crank is not None:
            to_ee = self.ee_position()[:2] - self.crank_centre
            c.resetJointState(self.crank, 0, math.atan2(to_ee[1], to_ee[0]), 0.0)
        self.t, self.steps = 0.0, 0
        self.tau = np.zeros(self.m)
        return self.state()

    def clamp(self, tau: np.ndarray) -> np.ndarray:
        # as np.clip, without its wrapper's cost (this runs twice per step)
        return np.minimum(np.maximum(tau, -self.effort_limits), self.effort_limits)

    def step(self, tau: np.ndarray, substeps: int = 1, crank_torque: float = 0.0) -> WorldState:
        """Apply joint torques ``tau`` (m,) [Nm] (clamped to the limits; with
        ``drive_gravity_compensation`` g(q) added after) for ``substeps`` physics steps,
        friction (and g(q)) re-evaluated at every one, and return the new state.

        ``crank_torque`` [Nm] is an external torque on the crank axis (a disturbance or a
        load), added to the crank's own friction."""
        get_states, get_state, set_array, set_one, step, _ = self._calls
        self.tau = self.clamp(np.asarray(tau, dtype=float))
        for _ in range(substeps):
            dq = np.array([s[1] for s in get_states(self.arm, self.joints)])
            forces = self.tau - self.friction * dq
            if self._drive_gravity:
                forces = forces + self.gravity_torque()
            set_array(self.arm, self.joints, pybullet.TORQUE_CONTROL, forces=forces.tolist())
            if self.crank is not None:
                friction = self.config.crank_friction
                # the crank's velocity is read only when there is friction to take from it
                w = get_state(self.crank, 0)[1] if friction else 0.0
                set_one(self.crank, 0, pybullet.TORQUE_CONTROL, force=crank_torque - friction * w)
            d = self._disturbance
            if d is not None and d[2] <= self.steps < d[3]:
                # at the link's URDF origin (pybullet's link frame is its centre of mass);
                # pybullet clears external forces after every step
                push, link_state = self._feature_calls[:2]
                origin = link_state(self.arm, d[0], computeForwardKinematics=True)[4]
                push(self.arm, d[0], d[1].tolist(), origin, pybullet.WORLD_FRAME)
            step()
            self.t += self.config.time_step
            self.steps += 1
        return self.state()

    def constraint_force(self) -> np.ndarray:
        """Force (3,) the end-effector exerts on the crank handle, world frame [N].

        pybullet's ``getConstraintState`` of the point-to-point constraint (arm = parent,
        crank = child) is the force of the last step transmitted from the parent to the
        child, which is this force; the static-balance test pins the sign and frame.
        """
        if self.constraint is None:
            return np.zeros(3)
        return np.array(self._calls[5](self.constraint)[:3])

    def ft_wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """(force (3,) [N], torque (3,) [Nm]) the F/T joint's parent side exerts on its
        child (the probe), in the child link's frame, torque about its origin.

        pybullet's joint reaction of the last step is this wrench (the static tests pin
        sign, frame and moment point), in the child's link frame, moment about its centre
        of mass: for the probe (its centre of mass at its origin, no rotation) the probe's
        frame and centre.
        Before the first step (start, reset) there is no reaction yet: the tool at rest,
        −m Rᵀ g (the probe's centre of mass at its origin: no torque)."""
        if self.steps == 0:
            quat = self._feature_calls[1](self.arm, self.ft_index, computeForwardKinematics=True)[5]
            R = np.array(self.client.getMatrixFromQuaternion(quat)).reshape(3, 3)
            return -self._ft_mass * (R.T @ np.array(GRAVITY)), np.zeros(3)
        r = self._calls[1](self.arm, self.ft_index)[2]
        return np.array(r[:3]), np.array(r[3:])

    # how each kind of environment (ENVIRONMENT_KINDS) is added to the world
    _ADD = {"crank": _add_crank, "free": _add_free, "wall": _add_wall}

    def state(self) -> WorldState:
        get_states, get_state = self._calls[:2]
        states = get_states(self.arm, self.joints)
        q = np.array([s[0] for s in states])
        dq = np.array([s[1] for s in states])
        ws = WorldState(self.t, q, dq, self.tau.copy())
        if self.held:
            held = get_states(self.arm, self.held)
            ws.held_q = [s[0] for s in held]
            ws.held_dq = [s[1] for s in held]
            ws.held_tau = [s[3] for s in held]
        if self.crank is not None:
            pos, vel = get_state(self.crank, 0)[:2]
            ws.crank_angle, ws.crank_velocity = pos, vel
            ws.force = self.constraint_force()
        if self.ft_index >= 0:
            ws.force, ws.torque = self.ft_wrench()
        if self._disturbance is not None:
            ws.disturbance = self.disturbance_now()
        return ws

    def close(self) -> None:
        try:
            self.client.disconnect()
        except pybullet.error:
            pass


# The world of the paper's crank experiment is one environment of the arm's world.
CrankWorld = ArmWorld
