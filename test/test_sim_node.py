"""The ric_sim node in a private rclpy Context on a private domain."""

import gc
import math
import time

import numpy as np
import pytest
from sim_harness import SimHarness
from std_srvs.srv import Trigger

import ric_msgs_py as contract


def stamps(states):
    return [contract.stamp_to_ns(s.header.stamp) for s in states]


def test_realtime_publishes_at_the_configured_rate(sim):
    h = sim(mode="realtime", rate_hz=100.0)
    h.wait_matched()
    assert h.spin_until(lambda: len(h.states) > 0)
    h.states.clear()
    t0 = time.monotonic()
    h.spin_for(1.0)
    wall = time.monotonic() - t0
    got = stamps(h.states)
    # A fixed schedule that a late tick only delays: never more states than ticks fit in
    # the wall time (+1 at each end); how close to the rate a loaded machine gets is a speed.
    assert 2 <= len(got) <= wall * 100.0 + 2, (len(got), wall)
    # Each state is one 10 ms step after the previous one, in simulation time.
    assert set(np.diff(got)) == {10_000_000}
    msg = h.states[-1]
    assert list(msg.name) == h.arm + [contract.CRANK_JOINT]
    assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 5


def test_lockstep_waits_and_advances_one_step_per_answer(sim):
    h = sim(mode="lockstep", deadline_s=5.0)
    h.wait_matched()
    h.spin_for(0.4)
    assert h.sim.k == 0 and set(stamps(h.states)) == {0}, "advanced without a command"
    step = h.sim.step_ns
    for k in range(10):
        h.send(k * step, [1.0, 0.0, 0.0, 0.0])
        assert h.spin_until(lambda: h.sim.k == k + 1), f"no step for the answer to {k}"
        h.spin_for(0.02)
        assert h.sim.k == k + 1, "more than one step for one command"
    assert stamps(h.states)[-1] == 10 * step
    # An answer to an old state does not step.
    h.send(3 * step, [1.0, 0.0, 0.0, 0.0])
    h.spin_until(lambda: h.sim.stale_commands == 1, 2.0)
    h.spin_for(0.1)
    assert h.sim.k == 10 and h.sim.stale_commands == 1
    # effort in the state is the torque applied
    assert h.states[-1].effort[0] == pytest.approx(1.0)


def test_lockstep_missed_deadline_applies_the_fallback(sim):
    h = sim(mode="lockstep", deadline_s=0.05)
    h.wait_matched()
    h.send(0, [5.0, 0.0, 0.0, 0.0])
    assert h.spin_until(lambda: h.sim.k >= 1)
    assert h.spin_until(lambda: h.sim.missed_deadlines >= 2, 3.0)
    assert h.states[-1].effort[0] == 0.0  # zero-torque fallback


@pytest.mark.parametrize(
    "bad,kind",
    [
        (dict(efforts=[float("nan"), 0.0, 0.0, 0.0]), "non_finite"),
        (dict(efforts=[1.0, 2.0, 3.0]), "length"),
        (
            dict(efforts=[1.0, 0.0, 0.0, 0.0], names=["joint1", "joint2", "joint3", "elbow"]),
            "names",
        ),
        (
            dict(efforts=[1.0] * 5, names=["joint1", "joint2", "joint3", "joint4", "joint5"]),
            "names",
        ),
    ],
)
def test_bad_commands_are_rejected_counted_and_not_applied(sim, bad, kind):
    h = sim(mode="lockstep", deadline_s=5.0)
    h.wait_matched()
    names = bad.get("names")
    efforts = bad["efforts"]
    if kind == "length":
        msg = contract.effort_command_msg(0, h.arm, [0.0] * 4)
        msg.effort = efforts
        for _ in range(3):
            h.pub.publish(msg)
    else:
        for _ in range(3):
            h.send(0, efforts, names)
    assert h.spin_until(lambda: h.sim.rejected[kind] == 3), dict(h.sim.rejected)
    h.spin_for(0.1)
    assert h.sim.k == 0, "a rejected command advanced the simulation"
    # the node keeps running: a valid command still steps
    h.send(0, [0.0] * 4)
    assert h.spin_until(lambda: h.sim.k == 1)
    assert h.spin_until(
        lambda: any(
            kv.key == f"rejected_{kind}" and kv.value == "3"
            for d in h.diagnostics
            for st in d.status
            for kv in st.values
        ),
        3.0,
    )


def test_commands_are_matched_by_name_not_position(sim):
    h = sim(mode="lockstep", deadline_s=5.0)
    h.wait_matched()
    h.step_and_wait([4.0, 3.0, 2.0, 1.0], names=list(reversed(h.arm)))
    assert list(h.states[-1].effort[:4]) == [1.0, 2.0, 3.0, 4.0]


def test_efforts_are_clamped_to_the_limits(sim):
    h = sim(mode="lockstep", deadline_s=5.0)
    h.wait_matched()
    h.step_and_wait([1e4, -1e4, 0.0, 0.0])
    assert list(h.states[-1].effort[:2]) == [100.0, -100.0]
    assert h.sim.clamped_commands == 1


