"""Task coordinates (polar crank, Cartesian) and the equilibrium trajectory of eq. (19)."""

import math

import numpy as np
import pytest
from conftest import PLANAR_URDF

from ric_controller.model import RobotModel
from ric_controller.task import ERR_CENTRE, CartesianTask, PolarTask, unwrap_angle
from ric_controller.trajectory import ERR_TF, CrankTrajectory

RNG = np.random.default_rng(11)
Q0 = np.deg2rad([90.0, 30.0, -110.0, -40.0])


@pytest.fixture(scope="module")
def model():
    return RobotModel(PLANAR_URDF)


@pytest.fixture(scope="module")
def task(model):
    p0 = model.evaluate(Q0, np.zeros(4)).p
    return PolarTask(p0[:2] + np.array([0.15, 0.0]))


def test_initial_posture_is_at_crank_angle_pi(model, task):
    p0 = model.evaluate(Q0, np.zeros(4)).p
    x = task.coordinates(p0, math.pi)
    assert x[0] == pytest.approx(math.pi, abs=1e-12)
    assert x[1] == pytest.approx(0.15, abs=1e-12)


@pytest.mark.parametrize("make_task", ["polar", "cartesian"])
def test_task_jacobian_and_drift_against_finite_differences(model, task, make_task):
    tk = task if make_task == "polar" else CartesianTask(2)
    eps = 1e-6
    for _ in range(10):
        q = Q0 + RNG.uniform(-0.3, 0.3, 4)
        dq = RNG.uniform(-2.0, 2.0, 4)

        def x_of(qq):
            return tk.coordinates(model.evaluate(qq, dq).p, math.pi)

        def terms(qq):
            t = model.evaluate(qq, dq)
            return tk.evaluate(t.p, t.J, t.dJ_dq, dq, reference=np.array([math.pi, 0.15]))

        tt = terms(q)
        J_fd = np.column_stack(
            [(x_of(q + eps * e) - x_of(q - eps * e)) / (2 * eps) for e in np.eye(4)]
        )
        np.testing.assert_allclose(tt.J, J_fd, atol=1e-7)
        np.testing.assert_allclose(tt.xdot, tt.J @ dq, atol=1e-12)
        # Along q(s) = q + s·dq the task acceleration is the drift alone.
        drift_fd = (terms(q + eps * dq).xdot - terms(q - eps * dq).xdot) / (2 * eps)
        np.testing.assert_allclose(tt.dJ_dq, drift_fd, atol=1e-6)


def test_phi_unwraps_through_several_turns():
    task = PolarTask([0.0, 0.0])
    phi = task.coordinates(np.array([0.15, 0.0]), 0.0)[0]
    true = np.linspace(0.0, 3 * 2 * math.pi + 0.5, 2000)
    for a in true[1:]:
        p = 0.15 * np.array([math.cos(a), math.sin(a)])
        phi = task.coordinates(p, phi)[0]
    assert phi == pytest.approx(true[-1], abs=1e-9)
    # and backwards
    for a in true[::-1][1:]:
        p = 0.15 * np.array([math.cos(a), math.sin(a)])
        phi = task.coordinates(p, phi)[0]
    assert phi == pytest.approx(0.0, abs=1e-9)


def test_deviation_is_taken_on_the_branch_of_the_target(model):
    task = PolarTask([0.0, 0.0])
    # Just past −π (raw atan2 near −π) while the target sits just below +π.
    p = 0.15 * np.array([math.cos(math.pi + 0.01), math.sin(math.pi + 0.01)])
    x = task.coordinates(p, math.pi - 0.01)
    assert x[0] - (math.pi - 0.01) == pytest.approx(0.02, abs=1e-12)
    # −π + 0.1 ≡ π + 0.1 (mod 2π); nearest to 4π is 3π + 0.1.
    assert unwrap_angle(-math.pi + 0.1, 4 * math.pi) == pytest.approx(3 * math.pi + 0.1)


