"""The pybullet world of the crank experiment: the planar arm, a free crank and the
closed chain between them. Pure pybullet; no rclpy and nothing of the control law.

Frames: world frame with z up; the arm moves in the horizontal x-y plane (gravity along
−z gives no joint torque). The crank turns about a fixed vertical axis through
``crank_centre``; its joint angle is the polar angle φ of the handle about the centre, so
the end-effector starts at crank angle π when the centre is the initial end-effector
position + (radius, 0).
"""

from __future__ import annotations

import functools
import math
import os
import tempfile
from dataclasses import dataclass, field

import numpy as np

from ._quiet import quiet_stdout
from .perturb import perturbed_urdf, sample

with quiet_stdout():  # pybullet prints its build time on import
    import pybullet
    from pybullet_utils import bullet_client

ERR_CONFIG = "world parameter {name}: {reason}"

CRANK_URDF = """<?xml version="1.0"?>
<robot name="crank">
  <link name="crank_base">
    <inertial><origin xyz="0 0 0"/><mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <joint name="crank_joint" type="continuous">
    <parent link="crank_base"/><child link="crank_link"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="crank_link">
    <inertial><origin xyz="0 0 0"/><mass value="{mass}"/>
      <inertia ixx="{inertia}" ixy="0" ixz="0" iyy="{inertia}" iyz="0" izz="{inertia}"/>
    </inertial>
    <visual><origin xyz="{half} 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.01" length="{radius}"/></geometry></visual>
  </link>
  <joint name="crank_handle_joint" type="fixed">
    <parent link="crank_link"/><child link="crank_handle"/><origin xyz="{radius} 0 0"/>
  </joint>
  <link name="crank_handle">
    <inertial><origin xyz="0 0 0"/><mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
</robot>
"""


