"""The probe's F/T sensor (pybullet's joint force/torque sensor of ric_probe_joint): sign,
frame and moment point pinned by static balances. The reading is the wrench the flange
exerts on the probe, in the probe's frame, torque about its centre: F_ext − m Rᵀ g."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet
import pytest
from test_world_arms import PROBE, make_world

from ric_msgs_py import robot

G = np.array([0.0, 0.0, -9.81])
Q0 = np.deg2rad([20.0, 50.0, -30.0, -80.0, 40.0, 60.0, -20.0])  # the probe tilted


def probe_pose(world) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), R (3, 3)) of the probe from Pinocchio (independent of pybullet)."""
    model = pin.buildModelFromXML(world.config.urdf_text)
    data = model.createData()
    pin.framesForwardKinematics(model, data, world.state().q)
    oMf = data.oMf[model.getFrameId(robot.PROBE_LINK)]
    return oMf.translation.copy(), oMf.rotation.copy()


def hold(world, steps: int, extra=lambda: np.zeros(7), before_step=None):
    """Steps with τ = g(q) + extra() (the arm held where it is); the last state."""
    for _ in range(steps):
        if before_step is not None:
            before_step()
        s = world.step(world.gravity_torque() + extra())
    return s


@pytest.fixture
def iiwa():
    w = make_world("iiwa_probe", q0=tuple(Q0))
    yield w
    w.close()


def test_the_probe_hanging_free_reads_minus_m_RT_g(iiwa):
    assert iiwa.wrench_frame == robot.PROBE_LINK
    _, R = probe_pose(iiwa)
    expected = -PROBE.mass * R.T @ G
    s0 = iiwa.state()  # before any physics step: the tool at rest, computed
    np.testing.assert_allclose(s0.force, expected, atol=1e-9)
    s = hold(iiwa, 50)
    np.testing.assert_allclose(s.q, Q0, atol=1e-6)  # static
    np.testing.assert_allclose(s.force, expected, atol=1e-6)
    np.testing.assert_allclose(s.torque, 0.0, atol=1e-6)  # the weight acts at the centre
    assert abs(np.linalg.norm(s.force) - PROBE.mass * 9.81) < 1e-6
    # the frame is the probe's, not the world's: tilted, the two differ
    assert np.linalg.norm(expected - (-PROBE.mass * G)) > 0.5


def test_a_push_off_the_centre_reads_minus_the_push_and_its_moment_about_the_centre(iiwa):
    """An external force F on the probe at a point d off its centre, the arm holding still
    (τ = g − J(point)ᵀ F): the flange holds the probe against F and its weight, so it
    exerts −F − m g, with moment −d × F about the centre (probe frame)."""
    c = iiwa.client
    centre, R = probe_pose(iiwa)
    F = np.array([4.0, -3.0, 2.0])
    d_local = np.array([0.0, 0.015, 0.01])  # probe frame, from its centre
    d = R @ d_local
    J = np.array(
        c.calculateJacobian(
            iiwa.arm, iiwa.ft_index, d_local.tolist(), iiwa.all_positions(Q0), [0.0] * 7, [0.0] * 7
        )[0]
    )

    def push():
        c.applyExternalForce(
            iiwa.arm, iiwa.ft_index, F.tolist(), (centre + d).tolist(), pybullet.WORLD_FRAME
        )

    s = hold(iiwa, 50, lambda: -J.T @ F, before_step=push)
    np.testing.assert_allclose(s.q, Q0, atol=1e-6)
    np.testing.assert_allclose(s.force, R.T @ (-F - PROBE.mass * G), atol=1e-5)
    np.testing.assert_allclose(s.torque, R.T @ -np.cross(d, F), atol=1e-6)


def test_the_probe_pressed_against_the_wall_reads_the_push_and_the_tool_weight():
    """The arm pushes the probe into the wall with F (τ = g + J(centre)ᵀ F): at rest the
    wall pushes back −F through the centre, the flange exerts F − m g on the probe."""
    free = make_world("iiwa_probe", q0=tuple(Q0))
    centre, R = probe_pose(free)
    free.close()
    n = -R[:, 2]  # the probe points into the wall (the rest of the arm behind it)
    world = make_world(
        "iiwa_probe",
        q0=tuple(Q0),
        environment="wall",
        wall_point=tuple(centre - PROBE.radius * n),
        wall_normal=tuple(n),
    )
    try:
        F = -8.0 * n  # into the wall
        J = np.array(
            world.client.calculateJacobian(
                world.arm,
                world.ft_index,
                [0.0, 0.0, 0.0],
                world.all_positions(Q0),
                [0.0] * 7,
                [0.0] * 7,
            )[0]
        )
        s = hold(world, 1000, lambda: J.T @ F)
        # pressed, at rest (but a slow drift along the self-motion, which nothing holds)
        np.testing.assert_allclose(s.dq, 0.0, atol=1e-4)
        np.testing.assert_allclose(s.force, R.T @ (F - PROBE.mass * G), atol=1e-3)
        np.testing.assert_allclose(s.torque, 0.0, atol=1e-4)
        contact = world.client.getContactPoints(world.arm, world.wall)
        assert [p[3] for p in contact] == [world.ft_index]  # the probe alone touches
        assert sum(p[9] for p in contact) == pytest.approx(8.0, rel=1e-3)  # normal force
        depth = np.dot(world.ee_position() - centre, -n)
        assert 0.0 <= depth < 1e-3, depth  # into the wall by less than a millimetre
    finally:
        world.close()


def test_without_a_probe_the_free_world_reads_a_zero_wrench_in_the_world_frame():
    world = make_world("panda", q0=tuple(np.deg2rad([0, -30, 0, -120, 0, 90, 45])))
    try:
        assert world.wrench_frame == "world" and world.ft_index == -1
        s = world.step(np.zeros(7))
        np.testing.assert_array_equal(s.force, 0.0)
        np.testing.assert_array_equal(s.torque, 0.0)
    finally:
        world.close()


def test_the_wall_is_a_fixed_box_behind_its_surface():
    n = np.array([0.0, -1.0, 0.0])
    world = make_world(
        "iiwa_probe", environment="wall", wall_point=(0.1, 0.7, 0.5), wall_normal=tuple(n)
    )
    try:
        c = world.client
        lo, hi = map(np.array, c.getAABB(world.wall))
        np.testing.assert_allclose(lo, [-0.4, 0.7, 0.0], atol=1e-3)
        np.testing.assert_allclose(hi, [0.6, 0.75, 1.0], atol=1e-3)
        assert c.getDynamicsInfo(world.wall, -1)[0] == 0.0  # fixed
    finally:
        world.close()


def test_an_arm_that_starts_inside_the_wall_is_refused():
    with pytest.raises(
        ValueError,
        match="^world parameter wall_point: the arm at its initial posture is inside the wall",
    ):
        make_world(
            "iiwa_probe",
            environment="wall",
            wall_point=(0.0, 0.0, 0.5),
            wall_normal=(1.0, 0.0, 0.0),
        )
