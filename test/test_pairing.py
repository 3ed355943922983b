"""The wrench pairing and the tare (ric_controller.pairing), alone: which wrench a state
takes, against a brute-force search over hand-built and random sequences; the force in the
world frame, the tool's weight and the offset taken off, the moment carried to the
end-effector point, each against its formula written out here; the fallback and the tare
window, counted and ended as they should."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ric_controller.ft_sensor import GRAVITY
from ric_controller.node_params import model_from_params, shared_params
from ric_controller.pairing import WRENCH_BUFFER, WrenchPairing, pair

MS = 1_000_000  # ns
PARAMS = {
    "max_wrench_age_s": 0.005,
    "wrench_tolerance_s": 0.0005,
    "tool.mass": 0.0,
    "tool.com": [0.0, 0.0, 0.0],
    "ft.use_torque": False,
    "ft.tare_window_s": 0.004,
    "ft.tare_max_joint_speed": 0.01,
    "ft.tare_max_force": 20.0,
}


class Log:
    def __init__(self):
        self.warnings = []

    def warning(self, msg, **kw):
        self.warnings.append(msg)


@pytest.fixture(scope="module")
def model():
    """The planar 4-joint arm: every joint turns about the world's z axis."""
    p = {
        s.name: (list(s.default) if isinstance(s.default, list) else s.default)
        for s in shared_params()
    }
    return model_from_params(p)


def wrench(stamp, frame="world", force=(1.0, 2.0, 3.0), torque=None):
    return (stamp, frame, np.array(force, float), None if torque is None else np.array(torque))


def brute_force(wrenches, stamp, max_age_ns, tolerance_ns):
    """The pairing rule written as a search over every wrench: the last one that came if it
    has the state's stamp, else the latest stamp within the window, the last that came of
    equal stamps."""
    if wrenches and wrenches[-1][0] == stamp:
        return wrenches[-1]
    inside = [
        (w[0], i, w)
        for i, w in enumerate(wrenches)
        if stamp - max_age_ns <= w[0] <= stamp + tolerance_ns
    ]
    return max(inside, key=lambda t: (t[0], t[1]))[2] if inside else None


def test_a_hand_built_sequence_pairs_as_written():
    ws = [wrench(s) for s in (0, 2 * MS, 4 * MS, 4 * MS, 9 * MS)]
    age, tol = 0.005, 0.0015
    # the last one has the state's stamp: it is taken
    assert pair(ws, 9 * MS, age, tol) is ws[4]
    # 5 ms: the latest within [0, 6.5] ms is 4 ms, the later of the two that came
    assert pair(ws, 5 * MS, age, tol) is ws[3]
    # 8 ms: 9 ms is 1 ms ahead, within the tolerance
    assert pair(ws, 8 * MS, age, tol) is ws[4]
    # 7 ms: 9 ms is 2 ms ahead (beyond), 4 ms is 3 ms old (within)
    assert pair(ws, 7 * MS, age, tol) is ws[3]
    # 20 ms: the newest is 11 ms old
    assert pair(ws, 20 * MS, age, tol) is None
    assert pair([], 0, age, tol) is None


def test_random_sequences_pair_as_the_brute_force_search():
    rng = np.random.default_rng(3)
    age, tol = PARAMS["max_wrench_age_s"], PARAMS["wrench_tolerance_s"]
    for _ in range(300):
        stamps = np.sort(rng.integers(0, 40, size=rng.integers(0, 12))) * 250_000
        ws = [wrench(int(s)) for s in stamps]
        state = int(rng.integers(0, 45)) * 250_000
        want = brute_force(ws, state, round(age * 1e9), round(tol * 1e9))
        assert pair(ws, state, age, tol) is want


def test_a_world_frame_force_is_taken_as_it_came_and_a_link_frame_one_turned(model):
    pairing = WrenchPairing(model, "world", Log())
    q = np.array([0.3, -0.5, 0.2, 0.1])
    f = np.array([1.0, -2.0, 0.5])
    pairing.add(0, "world", f)
    assert np.array_equal(pairing.force(PARAMS, 0, q), f)
    pairing.add(MS, "link2", f)
    # link2 hangs on joints 1 and 2, both about z: its frame is turned by q1 + q2
    a = q[0] + q[1]
    Rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    assert np.allclose(pairing.force(PARAMS, MS, q), Rz @ f, atol=1e-12)
    assert pairing.wrench_synced and pairing.force_fallback_steps == 0