def test_watchdog_zeroes_torque_after_its_timeout(sim):
    h = sim(mode="realtime", rate_hz=200.0, watchdog_s=0.05)
    h.wait_matched()
    h.spin_until(lambda: h.sim.k > 2)
    h.send(h.sim.stamp_ns, [2.0, 0.0, 0.0, 0.0])
    assert h.spin_until(lambda: h.states and h.states[-1].effort[0] == 2.0, 2.0)
    sent_at = h.sim.stamp_ns
    assert h.spin_until(lambda: h.sim.watchdog_active, 3.0)
    assert h.spin_until(lambda: h.states[-1].effort[0] == 0.0, 2.0)
    # zero torque only once the command is older than the watchdog, in simulation time
    first_zero = next(
        s for s in h.states if contract.stamp_to_ns(s.header.stamp) > sent_at and s.effort[0] == 0.0
    )
    assert (contract.stamp_to_ns(first_zero.header.stamp) - sent_at) * 1e-9 >= 0.05 - 1e-9
    assert h.sim.watchdog_trips == 1


def test_reset_restores_the_initial_state(sim):
    h = sim(mode="lockstep", deadline_s=5.0)
    h.wait_matched()
    for _ in range(50):
        h.step_and_wait([20.0, -10.0, 5.0, 2.0])
    moved = np.array(h.states[-1].position[:4])
    q0 = np.deg2rad([90.0, 30.0, -110.0, -40.0])
    assert np.abs(moved - q0).max() > 1e-3
    client = h.probe.create_client(Trigger, f"/{contract.SIM_NODE}/reset")
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Trigger.Request())
    assert h.spin_until(future.done)
    assert future.result().success
    assert h.spin_until(lambda: contract.stamp_to_ns(h.states[-1].header.stamp) == 0)
    last = h.states[-1]
    np.testing.assert_allclose(last.position[:4], q0, atol=1e-12)
    np.testing.assert_allclose(last.velocity, 0.0, atol=1e-12)
    assert last.position[4] == pytest.approx(math.pi)
    assert h.sim.k == 0


def test_invalid_parameter_stops_the_node_naming_it(ros_context):
    from rclpy.parameter import Parameter

    from ric_msgs_py.params import ParameterConfigError
    from ric_sim.node import SimNode

    with pytest.raises(ParameterConfigError) as exc:
        SimNode(context=ros_context, parameter_overrides=[Parameter("fallback", value="brake")])
    assert str(exc.value) == "parameter 'fallback': must be one of ['zero', 'hold'], got 'brake'"
    with pytest.raises(ParameterConfigError) as exc:
        SimNode(
            context=ros_context, parameter_overrides=[Parameter("crank.centre", value=[0.0, 0.0])]
        )
    assert exc.value.name == "crank.centre"
    assert "not the crank radius 0.15 m" in exc.value.reason


def test_realtime_counts_a_state_unanswered_by_the_next_tick_as_a_missed_deadline(sim):
    # 100 ms per step (10 Hz, 10 physics substeps): this test's thread plays the
    # controller, and a hiccup of the machine must not make it miss a deadline itself
    h = sim(mode="realtime", rate_hz=10.0, substeps=10)
    h.wait_matched()
    answered = set()

    def answer_each_state(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            h.turn()
            if h.states and (s := h.last_stamp()) not in answered:
                answered.add(s)
                h.send(s, [0.0] * 4)

    # This thread plays the controller: a collection of the test process's large heap
    # would stall it past a deadline, so the collector waits until the end.
    gc.disable()
    try:
        answer_each_state(0.3)  # the first answer may be to a state already superseded
        base = h.sim.missed_deadlines
        answer_each_state(1.5)
        assert len(answered) >= 10
        assert h.sim.missed_deadlines == base, h.sim.diagnostics_values()
        k0 = h.sim.k
        h.spin_for(0.8)  # no answers
        missed = h.sim.missed_deadlines
        assert h.sim.k - k0 >= 5
        assert abs(missed - (h.sim.k - k0)) <= 1, (missed, h.sim.k - k0)
        answer_each_state(0.4)
        assert h.sim.missed_deadlines <= missed + 2  # answered again: no more misses
    finally:
        gc.enable()


def test_timing_log_holds_each_answer_and_each_miss_when_the_node_stops(ros_context, tmp_path):
    path = tmp_path / "timing.npz"
    t0 = time.monotonic()  # state 0 goes out as the node starts
    h = SimHarness(ros_context, mode="lockstep", deadline_s=0.05, timing_log=str(path))
    try:
        h.wait_matched()
        for _ in range(5):
            h.step_and_wait([0.0] * 4)
        answered = time.monotonic()
        assert h.spin_until(lambda: h.sim.missed_deadlines >= 2, 3.0)  # no more answers
        assert not path.exists()  # written when the node stops
    finally:
        h.close()
    t1 = time.monotonic()
    log = np.load(path)
    sent, latency, missed = log["sent_s"], log["latency_us"], log["missed_s"]
    assert len(sent) == len(latency) == 5
    assert t0 <= sent[0] and np.all(np.diff(sent) > 0) and sent[-1] <= answered
    # each answer came after its state went out, and before the test saw the next state
    assert np.all(latency > 0) and np.all(sent + latency * 1e-6 <= answered)
    assert len(missed) >= 2 and answered < missed[0] and missed[-1] <= t1
    assert np.all(np.diff(missed) >= 0.05 - 1e-3)  # one per deadline_s without an answer


def test_a_timing_log_that_cannot_be_written_is_reported_not_raised(ros_context, tmp_path):
    h = SimHarness(ros_context, timing_log=str(tmp_path / "no" / "such" / "dir.npz"))
    h.close()  # logs the error; nothing raised
    assert not (tmp_path / "no").exists()
