"""A real F/T sensor at the node: wrenches on their own clock and at their own rate, in a
frame of the arm, or none at all. Every state is answered, with the newest wrench in its
window turned into the world frame, or with the counted zero-force fallback."""

import functools
import math

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from node_harness import Q0, Harness, stamps

import ric_msgs_py as contract

MS = 1_000_000
STATE_NS = 5 * MS  # states at 200 Hz
OFFSET_NS = 300_000  # each wrench 0.3 ms after a state: a sensor on its own clock
T0_NS = 1_000_000_000


class SensorHarness(Harness):
    """The controller with an unfiltered force, taken in the world frame (what
    /ric_controller/force shows is exactly the force the step paired with its state), and
    a probe that records that force."""

    def __init__(self, context, **params):
        super().__init__(context, force_filter_tau_s=0.0, force_filter_frame="world", **params)
        self.forces = self.record(WrenchStamped, contract.CONTROLLER_TOPICS["force"])
        assert self.spin_until(lambda: self.ctl.pub_force.get_subscription_count() > 0)

    def turn_until(self, pred, timeout=5.0):
        """spin_until in short turns: the executor not waiting, the control path 1 ms."""
        return self.spin_until(pred, timeout, spin_s=0.0, control_s=0.001)

    def send_wrench(self, stamp_ns, force, frame=contract.WORLD_FRAME):
        """Publish a wrench and wait until the controller has taken it."""
        self.pub_wrench.publish(contract.wrench_msg(stamp_ns, force, frame=frame))
        assert self.turn_until(lambda: self.ctl._wrench_last_ns == stamp_ns)

    def send_state(self, stamp_ns, q=Q0):
        """Publish a state (no wrench with it) and wait for its command."""
        n = len(self.commands)
        self.state(stamp_ns, q=q, wrench=None)
        assert self.turn_until(lambda: len(self.commands) == n + 1 and len(self.forces) == n + 1), (
            f"state at {stamp_ns} ns not answered; rejected {dict(self.ctl.rejected)}"
        )
        assert stamps(self.commands)[-1] == stamp_ns
        f = self.forces[-1].wrench.force
        return np.array([f.x, f.y, f.z])


@pytest.fixture
def sensor(harnesses):
    return functools.partial(harnesses, SensorHarness)


def expected(sent, stamp, age_ns, tol_ns):
    """The force of the newest wrench sent so far stamped in [stamp - age, stamp + tol]."""
    window = [(s, f) for s, f in sent if stamp - age_ns <= s <= stamp + tol_ns]
    return max(window)[1] if window else None


@pytest.mark.parametrize("rate", [0.25, 1.0, 4.0])
def test_a_sensor_on_its_own_clock_at_any_rate_is_paired_with_every_state(sensor, rate):
    h = sensor()
    n_states = 400 if rate == 1.0 else 100
    period = round(STATE_NS / rate)
    # wrenches from one sensor period before the first state, 0.3 ms off the state grid,
    # each with a force of its own so the pairing shows
    wrench_stamps = [T0_NS + OFFSET_NS + j * period for j in range(-1, int(n_states * rate))]
    events = sorted(
        [(s, "w") for s in wrench_stamps] + [(T0_NS + k * STATE_NS, "s") for k in range(n_states)]
    )
    sent, used = [], []
    for stamp, kind in events:
        if kind == "w":
            f = np.array([1.0 + 0.01 * len(sent), -2.0, 0.5])
            h.send_wrench(stamp, f)
            sent.append((stamp, f))
        else:
            want = expected(sent, stamp, 50 * MS, 500_000)
            got = h.send_state(stamp)
            np.testing.assert_array_equal(got, want)
            used.append(got[0])
    assert len(h.commands) == n_states
    assert h.ctl.force_fallback_steps == 0 and not h.ctl.rejected
    # the age bound: each state took a wrench at most one sensor period old
    assert len(set(used)) == min(n_states, len(sent))


