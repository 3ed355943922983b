"""What the world measures, each a sensor reading pybullet after a step: the arm's joint
states (:class:`JointSensor`), the F/T sensor of a fixed joint (:class:`ForceTorqueSensor`,
the probe's) and the force of the crank's closed chain (:class:`ConstraintForceSensor`).
No ROS here; the readings are pybullet's own, their signs and frames pinned by the static
balances of test/test_world.py and test/test_world_ft.py."""

from __future__ import annotations

import numpy as np

from .bullet import GRAVITY, bind, bullet_client, pybullet
from .world_config import check


class JointSensor:
    """Positions, velocities and motor forces of a body's joints.

    Args:
        client: the pybullet client id.
        body: the arm's body.
        joints: the controlled joints' indices, in the order of q.
        held: the held joints' indices.
    """

    def __init__(self, client: int, body: int, joints: list, held: list) -> None:
        (self._get,) = bind(client, pybullet.getJointStates)
        self.body, self.joints, self.held = body, joints, held

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """(q (m,) [rad], dq (m,) [rad/s]) of the controlled joints."""
        states = self._get(self.body, self.joints)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def velocities(self) -> np.ndarray:
        """dq (m,) [rad/s] of the controlled joints."""
        return np.array([s[1] for s in self._get(self.body, self.joints)])

    def read_held(self) -> tuple[list, list, list]:
        """(positions, velocities, motor forces) of the held joints, in their order."""
        states = self._get(self.body, self.held)
        return [s[0] for s in states], [s[1] for s in states], [s[3] for s in states]


class ForceTorqueSensor:
    """pybullet's force/torque sensor of the fixed joint ``joint`` of ``body``.

    Attributes:
        index: the joint's index (its child link's index).
        frame: the name of its child link, the frame of the reading.
        mass: the child link's mass [kg] (the reading before the first step).

    Raises ValueError (field ``ft_joint``) when the body has no such joint.
    """

    def __init__(self, client: bullet_client.BulletClient, body: int, joint: str) -> None:
        self.client, self.body = client, body
        self.index, self.frame = -1, ""
        for j in range(client.getNumJoints(body)):
            info = client.getJointInfo(body, j)
            if info[1].decode() == joint:
                self.index, self.frame = j, info[12].decode()
        check(self.index >= 0, "ft_joint", f"the URDF has no joint {joint!r}")
        client.enableJointForceTorqueSensor(body, self.index, True)
        self.mass = client.getDynamicsInfo(body, self.index)[0]
        self._joint_state, self._link_state = bind(
            client._client, pybullet.getJointState, pybullet.getLinkState
        )

    def read(self, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """(force (3,) [N], torque (3,) [Nm]) the joint's parent side (the flange) exerts on
        its child (the probe), in the child link's frame, torque about its origin, after
        ``steps`` physics steps.

        pybullet's joint reaction of the last step is this wrench, in the child's link
        frame, moment about its centre of mass: for the probe (its centre of mass at its
        origin, no rotation) the probe's frame and centre. Before the first step (start,
        reset) there is no reaction yet: the tool at rest, −m Rᵀ g (the probe's centre of
        mass at its origin: no torque)."""
        if steps == 0:
            quat = self._link_state(self.body, self.index, computeForwardKinematics=True)[5]
            R = np.array(self.client.getMatrixFromQuaternion(quat)).reshape(3, 3)
            return -self.mass * (R.T @ np.array(GRAVITY)), np.zeros(3)
        r = self._joint_state(self.body, self.index)[2]
        return np.array(r[:3]), np.array(r[3:])


class ConstraintForceSensor:
    """The force a point-to-point constraint transmits (the crank's closed chain).

    pybullet's ``getConstraintState`` of the constraint (arm = parent, crank = child) is
    the force of the last step transmitted from the parent to the child: the force the
    end-effector exerts on the crank handle, world frame."""

    def __init__(self, client: int, constraint: int) -> None:
        (self._get,) = bind(client, pybullet.getConstraintState)
        self.constraint = constraint

    def read(self) -> np.ndarray:
        """The force (3,) [N], world frame, of the last step (zero before the first)."""
        return np.array(self._get(self.constraint)[:3])
