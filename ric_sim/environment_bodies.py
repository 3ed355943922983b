"""The environments of the arm's world in pybullet, each an object built from its folder
of ``config/environments/`` (:func:`ric_sim.environment.load_environment`) by the folder's
``kind`` (:data:`KINDS`, the same keys as :data:`ric_sim.environment.ENVIRONMENT_KINDS`),
so a new folder of a known kind (another wall) needs no code:

- ``crank`` (:class:`CrankEnvironment`): a free crank about a fixed vertical axis through
  ``crank_centre`` and the closed chain between its handle and the end-effector (the
  paper's experiment). The crank joint's angle is the polar angle φ of the handle about
  the centre, so the end-effector starts at crank angle π when the centre is the initial
  end-effector position + (radius, 0).
- ``free`` (:class:`FreeEnvironment`): nothing besides the arm.
- ``wall`` (:class:`WallEnvironment`): a fixed box, one face through ``wall_point`` facing
  ``wall_normal``.

The world calls an environment's :meth:`~WorldEnvironment.substep` before every physics
step, :meth:`~WorldEnvironment.measure` for every state and
:meth:`~WorldEnvironment.reset` after the arm's reset. No ROS here.
"""

from __future__ import annotations

import math

import numpy as np

from ric_msgs_py import robot_folders

from .arm import Arm
from .bullet import bind, bullet_client, free_dynamics, load_urdf_text, pybullet
from .environment import Environment, crank_urdf, load_environment
from .sensors import ConstraintForceSensor
from .world_config import ERR_CONFIG, WorldConfig, check


class WorldEnvironment:
    """What the arm is in: nothing here (the base of every kind).

    Attributes:
        folder: the environment folder it was built from.
        crank, constraint: the crank's body and its closed chain (None but in a crank).
        crank_centre: (2,) the crank axis's (x, y), world frame [m] (None but in a crank).
        wall: the wall's body (None but at a wall).
        resolved: {WorldConfig field: value} of what the folder supplied (the fields the
            world was given none of).
    """

    crank: int | None = None
    constraint: int | None = None
    crank_centre: np.ndarray | None = None
    wall: int | None = None

    def __init__(
        self, folder: Environment, client: bullet_client.BulletClient, arm: Arm, cfg: WorldConfig
    ) -> None:
        self.folder = folder
        self.resolved: dict = {}

    def substep(self, crank_torque: float) -> None:
        """Before a physics step: ``crank_torque`` [Nm] on the crank axis (where there is one)."""

    def measure(self, state) -> None:
        """What it measures into ``state`` (a :class:`ric_sim.world.WorldState`)."""

    def reset(self) -> None:
        """After the arm's reset to its initial posture."""


class FreeEnvironment(WorldEnvironment):
    """Free space: nothing besides the arm."""


def crank_nominal(folder: Environment) -> tuple[float, float]:
    """(radius [m], inertia [kg m²]) the folder's crank URDF is written for: the x offset
    of its ``crank_handle_joint`` and the ``izz`` of its ``crank_link``
    (:func:`ric_msgs_py.robot_folders.crank_nominal`, whence ``crank.radius`` has its
    default)."""
    try:
        return robot_folders.crank_nominal(folder.urdf)
    except ValueError:
        raise ValueError(
            ERR_CONFIG.format(
                name="environment",
                reason=f"the crank URDF of {folder.name!r} needs crank_link's inertia and "
                "crank_handle_joint's origin",
            )
        ) from None


