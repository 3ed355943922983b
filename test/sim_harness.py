"""Drive a SimNode and a probe node in one private rclpy Context, in this thread."""

from __future__ import annotations

import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

import ric_msgs_py as contract
from ric_sim.node import SimNode


class SimHarness:
    def __init__(self, context, **params):
        overrides = [Parameter(k.replace("__", "."), value=v) for k, v in params.items()]
        self.sim = SimNode(context=context, parameter_overrides=overrides)
        self.probe = rclpy.create_node("probe", context=context)
        self.states: list[JointState] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.probe.create_subscription(
            JointState, contract.JOINT_STATES, self.states.append, contract.RECORD_QOS
        )
        self.probe.create_subscription(
            DiagnosticArray, contract.DIAGNOSTICS, self.diagnostics.append, 10
        )
        self.pub = self.probe.create_publisher(
            JointState, contract.EFFORT_COMMANDS, contract.COMMAND_QOS
        )
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.sim)
        self.executor.add_node(self.probe)
        self.arm = self.sim.arm_joints

    def turn(self) -> None:
        self.executor.spin_once(timeout_sec=0.001)
        self.sim.control_turn(0.001)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.turn()

    def spin_until(self, predicate, timeout: float = 5.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.turn()
        return predicate()

    def wait_matched(self, timeout: float = 5.0) -> None:
        ok = self.spin_until(
            lambda: (
                self.pub.get_subscription_count() > 0
                and self.sim.pub_state.get_subscription_count() >= 1
            ),
            timeout,
        )
        assert ok, "probe and simulator did not discover each other"

    def last_stamp(self) -> int:
        return contract.stamp_to_ns(self.states[-1].header.stamp) if self.states else -1

    def step_and_wait(self, efforts, names=None) -> None:
        """Answer the current state and wait until the probe has the next one."""
        k = self.sim.k
        self.send(k * self.sim.step_ns, efforts, names)
        assert self.spin_until(lambda: self.last_stamp() == (k + 1) * self.sim.step_ns), (
            f"no state for step {k + 1}"
        )

    def send(self, stamp_ns: int, efforts, names=None) -> None:
        self.pub.publish(contract.effort_command_msg(stamp_ns, names or self.arm, efforts))

    def close(self) -> None:
        self.executor.shutdown()
        self.probe.destroy_node()
        self.sim.destroy_node()
