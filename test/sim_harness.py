"""Drive a SimNode and a probe node in one private rclpy Context, in this thread."""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from node_harness import NodeHarness, overrides
from sensor_msgs.msg import JointState

import ric_msgs_py as contract
from ric_sim.node import SimNode


class SimHarness(NodeHarness):
    """The simulator node (``sim``) with ``params`` and a probe that records its states and
    diagnostics and publishes effort commands (``pub``)."""

    turn_s = 0.001

    def __init__(self, context, **params):
        self.sim = SimNode(context=context, parameter_overrides=overrides(params))
        super().__init__(context, self.sim)
        self.states: list[JointState] = self.record(JointState, contract.JOINT_STATES)
        self.diagnostics: list[DiagnosticArray] = self.record(
            DiagnosticArray, contract.DIAGNOSTICS, 10
        )
        self.pub = self.publisher(JointState, contract.EFFORT_COMMANDS, contract.COMMAND_QOS)
        self.arm = self.sim.arm_joints

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.turn()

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