class CrankEnvironment(WorldEnvironment):
    """The crank (radius ``crank_radius``, inertia ``crank_inertia``, each else the one
    its folder's URDF is written for; viscous friction ``crank_friction``; mass and the
    constraint's force limit: the folder's) at the height
    of the initial end-effector, its handle tied to the end-effector by a point-to-point
    constraint. It measures the crank angle φ [rad] (continuous), its rate and the force
    the end-effector exerts on the handle (world frame) into a state. ``radius`` [m] and
    ``inertia`` [kg m²]: as built."""

    def __init__(
        self, folder: Environment, client: bullet_client.BulletClient, arm: Arm, cfg: WorldConfig
    ) -> None:
        super().__init__(folder, client, arm, cfg)
        self.client, self.arm = client, arm
        self.friction = cfg.crank_friction
        radius, inertia = crank_nominal(folder)
        if cfg.crank_radius is None:
            self.resolved["crank_radius"] = radius
        else:
            radius = cfg.crank_radius
        if cfg.crank_inertia is None:
            self.resolved["crank_inertia"] = inertia
        else:
            inertia = cfg.crank_inertia
        self.radius, self.inertia = radius, inertia
        p0 = arm.ee_position()
        centre = (
            np.asarray(cfg.crank_centre, float)
            if cfg.crank_centre is not None
            else arm.p_start[:2] + np.array([radius, 0.0])
        )
        self.crank_centre = centre
        to_ee = p0[:2] - centre
        # The crank joint angle is the handle's polar angle about the centre.
        phi0 = math.atan2(to_ee[1], to_ee[0])
        gap = abs(math.hypot(*to_ee) - radius)
        check(
            gap < 1e-6,
            "crank_centre",
            f"the initial end-effector is {math.hypot(*to_ee):.4f} m from the centre, "
            f"not the crank radius {radius} m",
        )
        self.crank = crank = load_urdf_text(
            client,
            crank_urdf(folder, radius, inertia),
            "ric-crank-",
            basePosition=[centre[0], centre[1], p0[2]],
            useFixedBase=True,
            flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
        )
        free_dynamics(client, crank)
        client.resetJointState(crank, 0, phi0, 0.0)
        # Closed chain: end-effector point tied to the handle.
        self.constraint = client.createConstraint(
            arm.body,
            arm.ee_index,
            crank,
            1,
            pybullet.JOINT_POINT2POINT,
            [0, 0, 0],
            [0, 0, 0],
            [0, 0, 0],
        )
        client.changeConstraint(
            self.constraint, maxForce=float(folder.parameters["constraint_max_force"])
        )
        self.force_sensor = ConstraintForceSensor(client._client, self.constraint)
        self._get_state, self._set_torque = bind(
            client._client, pybullet.getJointState, pybullet.setJointMotorControl2
        )

    def handle_position(self) -> np.ndarray:
        """Crank handle position (3,), world frame [m]."""
        return np.array(self.client.getLinkState(self.crank, 1, computeForwardKinematics=True)[4])

    def substep(self, crank_torque: float) -> None:
        friction = self.friction
        # the crank's velocity is read only when there is friction to take from it
        w = self._get_state(self.crank, 0)[1] if friction else 0.0
        self._set_torque(self.crank, 0, pybullet.TORQUE_CONTROL, force=crank_torque - friction * w)

    def measure(self, state) -> None:
        state.crank_angle, state.crank_velocity = self._get_state(self.crank, 0)[:2]
        state.force = self.force_sensor.read()

    def reset(self) -> None:
        """The crank at the angle of the end-effector's position, at rest."""
        to_ee = self.arm.ee_position()[:2] - self.crank_centre
        self.client.resetJointState(self.crank, 0, math.atan2(to_ee[1], to_ee[0]), 0.0)


class WallEnvironment(WorldEnvironment):
    """A fixed box (half extents: the folder's) whose face through ``wall_point`` faces
    ``wall_normal``; ValueError (field ``wall_point``) when the arm starts inside it (the
    first step would fling it out)."""

    def __init__(
        self, folder: Environment, client: bullet_client.BulletClient, arm: Arm, cfg: WorldConfig
    ) -> None:
        super().__init__(folder, client, arm, cfg)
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
        quat = client.getQuaternionFromAxisAngle(axis.tolist(), angle)
        half = tuple(float(v) for v in folder.parameters["half_extents"])
        shape = client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half)
        visual = client.createVisualShape(pybullet.GEOM_BOX, halfExtents=half)
        self.wall = client.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=shape,
            baseVisualShapeIndex=visual,
            basePosition=(self.wall_point - half[2] * n).tolist(),
            baseOrientation=quat,
        )
        client.performCollisionDetection()
        inside = [
            (p[3], p[8]) for p in client.getClosestPoints(arm.body, self.wall, 0.0) if p[8] < -1e-4
        ]
        if inside:
            names = {j: name for name, j in arm.link_index.items()}
            link, depth = min(inside, key=lambda x: x[1])
            check(
                False,
                "wall_point",
                f"the arm at its initial posture is inside the wall "
                f"(link {names.get(link, link)!r} by {-depth * 1e3:.1f} mm)",
            )


# How each kind of environment (ric_sim.environment.ENVIRONMENT_KINDS) is built.
KINDS: dict[str, type[WorldEnvironment]] = {
    "crank": CrankEnvironment,
    "free": FreeEnvironment,
    "wall": WallEnvironment,
}


def build_environment(
    name: str, client: bullet_client.BulletClient, arm: Arm, cfg: WorldConfig
) -> WorldEnvironment:
    """The environment of the folder ``name`` around ``arm``; ValueError (field
    ``environment``) when the folder is wrong, or naming the field at fault."""
    try:
        folder = load_environment(name)
    except ValueError as exc:
        raise ValueError(ERR_CONFIG.format(name="environment", reason=exc)) from None
    return KINDS[folder.kind](folder, client, arm, cfg)
