"""Independent reference computations shared by the tests."""

from __future__ import annotations

import numpy as np
import pybullet
import pybullet_data
from pybullet_utils import bullet_client

from ric_controller.law import Gains
from ric_controller.projection import consistent_projector, paper_projector

IIWA_URDF = pybullet_data.getDataPath() + "/kuka_iiwa/model.urdf"
IIWA_EE = "lbr_iiwa_link_7"
LINK_LENGTHS = np.array([0.28, 0.28, 0.28, 0.25])


def paper_gains(mode="ric", damping=0.0) -> Gains:
    """Table values of section 4."""
    return Gains.from_diagonals(
        M_e=[2.25e-3, 0.1],
        B_e=[0.45, 2.0],
        K_e=[22.5, 10.0],
        M_j_des=[0.001, 0.0001, 0.0001, 0.001],
        B_j_des=[2.0, 0.2, 0.2, 2.0],
        K_j_des=[1000.0, 100.0, 100.0, 1000.0],
        weight=[50.0, 1.0, 1.0, 50.0],
        mode=mode,
        damping=damping,
    )


def iiwa_pose_gains(mode, M_e, B_e, K_e) -> Gains:
    """Gains of a pose task (l = 6) on the iiwa (m = 7): the task's diagonals ``M_e``,
    ``B_e``, ``K_e`` (6,) as given, M_j* 0.01, B_j* 2, K_j* 50 on every joint, the fourth
    joint weighted 10 in eq. (16), no singularity damping."""
    return Gains.from_diagonals(
        M_e=M_e,
        B_e=B_e,
        K_e=K_e,
        M_j_des=[0.01] * 7,
        B_j_des=[2.0] * 7,
        K_j_des=[50.0] * 7,
        weight=[1, 1, 1, 10, 1, 1, 1],
        mode=mode,
        damping=0.0,
    )


def param_value(pv):
    """The Python value of a rcl_interfaces/ParameterValue."""
    return {
        1: pv.bool_value,
        2: pv.integer_value,
        3: pv.double_value,
        4: pv.string_value,
        8: list(pv.double_array_value),
    }.get(pv.type)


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
            j
            for j in range(self.client.getNumJoints(self.body))
            if self.client.getJointInfo(self.body, j)[2] != pybullet.JOINT_FIXED
        ]

    def mass_matrix(self, q) -> np.ndarray:
        return np.array(self.client.calculateMassMatrix(self.body, list(map(float, q))))

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        return np.array(
            self.client.calculateInverseDynamics(
                self.body, list(map(float, q)), list(map(float, dq)), list(map(float, ddq))
            )
        )

    def close(self):
        self.client.disconnect()


def expected_torque(model, task, state, target, g):
    """(τ, τ_joint) of eq. (3)-(7) computed here, independently of the law: eq. (4)-(5)
    with a plain (damped) inverse for Λ, Γ from :mod:`ric_controller.projection` (eq. (16)
    for ``ric``, the dynamically consistent projector for ``consistent``), and τ_joint of
    eq. (7) with the acceleration the arm's own equation (1) gives under the whole τ."""
    terms = model.evaluate(state.q, state.dq)
    tt = task.evaluate(terms.p, terms.J, terms.dJ_dq, state.dq, reference=target.x_d)
    f = task.force_to_task(terms.p, state.f_ext)
    J, M, h = tt.J, terms.M, terms.h
    l = J.shape[0]
    Lam = np.linalg.inv(J @ np.linalg.solve(M, J.T) + g.damping * np.eye(l))
    M_e_inv = np.linalg.inv(g.M_e)
    dX, ddX = tt.x - target.x_d, tt.xdot - target.dx_d
    tau_0 = J.T @ (
        Lam @ (M_e_inv @ (-g.K_e @ dX - g.B_e @ ddX) + target.ddx_d - tt.dJ_dq)
        + (np.eye(l) - Lam @ M_e_inv) @ f
    )  # eq. (4)
    tau_0 = tau_0 + J.T @ Lam @ J @ np.linalg.solve(M, h)  # eq. (5)
    if g.mode == "conventional":
        return tau_0, np.zeros(model.m)
    Gamma = (
        paper_projector(J, g.weight, g.damping)
        if g.mode == "ric"
        else consistent_projector(J, M, g.damping)
    )
    # M θ̈ + h + Jᵀ F = τ₀ + τ_joint,  τ_joint = −Γ(M_j* (θ̈ − θ̈_d) + B_j* dθ̇ + K_j* dθ)
    z = (
        g.B_j_des @ (state.dq - target.dq_d)
        + g.K_j_des @ (state.q - target.q_d)
        - g.M_j_des @ target.ddq_d
    )
    ddq = np.linalg.solve(M + Gamma @ g.M_j_des, tau_0 - h - J.T @ f - Gamma @ z)
    tau_joint = -Gamma @ (g.M_j_des @ ddq + z)
    return tau_0 + tau_joint, tau_joint