def test_a_wrench_older_than_the_age_bound_is_not_used(sensor):
    h = sensor(max_wrench_age_s=0.02)
    h.send_wrench(T0_NS - 30 * MS, (5.0, 0.0, 0.0))  # 30 ms before the state
    got = h.send_state(T0_NS)
    np.testing.assert_array_equal(got, 0.0)
    assert h.ctl.force_fallback_steps == 1
    h.send_wrench(T0_NS + 2 * MS, (7.0, 0.0, 0.0))  # 3 ms before the next state
    np.testing.assert_array_equal(h.send_state(T0_NS + STATE_NS), (7.0, 0.0, 0.0))
    assert h.ctl.force_fallback_steps == 1


def test_a_wrench_too_far_ahead_of_the_state_is_not_used(sensor):
    h = sensor()
    h.send_wrench(T0_NS - 1 * MS, (2.0, 0.0, 0.0))
    h.send_wrench(T0_NS + 2 * MS, (9.0, 0.0, 0.0))  # 2 ms after the state: beyond 0.5 ms
    np.testing.assert_array_equal(h.send_state(T0_NS), (2.0, 0.0, 0.0))


def test_no_wrench_at_all_every_state_answered_with_zero_force_and_counted(sensor):
    h = sensor()
    for k in range(50):
        got = h.send_state(T0_NS + k * STATE_NS)
        np.testing.assert_array_equal(got, 0.0)
        assert np.all(np.isfinite(h.commands[-1].effort))
    assert h.ctl.force_fallback_steps == 50

    def reported():
        return any(
            kv.key == "force_fallback_steps" and int(kv.value) == 50
            for d in h.diags
            for s in d.status
            for kv in s.values
        )

    assert h.turn_until(reported, timeout=3.0)


def test_the_simulators_pairing_is_exact(sensor):
    """A wrench stamped as its state (the simulator) is the one used, even when a newer
    one within the tolerance came as well; a state waits for it while it is on its way."""
    h = sensor()
    for k in range(5):
        stamp = T0_NS + k * MS
        h.send_wrench(stamp, (float(k), 0.0, 0.0))
        np.testing.assert_array_equal(h.send_state(stamp), (float(k), 0.0, 0.0))
    assert h.ctl._wrench_synced
    stamp = T0_NS + 5 * MS
    h.state(stamp, wrench=None)  # its wrench has not come yet: waited for
    h.turn_until(lambda: len(h.commands) == 6, timeout=0.2)
    assert len(h.commands) == 5
    h.pub_wrench.publish(contract.wrench_msg(stamp, (5.0, 0.0, 0.0)))
    assert h.turn_until(lambda: len(h.forces) == 6)
    f = h.forces[-1].wrench.force
    assert (f.x, f.y, f.z) == (5.0, 0.0, 0.0) and h.ctl.force_fallback_steps == 0


def rot_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize(
    "frame,joints", [("link4", 4), ("ee", 4), ("link2", 2), ("base_link", 0), ("world", 0)]
)
def test_a_wrench_in_a_frame_of_the_arm_is_turned_into_the_world_frame(sensor, frame, joints):
    h = sensor()
    q = np.deg2rad([70.0, 35.0, -100.0, -50.0])
    f_sensor = np.array([3.0, -1.0, 0.25])
    h.send_wrench(T0_NS, f_sensor, frame=frame)
    got = h.send_state(T0_NS, q=q)
    # planar arm, vertical axes: link i is turned by q_1 + ... + q_i about z
    np.testing.assert_allclose(got, rot_z(q[:joints].sum()) @ f_sensor, atol=1e-12)
    assert not h.ctl.rejected and h.ctl.force_fallback_steps == 0


def test_a_wrench_in_an_unknown_frame_is_refused_and_the_fallback_used(sensor):
    h = sensor()
    h.send_wrench(T0_NS, (4.0, 0.0, 0.0))
    np.testing.assert_array_equal(h.send_state(T0_NS), (4.0, 0.0, 0.0))
    stamp = T0_NS + MS
    h.send_wrench(stamp, (6.0, 0.0, 0.0), frame="tool0")
    assert h.ctl.rejected["wrench_frame"] == 1
    # zero force, not the last good one of a millisecond before
    np.testing.assert_array_equal(h.send_state(stamp), 0.0)
    assert h.ctl.force_fallback_steps == 1


