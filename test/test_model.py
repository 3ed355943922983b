"""Pinocchio model against pybullet's own dynamics and against finite differences."""

import numpy as np
import pytest
from conftest import PLANAR_URDF
from helpers import IIWA_EE, IIWA_URDF, BulletArm, planar_fk

from ric_controller.model import ERR_FRICTION, RobotModel

RNG = np.random.default_rng(7)


@pytest.fixture(scope="module")
def planar():
    return RobotModel(PLANAR_URDF, "ee", friction=0.0)


@pytest.fixture(scope="module")
def iiwa():
    return RobotModel(IIWA_URDF, IIWA_EE, friction=0.0)


def test_planar_description_matches_table_1(planar):
    assert planar.m == 4
    assert planar.joint_names == ("joint1", "joint2", "joint3", "joint4")
    np.testing.assert_array_equal(planar.effort_limits, [100.0] * 4)
    masses = [planar.model.inertias[i].mass for i in range(1, 5)]
    np.testing.assert_allclose(masses, [3.392, 3.392, 3.392, 1.92])
    coms = [planar.model.inertias[i].lever[0] for i in range(1, 5)]
    np.testing.assert_allclose(coms, [0.128, 0.128, 0.128, 0.1025])
    # Pinocchio stores inertia about the centre of mass.
    izz = [planar.model.inertias[i].inertia[2, 2] for i in range(1, 5)]
    np.testing.assert_allclose(izz, [0.29312, 0.29312, 0.29312, 0.011017])


def test_end_effector_position_matches_planar_kinematics(planar):
    for _ in range(20):
        q = RNG.uniform(-np.pi, np.pi, 4)
        t = planar.evaluate(q, np.zeros(4))
        np.testing.assert_allclose(t.p[:2], planar_fk(q), atol=1e-12)
        assert abs(t.p[2]) < 1e-12
    t = planar.evaluate(np.deg2rad([90.0, 30.0, -110.0, -40.0]), np.zeros(4))
    np.testing.assert_allclose(t.p[:2], planar_fk(np.deg2rad([90, 30, -110, -40])))


@pytest.mark.parametrize("which", ["planar", "iiwa"])
def test_mass_matrix_and_bias_match_pybullet(which, planar, iiwa):
    model, urdf = (planar, PLANAR_URDF) if which == "planar" else (iiwa, IIWA_URDF)
    arm = BulletArm(str(urdf))
    try:
        assert len(arm.joints) == model.m
        for _ in range(10):
            q = RNG.uniform(-2.0, 2.0, model.m)
            dq = RNG.uniform(-3.0, 3.0, model.m)
            ddq = RNG.uniform(-5.0, 5.0, model.m)
            t = model.evaluate(q, dq)
            np.testing.assert_allclose(t.M, arm.mass_matrix(q), atol=1e-8, rtol=0)
            np.testing.assert_allclose(
                t.h, arm.inverse_dynamics(q, dq, np.zeros(model.m)), atol=1e-8, rtol=0
            )
            np.testing.assert_allclose(
                model.inverse_dynamics(q, dq, ddq),
                arm.inverse_dynamics(q, dq, ddq),
                atol=1e-8,
                rtol=0,
            )
            np.testing.assert_allclose(t.M @ t.Minv, np.eye(model.m), atol=1e-9)
            np.testing.assert_allclose(t.M, t.M.T, atol=0)
    finally:
        arm.close()


@pytest.mark.parametrize("which", ["planar", "iiwa"])
def test_jacobian_and_drift_against_finite_differences(which, planar, iiwa):
    model = planar if which == "planar" else iiwa
    eps = 1e-6
    for _ in range(5):
        q = RNG.uniform(-2.0, 2.0, model.m)
        dq = RNG.uniform(-2.0, 2.0, model.m)
        t = model.evaluate(q, dq)
        J_fd = np.column_stack(
            [
                (model.evaluate(q + eps * e, dq).p - model.evaluate(q - eps * e, dq).p) / (2 * eps)
                for e in np.eye(model.m)
            ]
        )
        np.testing.assert_allclose(t.J, J_fd, atol=1e-8)
        # Along q(s) = q + s dq (so ddq = 0), d/ds [J(q(s)) dq] is the drift J̇ dq.
        d_fd = (
            model.evaluate(q + eps * dq, dq).J @ dq - model.evaluate(q - eps * dq, dq).J @ dq
        ) / (2 * eps)
        np.testing.assert_allclose(t.dJ_dq, d_fd, atol=1e-7)


def test_viscous_friction_enters_h():
    with_f = RobotModel(PLANAR_URDF, friction=10.0)
    without = RobotModel(PLANAR_URDF, friction=0.0)
    q, dq = RNG.uniform(-1, 1, 4), RNG.uniform(-1, 1, 4)
    np.testing.assert_allclose(
        with_f.evaluate(q, dq).h - without.evaluate(q, dq).h, 10.0 * dq, atol=1e-12
    )
    per_joint = RobotModel(PLANAR_URDF, friction=[1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(
        per_joint.evaluate(q, dq).h - without.evaluate(q, dq).h, [1, 2, 3, 4] * dq, atol=1e-12
    )


def test_gravity_gives_no_torque_in_the_horizontal_plane(planar):
    t = planar.evaluate(RNG.uniform(-2, 2, 4), np.zeros(4))
    np.testing.assert_allclose(t.h, 0.0, atol=1e-12)


def test_bad_frame_and_friction_are_refused():
    with pytest.raises(ValueError, match="no frame named 'tool0'"):
        RobotModel(PLANAR_URDF, "tool0")
    for bad in (-1.0, float("nan"), [1.0, 2.0]):
        with pytest.raises(ValueError) as exc:
            RobotModel(PLANAR_URDF, friction=bad)
        assert str(exc.value) == ERR_FRICTION.format(m=4)