def test_the_tools_weight_and_the_offset_come_off_in_the_sensor_frame(model):
    p = {**PARAMS, "tool.mass": 0.4, "tool.com": [0.0, 0.0, 0.05], "ft.use_torque": True}
    pairing = WrenchPairing(model, "world", Log())
    pairing.tare.offset = np.array([0.1, 0.2, 0.3, 0.01, 0.02, 0.03])
    q = np.array([0.3, -0.5, 0.2, 0.1])
    f, tau = np.array([1.0, -2.0, 0.5]), np.array([0.2, 0.0, -0.1])
    pairing.add(0, "world", f, tau)
    got = pairing.force(p, 0, q)
    # F_ext = reading + m g_sensor − offset (the sensor frame is the world's here)
    f_tool = -0.4 * GRAVITY
    want_f = f - f_tool - pairing.tare.offset[:3]
    assert np.allclose(got, want_f, atol=1e-12)
    # the moment about the end-effector point p: m_p = τ_net + (0 − p) × F_ext
    tau_net = tau - np.cross([0.0, 0.0, 0.05], f_tool) - pairing.tare.offset[3:]
    ee = model.evaluate(q, np.zeros(4)).p
    assert np.allclose(pairing.moment, tau_net + np.cross(-ee, want_f), atol=1e-12)


def test_no_usable_wrench_gives_zero_force_counted_and_ends_a_tare_window(model):
    log = Log()
    pairing = WrenchPairing(model, "world", log)
    q = np.zeros(4)
    pairing.begin_tare(PARAMS)
    pairing.add(0, None, None)  # a refused measurement
    assert np.array_equal(pairing.force(PARAMS, 0, q), np.zeros(3))
    assert pairing.force_fallback_steps == 1 and pairing.wrench_synced  # its stamp, refused
    assert pairing.tare_result == (False, "no usable wrench paired with a state")
    assert np.array_equal(pairing.force(PARAMS, 20 * MS, q), np.zeros(3))  # nothing near
    assert pairing.force_fallback_steps == 2 and not pairing.wrench_synced
    assert len(log.warnings) == 2 and "zero force (2 steps so far)" in log.warnings[1]


def test_a_tare_window_takes_the_mean_of_its_readings_as_the_offset(model):
    pairing = WrenchPairing(model, "world", Log())
    q, dq = np.zeros(4), np.zeros(4)
    readings = [np.array([1.0, 2.0, 3.0]) + 0.1 * k for k in range(5)]
    pairing.begin_tare(PARAMS)
    for k, f in enumerate(readings):  # the window: 4 ms from the first state, 5 states
        pairing.add(k * MS, "world", f)
        pairing.force(PARAMS, k * MS, q, dq)
    assert pairing.tared and pairing.tare_result[0], pairing.tare_result
    assert "the mean of 5 readings" in pairing.tare_result[1]
    assert np.allclose(pairing.tare.offset[:3], np.mean(readings, axis=0), atol=1e-12)
    # from then on the offset comes off every reading
    pairing.add(9 * MS, "world", np.array([5.0, 5.0, 5.0]))
    got = pairing.force(PARAMS, 9 * MS, q)
    assert np.allclose(got, np.array([5.0, 5.0, 5.0]) - np.mean(readings, axis=0), atol=1e-12)


def test_a_moving_arm_ends_the_tare_window_with_the_reason_and_keeps_the_old_offset(model):
    pairing = WrenchPairing(model, "world", Log())
    old = np.arange(6.0)
    pairing.tare.offset = old.copy()
    pairing.begin_tare(PARAMS)
    pairing.add(0, "world", np.ones(3))
    pairing.force(PARAMS, 0, np.zeros(4), np.array([0.0, 0.5, 0.0, 0.0]))
    assert pairing.tare_result[0] is False and "moving" in pairing.tare_result[1]
    assert not pairing.tared and np.array_equal(pairing.tare.offset, old)


def test_a_restart_keeps_only_the_wrenches_of_the_new_run(model):
    pairing = WrenchPairing(model, "world", Log())
    for s in (5 * MS, 6 * MS, 7 * MS):  # the old run
        pairing.add(s, "world", np.ones(3))
    pairing.add(0, "world", np.ones(3))  # the new run's first wrench came already
    pairing.restart(PARAMS, 0)
    assert [w[0] for w in pairing.wrenches] == [0]
    assert pairing.wrench_last_ns == 0
    pairing.restart(PARAMS, -MS)  # none left
    assert list(pairing.wrenches) == [] and pairing.wrench_last_ns == -1


def test_the_buffer_keeps_the_newest_wrenches(model):
    pairing = WrenchPairing(model, "world", Log())
    for k in range(WRENCH_BUFFER + 10):
        pairing.add(k, "world", np.ones(3))
    assert [w[0] for w in pairing.wrenches] == list(range(10, WRENCH_BUFFER + 10))