def test_the_cdr_parser_gives_the_frame_and_reads_a_publishers_next_wrench_in_one_view(monkeypatch):
    from ric_msgs_py import cdr

    frames = frozenset({"world", "link4"})
    writer = cdr.WrenchWriter("link4")
    assert (
        contract.parse_wrench_in_frame_cdr(writer.write(1, (0.1, 0.2, 0.3)), frames)[1] == "link4"
    )

    def full_parse(*_):
        raise AssertionError("parsed in full")

    monkeypatch.setattr(cdr, "wrench_fields", full_parse)
    stamp, frame, force = contract.parse_wrench_in_frame_cdr(
        writer.write(2_000_000_001, (4.0, -5.0, 6.0)), frames
    )
    assert (stamp, frame, force.tolist()) == (2_000_000_001, "link4", [4.0, -5.0, 6.0])


@pytest.mark.parametrize("bad, kind", [(np.nan, "non_finite"), (2e6, "out_of_range")])
def test_a_wrench_whose_torque_is_bad_is_refused_once_its_layout_is_known_too(bad, kind):
    """The torque is checked as the force is, in the full parse and in the one-view read
    of a publisher's next message (its layout learned from a good one)."""
    from ric_msgs_py import cdr

    frames = frozenset({"world", "link5"})
    writer = cdr.WrenchWriter("link5")
    for stamp in (1, 2):  # the first: parsed in full; the second: the layout's view
        got = contract.parse_wrench6_in_frame_cdr(
            writer.write(stamp, (0.1, 0.2, 0.3), (0.4, -0.5, 0.6)), frames
        )
        assert got[0] == stamp and got[1] == "link5"
        assert got[2].tolist() == [0.1, 0.2, 0.3] and got[3].tolist() == [0.4, -0.5, 0.6]
    with pytest.raises(contract.ContractError) as e:
        contract.parse_wrench6_in_frame_cdr(
            writer.write(3, (0.1, 0.2, 0.3), (0.0, bad, 0.0)), frames
        )
    assert e.value.kind == kind and e.value.stamp_ns == 3 and "torque" in str(e.value)


def test_a_refused_wrench_carries_its_stamp():
    from rclpy.serialization import serialize_message

    data = serialize_message(contract.wrench_msg(123, (1.0, 0.0, 0.0), frame="tool0"))
    with pytest.raises(contract.ContractError) as e:
        contract.parse_wrench_in_frame_cdr(data, frozenset({"world", "link4"}))
    assert e.value.kind == "frame" and e.value.stamp_ns == 123
    with pytest.raises(contract.ContractError) as e:  # no stamp in bytes that are no wrench
        contract.parse_wrench_in_frame_cdr(b"\x00\x01\x00\x00\x01", frozenset({"world"}))
    assert e.value.kind == "malformed" and e.value.stamp_ns is None


def test_a_state_superseded_while_it_waits_for_its_wrench_is_counted(sensor):
    h = sensor()
    h.send_wrench(T0_NS, (1.0, 0.0, 0.0))
    h.send_state(T0_NS)  # the sensor stamps as the states: its wrench is waited for
    h.state(T0_NS + MS, wrench=None)
    h.turn_until(lambda: False, timeout=0.1)  # waiting, in turns of its own
    assert len(h.commands) == 1 and h.ctl.skipped_late_states == 0
    h.state(T0_NS + 2 * MS, wrench=None)  # a newer state before that wrench came
    h.turn_until(lambda: h.ctl.skipped_late_states == 1, timeout=1.0)
    assert h.ctl.skipped_late_states == 1 and len(h.commands) == 1
    h.pub_wrench.publish(contract.wrench_msg(T0_NS + 2 * MS, (3.0, 0.0, 0.0)))
    assert h.turn_until(lambda: len(h.forces) == 2)
    f = h.forces[-1].wrench.force
    assert (f.x, f.y, f.z) == (3.0, 0.0, 0.0)
    assert stamps(h.commands) == [T0_NS, T0_NS + 2 * MS]  # T0 + 1 ms: counted, unanswered
