"""The pybullet crank world: rest, closed chain, force sign and frame, friction."""

import math

import numpy as np
import pytest
from conftest import PLANAR_URDF

from ric_controller.model import RobotModel
from ric_sim.world import ERR_CONFIG, CrankWorld, WorldConfig

URDF = str(PLANAR_URDF)


@pytest.fixture
def world():
    w = CrankWorld(WorldConfig(URDF))
    yield w
    w.close()


def set_state(world, q, dq):
    for j, qi, dqi in zip(world.joints, q, dq):
        world.client.resetJointState(world.arm, j, float(qi), float(dqi))


def test_initial_state_is_the_papers_posture_at_crank_angle_pi(world):
    s = world.state()
    np.testing.assert_allclose(np.rad2deg(s.q), [90.0, 30.0, -110.0, -40.0], atol=1e-12)
    assert s.crank_angle == pytest.approx(math.pi, abs=1e-12)
    np.testing.assert_allclose(world.crank_centre, world.ee_position()[:2] + [0.15, 0.0])
    np.testing.assert_allclose(world.ee_position(), world.handle_position(), atol=1e-12)


def test_zero_torque_keeps_the_arm_at_rest(world):
    for _ in range(1000):
        s = world.step(np.zeros(4))
    np.testing.assert_allclose(s.q, world.q0, atol=1e-6)
    np.testing.assert_allclose(s.dq, 0.0, atol=1e-5)
    assert abs(s.crank_angle - math.pi) < 1e-5


def test_pushed_crank_turns_with_the_arm_attached(world):
    worst_gap = 0.0
    for _ in range(1500):
        s = world.step(np.zeros(4), crank_torque=0.5)
        worst_gap = max(worst_gap, np.linalg.norm(world.ee_position() - world.handle_position()))
    assert s.crank_angle - math.pi > math.radians(30.0)
    assert np.abs(s.q - world.q0).max() > math.radians(5.0)  # the arm was dragged along
    assert worst_gap < 1e-4


def test_measured_force_matches_a_static_balance(world):
    """Arm torques Jᵀ F and a crank torque −(d × F) hold everything still exactly when the
    end-effector pushes the crank with F: the sensor must then read F, world frame."""
    model = RobotModel(URDF)
    for F in (np.array([3.0, -2.0, 0.0]), np.array([-5.0, 1.0, 0.0])):
        world.reset()
        terms = model.evaluate(world.q0, np.zeros(4))
        tau = terms.J[:2].T @ F[:2]
        d = terms.p[:2] - world.crank_centre
        crank_torque = d[0] * F[1] - d[1] * F[0]
        for _ in range(300):
            s = world.step(tau, crank_torque=-crank_torque)
        np.testing.assert_allclose(s.force, F, atol=1e-3 * np.abs(F).max())
        np.testing.assert_allclose(s.q, world.q0, atol=1e-5)


def test_friction_torque_is_minus_ten_dq():
    """One step from the same state with and without friction: M Δq̈ = −10 dq."""
    model = RobotModel(URDF, friction=0.0)
    q = np.deg2rad([80.0, 20.0, -100.0, -30.0])
    dq = np.array([0.5, -1.0, 0.8, 2.0])
    acc = {}
    for f in (10.0, 0.0):
        w = CrankWorld(WorldConfig(URDF, friction=f, with_crank=False, q0=tuple(q)))
        set_state(w, q, dq)
        s = w.step(np.zeros(4))
        acc[f] = (s.dq - dq) / w.config.time_step
        w.close()
    M = model.evaluate(q, dq).M
    np.testing.assert_allclose(M @ (acc[10.0] - acc[0.0]), -10.0 * dq, rtol=1e-6, atol=1e-6)


def test_torques_are_clamped_to_the_urdf_limits(world):
    s = world.step(np.array([500.0, -500.0, 20.0, 0.0]))
    np.testing.assert_array_equal(s.tau, [100.0, -100.0, 20.0, 0.0])


def test_reset_restores_the_initial_state(world):
    for _ in range(200):
        world.step(np.array([5.0, -3.0, 2.0, 1.0]))
    s = world.reset()
    np.testing.assert_array_equal(s.q, world.q0)
    np.testing.assert_array_equal(s.dq, 0.0)
    assert s.t == 0.0 and s.crank_angle == pytest.approx(math.pi)
    np.testing.assert_allclose(world.ee_position(), world.handle_position(), atol=1e-12)


def test_worlds_in_one_process_are_independent():
    a, b = CrankWorld(WorldConfig(URDF)), CrankWorld(WorldConfig(URDF))
    try:
        for _ in range(100):
            a.step(np.array([3.0, 0.0, 0.0, 0.0]))
        np.testing.assert_allclose(b.state().q, b.q0)
        assert np.abs(a.state().q - a.q0).max() > 1e-3
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize(
    "field,value,reason",
    [
        ("crank_radius", -0.1, "must be > 0 m"),
        ("time_step", 0.5, "must be in (0, 0.01] s"),
        ("urdf_path", "/nonexistent.urdf", "no file '/nonexistent.urdf'"),
        ("crank_centre", (0.0, 0.0), None),
    ],
)
def test_bad_world_parameters_name_the_parameter(field, value, reason):
    with pytest.raises(ValueError) as exc:
        CrankWorld(WorldConfig(**{"urdf_path": URDF, field: value}))
    assert str(exc.value).startswith(f"world parameter {field}: ")
    if reason:
        assert str(exc.value) == ERR_CONFIG.format(name=field, reason=reason)


def test_crank_friction_resists_the_cranks_motion():
    """The same push turns a crank with viscous friction less. The arm's joint friction,
    seen at the crank axis, is a damping of about 1 Nms/rad here, so a crank friction of
    1 Nms/rad should about halve the turn, and even 0.05 must show."""
    turned = {}
    for friction in (0.0, 0.05, 1.0):
        w = CrankWorld(WorldConfig(URDF, crank_friction=friction))
        try:
            for _ in range(1500):
                s = w.step(np.zeros(4), crank_torque=0.5)
            turned[friction] = s.crank_angle - math.pi
        finally:
            w.close()
    assert turned[0.0] > math.radians(30.0)
    assert turned[0.05] < 0.99 * turned[0.0]
    assert 0.0 < turned[1.0] < 0.8 * turned[0.0]
