"""~/reset of a realtime simulator, called again and again while it runs, as
`ros2 service call /ric_sim/reset std_srvs/srv/Trigger` does: the node runs as its process
runs it (control path in one thread, an executor serving the service in another), and a
probe node plays the controller and the user."""

import sys
import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

import ric_msgs_py as contract
from ric_msgs_py.process import make_executor
from ric_sim.node import SimNode

RESETS = 40
STEPS_BETWEEN = 50  # states answered after each reset before the next one (50 ms)


class RunningSim:
    """A SimNode with its control path and its executor each in a thread of their own;
    whatever either raises is kept in ``errors``."""

    def __init__(self, context, **params):
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        self.sim = SimNode(context=context, parameter_overrides=overrides)
        self.executor = make_executor(context)
        self.executor.add_node(self.sim)
        self.errors: list[BaseException] = []
        self.done = threading.Event()
        self.threads = [
            threading.Thread(target=self._loop, args=(f,), daemon=True)
            for f in (self.sim.control_turn, lambda: self.executor.spin_once(timeout_sec=0.05))
        ]
        for t in self.threads:
            t.start()

    def _loop(self, turn) -> None:
        try:
            while not self.done.is_set():
                turn()
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            self.errors.append(exc)

    def alive(self) -> bool:
        return all(t.is_alive() for t in self.threads)

    def close(self) -> None:
        self.done.set()
        for t in self.threads:
            t.join(timeout=5.0)
        self.executor.shutdown()
        self.sim.destroy_node()


@pytest.fixture
def running(ros_context):
    # the process's switch interval (ric_msgs_py.process): the executor thread gets the
    # GIL as often as in a node process
    interval = sys.getswitchinterval()
    sys.setswitchinterval(2e-4)
    r = RunningSim(ros_context, mode="realtime", rate_hz=1000.0)
    yield r
    r.close()
    sys.setswitchinterval(interval)


def test_many_resets_during_a_realtime_run_neither_crash_nor_miscount(ros_context, running):
    sim = running.sim
    probe = rclpy.create_node("probe", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(probe)
    pub = probe.create_publisher(JointState, contract.EFFORT_COMMANDS, contract.COMMAND_QOS)
    seen = []  # stamps of the states, as they came

    def answer(msg):  # the controller: every state answered at once, zero torque
        stamp = contract.stamp_to_ns(msg.header.stamp)
        seen.append(stamp)
        pub.publish(contract.effort_command_msg(stamp, sim.arm_joints, [0.0] * 4))

    probe.create_subscription(JointState, contract.JOINT_STATES, answer, contract.CONTROL_QOS)
    client = probe.create_client(Trigger, f"/{contract.SIM_NODE}/reset")

    def spin_until(pred, timeout=10.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end and not pred():
            assert running.alive(), f"the simulator stopped: {running.errors!r}"
            executor.spin_once(timeout_sec=0.005)
        return pred()

    try:
        assert client.wait_for_service(timeout_sec=10.0)
        step = sim.step_ns
        for i in range(RESETS):
            # stepping, and answered: the probe's commands are applied
            assert spin_until(
                lambda: seen and seen[-1] >= STEPS_BETWEEN * step and sim.latency_samples > 0
            ), f"no stepping after reset {i}: {sim.diagnostics_values()}"
            n = len(seen)
            future = client.call_async(Trigger.Request())
            assert spin_until(future.done), f"no answer to reset {i}"
            assert future.result().success
            # the state of t = 0 is published again, and from it the run goes on
            assert spin_until(lambda n=n: 0 in seen[n:]), f"no state at t = 0 after reset {i}"
        assert spin_until(lambda: seen[-1] >= STEPS_BETWEEN * step)
        assert not running.errors, running.errors
        # Nothing bogus counted: an answer to a state from before a reset, in flight when
        # it came, is a stale command (stale_commands), not a rejected future stamp
        assert not sim.rejected, dict(sim.rejected)
        # every latency measured pairs a command with its own state's publication
        lat = sim.latency_us()
        assert lat.size > 0 and np.all(np.isfinite(lat)) and np.all(lat > 0)
    finally:
        executor.shutdown()
        probe.destroy_node()


def test_reset_after_reset_through_the_service_in_a_realtime_run(tmp_path):
    """Both node processes in realtime at 1 kHz, ~/reset called 40 times 0.1-0.3 s apart
    by a client of its own each time, as `ros2 service call` makes one: the simulator
    survives every reset (a crash is a NodeCrashed from check()), starts again from t = 0
    and is answered again, and neither node counts a rejection for it."""
    import random

    from rclpy.serialization import deserialize_message

    from ric_bringup.running.orchestrator import System, prepare_config

    rng = random.Random(15)
    with System(prepare_config(mode="ric", lockstep=False), tmp_path) as system:
        mon = system.monitor

        def spin_until(pred, timeout=20.0):
            end = time.monotonic() + timeout
            while time.monotonic() < end and not pred():
                system.check()
                mon.spin(0.01)
            system.check()
            return pred()

        class Stamps:
            """Stamps of a topic's messages from now on, read as they come."""

            def __init__(self, topic):
                self.rows, self.stamps = mon.raw[topic], []
                self.n = len(self.rows)

            def __call__(self):
                new, self.n = self.rows[self.n :], len(self.rows)
                self.stamps += [
                    contract.stamp_to_ns(deserialize_message(d, JointState).header.stamp)
                    for _, d in new
                ]
                return self.stamps

        def reset(i):
            states, commands = Stamps(contract.JOINT_STATES), Stamps(contract.EFFORT_COMMANDS)
            client = mon.node.create_client(Trigger, f"/{contract.SIM_NODE}/reset")
            try:
                assert client.wait_for_service(timeout_sec=10.0)
                future = client.call_async(Trigger.Request())
                assert spin_until(future.done), f"no answer to reset {i}"
                assert future.result().success
            finally:
                mon.node.destroy_client(client)
            # from t = 0 again, and answered again: a command for a state after it
            assert spin_until(lambda: 0 in states()), f"no state at t = 0 after reset {i}"

            def after():
                return states()[states().index(0) :]

            assert spin_until(lambda: max(after()) >= 50_000_000), f"no stepping after {i}"
            assert spin_until(lambda: any(0 < s <= max(after()) for s in commands()[-5:])), (
                f"not answered after reset {i}"
            )
            t_end = time.monotonic() + rng.uniform(0.05, 0.2)
            spin_until(lambda: time.monotonic() > t_end)

        for i in range(40):
            reset(i)
        mon.collect_final_diagnostics(timeout=5.0)  # a report from each after the last
        system.check()
        sim, ctl = (
            mon.diagnostics[f"{n}: loop"] for n in (contract.SIM_NODE, contract.CONTROLLER_NODE)
        )
        assert sim["rejected_commands"] == "0", sim
        assert ctl["rejected_inputs"] == "0", ctl
        assert ctl["non_finite_torques"] == "0"
