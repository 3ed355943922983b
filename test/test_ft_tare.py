"""The F/T sensor's reading made a contact force at the controller node: ~/tare finds the
sensor's offset (refused, with the reason, while the arm moves or is in contact), and the
tool's weight is taken off in the sensor's frame, however that frame is turned."""

import functools
import threading
import time

import numpy as np
import pytest
from node_harness import Q0, stamps
from std_srvs.srv import Trigger
from test_wrench_pairing import STATE_NS, T0_NS, SensorHarness

import ric_msgs_py as contract
from ric_bringup.paths import PLANAR_URDF
from ric_controller.ft_sensor import GRAVITY
from ric_sim.ft_output import FtOutput

WINDOW_S = 0.1  # ft.tare_window_s: 20 states at 200 Hz
BIAS = (3.0, -2.0, 1.5, 0.1, 0.2, -0.3)
NOISE = 0.2  # [N]


class TareHarness(SensorHarness):
    """SensorHarness (unfiltered force in the world frame on /ric_controller/force) with a
    ~/tare client. The service waits for the control path to collect its window, so while
    it is called the executor spins in a thread of its own (as in the node's process)."""

    def __init__(self, context, **params):
        super().__init__(context, **{"ft__tare_window_s": WINDOW_S, **params})
        self.client = self.probe.create_client(Trigger, f"/{contract.CONTROLLER_NODE}/tare")
        assert self.spin_until(lambda: self.client.service_is_ready())
        self.k = 0

    def send(self, force, dq=np.zeros(4), frame=contract.WORLD_FRAME):
        """The next state (200 Hz) with the wrench ``force`` of its stamp."""
        stamp = T0_NS + self.k * STATE_NS
        self.k += 1
        self.pub_wrench.publish(contract.wrench_msg(stamp, force, frame=frame))
        self.state(stamp, dq=dq, wrench=None)
        return stamp

    def tare(self, reading, dq=np.zeros(4), frame=contract.WORLD_FRAME):
        """Call ~/tare while sending states with the wrench ``reading(stamp)``; the
        response."""
        stop = threading.Event()

        def spin():
            while not stop.is_set():
                self.executor.spin_once(timeout_sec=0.005)

        spinner = threading.Thread(target=spin)
        spinner.start()
        try:
            future = self.client.call_async(Trigger.Request())
            # the window starts at the first state after the call: wait until it is open
            assert self.control_until(lambda: self.ctl.core.tare.collecting or future.done())
            for _ in range(200):
                if future.done():
                    break
                # (the probe's subscriptions wait: the executor is in the service call)
                n = self.ctl.steps
                stamp = T0_NS + self.k * STATE_NS
                self.send(reading(stamp), dq=dq, frame=frame)
                assert self.control_until(lambda: self.ctl.steps > n or future.done())
            assert self.control_until(future.done)
        finally:
            stop.set()
            spinner.join()
        return future.result()

    def control_until(self, pred, timeout=10.0):
        """Run the control path (the executor spins elsewhere) until ``pred``."""
        end = time.monotonic() + timeout
        while time.monotonic() < end and not pred():
            self.ctl.control_turn(0.001)
        return pred()

    def force_of(self, force, frame=contract.WORLD_FRAME):
        """/ric_controller/force for the next state with the wrench ``force``."""
        stamp = self.send(force, frame=frame)
        assert self.turn_until(lambda: self.forces and stamps(self.forces)[-1] == stamp)
        f = self.forces[-1].wrench.force
        return np.array([f.x, f.y, f.z])


@pytest.fixture
def tare_harness(harnesses):
    return functools.partial(harnesses, TareHarness)


def test_tare_is_refused_with_the_reason_while_the_arm_moves(tare_harness):
    h = tare_harness()
    res = h.tare(lambda stamp: BIAS[:3], dq=np.array([0.0, 0.05, 0.0, 0.0]))
    assert not res.success
    assert "moving" in res.message and "0.05" in res.message
    # nothing was tared: the reading is still the force
    np.testing.assert_array_equal(h.force_of((4.0, 5.0, 6.0)), [4.0, 5.0, 6.0])


def test_tare_is_refused_with_the_reason_in_contact(tare_harness):
    h = tare_harness(ft__tare_max_force=10.0)
    res = h.tare(lambda stamp: (12.0, 0.0, 0.0))
    assert not res.success
    assert "contact" in res.message and "12" in res.message
    np.testing.assert_array_equal(h.force_of((4.0, 5.0, 6.0)), [4.0, 5.0, 6.0])