@dataclass(frozen=True)
class WorldConfig:
    """Parameters of the crank world.

    Attributes:
        urdf_path: arm description (revolute joints, an end-effector link ``ee_link``).
        ee_link: name of the end-effector link.
        time_step: physics time step [s].
        friction: viscous friction of each arm joint [Nms/rad], applied explicitly.
        q0: (m,) initial joint angles [rad], relative as in the URDF.
        crank_radius: crank radius [m].
        crank_inertia: crank inertia about its axis [kg m²].
        crank_friction: viscous friction of the crank axis [Nms/rad].
        crank_centre: (x, y) of the crank axis [m]; None → initial end-effector position
            + (crank_radius, 0), so the end-effector starts at crank angle π.
        with_crank: False gives the free arm alone.
        effort_limits: (m,) torque limits [Nm]; None → the URDF's effort limits.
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


def _check(cond: bool, name: str, reason: str) -> None:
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
        force: (3,) force the end-effector exerts on the crank, world frame [N].
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    crank_angle: float = 0.0
    crank_velocity: float = 0.0
    force: np.ndarray = field(default_factory=lambda: np.zeros(3))


class CrankWorld:
    """One pybullet DIRECT client holding the arm, the crank and their closed chain."""

    def __init__(self, config: WorldConfig) -> None:
        self.config = config
        self._validate_basic(config)
        with quiet_stdout():  # and argv[0] on connect
            self.client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        c = self.client
        # The per-step calls, bound once: BulletClient builds a new partial on every
        # attribute access.
        cid = {"physicsClientId": c._client}
        self._calls = tuple(functools.partial(f, **cid) for f in (
            pybullet.getJointStates, pybullet.getJointState, pybullet.setJointMotorControlArray,
            pybullet.setJointMotorControl2, pybullet.stepSimulation,
            pybullet.getConstraintState))
        c.setGravity(0.0, 0.0, -9.81)
        c.setTimeStep(config.time_step)
        c.setPhysicsEngineParameter(numSolverIterations=config.solver_iterations)
        self.perturbation = None
        self.arm = self._load_arm(config)
        self.joints: list[int] = []
        self.joint_names: list[str] = []
        limits = []
        self.ee_index = -1
        for j in range(c.getNumJoints(self.arm)):
            info = c.getJointInfo(self.arm, j)
            if info[2] == pybullet.JOINT_REVOLUTE:
                self.joints.append(j)
                self.joint_names.append(info[1].decode())
                limits.append(info[10])
            if info[12].decode() == config.ee_link:
                self.ee_index = j
        _check(self.ee_index >= 0, "ee_link", f"the URDF has no link named {config.ee_link!r}")
        self.m = len(self.joints)
        self.effort_limits = np.array(config.effort_limits if config.effort_limits is not None
                                      else limits, dtype=float)
        _check(self.effort_limits.shape == (self.m,) and np.all(self.effort_limits > 0),
               "effort_limits", f"need {self.m} positive values")
        self.friction = config.friction_scale * np.broadcast_to(
            np.asarray(config.friction, float), (self.m,))
        _check(np.all(np.isfinite(self.friction)) and np.all(self.friction >= 0), "friction",
               "must be finite and >= 0")
        self.q0 = np.asarray(config.q0, dtype=float)
        _check(self.q0.shape == (self.m,) and np.all(np.isfinite(self.q0)), "q0",
               f"need {self.m} finite joint angles")
        self._free_dynamics(self.arm)
        for j, q in zip(self.joints, self.q0):
            c.resetJointState(self.arm, j, float(q), 0.0)
        self._p_start = self.ee_position()  # where q0 puts the end-effector
        if config.initial_posture_std > 0:
            self.q0 = self._noisy_start(config)
        self.crank = None
        self.constraint = None
        self.crank_centre = None
        if config.with_crank:
            self._add_crank()
        self.t = 0.0
        self.tau = np.zeros(self.m)
        self.steps = 0

    @staticmethod
    def _validate_basic(cfg: WorldConfig) -> None:
        _check(os.path.isfile(cfg.urdf_path), "urdf_path", f"no file {cfg.urdf_path!r}")
        _check(math.isfinite(cfg.time_step) and 0 < cfg.time_step <= 0.01, "time_step",
               "must be in (0, 0.01] s")
        _check(math.isfinite(cfg.crank_radius) and cfg.crank_radius > 0, "crank_radius",
               "must be > 0 m")
        _check(math.isfinite(cfg.crank_inertia) and cfg.crank_inertia > 0, "crank_inertia",
               "must be > 0 kg m²")
        _check(math.isfinite(cfg.crank_friction) and cfg.crank_friction >= 0, "crank_friction",
               "must be >= 0 Nms/rad")
        if cfg.crank_centre is not None:
            _check(len(cfg.crank_centre) == 2 and all(map(math.isfinite, cfg.crank_centre)),
                   "crank_centre", "must be two finite numbers (x, y) in metres")
        _check(isinstance(cfg.perturb_seed, (int, np.integer)) and cfg.perturb_seed >= 0,
               "perturb_seed", "must be an integer >= 0")
        for name in ("perturb_mass_rel", "perturb_inertia_rel"):
            v = getattr(cfg, name)
            _check(math.isfinite(v) and 0 <= v < 1, name, "must be in [0, 1)")
        _check(math.isfinite(cfg.perturb_com_shift_m) and cfg.perturb_com_shift_m >= 0,
               "perturb_com_shift_m", "must be >= 0 m")
        _check(math.isfinite(cfg.friction_scale) and cfg.friction_scale >= 0,
               "friction_scale", "must be finite and >= 0")
        _check(math.isfinite(cfg.initial_posture_std) and cfg.initial_posture_std >= 0,
               "initial_posture_std", "must be finite and >= 0")
        _check(cfg.initial_posture_std == 0 or cfg.perturb_seed != 0, "initial_posture_std",
               "is drawn from the perturbation seed, which is 0 (none)")

    def _load_arm(self, cfg: WorldConfig) -> int:
        """The arm's body: the URDF as it is, or perturbed as drawn from ``perturb_seed``."""
        flags = pybullet.URDF_USE_INERTIA_FROM_FILE
        if cfg.perturb_seed == 0:
            return self.client.loadURDF(cfg.urdf_path, useFixedBase=True, flags=flags)
        with open(cfg.urdf_path) as f:
            text = f.read()
        self.perturbation = sample(text, cfg.perturb_seed, cfg.perturb_mass_rel,
                                   cfg.perturb_inertia_rel, cfg.perturb_com_shift_m)
        # meshes named relative to the original file are found from its directory
        self.client.setAdditionalSearchPath(os.path.dirname(os.path.abspath(cfg.urdf_path)))
        fd, path = tempfile.mkstemp(prefix="ric-perturbed-", suffix=".urdf")
        with os.fdopen(fd, "w") as f:
            f.write(perturbed_urdf(text, self.perturbation))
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
        zeros = [0.0] * self.m
        for _ in range(50):
            for j, qj in zip(self.joints, q):
                c.resetJointState(self.arm, j, float(qj), 0.0)
            e = self._p_start - self.ee_position()
            if np.linalg.norm(e) < 1e-12:
                return q
            J = np.array(c.calculateJacobian(self.arm, self.ee_index, [0.0, 0.0, 0.0],
                                             q.tolist(), zeros, zeros)[0])
            q = q + np.linalg.pinv(J) @ e
        _check(False, "initial_posture_std", "the noisy posture cannot keep the "
               "end-effector at its start (noise too large?)")

    def _free_dynamics(self, body: int) -> None:
        """No hidden damping, no velocity motors: torque control only."""
        c = self.client
        n = c.getNumJoints(body)
        for link in range(-1, n):
            c.changeDynamics(body, link, linearDamping=0.0, angularDamping=0.0,
                             jointDamping=0.0)
        c.setJointMotorControlArray(body, list(range(n)), pybullet.VELOCITY_CONTROL,
                                    forces=[0.0] * n)

    def ee_position(self) -> np.ndarray:
        """End-effector position (3,), world frame [m]."""
        return np.array(self.client.getLinkState(self.arm, self.ee_index,
                                                 computeForwardKinematics=True)[4])

    def handle_position(self) -> np.ndarray:
        """Crank handle position (3,), world frame [m]."""
        return np.array(self.client.getLinkState(self.crank, 1,
                                                 computeForwardKinematics=True)[4])

    def _add_crank(self) -> None:
        cfg, c = self.config, self.client
        p0 = self.ee_position()
        centre = (np.asarray(cfg.crank_centre, float) if cfg.crank_centre is not None
                  else self._p_start[:2] + np.array([cfg.crank_radius, 0.0]))
        self.crank_centre = centre
        to_ee = p0[:2] - centre
        # The crank joint angle is the handle's polar angle about the centre.
        phi0 = math.atan2(to_ee[1], to_ee[0])
        gap = abs(math.hypot(*to_ee) - cfg.crank_radius)
        _check(gap < 1e-6, "crank_centre",
               f"the initial end-effector is {math.hypot(*to_ee):.4f} m from the centre, "
               f"not the crank radius {cfg.crank_radius} m")
        fd, path = tempfile.mkstemp(prefix="ric-crank-", suffix=".urdf")
        with os.fdopen(fd, "w") as f:
            f.write(CRANK_URDF.format(mass=0.1, inertia=cfg.crank_inertia,
                                      radius=cfg.crank_radius, half=cfg.crank_radius / 2))
        try:
            self.crank = c.loadURDF(path, basePosition=[centre[0], centre[1], p0[2]],
                                    useFixedBase=True,
                                    flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        finally:
            os.unlink(path)
        self._free_dynamics(self.crank)
        c.resetJointState(self.crank, 0, phi0, 0.0)
        # Closed chain: end-effector point tied to the handle.
        self.constraint = c.createConstraint(
            self.arm, self.ee_index, self.crank, 1, pybullet.JOINT_POINT2POINT, [0, 0, 0],
            [0, 0, 0], [0, 0, 0])
        c.changeConstraint(self.constraint, maxForce=1e6)

    def reset(self) -> WorldState:
        """Back to the initial posture, at rest, time 0."""
        c = self.client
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
        """Apply joint torques ``tau`` (m,) [Nm] (clamped to the limits) for ``substeps``
        physics steps, friction re-evaluated at every one, and return the new state.

        ``crank_torque`` [Nm] is an external torque on the crank axis (a disturbance or a
        load), added to the crank's own friction."""
        get_states, get_state, set_array, set_one, step, _ = self._calls
        self.tau = self.clamp(np.asarray(tau, dtype=float))
        for _ in range(substeps):
            dq = np.array([s[1] for s in get_states(self.arm, self.joints)])
            set_array(self.arm, self.joints, pybullet.TORQUE_CONTROL,
                      forces=(self.tau - self.friction * dq).tolist())
            if self.crank is not None:
                friction = self.config.crank_friction
                # the crank's velocity is read only when there is friction to take from it
                w = get_state(self.crank, 0)[1] if friction else 0.0
                set_one(self.crank, 0, pybullet.TORQUE_CONTROL, force=crank_torque - friction * w)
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

    def state(self) -> WorldState:
        get_states, get_state = self._calls[:2]
        states = get_states(self.arm, self.joints)
        q = np.array([s[0] for s in states])
        dq = np.array([s[1] for s in states])
        ws = WorldState(self.t, q, dq, self.tau.copy())
        if self.crank is not None:
            pos, vel = get_state(self.crank, 0)[:2]
            ws.crank_angle, ws.crank_velocity = pos, vel
            ws.force = self.constraint_force()
        return ws

    def close(self) -> None:
        try:
            self.client.disconnect()
        except pybullet.error:
            pass
