"""The pybullet world: one DIRECT client holding an arm in an environment, stepped with
joint torques, read as a :class:`WorldState`. Pure pybullet; no rclpy and nothing of the
control law. It composes, each a module of its own:

- the arm (:mod:`ric_sim.arm`): the URDF's body, its controlled joints torque-controlled
  with an explicit viscous friction, the others held; its initial posture ``q0`` or its
  robot folder's;
- the environment (:mod:`ric_sim.environment_bodies`), built from its folder of
  ``config/environments/`` by the folder's kind: ``crank`` (a free crank and the closed
  chain between it and the end-effector, the paper's experiment), ``free`` or ``wall``;
- the sensors (:mod:`ric_sim.sensors`): joint states, the F/T joint, the closed chain's
  force;
- the disturbance (:mod:`ric_sim.disturbance`); the parameters and their checks
  (:mod:`ric_sim.world_config`).

Gravity acts along −z of the world frame (the planar arm moves in the horizontal x-y plane:
no joint torque from it).

Wrench of a state (``force``, ``torque``, frame :attr:`ArmWorld.wrench_frame`): with an F/T
joint (``ft_joint``, the probe's), what the joint's parent side (the flange) exerts on its
child (the probe), in the child link's frame, torque about its origin; else, in the crank,
the force the end-effector exerts on the handle, world frame; else zero, world frame.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ._quiet import quiet_stdout
from .arm import HOLD_FORCE, HOLD_POSITION_GAIN, HOLD_VELOCITY_GAIN, Arm
from .bullet import GRAVITY, bind, bullet_client, pybullet
from .disturbance import ZERO3, Disturbance

# ENVIRONMENTS (the folders on disk: the node's choices), WALL_HALF_EXTENTS: here too
from .environment import (
    ENVIRONMENTS,
    WALL_HALF_EXTENTS,
    Environment,
    crank_urdf,
    load_environment,
)
from .environment_bodies import CrankEnvironment, WorldEnvironment, build_environment
from .perturb import Perturbation
from .sensors import ForceTorqueSensor, JointSensor
from .world_config import ERR_CONFIG, WorldConfig, validate

# the names the world's users import from here
__all__ = [
    "ENVIRONMENTS",
    "ERR_CONFIG",
    "WALL_HALF_EXTENTS",
    "Environment",
    "Perturbation",
    "WorldEnvironment",
    "crank_urdf",
    "load_environment",
    "GRAVITY",
    "HOLD_FORCE",
    "HOLD_POSITION_GAIN",
    "HOLD_VELOCITY_GAIN",
    "WORLD_FRAME",
    "ZERO3",
    "ArmWorld",
    "CrankWorld",
    "WorldConfig",
    "WorldState",
]

WORLD_FRAME = "world"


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
    """One pybullet DIRECT client holding the arm (``robot``, :class:`ric_sim.arm.Arm`) and
    its environment (``scene``, :class:`ric_sim.environment_bodies.WorldEnvironment`).

    The arm's attributes are the world's too (``arm``: its body, ``joints``,
    ``joint_names``, ``held_names``, ``q0``, ``effort_limits``, ... as :class:`Arm` gives
    them), and the environment's (``crank``, ``crank_centre``, ``constraint``, ``wall``);
    ``environment`` is the folder's name; ``config`` the parameters as built (every
    value a folder supplied, :attr:`Arm.resolved`, filled in)."""

    def __init__(self, config: WorldConfig) -> None:
        self.config = config
        validate(config)
        with quiet_stdout():  # and argv[0] on connect
            self.client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        c = self.client
        c.setGravity(*GRAVITY)
        c.setTimeStep(config.time_step)
        c.setPhysicsEngineParameter(numSolverIterations=config.solver_iterations)
        self.environment = config.environment
        if self.environment == "crank" and not config.with_crank:
            self.environment = "free"
        self.robot = arm = Arm(c, config)
        # what the world's users read of the arm (its structure: none changes after this;
        # the values a user may change are properties below)
        self.arm = arm.body
        self.urdf, self.perturbation = arm.urdf, arm.perturbation
        self.joint_names, self.joints, self.m = arm.joint_names, arm.joints, len(arm.joints)
        self.held_names, self.held, self.held_q = arm.held_names, arm.held, arm.held_q
        self.dofs, self._dof_of, self.joint_limits = arm.dofs, arm.dof_of, arm.joint_limits
        self.link_index, self.ee_index = arm.link_index, arm.ee_index
        self.friction_step_factor = arm.friction_step_factor
        self.scene = build_environment(self.environment, c, arm, config)
        # the parameters as built: what the robot and environment folders supplied filled in
        self.config = dataclasses.replace(config, **arm.resolved, **self.scene.resolved)
        self.crank, self.constraint = self.scene.crank, self.scene.constraint
        self.crank_centre, self.wall = self.scene.crank_centre, self.scene.wall
        self.joint_sensor = JointSensor(c._client, arm.body, arm.joints, arm.held)
        self.ft_sensor: ForceTorqueSensor | None = None
        self.ft_index, self.wrench_frame = -1, WORLD_FRAME
        if config.ft_joint:
            self.ft_sensor = ForceTorqueSensor(c, arm.body, config.ft_joint)
            self.ft_index, self.wrench_frame = self.ft_sensor.index, self.ft_sensor.frame
        self._disturbance: Disturbance | None = None
        if config.disturbance_link:
            self._disturbance = Disturbance(c._client, arm.body, arm.link_index, config)
        (self._step,) = bind(c._client, pybullet.stepSimulation)
        self.t = 0.0
        self.tau = np.zeros(self.m)
        self.steps = 0

    # The arm's values its steps and resets use: read and set on the arm (a study lifts the
    # limits for a while, ric_bringup.analysis.margin).
    @property
    def effort_limits(self) -> np.ndarray:
        """(m,) torque limits [Nm] of the clamp."""
        return self.robot.effort_limits

    @effort_limits.setter
    def effort_limits(self, value: np.ndarray) -> None:
        self.robot.effort_limits = value

    @property
    def friction(self) -> np.ndarray:
        """(m,) simulated viscous friction [Nms/rad]."""
        return self.robot.friction

    @friction.setter
    def friction(self, value: np.ndarray) -> None:
        self.robot.friction = value

    @property
    def q0(self) -> np.ndarray:
        """(m,) initial posture [rad], where a reset puts the arm."""
        return self.robot.q0

    @q0.setter
    def q0(self, value: np.ndarray) -> None:
        self.robot.q0 = value

    def all_positions(self, q) -> list:
        """Every movable joint's position (:meth:`ric_sim.arm.Arm.all_positions`)."""
        return self.robot.all_positions(q)

    def ee_position(self) -> np.ndarray:
        """End-effector position (3,), world frame [m]."""
        return self.robot.ee_position()

    def gravity_torque(self) -> np.ndarray:
        """g(q) (m,) [Nm] of the controlled joints at the current posture."""
        return self.robot.gravity_torque()

    def handle_position(self) -> np.ndarray:
        """Crank handle position (3,), world frame [m] (in a crank only)."""
        if not isinstance(self.scene, CrankEnvironment):
            raise ValueError(f"no crank in environment {self.environment!r}")
        return self.scene.handle_position()

    def disturbance_now(self) -> np.ndarray:
        """The disturbance force (3,) [N], world frame, the next physics step applies."""
        d = self._disturbance
        return ZERO3 if d is None else d.force_at(self.steps)

    def constraint_force(self) -> np.ndarray:
        """Force (3,) the end-effector exerts on the crank handle, world frame [N]; zero
        without a crank (:class:`ric_sim.sensors.ConstraintForceSensor`)."""
        if not isinstance(self.scene, CrankEnvironment):
            return np.zeros(3)
        return self.scene.force_sensor.read()

    def ft_wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """(force (3,) [N], torque (3,) [Nm]) of the F/T joint
        (:meth:`ric_sim.sensors.ForceTorqueSensor.read`)."""
        if self.ft_sensor is None:
            raise ValueError("no F/T joint in this world (ft_joint is empty)")
        return self.ft_sensor.read(self.steps)

    def reset(self) -> WorldState:
        """Back to the initial posture, at rest, time 0."""
        self.robot.reset()
        self.scene.reset()
        self.t, self.steps = 0.0, 0
        self.tau = np.zeros(self.m)
        return self.state()

    def clamp(self, tau: np.ndarray) -> np.ndarray:
        """``tau`` (m,) [Nm] within the effort limits."""
        return self.robot.clamp(tau)

    def step(self, tau: np.ndarray, substeps: int = 1, crank_torque: float = 0.0) -> WorldState:
        """Apply joint torques ``tau`` (m,) [Nm] (clamped to the limits; with
        ``drive_gravity_compensation`` g(q) added after) for ``substeps`` physics steps,
        friction (and g(q)) re-evaluated at every one, and return the new state.

        ``crank_torque`` [Nm] is an external torque on the crank axis (a disturbance or a
        load), added to the crank's own friction."""
        arm, scene, velocities = self.robot, self.scene, self.joint_sensor.velocities
        self.tau = arm.clamp(np.asarray(tau, dtype=float))
        for _ in range(substeps):
            arm.drive(self.tau, velocities())
            scene.substep(crank_torque)
            if self._disturbance is not None:
                self._disturbance.apply(self.steps)
            self._step()
            self.t += self.config.time_step
            self.steps += 1
        return self.state()

    def state(self) -> WorldState:
        """The state now (the sensors' readings of the last step)."""
        q, dq = self.joint_sensor.read()
        ws = WorldState(self.t, q, dq, self.tau.copy())
        if self.held:
            ws.held_q, ws.held_dq, ws.held_tau = self.joint_sensor.read_held()
        self.scene.measure(ws)
        if self.ft_sensor is not None:
            ws.force, ws.torque = self.ft_sensor.read(self.steps)
        if self._disturbance is not None:
            ws.disturbance = self._disturbance.force_at(self.steps)
        return ws

    def close(self) -> None:
        try:
            self.client.disconnect()
        except pybullet.error:
            pass


# The world of the paper's crank experiment is one environment of the arm's world.
CrankWorld = ArmWorld
