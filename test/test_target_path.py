"""Moves of a live target: the quintic path from any position, velocity and acceleration to
rest at the goal, its speed limit, and the pose move's orientation, angular velocity and
acceleration against finite differences of the rotation itself."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ric_controller.trajectory import PoseMove, QuinticPath, move_duration

RNG = np.random.default_rng(2)


def test_quintic_meets_its_six_boundary_values_and_holds_outside():
    x0, v0, a0, x1 = RNG.normal(size=(4, 3))
    path = QuinticPath.between(x0, v0, a0, x1, T=1.7, t0=0.4)
    x, v, a = path.sample(0.4)
    np.testing.assert_allclose((x, v, a), (x0, v0, a0), atol=1e-12)
    x, v, a = path.sample(0.4 + 1.7 - 1e-12)
    np.testing.assert_allclose(x, x1, atol=1e-9)
    np.testing.assert_allclose((v, a), 0.0, atol=1e-8)
    assert np.array_equal(path.sample(0.0)[0], x0) and not path.sample(0.0)[1].any()
    assert np.allclose(path.sample(5.0)[0], x1) and not path.sample(5.0)[2].any()


def test_quintic_derivatives_against_finite_differences():
    path = QuinticPath.between(*RNG.normal(size=(4, 2)), T=2.0)
    h = 1e-6
    for t in (0.3, 1.0, 1.7):
        x_p, v_p, _ = path.sample(t + h)
        x_m, v_m, _ = path.sample(t - h)
        _, v, a = path.sample(t)
        np.testing.assert_allclose(v, (x_p - x_m) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(a, (v_p - v_m) / (2 * h), atol=1e-6)


def test_rest_to_rest_is_the_papers_profile():
    path = QuinticPath.between([0.0], [0.0], [0.0], [2 * np.pi], T=2.0)
    for t in (0.25, 1.0, 1.5):
        s = t / 2.0
        assert path.sample(t)[0][0] == pytest.approx(
            2 * np.pi * (10 * s**3 - 15 * s**4 + 6 * s**5), abs=1e-12
        )


def test_duration_grows_until_the_speed_limit_holds():
    x0, x1 = np.zeros(3), np.array([0.3, 0.0, 0.0])
    T = move_duration(x0, np.zeros(3), np.zeros(3), x1, 0.1, max_speed=0.2)
    assert T == pytest.approx(1.875 * 0.3 / 0.2)  # rest to rest: 15/8 of the mean speed
    path = QuinticPath.between(x0, np.zeros(3), np.zeros(3), x1, T)
    assert path.peak_speed() <= 0.2 * (1 + 1e-9)
    # moving away at 0.5 m/s already: longer, and still within the limit
    v0 = np.array([-0.15, 0.0, 0.0])
    T2 = move_duration(x0, v0, np.zeros(3), x1, 0.1, max_speed=0.2)
    assert QuinticPath.between(x0, v0, np.zeros(3), x1, T2).peak_speed() <= 0.2 * (1 + 1e-9)
    assert move_duration(x0, v0, np.zeros(3), x1, 3.0, max_speed=None) == 3.0
    with pytest.raises(ValueError, match="speed limit"):
        move_duration(x0, v0, np.zeros(3), x1, 1.0, max_speed=0.0)


def _rotation(scale=1.0):
    return pin.exp3(RNG.normal(size=3) * scale)


def test_pose_move_orientation_rates_against_finite_differences_of_the_rotation():
    R0, R1 = _rotation(), _rotation()
    w0, dw0 = RNG.normal(size=3), RNG.normal(size=3)
    move = PoseMove(
        np.zeros(3),
        np.zeros(3),
        np.zeros(3),
        R0,
        w0,
        dw0,
        np.ones(3) * 0.1,
        R1,
        duration=1.5,
        t0=0.2,
    )
    np.testing.assert_allclose(move.orientation(0.2), R0, atol=1e-12)
    np.testing.assert_allclose(move.orientation(1.7 - 1e-10), R1, atol=1e-8)
    _, xd, xdd = move.sample(0.2)
    np.testing.assert_allclose(xd[3:], w0, atol=1e-9)  # starts from the current ω, ω̇
    np.testing.assert_allclose(xdd[3:], dw0, atol=1e-5)
    h = 1e-5
    for t in (0.5, 1.0, 1.5):
        x, xd, xdd = move.sample(t)
        np.testing.assert_allclose(pin.exp3(x[3:]), move.orientation(t), atol=1e-12)
        w_fd = pin.log3(move.orientation(t + h) @ move.orientation(t - h).T) / (2 * h)
        np.testing.assert_allclose(xd[3:], w_fd, atol=1e-6)
        dw_fd = (move.sample(t + h)[1][3:] - move.sample(t - h)[1][3:]) / (2 * h)
        np.testing.assert_allclose(xdd[3:], dw_fd, atol=1e-4)


def test_a_new_target_during_a_move_starts_from_where_the_target_is_with_no_jump():
    R0 = _rotation(0.5)
    first = PoseMove(
        np.zeros(3),
        np.zeros(3),
        np.zeros(3),
        R0,
        np.zeros(3),
        np.zeros(3),
        np.array([0.2, 0.1, 0.0]),
        _rotation(0.5),
        duration=2.0,
    )
    t = 0.8
    x, xd, xdd = first.sample(t)
    second = PoseMove(
        x[:3],
        xd[:3],
        xdd[:3],
        first.orientation(t),
        xd[3:],
        xdd[3:],
        np.array([-0.1, 0.3, 0.2]),
        _rotation(0.5),
        duration=2.0,
        t0=t,
    )
    y, yd, ydd = second.sample(t)
    np.testing.assert_allclose(y[:3], x[:3], atol=1e-15)
    np.testing.assert_allclose(pin.exp3(y[3:]), pin.exp3(x[3:]), atol=1e-12)
    np.testing.assert_allclose(yd, xd, atol=1e-9)
    np.testing.assert_allclose(ydd, xdd, atol=1e-4)


def test_a_move_that_starts_faster_than_the_limit_is_the_slowest_one_tried_not_endless():
    """A target taken while X_d runs at twice the limit: no duration meets the limit, so
    the move is the one whose peak speed is lowest, and finite."""
    x0, x1 = np.zeros(3), np.array([0.05, 0.0, 0.0])
    v0 = np.array([0.0, 0.4, 0.0])  # twice the limit, across the move
    T = move_duration(x0, v0, np.zeros(3), x1, 0.5, max_speed=0.2)
    assert 0.5 <= T <= 600.0
    peak = QuinticPath.between(x0, v0, np.zeros(3), x1, T).peak_speed()
    assert peak > 0.2  # the limit cannot hold from such a start
    for other in (0.5, T / 1.1, T * 1.1, 10.0, 100.0):  # and no other duration does better
        if 0.5 <= other <= 600.0:
            assert peak <= QuinticPath.between(x0, v0, np.zeros(3), x1, other).peak_speed() + 1e-9