def test_a_tared_biased_noisy_sensor_reads_as_the_unbiased_one_within_the_noise(tare_harness):
    """The simulator's F/T output (ric_sim.ft_output) with a bias and white noise, tared at
    rest, then in contact: the force the law takes is the unbiased sensor's, to within the
    error of a mean of the window's noise."""
    biased, unbiased = FtOutput(BIAS, NOISE, seed=7), FtOutput((0.0,) * 6, NOISE, seed=7)
    h = tare_harness()
    res = h.tare(lambda stamp: biased.wrench(stamp, np.zeros(3))[0])
    assert res.success, res.message
    n = round(WINDOW_S / (STATE_NS * 1e-9)) + 1  # states from the first to the window's end
    assert f"mean of {n} readings" in res.message
    contact = np.array([8.0, -5.0, 0.0])
    for _ in range(10):
        stamp = T0_NS + h.k * STATE_NS
        got = h.force_of(biased.wrench(stamp, contact)[0])
        want = unbiased.wrench(stamp, contact)[0]
        # the offset's error is the window's mean noise: std NOISE / sqrt(n) per component
        np.testing.assert_allclose(got, want, rtol=0, atol=5 * NOISE / np.sqrt(n))
        # and the bias itself is gone (it is many times that error)
        assert np.abs(got - want).max() < 0.1 * np.abs(BIAS[:3]).min()


@pytest.fixture
def sensor_urdf(tmp_path):
    """The planar arm with an F/T sensor frame at the end-effector, turned out of the arm's
    plane (so gravity has components along all of its axes)."""
    text = PLANAR_URDF.read_text().replace(
        "</robot>",
        """
  <joint name="ft_mount" type="fixed">
    <parent link="ee"/><child link="ft_sensor"/>
    <origin xyz="0 0 0" rpy="0.4 -0.9 0.3"/>
  </joint>
  <link name="ft_sensor"/>
</robot>""",
    )
    path = tmp_path / "planar4_ft.urdf"
    path.write_text(text)
    return path


def planar4_arm() -> dict:
    """What a URDF of no robot folder states itself: the end-effector, posture and friction
    the nodes would take from a folder, here planar4's (its folder's defaults)."""
    from ric_msgs_py.robot import shared_specs

    d = {s.name: s.default for s in shared_specs(None)}
    return {k: d[k] for k in ("ee_link", "initial_joint_angles_deg", "friction")}


def test_the_tools_weight_is_taken_off_in_a_turned_sensor_frame(tare_harness, sensor_urdf):
    mass, com = 1.5, [0.01, 0.02, 0.05]
    h = tare_harness(urdf_path=str(sensor_urdf), tool__mass=mass, tool__com=com, **planar4_arm())
    R, _ = h.ctl.model.link_placement(Q0, "ft_sensor")
    # the sensor reads, in its own frame, the contact plus the force holding the tool up
    # (world: -m g)
    for contact in ([0.0, 0.0, 0.0], [6.0, -4.0, 2.0]):
        reading = R.T @ (np.array(contact) - mass * GRAVITY)
        np.testing.assert_allclose(
            h.force_of(reading, frame="ft_sensor"), contact, rtol=0, atol=1e-9
        )


def test_the_offset_is_taken_off_in_the_sensors_frame_before_it_is_turned(
    tare_harness, sensor_urdf
):
    """A sensor turned out of the arm's plane, with a bias in its own frame: the tare's
    offset comes off the reading in that frame, then the force is turned into the world
    (offset taken off after the turn, the force would be off by R b - b, 3.6 N here)."""
    h = tare_harness(urdf_path=str(sensor_urdf), **planar4_arm())
    R, _ = h.ctl.model.link_placement(Q0, "ft_sensor")
    bias = np.array(BIAS[:3])
    assert np.linalg.norm(R @ bias - bias) > 1.0  # the test can tell the two apart
    res = h.tare(lambda stamp: bias, frame="ft_sensor")
    assert res.success, res.message
    for contact in ([6.0, -4.0, 2.0], [0.0, 3.0, -7.0]):
        reading = R.T @ np.array(contact) + bias
        np.testing.assert_allclose(
            h.force_of(reading, frame="ft_sensor"), contact, rtol=0, atol=1e-9
        )


def test_a_refused_tare_keeps_the_offset_found_before(tare_harness):
    h = tare_harness()
    assert h.tare(lambda stamp: BIAS[:3]).success
    res = h.tare(lambda stamp: BIAS[:3], dq=np.array([0.2, 0.0, 0.0, 0.0]))
    assert not res.success and "moving" in res.message
    np.testing.assert_allclose(
        h.force_of(np.add(BIAS[:3], (4.0, 5.0, 6.0))), [4.0, 5.0, 6.0], rtol=0, atol=1e-12
    )
