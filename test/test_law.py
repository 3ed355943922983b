"""The law of eq. (3)-(7): closed-loop impedance, resolved acceleration, singularities."""

import math

import numpy as np
import pytest
from conftest import PLANAR_URDF
from helpers import IIWA_EE, IIWA_URDF, expected_torque, paper_gains

from ric_controller.law import ERR_MODE, MODES, ControlState, Gains, Target, compute_torque
from ric_controller.model import RobotModel
from ric_controller.task import CartesianTask, PolarTask

RNG = np.random.default_rng(5)
Q0 = np.deg2rad([90.0, 30.0, -110.0, -40.0])


@pytest.fixture(scope="module")
def model():
    return RobotModel(PLANAR_URDF, friction=10.0)


@pytest.fixture(scope="module")
def task(model):
    p0 = model.evaluate(Q0, np.zeros(4)).p
    return PolarTask(p0[:2] + np.array([0.15, 0.0]))


def random_case(model, task):
    q = Q0 + RNG.uniform(-0.2, 0.2, 4)
    dq = RNG.uniform(-1.0, 1.0, 4)
    state = ControlState(q, dq, np.array([*RNG.normal(size=2) * 5.0, 0.0]))
    x_now = task.coordinates(model.evaluate(q, dq).p, math.pi)
    target = Target(
        x_d=x_now + RNG.normal(size=2) * [0.05, 0.002],
        dx_d=RNG.normal(size=2),
        ddx_d=RNG.normal(size=2),
        q_d=Q0,
        dq_d=RNG.normal(size=4) * 0.1,
        ddq_d=RNG.normal(size=4) * 0.1,
    )
    return state, target


