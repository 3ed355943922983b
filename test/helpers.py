"""Independent reference computations shared by the tests."""

from __future__ import annotations

import numpy as np
import pybullet
import pybullet_data
from pybullet_utils import bullet_client

IIWA_URDF = pybullet_data.getDataPath() + "/kuka_iiwa/model.urdf"
IIWA_EE = "lbr_iiwa_link_7"
LINK_LENGTHS = np.array([0.28, 0.28, 0.28, 0.25])


def planar_fk(q: np.ndarray, lengths=LINK_LENGTHS) -> np.ndarray:
    """Tip position (x, y) of a planar chain with relative joint angles ``q``."""
    angles = np.cumsum(q)
    return np.array([np.sum(lengths * np.cos(angles)), np.sum(lengths * np.sin(angles))])


class BulletArm:
    """An arm loaded in its own pybullet DIRECT client, for reference dynamics."""

    def __init__(self, urdf: str, gravity=(0.0, 0.0, -9.81)):
        self.client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self.client.setGravity(*gravity)
        self.body = self.client.loadURDF(
            urdf, useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE
        )
        self.joints = [
            j for j in range(self.client.getNumJoints(self.body))
            if self.client.getJointInfo(self.body, j)[2] != pybullet.JOINT_FIXED
        ]

    def mass_matrix(self, q) -> np.ndarray:
        return np.array(self.client.calculateMassMatrix(self.body, list(map(float, q))))

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        return np.array(self.client.calculateInverseDynamics(
            self.body, list(map(float, q)), list(map(float, dq)), list(map(float, ddq))))

    def close(self):
        self.client.disconnect()
