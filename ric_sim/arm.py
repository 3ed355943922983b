"""The arm in a pybullet world: a fixed-base serial arm loaded from URDF text (the paper's
planar arm, a KUKA iiwa, a Franka Panda, ...), as it is or with a model error
(:mod:`ric_sim.perturb`), its controlled joints driven by torque with an explicit viscous
friction, every other movable joint (a gripper's fingers) held by a stiff position motor.
No ROS here beyond what ric_msgs_py loads.

Its initial posture is the world's ``q0``, or the nominal posture of its robot folder
(``config/robots/<name>/robot.yaml``, ``posture_deg`` by joint name), its end-effector the
world's ``ee_link`` or the folder's ``frames.tip``, its joint friction the world's
``friction`` or the folder's (``joints.<name>.friction``): the generic code holds no arm's
angles, link names or friction.
"""

from __future__ import annotations

import math
import os

import numpy as np

from ric_msgs_py import robot, robot_folders, urdf_files

from .bullet import bind, bullet_client, free_dynamics, load_urdf_text, pybullet
from .perturb import Perturbation, perturbed_urdf, sample
from .world_config import ERR_CONFIG, WorldConfig, check

# The hold of a joint the controller does not control (its model has it locked): a
# pybullet position motor solved with the contact constraints, asked to cancel the whole
# position error in one step (gain 1) and the whole velocity (gain 1), with up to this
# force [Nm] or [N] whatever the URDF's effort limit: a drive holds a locked joint, its
# limit is the controlled joints'. The run's held_joint_excursion_deg says how well.
HOLD_POSITION_GAIN = 1.0
HOLD_VELOCITY_GAIN = 1.0
HOLD_FORCE = 1e5


def robot_folder_of(urdf_path: str) -> robot_folders.RobotFolder | None:
    """The robot folder of ``config/robots/`` whose URDF is the file ``urdf_path``
    (symbolic links followed), or None: the rule both nodes take an arm's defaults by
    (:func:`ric_msgs_py.robot_folders.folder_of`)."""
    return robot_folders.folder_of(urdf_path) if urdf_path else None


def _folder_value(urdf_path: str, field: str, key: str, joint_names=()):
    """The default the robot folder of ``urdf_path`` gives ``key``
    (:func:`ric_msgs_py.robot_folders.folder_default`); ValueError (``field``) where it
    gives none."""
    folder = robot_folder_of(urdf_path)
    got = robot_folders.folder_default(folder, key, tuple(joint_names), urdf_path)
    check("required" not in got, field, got.get("required", ""))
    return got["default"]


def folder_posture(urdf_path: str, joint_names: list) -> np.ndarray:
    """(m,) [rad]: the ``posture_deg`` of the robot folder of ``urdf_path``, in the order
    of ``joint_names``. ValueError (field ``q0``) when no folder has that URDF or its
    posture lacks a joint."""
    return np.deg2rad(_folder_value(urdf_path, "q0", "posture_deg", joint_names))


def folder_friction(urdf_path: str, joint_names: list) -> np.ndarray:
    """(m,) [Nms/rad]: the per-joint ``friction`` (``joints.<name>.friction``) of the robot
    folder of ``urdf_path``, in the order of ``joint_names`` (the world takes one per
    joint; the nodes' ``friction`` parameter, one value, takes it where all are one).
    ValueError (field ``friction``) when no folder has that URDF or it gives no friction
    for a joint."""
    folder = robot_folder_of(urdf_path)
    missing = robot_folders.folder_default(folder, "friction", tuple(joint_names), urdf_path)
    why = missing.get("required", "")
    check(folder is not None and "gives none" not in why, "friction", why)
    assert folder is not None  # check raised
    return np.array([float(folder.joints[n]["friction"]) for n in joint_names])


def folder_tip(urdf_path: str) -> str:
    """The end-effector link (``frames.tip``) of the robot folder of ``urdf_path``;
    ValueError (field ``ee_link``) when no folder has that URDF."""
    return _folder_value(urdf_path, "ee_link", "tip")


