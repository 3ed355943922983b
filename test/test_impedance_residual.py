"""The end-effector impedance residual M_e dẌ + B_e dẊ + K_e dX + F_ext on synthetic
trajectories whose residual is known in closed form, and the series a run is measured
from."""

import numpy as np

import ric_msgs_py as contract
from ric_bringup.analysis.metrics import impedance_residual
from ric_bringup.record.monitor import series_from_records

CTL = {"M_e": [2.25e-3, 0.1], "B_e": [0.45, 2.0], "K_e": [22.5, 10.0]}


def series_of(t, dX, d_xdot, f_task):
    """A recorded task series with deviation dX (K, 2) and its rate d_xdot; X_d and Ẋ_d
    are made up (the residual depends on the deviations only)."""
    x_d = np.column_stack([np.pi + 0.3 * t + 2.0 * t**2, 0.15 + 0.01 * t**2])
    dx_d = np.column_stack([0.3 + 4.0 * t, 0.02 * t])
    return {
        "task_t": t,
        "x": x_d + dX,
        "x_d": x_d,
        "dx": dX,
        "xdot": dx_d + d_xdot,
        "dx_d": dx_d,
        "f_task": f_task,
    }


def test_residual_of_a_quadratic_deviation_is_exact():
    """dX = ½αt² + βt + γ: dẊ is linear, so the differences are exact (also across a skipped
    state and at the ends) and the residual is M_e α + B_e (αt + β) + K_e dX + F."""
    t = np.delete(np.arange(0, 501) * 1e-3, [7, 200, 201])  # states the controller skipped
    a, b, c = np.array([3.0, -0.5]), np.array([-0.2, 0.01]), np.array([0.01, -0.002])
    T = t[:, None]
    dX = 0.5 * a * T**2 + b * T + c
    d_xdot = a * T + b
    f = np.column_stack([0.05 * np.sin(7 * t), 1.0 + 0 * t])
    M, B, K = (np.array(CTL[k]) for k in ("M_e", "B_e", "K_e"))
    expected = M * a + B * d_xdot + K * dX + f
    np.testing.assert_allclose(
        impedance_residual(series_of(t, dX, d_xdot, f), CTL), expected, rtol=1e-9, atol=1e-12
    )


def test_residual_of_a_trajectory_that_is_the_target_impedance_is_the_differences_error():
    """The paper's gains are critically damped in both coordinates (ζ = B/2M = √(K/M)), so
    dX(t) = t e^{−ζt} solves M_e dẌ + B_e dẊ + K_e dX = −F with F = 0: the residual is only
    the central differences' error, ≤ h²/6 · max|d⁴dX/dt⁴| · M_e = h²/6 · 4ζ³ M_e inside (a
    one-sided difference would leave h/2 · 3ζ² M_e at the start, a hundred times more)."""
    M, B, K = (np.array(CTL[k]) for k in ("M_e", "B_e", "K_e"))
    zeta = B / (2 * M)
    np.testing.assert_allclose(zeta**2, K / M)  # critically damped: (100, 10) 1/s
    h = 1e-4
    t = np.arange(0, 3001) * h
    T = t[:, None]
    e = np.exp(-zeta * T)
    dX, d_xdot = T * e, (1 - zeta * T) * e
    res = impedance_residual(series_of(t, dX, d_xdot, np.zeros_like(dX)), CTL)
    bound = h**2 / 6 * 4 * zeta**3 * M
    assert np.all(np.abs(res[1:-1]) <= bound), (np.abs(res[1:-1]).max(axis=0), bound)
    assert np.all(np.abs(res[1:-1]).max(axis=0) > bound / 10)  # the check is not vacuous


def test_a_hostile_state_in_the_recording_does_not_enter_the_series():
    names = ["joint1", "joint2", "joint3", "joint4", contract.CRANK_JOINT]
    good = [(k * 2_000_000, names, [0.1 * k] * 5, [0.0] * 5, [1.0] * 5) for k in range(3)]
    hostile = (2_000_001, names, [0.1] * 4, [0.0] * 5, [0.0] * 5)
    expect = series_from_records(good, [], [], [], [], {})
    got = series_from_records([*good[:2], hostile, good[2]], [], [], [], [], {})
    np.testing.assert_array_equal(got["state_t"], expect["state_t"])
    np.testing.assert_array_equal(got["q"], expect["q"])
