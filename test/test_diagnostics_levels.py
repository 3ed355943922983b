"""The level of each node's /diagnostics comes from rates over the last reports
(ric_msgs_py.diagnostics: WINDOW_REPORTS and the thresholds): WARN and ERROR as rejected
inputs, missed deadlines or skipped states pass them, and OK again once the window no
longer holds them. Both nodes in a private rclpy Context."""

import math
import time

import numpy as np

import ric_msgs_py as contract
from ric_msgs_py import diagnostics as diag
from ric_msgs_py.diagnostics import ERROR, OK, WARN


def status(msgs, node):
    """(level, message) of every report of ``node`` so far."""
    return [(st.level, st.message) for d in msgs for st in d.status if st.name == f"{node}: loop"]


def reports_after(msgs, node, n):
    return status(msgs, node)[n:]


def until_level(spin_until, msgs, node, level, timeout=15.0):
    """Spin until a report of ``node`` at ``level`` comes; its message."""
    n = len(status(msgs, node))
    found = []

    def seen():
        found[:] = [m for lv, m in reports_after(msgs, node, n) if lv == level]
        return bool(found)

    assert spin_until(seen, timeout), (level, reports_after(msgs, node, n))
    return found[0]


def test_simulator_rejections_raise_warn_then_error_then_ok_again(sim):
    h = sim(mode="lockstep", deadline_s=5.0)
    h.wait_matched()
    node = contract.SIM_NODE
    until_level(h.spin_until, h.diagnostics, node, OK)
    # 20 in one burst: 4-20 per second over the 1-5 s the window spans
    for _ in range(20):
        h.send(0, [math.nan, 0.0, 0.0, 0.0])
    message = until_level(h.spin_until, h.diagnostics, node, WARN)
    assert "rejected commands/s" in message
    assert h.sim.rejected["non_finite"] == 20
    for _ in range(1000):  # above 100 per second however long the window
        h.send(0, [math.nan, 0.0, 0.0, 0.0])
    assert "rejected commands/s" in until_level(h.spin_until, h.diagnostics, node, ERROR)
    # nothing rejected any more: OK once the window has passed
    n = len(status(h.diagnostics, node))
    assert (
        until_level(h.spin_until, h.diagnostics, node, OK, timeout=20.0)
        == "waiting for a controller"
    )
    later = reports_after(h.diagnostics, node, n)
    assert len(later) >= diag.WINDOW_REPORTS - 1, later  # not before the window passed


def play(h, seconds, answer):
    """Play the controller for ``seconds``: answer each new state k if ``answer(k)``."""
    answered = set()
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        h.turn()
        k = h.sim.k
        if k not in answered and answer(k):
            answered.add(k)
            h.send(k * h.sim.step_ns, [0.0] * 4)


def test_simulator_missed_deadlines_raise_warn_then_error_then_ok_again(sim):
    h = sim(mode="lockstep", deadline_s=0.1)
    h.wait_matched()
    node = contract.SIM_NODE
    reports = len(status(h.diagnostics, node))
    # one step in 8 unanswered: 12.5 % of the steps miss their deadline
    play(h, 3.0, lambda k: k % 8 != 7)
    got = reports_after(h.diagnostics, node, reports)
    assert any(lv == WARN and "missed deadlines" in m for lv, m in got), got
    assert all(lv != ERROR for lv, m in got), got
    reports = len(status(h.diagnostics, node))
    play(h, 7.0, lambda k: False)  # no answer at all: every step misses
    got = reports_after(h.diagnostics, node, reports)
    assert any(lv == ERROR and "missed deadlines" in m for lv, m in got), got
    assert got[-1][0] == ERROR and "missed deadlines: 100.0 %" in got[-1][1], got[-1]
    reports = len(status(h.diagnostics, node))
    play(h, 7.0, lambda k: True)
    got = reports_after(h.diagnostics, node, reports)
    assert got[-1] == (OK, "running"), got


def test_a_realtime_simulator_below_its_rate_is_an_error(sim):
    # 100 physics steps per control step at 20 kHz: two million physics steps a second
    h = sim(mode="realtime", rate_hz=20000.0, substeps=100)
    h.wait_matched()
    message = until_level(h.spin_until, h.diagnostics, contract.SIM_NODE, ERROR)
    assert "steps/s of 20000 configured" in message


def test_controller_rejections_and_skipped_states_raise_error_then_ok_again(controller):
    from rosgraph_msgs.msg import Clock

    h = controller()
    node = contract.CONTROLLER_NODE
    q_bad = [math.nan, 0.0, 0.0, 0.0]
    stamp = [0]

    def good_state():
        stamp[0] += 1_000_000
        h.state(stamp[0])

    def answering(pred):  # valid states, one a turn, until pred()
        def step():
            good_state()
            return pred()

        return step

    assert h.spin_until(answering(lambda: (status(h.diags, node) or [(None,)])[-1][0] == OK))
    n = len(status(h.diags, node))

    def hostile():  # ten bad states a turn: well above 100 a second
        for _ in range(10):
            h.state(1_000, q=np.array(q_bad))
        return any(
            lv == ERROR and "rejected inputs/s" in m for lv, m in reports_after(h.diags, node, n)
        )

    assert h.spin_until(hostile, timeout=15.0), reports_after(h.diags, node, n)
    assert h.ctl.rejected["state_non_finite"] > 100

    n = len(status(h.diags, node))
    assert h.spin_until(
        answering(lambda: any(lv == OK for lv, _ in reports_after(h.diags, node, n))), timeout=20.0
    ), reports_after(h.diags, node, n)
    # a clock far ahead of the states: every state is late and skipped
    pub_clock = h.probe.create_publisher(Clock, contract.CLOCK, contract.STATE_PUB_QOS)
    assert h.spin_until(lambda: pub_clock.get_subscription_count() > 0)
    pub_clock.publish(Clock(clock=contract.ns_to_stamp(stamp[0] + 100_000_000_000)))
    n = len(status(h.diags, node))
    assert h.spin_until(
        answering(
            lambda: any(lv == ERROR and "as late" in m for lv, m in reports_after(h.diags, node, n))
        ),
        timeout=15.0,
    ), reports_after(h.diags, node, n)
    assert h.ctl.skipped_late_states > 0