def test_the_reference_picks_the_branch_and_nothing_else():
    # φ taken from the previous φ: the same measurement must give the same bits whatever
    # reference on its branch (a re-answered state, the same lockstep run twice); a
    # reference + wrap(raw − reference) differs in the last bits and a chaotic run then
    # diverges from its twin.
    rng = np.random.default_rng(3)
    for _ in range(200):
        raw = rng.uniform(-math.pi, math.pi)
        turns = int(rng.integers(-3, 4))
        ref = raw + 2 * math.pi * turns + rng.uniform(-3.0, 3.0)
        phi = unwrap_angle(raw, ref)
        assert phi == raw + 2 * math.pi * turns
        assert unwrap_angle(raw, ref + 1e-3) == phi and unwrap_angle(raw, phi) == phi


def test_force_conversion_preserves_joint_torque(model, task):
    for _ in range(20):
        q = Q0 + RNG.uniform(-0.3, 0.3, 4)
        t = model.evaluate(q, np.zeros(4))
        tt = task.evaluate(t.p, t.J, t.dJ_dq, np.zeros(4))
        F = np.append(RNG.normal(size=2) * 20, 0.0)
        f_task = task.force_to_task(t.p, F)
        np.testing.assert_allclose(tt.J.T @ f_task, t.J[:2].T @ F[:2], atol=1e-10)
        np.testing.assert_allclose(task.force_to_world(t.p, f_task), F[:2], atol=1e-10)
    # A purely tangential push of 10 N at radius 0.15 m is a torque of 1.5 Nm.
    c = task.centre
    p = np.array([c[0] + 0.15, c[1], 0.0])
    np.testing.assert_allclose(task.force_to_task(p, np.array([0.0, 10.0, 0.0])), [1.5, 0.0])


def test_bad_centre_is_refused():
    with pytest.raises(ValueError) as exc:
        PolarTask([0.0, float("nan")])
    assert str(exc.value) == ERR_CENTRE.format(value=[0.0, float("nan")])


def test_trajectory_is_the_papers_polynomial():
    tr = CrankTrajectory(phi_0=0.0, r_0=0.15, t_f=2.0, turns=1.0)
    for t in np.linspace(0.0, 2.0, 41):
        tf = 2.0
        literal = (
            20 * math.pi * t**3 / tf**3 - 30 * math.pi * t**4 / tf**4 + 12 * math.pi * t**5 / tf**5
        )
        x, _, _ = tr.sample(t)
        assert x[0] == pytest.approx(literal, abs=1e-12)
        assert x[1] == 0.15


def test_trajectory_derivatives_against_finite_differences():
    tr = CrankTrajectory(phi_0=math.pi, r_0=0.15, t_f=2.0, turns=1.5, t_start=0.3)
    h = 1e-6
    for t in np.linspace(0.31, 2.29, 30):
        x, v, a = tr.sample(t)
        np.testing.assert_allclose(
            v, (tr.sample(t + h)[0] - tr.sample(t - h)[0]) / (2 * h), atol=1e-7
        )
        np.testing.assert_allclose(
            a, (tr.sample(t + h)[1] - tr.sample(t - h)[1]) / (2 * h), atol=1e-6
        )


def test_trajectory_rests_before_and_after():
    tr = CrankTrajectory(phi_0=math.pi, r_0=0.15, t_f=2.0, turns=1.0, t_start=1.0)
    for t, phi in ((0.0, math.pi), (1.0, math.pi), (3.0, 3 * math.pi), (9.0, 3 * math.pi)):
        x, v, a = tr.sample(t)
        assert x[0] == pytest.approx(phi)
        np.testing.assert_array_equal(v, 0.0)
        np.testing.assert_array_equal(a, 0.0)
    # Zero velocity and acceleration at both ends of the turn itself.
    for t in (1.0 + 1e-9, 3.0 - 1e-9):
        _, v, a = tr.sample(t)
        assert abs(v[0]) < 1e-6 and abs(a[0]) < 1e-5


def test_bad_duration_is_refused():
    for bad in (0.0, -1.0, float("inf")):
        with pytest.raises(ValueError) as exc:
            CrankTrajectory(0.0, 0.15, t_f=bad)
        assert str(exc.value) == ERR_TF.format(value=bad)


def test_force_given_to_evaluate_equals_force_to_task(model, task):
    t = model.evaluate(Q0, np.zeros(4))
    F = np.array([2.0, -7.0, 0.0])
    tt = task.evaluate(t.p, t.J, t.dJ_dq, np.zeros(4), f_world=F)
    np.testing.assert_allclose(tt.f, task.force_to_task(t.p, F), atol=1e-15)
