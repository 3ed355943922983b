"""The ric_controller node in a private rclpy Context: one torque per state, bad input
refused and counted, stale state reported, new turns on request."""

import math
import time

import numpy as np
import pytest
from node_harness import ARM, Q0, stamps
from std_srvs.srv import Trigger

import ric_msgs_py as contract


def test_one_command_per_state_with_its_stamp(controller):
    h = controller()
    for k in range(5):
        h.state(k * 1_000_000)
        assert h.spin_until(lambda: len(h.commands) == k + 1)
    assert stamps(h.commands) == [k * 1_000_000 for k in range(5)]
    cmd = h.commands[-1]
    assert list(cmd.name) == ARM and len(cmd.effort) == 4
    assert all(math.isfinite(e) for e in cmd.effort)


def test_waits_for_the_wrench_of_the_same_stamp(controller):
    h = controller()
    h.state(0)
    assert h.spin_until(lambda: len(h.commands) == 1)
    h.state(1_000_000, wrench=None)  # its wrench has not come yet
    h.spin_until(lambda: len(h.commands) == 2, timeout=0.3)
    assert len(h.commands) == 1
    h.pub_wrench.publish(contract.wrench_msg(1_000_000, (1.0, 0.0, 0.0)))
    assert h.spin_until(lambda: len(h.commands) == 2)


@pytest.mark.parametrize(
    "bad,kind",
    [
        (dict(q=[math.nan, *Q0[1:]]), "state_non_finite"),
        (dict(dq=[0.0, math.inf, 0.0, 0.0]), "state_non_finite"),
        (dict(names=["joint1", "joint2", "joint3", "elbow", contract.CRANK_JOINT]), "state_names"),
    ],
)
def test_bad_states_are_refused_and_counted(controller, bad, kind):
    h = controller()
    h.state(0)
    assert h.spin_until(lambda: len(h.commands) == 1)
    h.state(1_000_000, **bad)
    assert h.spin_until(lambda: h.ctl.rejected[kind] == 1), dict(h.ctl.rejected)
    h.spin_until(lambda: len(h.commands) > 1, timeout=0.3)
    assert len(h.commands) == 1, "a torque was computed from a bad state"
    h.state(2_000_000)
    assert h.spin_until(lambda: len(h.commands) == 2)  # and it keeps working


def test_bad_wrench_is_refused(controller):
    h = controller()
    h.pub_wrench.publish(contract.wrench_msg(0, (math.nan, 0.0, 0.0)))
    msg = contract.wrench_msg(0, (1.0, 0.0, 0.0))
    msg.header.frame_id = "tool0"
    h.pub_wrench.publish(msg)
    assert h.spin_until(
        lambda: h.ctl.rejected["wrench_non_finite"] == 1 and h.ctl.rejected["wrench_frame"] == 1
    ), dict(h.ctl.rejected)


def test_stale_state_is_reported(controller):
    h = controller(input_timeout_s=0.2)
    h.state(0)
    assert h.spin_until(lambda: len(h.commands) == 1)
    time.sleep(0.3)

    def stale_reported():
        return any(
            kv.key == "stale_state" and kv.value == "True"
            for d in h.diags
            for s in d.status
            for kv in s.values
        )

    assert h.spin_until(stale_reported, timeout=3.0)
    assert len(h.commands) == 1  # nothing new was sent


def test_start_turn_starts_a_new_turn_from_the_end_of_the_last(controller):
    h = controller(trajectory__t_f=0.5)
    h.state(0)
    assert h.spin_until(lambda: len(h.task) == 1)
    h.state(600_000_000)  # after the first turn
    assert h.spin_until(lambda: len(h.task) == 2)
    phi_d_end = h.task[-1].position[2]
    assert phi_d_end == pytest.approx(3 * math.pi)
    client = h.probe.create_client(Trigger, f"/{contract.CONTROLLER_NODE}/start_turn")
    assert client.wait_for_service(timeout_sec=5.0)
    fut = client.call_async(Trigger.Request())
    assert h.spin_until(fut.done) and fut.result().success
    h.state(850_000_000)  # half-way through the new turn
    assert h.spin_until(lambda: len(h.task) == 3)
    assert h.task[-1].position[2] == pytest.approx(3 * math.pi + math.pi, abs=1e-9)


def test_a_state_far_ahead_of_the_last_one_is_refused(controller):
    h = controller()
    h.state(1_000_000)
    assert h.spin_until(lambda: len(h.commands) == 1)
    h.state(5_000_000_000)  # 5 s after a state at 1 ms, no /clock at all
    assert h.spin_until(lambda: h.ctl.rejected["state_future_stamp"] == 1)
    h.state(2_000_000)  # the simulator's next state is still answered
    assert h.spin_until(lambda: len(h.commands) == 2)
    assert stamps(h.commands) == [1_000_000, 2_000_000]


