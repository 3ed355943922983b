"""The 6-D pose task against independent computations: the orientation error against the
rotation it names, the angular Jacobian and drift against finite differences of the
end-effector's orientation, and the law's closed loop with the pose task (KUKA iiwa,
m = 7, l = 6) in every mode."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers import IIWA_EE, IIWA_URDF, iiwa_pose_gains
from oracles import rotation_vector

from ric_controller.law import MODES, ControlState, Target, torque_law
from ric_controller.model import RobotModel
from ric_controller.pose_task import PoseTask, orientation_error

RNG = np.random.default_rng(11)
Q0 = np.array([0.1, 0.6, -0.2, -1.2, 0.3, 0.8, 0.1])


@pytest.fixture(scope="module")
def iiwa():
    return RobotModel(IIWA_URDF, IIWA_EE, friction=0.5)


def random_rotation():
    q = RNG.normal(size=4)
    q /= np.linalg.norm(q)
    return pin.Quaternion(q[3], q[0], q[1], q[2]).toRotationMatrix()


def test_orientation_error_is_the_rotation_from_the_target_to_the_measured():
    for _ in range(50):
        R, R_d = random_rotation(), random_rotation()
        e = orientation_error(R, R_d)
        assert np.linalg.norm(e) <= np.pi + 1e-12
        np.testing.assert_allclose(pin.exp3(e) @ R_d, R, atol=1e-12)
    np.testing.assert_allclose(orientation_error(R_d, R_d), 0.0, atol=1e-12)


def test_angular_jacobian_and_drift_against_finite_differences(iiwa):
    eps = 1e-6
    for _ in range(5):
        q = Q0 + RNG.uniform(-0.3, 0.3, 7)
        dq = RNG.uniform(-1.0, 1.0, 7)
        t = iiwa.evaluate(q, dq)
        # ω from the change of orientation along dq: R(q + ε dq) = exp(ε ω) R(q)
        Rp = iiwa.evaluate(q + eps * dq, dq).R
        Rm = iiwa.evaluate(q - eps * dq, dq).R
        omega_fd = pin.log3(Rp @ Rm.T) / (2 * eps)
        np.testing.assert_allclose(t.J_w @ dq, omega_fd, atol=1e-7)
        # ω̇ at ddq = 0: the change of J_w(q) dq along the motion
        wp = iiwa.evaluate(q + eps * dq, dq).J_w @ dq
        wm = iiwa.evaluate(q - eps * dq, dq).J_w @ dq
        np.testing.assert_allclose(t.dJ_w_dq, (wp - wm) / (2 * eps), atol=1e-6)


def test_task_deviation_is_position_error_and_orientation_error(iiwa):
    task = PoseTask()
    q, dq = Q0, RNG.uniform(-1, 1, 7)
    t = iiwa.evaluate(q, dq)
    R_d = pin.exp3(RNG.normal(size=3) * 0.3) @ t.R
    p_d = t.p + [0.01, -0.02, 0.03]
    x_d = np.concatenate((p_d, rotation_vector(R_d)))
    tt = task.terms(t, dq, x_d, f_world=np.array([1.0, 2.0, 3.0]))
    dx = tt.x - x_d
    np.testing.assert_allclose(dx[:3], t.p - p_d, atol=1e-15)
    np.testing.assert_allclose(pin.exp3(dx[3:]) @ R_d, t.R, atol=1e-12)
    np.testing.assert_allclose(tt.xdot, np.concatenate((t.J @ dq, t.J_w @ dq)), atol=1e-15)
    np.testing.assert_array_equal(tt.f, [1.0, 2.0, 3.0, 0.0, 0.0, 0.0])
    assert tt.J.shape == (6, 7) and tt.dJ_dq.shape == (6,)


def pose_gains(mode):
    # M_e, B_e, K_e: one value on the position axes, one on the orientation axes
    diagonals = ([2.0] * 3 + [0.05] * 3, [80.0] * 3 + [2.0] * 3, [800.0] * 3 + [30.0] * 3)
    return iiwa_pose_gains(mode, *diagonals)


@pytest.mark.parametrize("mode", MODES)
def test_closed_loop_is_the_target_impedance_plus_the_leak_for_the_pose_task(iiwa, mode):
    task, g = PoseTask(), pose_gains(mode)
    leaks = []
    for _ in range(10):
        q, dq = Q0 + RNG.uniform(-0.3, 0.3, 7), RNG.uniform(-1, 1, 7)
        wrench = RNG.normal(size=6) * [5, 5, 5, 0.5, 0.5, 0.5]
        state = ControlState(q, dq, wrench)
        terms = iiwa.evaluate(q, dq)
        R_d = pin.exp3(RNG.normal(size=3) * 0.2) @ terms.R
        target = Target(
            x_d=np.concatenate((terms.p + RNG.normal(size=3) * 0.01, rotation_vector(R_d))),
            dx_d=RNG.normal(size=6) * 0.1,
            ddx_d=RNG.normal(size=6) * 0.1,
            q_d=Q0,
            dq_d=np.zeros(7),
            ddq_d=np.zeros(7),
        )
        tt = task.terms(terms, dq, target.x_d, f_world=wrench)
        parts = torque_law(terms, tt, tt.f, state, target, g)
        # the arm's own equation under τ and the wrench, solved independently of the law
        ddq = np.linalg.solve(terms.M, parts.tau - terms.h - tt.J.T @ tt.f)
        ddX = tt.J @ ddq + tt.dJ_dq
        residual = (
            g.M_e @ (ddX - target.ddx_d)
            + g.B_e @ (tt.xdot - target.dx_d)
            + g.K_e @ (tt.x - target.x_d)
            + tt.f
        )
        leak = g.M_e @ tt.J @ np.linalg.solve(terms.M, parts.tau_joint)
        np.testing.assert_allclose(residual, leak, atol=1e-8)
        leaks.append(np.abs(leak).max())
    if mode == "ric":
        assert max(leaks) > 1e-3  # the paper's projection is static only
    else:
        assert max(leaks) < 1e-8
