"""The simulator's F/T output: a constant bias and seeded white noise on the contact force
(ft.bias, ft.noise_std, ft.seed), the same in the ric_sim node and in the in-process run;
none by default."""

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from sim_harness import SimHarness

import ric_msgs_py as contract
from ric_bringup.analysis.run_metrics import run
from ric_bringup.record.recording import deserialize, read_recording
from ric_sim.ft_output import FtOutput

BIAS = [3.0, -2.0, 1.5, 0.1, 0.2, -0.3]


def test_by_default_the_reading_is_the_contact_force_itself():
    f = np.array([1.0, -0.0, 2.5])
    force, torque = FtOutput().wrench(5, f)
    assert force is f and tuple(torque) == (0.0, 0.0, 0.0)


def test_bias_is_added_and_the_noise_is_white_with_its_std_and_seeded():
    out = FtOutput(BIAS, noise_std=0.5, seed=3)
    f = np.array([1.0, 2.0, 3.0])
    readings = np.array([out.wrench(k * 1_000_000, f)[0] for k in range(2000)])
    noise = readings - f - BIAS[:3]
    # sample mean within 4 standard errors of 0, sample std within 4 of its own (s/sqrt(2n))
    n = len(noise)
    assert np.all(np.abs(noise.mean(axis=0)) < 4 * 0.5 / np.sqrt(n))
    assert np.all(np.abs(noise.std(axis=0) - 0.5) < 4 * 0.5 / np.sqrt(2 * n))
    # uncorrelated between components and steps
    assert abs(np.corrcoef(noise[:, 0], noise[:, 1])[0, 1]) < 4 / np.sqrt(n)
    assert abs(np.corrcoef(noise[1:, 0], noise[:-1, 0])[0, 1]) < 4 / np.sqrt(n)
    np.testing.assert_array_equal(out.wrench(7, f)[1], BIAS[3:])
    # a stamp always reads the same (a re-sent state); another seed reads otherwise
    np.testing.assert_array_equal(out.wrench(7, f)[0], FtOutput(BIAS, 0.5, 3).wrench(7, f)[0])
    assert not np.array_equal(out.wrench(7, f)[0], FtOutput(BIAS, 0.5, 4).wrench(7, f)[0])


def _sim_wrenches(context, steps=5, **params):
    """{stamp: (force, torque)} the ric_sim node publishes over ``steps`` lockstep steps."""
    h = SimHarness(context, mode="lockstep", deadline_s=5.0, **params)
    got = {}
    try:
        h.probe.create_subscription(
            WrenchStamped,
            contract.WRENCH,
            lambda m: got.setdefault(
                contract.stamp_to_ns(m.header.stamp),
                (
                    np.array([m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]),
                    np.array([m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z]),
                ),
            ),
            contract.RECORD_QOS,
        )
        h.wait_matched()
        for _ in range(steps):
            h.step_and_wait([1.0, -0.5, 0.0, 0.0])
        assert h.spin_until(lambda: steps * h.sim.step_ns in got)
    finally:
        h.close()
    return got


def test_the_sim_node_publishes_the_contact_force_with_bias_and_noise(ros_context):
    plain = _sim_wrenches(ros_context)
    noisy = _sim_wrenches(ros_context, ft__bias=BIAS, ft__noise_std=0.2, ft__seed=11)
    expect = FtOutput(BIAS, 0.2, 11)
    assert set(noisy) == set(plain)
    for stamp, (f, t) in plain.items():
        np.testing.assert_array_equal(t, [0.0, 0.0, 0.0])
        want_f, want_t = expect.wrench(stamp, f)
        np.testing.assert_allclose(noisy[stamp][0], want_f, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(noisy[stamp][1], want_t)
        assert not np.allclose(noisy[stamp][0], f + BIAS[:3])  # the noise is in


@pytest.mark.parametrize("noise", [0.0, 0.2])
def test_the_inproc_run_writes_the_same_sensor_output(tmp_path, noise):
    """The first state (t = 0) is the same with and without bias: its wrench differs by
    exactly the sensor's output, as the ric_sim node writes it."""

    def first_wrench(out, params):
        m = run(out=out, transport="inproc", duration=0.01, params=params)
        topics, _ = read_recording(m["recording"])
        msg = deserialize(topics, contract.WRENCH)[0][1]
        assert contract.stamp_to_ns(msg.header.stamp) == 0
        w = msg.wrench
        return (
            np.array([w.force.x, w.force.y, w.force.z]),
            np.array([w.torque.x, w.torque.y, w.torque.z]),
        )

    f, _ = first_wrench(tmp_path / "plain", {})
    got_f, got_t = first_wrench(
        tmp_path / "biased", {"ric_sim": {"ft.bias": BIAS, "ft.noise_std": noise, "ft.seed": 5}}
    )
    want_f, want_t = FtOutput(BIAS, noise, 5).wrench(0, f)
    np.testing.assert_allclose(got_f, want_f, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got_t, want_t)