def test_a_lagging_clock_does_not_refuse_the_next_state(controller):
    """/clock comes at a lower rate than the states and may lag them on a loaded machine:
    states one step apart are answered even when they run far ahead of it."""
    from rosgraph_msgs.msg import Clock

    h = controller()
    pub_clock = h.probe.create_publisher(Clock, contract.CLOCK, contract.STATE_PUB_QOS)
    assert h.spin_until(lambda: pub_clock.get_subscription_count() > 0)
    pub_clock.publish(Clock(clock=contract.ns_to_stamp(100_000_000)))
    assert h.spin_until(lambda: h.ctl.get_clock().now().nanoseconds == 100_000_000)
    # to 1.65 s: beyond the clock by more than the tolerance (1 s) for a future stamp
    expected = [150_000_000 + k * 50_000_000 for k in range(31)]
    for k, stamp in enumerate(expected):
        h.state(stamp)
        assert h.spin_until(lambda: len(h.commands) == k + 1), dict(h.ctl.rejected)
    assert stamps(h.commands) == expected
    assert not h.ctl.rejected


def law_torque(msg):
    """The law's own torque τ = τ_effector + τ_comp + τ_joint of one /ric_controller/torques
    message (its first four values are the torque sent, after the limits)."""
    e = np.array(msg.effort)
    return e[4:8] + e[8:12] + e[12:16]


# Joint deviations that make the joint impedance (K_j* up to 1000 Nm/rad) demand tens of Nm.
DEMANDING = [
    np.zeros(4),
    np.array([0.3, -0.2, 0.2, -0.3]),
    np.array([-0.3, 0.1, -0.2, 0.3]),
    np.array([0.02, 0.0, 0.0, -0.02]),
]


def test_a_torque_beyond_the_limits_is_clamped_to_them_and_counted(controller):
    limits = np.array([5.0, 4.0, 3.0, 2.0])
    h = controller(torque_limits=limits.tolist(), max_torque_step=0.0)
    for k, dev in enumerate(DEMANDING):
        h.state(k * 1_000_000, q=Q0 + dev)
        assert h.spin_until(lambda: len(h.commands) == k + 1 and len(h.torques) == k + 1)
    raw = np.array([law_torque(m) for m in h.torques])
    sent = np.array([m.effort for m in h.commands])
    beyond = np.any(np.abs(raw) > limits, axis=1)
    assert beyond.sum() >= 2 and not beyond.all(), raw  # the states do demand more
    np.testing.assert_array_equal(sent, np.clip(raw, -limits, limits))
    assert np.any(np.abs(sent) == limits)
    assert h.ctl.clamped_torques == beyond.sum()
    assert h.ctl.diagnostics_values()["clamped_torques"] == beyond.sum()
    assert h.ctl.rate_limited_torques == 0


def test_a_torque_jump_is_limited_to_max_torque_step_and_counted(controller):
    step = 0.5
    h = controller(max_torque_step=step, torque_limits=[1e4] * 4)  # no clamp in the way
    for k, dev in enumerate([*DEMANDING, DEMANDING[-1]]):
        h.state(k * 1_000_000, q=Q0 + dev)
        assert h.spin_until(lambda: len(h.commands) == k + 1 and len(h.torques) == k + 1)
    h.state(4_000_000, q=Q0 + DEMANDING[-1])  # a state sent again: the same answer
    assert h.spin_until(lambda: len(h.commands) == 6)
    raw = np.array([law_torque(m) for m in h.torques])
    assert np.all(np.abs(raw) < 1e4), raw
    sent = np.array([m.effort for m in h.commands])
    prev, limited = np.zeros(4), 0
    for k in range(5):  # from the zero torque before the first state
        expect = prev + np.clip(raw[k] - prev, -step, step)
        np.testing.assert_allclose(sent[k], expect, rtol=0, atol=1e-12)
        limited += int(np.any(np.abs(raw[k] - prev) > step))
        prev = sent[k]
    np.testing.assert_array_equal(sent[5], sent[4])
    assert limited >= 3 and np.abs(np.diff(sent[:5], axis=0)).max() == pytest.approx(step)
    assert h.ctl.rate_limited_torques == limited + 1  # the re-sent state's answer too
    assert h.ctl.diagnostics_values()["rate_limited_torques"] == limited + 1
    assert h.ctl.clamped_torques == 0