@pytest.mark.parametrize("mode", MODES)
def test_torque_is_eq_3_to_7_with_the_projector_of_its_mode(model, task, mode):
    """Ties each mode to its projector: the law's τ and τ_joint against a computation
    from the projection module's own functions."""
    g = paper_gains(mode)
    for _ in range(20):
        state, target = random_case(model, task)
        parts = compute_torque(state, target, g, model, task)
        tau, tau_joint = expected_torque(model, task, state, target, g)
        assert np.abs(tau_joint).max() > 1e-2 or mode == "conventional"
        np.testing.assert_allclose(parts.tau_joint, tau_joint, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(parts.tau, tau, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("mode", MODES)
def test_closed_loop_is_the_target_impedance_plus_the_joint_leak(model, task, mode):
    g = paper_gains(mode)
    leaks = []
    for _ in range(20):
        state, target = random_case(model, task)
        parts = compute_torque(state, target, g, model, task)
        terms = model.evaluate(state.q, state.dq)
        tt = task.evaluate(terms.p, terms.J, terms.dJ_dq, state.dq, reference=target.x_d)
        f = task.force_to_task(terms.p, state.f_ext)
        # The arm's own equation (1) under τ, solved independently of the law.
        ddq = np.linalg.solve(terms.M, parts.tau - terms.h - tt.J.T @ f)
        np.testing.assert_allclose(ddq, parts.ddq, atol=1e-9)
        ddX = tt.J @ ddq + tt.dJ_dq
        dX = tt.x - target.x_d
        residual = g.M_e @ (ddX - target.ddx_d) + g.B_e @ (tt.xdot - target.dx_d) + g.K_e @ dX + f
        leak = g.M_e @ tt.J @ np.linalg.solve(terms.M, parts.tau_joint)
        np.testing.assert_allclose(residual, leak, atol=1e-9)
        # τ_joint is exactly eq. (7) with the acceleration the arm really has.
        dq_err, q_err = state.dq - target.dq_d, state.q - target.q_d
        if mode != "conventional":
            G = parts.Gamma
            expect = (
                -(G @ g.M_j_des) @ (ddq - target.ddq_d)
                - (G @ g.B_j_des) @ dq_err
                - (G @ g.K_j_des) @ q_err
            )
            np.testing.assert_allclose(parts.tau_joint, expect, atol=1e-9)
        np.testing.assert_allclose(
            parts.tau, parts.tau_effector + parts.tau_comp + parts.tau_joint, atol=1e-12
        )
        leaks.append(np.abs(leak).max())
    if mode == "ric":
        # The paper's projection is only static: its joint impedance does leak.
        assert max(leaks) > 1e-3
    else:
        assert max(leaks) < 1e-9


def test_ric_joint_torque_is_in_the_static_null_space(model, task):
    state, target = random_case(model, task)
    parts = compute_torque(state, target, paper_gains("ric"), model, task)
    terms = model.evaluate(state.q, state.dq)
    J = task.evaluate(terms.p, terms.J, terms.dJ_dq, state.dq).J
    np.testing.assert_allclose(np.linalg.pinv(J.T) @ parts.tau_joint, 0.0, atol=1e-9)  # (8)


def test_no_hidden_state(model, task):
    state, target = random_case(model, task)
    a = compute_torque(state, target, paper_gains("ric"), model, task).tau
    compute_torque(*random_case(model, task), paper_gains("consistent"), model, task)
    b = compute_torque(state, target, paper_gains("ric"), model, task).tau
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("mode", MODES)
def test_stretched_out_arm_gives_finite_torque(model, mode):
    """At q = 0 the planar Jacobian has rank 1: damping keeps the law finite."""
    task = CartesianTask(2)
    g = Gains.from_diagonals(
        [0.1, 0.1],
        [2.0, 2.0],
        [10.0, 10.0],
        [0.001] * 4,
        [0.2] * 4,
        [100.0] * 4,
        [50.0, 1.0, 1.0, 50.0],
        mode=mode,
        damping=1e-4,
    )
    q = np.zeros(4)
    state = ControlState(q, np.zeros(4), np.zeros(3))
    target = Target(np.array([1.2, 0.05]), np.zeros(2), np.zeros(2), q, np.zeros(4), np.zeros(4))
    parts = compute_torque(state, target, g, model, task)
    tau, _ = expected_torque(model, task, state, target, g)
    assert np.abs(tau).max() > 1.0  # the target is out of reach: the law pulls
    np.testing.assert_allclose(parts.tau, tau, rtol=1e-9, atol=1e-9)


def test_iiwa_with_a_cartesian_task():
    model = RobotModel(IIWA_URDF, IIWA_EE, friction=0.5)
    task = CartesianTask(3)
    m = model.m
    g = Gains(
        np.eye(3) * 2.0,
        np.eye(3) * 40.0,
        np.eye(3) * 400.0,
        np.eye(m) * 0.01,
        np.eye(m) * 1.0,
        np.eye(m) * 50.0,
        np.ones(m),
        mode="ric",
    )
    q = np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0])
    state = ControlState(q, RNG.normal(size=m) * 0.2, np.zeros(3))
    x = model.evaluate(q, state.dq).p
    target = Target(x + [0.01, 0.0, -0.01], np.zeros(3), np.zeros(3), q, np.zeros(m), np.zeros(m))
    parts = compute_torque(state, target, g, model, task)
    tau, tau_joint = expected_torque(model, task, state, target, g)
    np.testing.assert_allclose(parts.tau, tau, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(parts.tau_joint, tau_joint, rtol=1e-9, atol=1e-9)
    # J M⁻¹ τ_joint ≠ 0 but Jᵀ-pseudo-inverse of τ_joint vanishes, as for the planar arm.
    terms = model.evaluate(q, state.dq)
    np.testing.assert_allclose(np.linalg.pinv(terms.J.T) @ parts.tau_joint, 0.0, atol=1e-8)


@pytest.mark.parametrize(
    "field,value,message",
    [
        ("mode", "admittance", ERR_MODE.format(modes=MODES, value="admittance")),
        ("K_e", np.diag([-1.0, 10.0]), "K_e must have non-negative diagonal entries"),
        (
            "M_e",
            np.diag([0.0, 0.1]),
            "M_e must be positive definite (symmetric, every diagonal entry > 0)",
        ),
        ("B_j_des", np.eye(3), "B_j_des must be a finite (4, 4) matrix, got shape (3, 3)"),
        (
            "M_e",
            np.array([[0.1, 0.2], [0.2, 0.1]]),
            "M_e must be positive definite (symmetric, every diagonal entry > 0)",
        ),
        ("weight", np.array([1.0, np.nan, 1.0, 1.0]), "weight must be finite"),
        (
            "weight",
            np.array([1.0, 0.0, 1.0, 1.0]),
            "weight must be positive definite (symmetric, every diagonal entry > 0)",
        ),
        ("damping", -1.0, "singularity damping must be finite and >= 0, got -1.0"),
    ],
)
def test_invalid_gains_are_refused_with_the_reason(field, value, message):
    base = paper_gains()
    kwargs = {
        k: getattr(base, k)
        for k in ("M_e", "B_e", "K_e", "M_j_des", "B_j_des", "K_j_des", "weight", "mode", "damping")
    }
    kwargs[field] = value
    with pytest.raises(ValueError) as exc:
        Gains(**kwargs)
    assert str(exc.value) == message
