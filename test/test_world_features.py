"""The simulator's disturbance, drives' gravity compensation and measurement delay, each
against the physics it should give."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from test_world_arms import make_world

from ric_sim.core import SimCore

Q_IIWA = np.deg2rad([10.0, 40.0, 0.0, -70.0, 0.0, 50.0, 0.0])
Q_PANDA = np.deg2rad([0.0, -30.0, 0.0, -120.0, 0.0, 90.0, 45.0])
DT = 0.001


def pin_model(world):
    model = pin.buildModelFromXML(world.config.urdf_text)
    return model, model.createData()


def test_the_disturbance_gives_the_arm_the_impulse_of_its_force_at_the_links_origin():
    """20 N on the elbow for 10 ms, gravity held by τ = g(q), no friction: the joint
    momentum M dq grows by J(origin)ᵀ F T (Pinocchio's Jacobian of the link's URDF origin,
    which pybullet's link frame, the centre of mass, is not)."""
    F = np.array([20.0, 0.0, 0.0])
    world = make_world(
        "iiwa_probe",
        q0=tuple(Q_IIWA),
        friction=0.0,
        disturbance_link="lbr_iiwa_link_4",
        disturbance_force=tuple(F),
        disturbance_start=0.005,
        disturbance_duration=0.010,
    )
    try:
        states = [world.state()] + [world.step(world.gravity_torque()) for _ in range(20)]
    finally:
        world.close()
    # the window: physics steps 5..14; each state reports the force of the step after it
    pushed = [k for k, s in enumerate(states) if np.any(s.disturbance)]
    assert pushed == list(range(5, 15))
    np.testing.assert_array_equal(states[5].disturbance, F)
    np.testing.assert_allclose(states[4].dq, 0.0, atol=1e-12)  # nothing before the window
    model, data = pin_model(world)
    frame = model.getFrameId("lbr_iiwa_link_4")
    J6 = pin.computeFrameJacobian(model, data, Q_IIWA, frame, pin.LOCAL_WORLD_ALIGNED)
    J = J6[:3]
    expected = J.T @ F * 0.010
    s = states[15]
    momentum = pin.crba(model, data, s.q)
    momentum = (np.triu(momentum) + np.triu(momentum, 1).T) @ s.dq
    tol = {"rtol": 0.02, "atol": 0.02 * np.abs(expected).max()}
    np.testing.assert_allclose(momentum, expected, **tol)
    # at the centre of mass r away instead (J_com = J − [r]× J_ω) it would not
    r = data.oMf[frame].rotation @ model.inertias[model.getJointId("lbr_iiwa_joint_4")].lever
    J_com = J - pin.skew(r) @ J6[3:]
    assert not np.allclose(J_com.T @ F * 0.010, expected, **tol)


def test_no_disturbance_reports_none():
    world = make_world("iiwa_probe", q0=tuple(Q_IIWA))
    try:
        assert not np.any(world.step(np.zeros(7)).disturbance)
    finally:
        world.close()


@pytest.mark.parametrize("drives", [True, False])
def test_with_the_drives_compensating_gravity_a_zero_command_holds_the_arm(drives):
    world = make_world("panda", q0=tuple(Q_PANDA), drive_gravity_compensation=drives)
    try:
        for _ in range(500):
            s = world.step(np.zeros(7))
    finally:
        world.close()
    moved = np.abs(s.q - Q_PANDA).max()
    if drives:
        assert moved < 1e-6
        np.testing.assert_array_equal(s.tau, 0.0)  # the effort published is the command
    else:
        assert moved > 0.05  # it falls


def test_the_effort_limits_clamp_the_command_before_the_drives_add_gravity():
    """From rest with the drives compensating, the first step's acceleration is
    M⁻¹ clamp(τ): g(q) cancels gravity exactly, whatever the clamp took off."""
    world = make_world("panda", q0=tuple(Q_PANDA), drive_gravity_compensation=True, friction=0.0)
    try:
        tau = np.array([0.0, 500.0, 0.0, -300.0, 0.0, 0.0, 0.0])
        s = world.step(tau)
        clamped = np.clip(tau, -world.effort_limits, world.effort_limits)
        np.testing.assert_array_equal(s.tau, clamped)
        model, data = pin_model(world)
        reduced = pin.buildReducedModel(
            model, [model.getJointId(n) for n in world.held_names], pin.neutral(model)
        )
        rdata = reduced.createData()
        M = pin.crba(reduced, rdata, Q_PANDA)
        M = np.triu(M) + np.triu(M, 1).T
        # (to the 1e-5 the held fingers' motors leave: they hold, not lock, them)
        ddq = np.linalg.solve(M, clamped)
        np.testing.assert_allclose(s.dq / DT, ddq, atol=1e-5 * np.abs(ddq).max())
    finally:
        world.close()


def test_a_delay_of_d_steps_publishes_the_states_of_d_steps_earlier():
    d = 3
    rng = np.random.default_rng(2)
    commands = rng.normal(0.0, 2.0, (12, 7))
    cores = {}
    for delay in (0, d):
        world = make_world(
            "iiwa_probe",
            q0=tuple(Q_IIWA),
            disturbance_link="lbr_iiwa_link_4",
            disturbance_force=(0.0, 5.0, 0.0),
            disturbance_start=0.004,
            disturbance_duration=0.004,
        )
        core = SimCore(world, 1000.0, 1, delay_steps=delay)
        published = [core.state]
        for tau in commands:
            published.append(core.answer(world.gravity_torque() + tau))
        cores[delay] = (core, published)
    (_, now), (core, late) = cores[0], cores[d]
    for k, s in enumerate(late):
        old = now[max(k - d, 0)]
        for name in ("q", "dq", "tau", "force", "torque"):
            np.testing.assert_array_equal(getattr(s, name), getattr(old, name), err_msg=name)
        # the disturbance is what the world applies at step k, not a measurement
        np.testing.assert_array_equal(s.disturbance, now[k].disturbance)
    assert not np.array_equal(late[-1].q, now[-1].q)
    s = core.reset()
    np.testing.assert_array_equal(s.q, Q_IIWA)
    core.answer(np.zeros(7))
    np.testing.assert_array_equal(core.state.q, Q_IIWA)  # the delay starts again from 0
    for c, _ in cores.values():
        c.world.close()