class Arm:
    """The arm's body in ``client``, at its initial posture, at rest.

    Attributes:
        body: the pybullet body.
        urdf: the URDF text as loaded, unperturbed (its joints).
        perturbation: the model error drawn from ``perturb_seed`` (None without).
        joint_names, joints: the controlled joints' names and indices, in the order of q.
        held_names, held, held_q: the held joints' names, indices and positions.
        dofs: every movable joint's index, in pybullet's order; ``dof_of``: each
            controlled joint's place among them.
        joint_limits: (m, 2) [rad] the controlled joints' URDF limits (lower > upper: none).
        link_index: {link name: index} of the links a joint moves (not the fixed base).
        ee_link, ee_index: the end-effector link's name and index.
        effort_limits: (m,) torque limits [Nm]; friction: (m,) the simulated viscous
            friction [Nms/rad] (``friction`` times ``friction_scale``).
        q0: (m,) the initial posture [rad] (with ``initial_posture_std``: the noisy one).
        p_start: (3,) where the nominal ``q0`` puts the end-effector, world frame [m].
        friction_step_factor: dt λ_max(M(q0)⁻¹ B) (:meth:`_friction_step_factor`).
        resolved: {WorldConfig field: value} of what the robot folder supplied (the
            fields the world was given none of: ``q0`` (nominal), ``ee_link``,
            ``friction`` (per joint, unscaled)).
    """

    def __init__(self, client: bullet_client.BulletClient, config: WorldConfig) -> None:
        self.client, self.config = client, config
        self.resolved: dict = {}
        self.perturbation: Perturbation | None = None
        self.body = self._load(config)
        self._find_joints(config)
        m = len(self.joints)
        self.effort_limits = np.array(
            config.effort_limits if config.effort_limits is not None else self._urdf_efforts,
            dtype=float,
        )
        check(
            self.effort_limits.shape == (m,) and np.all(self.effort_limits > 0),
            "effort_limits",
            f"need {m} positive values (one per controlled joint), got {self.effort_limits.size}",
        )
        friction = config.friction
        if friction is None:
            friction = tuple(folder_friction(config.urdf_path, self.joint_names).tolist())
            self.resolved["friction"] = friction
        self.friction = config.friction_scale * np.broadcast_to(np.asarray(friction, float), (m,))
        check(
            np.all(np.isfinite(self.friction)) and np.all(self.friction >= 0),
            "friction",
            "must be finite and >= 0",
        )
        if config.q0 is None:
            self.q0 = folder_posture(config.urdf_path, self.joint_names)
            self.resolved["q0"] = tuple(float(v) for v in self.q0)
        else:
            self.q0 = np.asarray(config.q0, dtype=float)
        self._check_posture()
        free_dynamics(client, self.body)
        self._hold_joints()
        for j, q in zip(self.joints, self.q0):
            client.resetJointState(self.body, j, float(q), 0.0)
        self.friction_step_factor = self._friction_step_factor(config)
        self.p_start = self.ee_position()  # where q0 puts the end-effector
        if config.initial_posture_std > 0:
            self.q0 = self._noisy_start(config)
        self._drive_gravity = bool(config.drive_gravity_compensation)
        self._get_states, self._set_torques, self._inverse_dynamics = bind(
            client._client,
            pybullet.getJointStates,
            pybullet.setJointMotorControlArray,
            pybullet.calculateInverseDynamics,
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

    def _load(self, cfg: WorldConfig) -> int:
        """The arm's body: the URDF (``urdf_text``, else the file) as it is, or perturbed as
        drawn from ``perturb_seed``."""
        self.urdf = text = self._text(cfg)
        if cfg.perturb_seed != 0:
            self.perturbation = perturbation = sample(
                text,
                cfg.perturb_seed,
                cfg.perturb_mass_rel,
                cfg.perturb_inertia_rel,
                cfg.perturb_com_shift_m,
            )
            text = perturbed_urdf(text, perturbation)
        return load_urdf_text(
            self.client,
            text,
            "ric-arm-",
            useFixedBase=True,
            flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
        )

    def _find_joints(self, cfg: WorldConfig) -> None:
        """The joints and links of the Attributes, from pybullet's joint table and the
        selection both nodes make (ric_msgs_py.robot: every revolute or continuous joint
        that mimics none, by default)."""
        c = self.client
        movable, revolute, info_of = [], [], {}
        self.link_index = {}
        for j in range(c.getNumJoints(self.body)):
            info = c.getJointInfo(self.body, j)
            name = info[1].decode()
            info_of[name] = info
            self.link_index[info[12].decode()] = j
            if info[2] in (pybullet.JOINT_REVOLUTE, pybullet.JOINT_PRISMATIC):
                movable.append(name)
                if info[2] == pybullet.JOINT_REVOLUTE:
                    revolute.append(name)
        try:
            names = list(robot.controlled_joints(self.urdf, cfg.controlled_joints))
            given = dict(cfg.held_positions) or robot.held_positions(self.urdf, names)
        except ValueError as exc:
            check(False, "controlled_joints", str(exc).removeprefix("controlled_joints: "))
        for name in names:
            check(
                name in revolute,
                "controlled_joints",
                f"{name!r} is no revolute joint of the URDF; revolute: {revolute}",
            )
        check(len(set(names)) == len(names), "controlled_joints", "names a joint twice")
        self.joint_names = list(names)
        self.joints = [info_of[n][0] for n in names]
        self._urdf_efforts = [info_of[n][10] for n in names]
        self.held_names = [n for n in movable if n not in names]
        self.held = [info_of[n][0] for n in self.held_names]
        self.held_q = [float(given[n]) for n in self.held_names]
        self.dofs = [info_of[n][0] for n in movable]
        self.dof_of = [movable.index(n) for n in names]
        self.joint_limits = np.array([info_of[n][8:10] for n in names], dtype=float)
        self.ee_link = cfg.ee_link or folder_tip(cfg.urdf_path)
        if not cfg.ee_link:
            self.resolved["ee_link"] = self.ee_link
        check(
            self.ee_link in self.link_index,
            "ee_link",
            f"the URDF has no link named {self.ee_link!r}",
        )
        self.ee_index = self.link_index[self.ee_link]

    def _check_posture(self) -> None:
        """q0: one finite angle per controlled joint, within the joint's limits."""
        m = len(self.joints)
        check(
            self.q0.shape == (m,) and np.all(np.isfinite(self.q0)),
            "q0",
            f"need {m} finite joint angles (one per controlled joint: "
            f"{', '.join(self.joint_names)}), got {self.q0.size}",
        )
        lo, hi = self.joint_limits[:, 0], self.joint_limits[:, 1]
        limited = lo <= hi  # pybullet gives lower > upper for a continuous joint
        outside = limited & ((self.q0 < lo - 1e-9) | (self.q0 > hi + 1e-9))
        for i in np.flatnonzero(outside)[:1]:
            check(
                False,
                "q0",
                f"joint {self.joint_names[i]!r} starts at {math.degrees(self.q0[i]):.3f} deg, "
                f"outside its limits [{math.degrees(lo[i]):.3f}, {math.degrees(hi[i]):.3f}] "
                "deg; choose an angle within them",
            )

    def _friction_step_factor(self, cfg: WorldConfig) -> float:
        """dt λ_max(M(q0)⁻¹ B): the explicit friction −b dq of a physics step (pybullet's
        semi-implicit Euler) scales the velocity by I − dt M⁻¹ B, stable only while this
        is < 2; a light wrist (the iiwa's last link) breaks that with the planar arm's
        10 Nms/rad at 1 ms. Above 1 (a margin: M changes with q) the node warns."""
        if not np.count_nonzero(self.friction):
            return 0.0
        M = np.array(self.client.calculateMassMatrix(self.body, self.all_positions(self.q0)))
        M = M[np.ix_(self.dof_of, self.dof_of)]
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
            c.resetJointState(self.body, j, q, 0.0)
        c.setJointMotorControlArray(
            self.body,
            self.held,
            pybullet.POSITION_CONTROL,
            targetPositions=self.held_q,
            targetVelocities=[0.0] * len(self.held),
            forces=[HOLD_FORCE] * len(self.held),
            positionGains=[HOLD_POSITION_GAIN] * len(self.held),
            velocityGains=[HOLD_VELOCITY_GAIN] * len(self.held),
        )

    def _noisy_start(self, cfg: WorldConfig) -> np.ndarray:
        """q0 (m,) plus a normal noise drawn from ``perturb_seed`` (a stream apart from the
        inertial draws), then moved back along the self-motion until the end-effector is at
        its nominal start (Newton steps on the position Jacobian's pseudo-inverse)."""
        c = self.client
        rng = np.random.default_rng((cfg.perturb_seed, 1))
        q = self.q0 + rng.normal(0.0, cfg.initial_posture_std, len(self.joints))
        zeros = [0.0] * len(self.dofs)
        for _ in range(50):
            for j, qj in zip(self.joints, q):
                c.resetJointState(self.body, j, float(qj), 0.0)
            e = self.p_start - self.ee_position()
            if np.linalg.norm(e) < 1e-12:
                return q
            J = np.array(
                c.calculateJacobian(
                    self.body, self.ee_index, [0.0, 0.0, 0.0], self.all_positions(q), zeros, zeros
                )[0]
            )
            J = J[:, self.dof_of]
            q = q + np.linalg.pinv(J) @ e
        raise ValueError(
            ERR_CONFIG.format(
                name="initial_posture_std",
                reason="the noisy posture cannot keep the "
                "end-effector at its start (noise too large?)",
            )
        )

    def all_positions(self, q) -> list:
        """Positions of every movable joint (pybullet's order, as its dynamics calls take
        them) with the controlled joints at ``q`` (m,) and the held at their values."""
        out = [0.0] * len(self.dofs)
        for j, v in zip(self.held, self.held_q):
            out[self.dofs.index(j)] = v
        for i, v in zip(self.dof_of, q):
            out[i] = float(v)
        return out

    def ee_position(self) -> np.ndarray:
        """End-effector position (3,), world frame [m]."""
        return np.array(
            self.client.getLinkState(self.body, self.ee_index, computeForwardKinematics=True)[4]
        )

    def gravity_torque(self) -> np.ndarray:
        """g(q) (m,) [Nm] of the controlled joints at the current posture (every movable
        joint where it is), from pybullet's inverse dynamics at dq = ddq = 0."""
        q = [s[0] for s in self._get_states(self.body, self.dofs)]
        zeros = [0.0] * len(q)
        g = self._inverse_dynamics(self.body, q, zeros, zeros)
        return np.array([g[i] for i in self.dof_of])

    def reset(self) -> None:
        """Every joint at its initial position, at rest."""
        c = self.client
        for j, q in zip(self.held, self.held_q):
            c.resetJointState(self.body, j, q, 0.0)
        for j, q in zip(self.joints, self.q0):
            c.resetJointState(self.body, j, float(q), 0.0)

    def clamp(self, tau: np.ndarray) -> np.ndarray:
        """``tau`` (m,) [Nm] within ±``effort_limits``."""
        # as np.clip, without its wrapper's cost (this runs twice per step)
        return np.minimum(np.maximum(tau, -self.effort_limits), self.effort_limits)

    def drive(self, tau: np.ndarray, dq: np.ndarray) -> None:
        """The motors' torques of the next physics step: ``tau`` (m,) [Nm] minus the
        friction at ``dq`` (m,) [rad/s], plus g(q) with ``drive_gravity_compensation``."""
        forces = tau - self.friction * dq
        if self._drive_gravity:
            forces = forces + self.gravity_torque()
        self._set_torques(self.body, self.joints, pybullet.TORQUE_CONTROL, forces=forces.tolist())
