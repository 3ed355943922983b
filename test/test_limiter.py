"""The torque limiter (ric_controller.limiter), alone and as the core's: the clamp and the
rate limit against a loop that applies them written out here, each counted when it acted,
a re-sent state answered from the same previous command, and limits written on the core
reaching its limiter."""

from __future__ import annotations

import numpy as np
import pytest

from ric_controller.limiter import TorqueLimiter

LIMITS = np.array([1.0, 2.0, 0.5])


def test_the_clamp_holds_each_joint_within_its_limit_and_counts():
    lim = TorqueLimiter(LIMITS.copy())
    out = lim.limit(np.array([0.5, -3.0, 0.6]), 0.0, False)
    assert np.array_equal(out, [0.5, -2.0, 0.5])
    assert lim.clamped_torques == 1 and lim.at_limit
    out = lim.limit(np.array([0.5, -1.0, 0.1]), 0.0, False)
    assert np.array_equal(out, [0.5, -1.0, 0.1])
    assert lim.clamped_torques == 1 and not lim.at_limit
    assert lim.rate_limited_torques == 0  # 0: no rate limit


def test_a_sequence_is_limited_as_the_loop_written_out_here():
    rng = np.random.default_rng(5)
    step = 0.6
    lim = TorqueLimiter(LIMITS.copy())
    prev = np.zeros(3)
    clamped = rate_limited = 0
    for _ in range(200):
        tau = prev + 0.4 * rng.standard_normal(3)  # near the last: some beyond either limit
        clipped = np.clip(tau, -LIMITS, LIMITS)
        clamped += bool(np.any(clipped != tau))
        moved = prev + np.clip(clipped - prev, -step, step)
        rate_limited += bool(np.any(moved != clipped))
        out = lim.limit(tau, step, False)
        assert np.array_equal(out, moved)
        assert np.all(np.abs(out) <= LIMITS) and np.all(np.abs(out - prev) <= step + 1e-15)
        lim.last_tau = prev = out  # the core's record of what it sent
    assert (lim.clamped_torques, lim.rate_limited_torques) == (clamped, rate_limited)
    assert 0 < rate_limited < 200 and 0 < clamped < 200


def test_a_resent_state_is_limited_from_the_command_before_the_first_answer():
    lim = TorqueLimiter(LIMITS.copy())
    first = lim.limit(np.array([1.0, 1.0, 0.0]), 0.25, False)
    assert np.array_equal(first, [0.25, 0.25, 0.0])
    lim.last_tau = first
    # the same state again: from zero, as the first time, so the same answer
    again = lim.limit(np.array([1.0, 1.0, 0.0]), 0.25, True)
    assert np.array_equal(again, first)
    lim.last_tau = again
    # the next state: from the command sent
    assert np.array_equal(lim.limit(np.array([1.0, 1.0, 0.0]), 0.25, False), [0.5, 0.5, 0.0])


def test_a_rate_limited_command_counts_as_at_a_limit():
    lim = TorqueLimiter(LIMITS.copy())
    lim.limit(np.array([0.1, 0.0, 0.0]), 0.05, False)
    assert lim.at_limit and lim.clamped_torques == 0 and lim.rate_limited_torques == 1


@pytest.mark.parametrize("limit", [0.01, 0.2])
def test_limits_written_on_the_core_bound_its_next_command(limit):
    from test_targets import core_for, run

    core = core_for(task="position", **{"guard__enabled": False})
    core.limits = np.full(core.model.m, limit)
    core.params = {**core.params, "max_torque_step": 0.0}
    core.add_wrench(0, "world", np.array([0.0, 30.0, 0.0]))  # a push: a torque to answer
    out = core.step(0, core.q0 + 0.05, np.zeros(core.model.m))
    assert out is not None
    assert np.all(np.abs(out.tau) <= limit)
    assert core.clamped_torques == 1 and core.limiter.clamped_torques == 1
    assert np.array_equal(core.last_tau, out.tau)
    run(core, 0.001)  # and the next step stays within them
    assert np.all(np.abs(core.last_tau) <= limit)
