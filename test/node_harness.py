"""Drive a node under test (the controller or the simulator) and a probe node in one private
rclpy Context, in this thread; and the controller's harnesses the node tests share."""

from __future__ import annotations

import math
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

import ric_msgs_py as contract
from ric_controller.node import ControllerNode

Q0 = np.deg2rad([90.0, 30.0, -110.0, -40.0])
ARM = ["joint1", "joint2", "joint3", "joint4"]
NAMES = ARM + [contract.CRANK_JOINT]


def overrides(params: dict) -> list[Parameter]:
    """Parameter overrides of ``params``; ``__`` in a name stands for ``.`` (keyword
    arguments cannot hold a dot)."""
    return [Parameter(k.replace("__", "."), value=v) for k, v in params.items()]


def stamps(msgs) -> list[int]:
    return [contract.stamp_to_ns(m.header.stamp) for m in msgs]


class NodeHarness:
    """``node`` and a probe node on one executor. A turn spins the executor once and runs
    the node's control path once, ``turn_s`` [s] each unless told otherwise."""

    turn_s = 0.005

    def __init__(self, context, node):
        self.node = node
        self.probe = rclpy.create_node("probe", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)
        self.executor.add_node(self.probe)

    def record(self, cls, topic, qos=contract.RECORD_QOS) -> list:
        """The list the probe appends each ``cls`` message on ``topic`` to."""
        got: list = []
        self.probe.create_subscription(cls, topic, got.append, qos)
        return got

    def publisher(self, cls, topic, qos=contract.STATE_PUB_QOS):
        return self.probe.create_publisher(cls, topic, qos)

    def turn(self, spin_s: float | None = None, control_s: float | None = None) -> None:
        self.executor.spin_once(timeout_sec=self.turn_s if spin_s is None else spin_s)
        self.node.control_turn(self.turn_s if control_s is None else control_s)

    def spin_until(self, predicate, timeout: float = 5.0, **turn) -> bool:
        """Turn until ``predicate()`` holds or ``timeout`` [s] has passed; whether it holds."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.turn(**turn)
        return predicate()

    def close(self) -> None:
        self.executor.shutdown()
        self.probe.destroy_node()
        self.node.destroy_node()


class ControllerHarness(NodeHarness):
    """The controller node (``ctl``) with ``params`` and a probe with publishers of the
    joint states and the wrench."""

    def __init__(self, context, **params):
        # The states a test feeds do not follow the torques: the guard would see an arm
        # stalled against its torque limits and (rightly) trip. Tests of the guard enable it.
        params.setdefault("guard__enabled", False)
        self.ctl = ControllerNode(context=context, parameter_overrides=overrides(params))
        super().__init__(context, self.ctl)
        self.pub_state = self.publisher(JointState, contract.JOINT_STATES)
        self.pub_wrench = self.publisher(WrenchStamped, contract.WRENCH)


class Harness(ControllerHarness):
    """The controller for the planar arm and a probe that feeds it states and records its
    commands, torques, task state and diagnostics."""

    def __init__(self, context, **params):
        super().__init__(context, **params)
        self.commands = self.record(JointState, contract.EFFORT_COMMANDS)
        self.torques = self.record(JointState, contract.CONTROLLER_TOPICS["torques"])
        self.task = self.record(JointState, contract.CONTROLLER_TOPICS["task_state"])
        self.diags = self.record(DiagnosticArray, contract.DIAGNOSTICS, 10)
        assert self.spin_until(
            lambda: (
                self.pub_state.get_subscription_count() > 0
                and self.pub_wrench.get_subscription_count() > 0
                and len(self.probe.get_publishers_info_by_topic(contract.EFFORT_COMMANDS)) > 0
            )
        )

    def state(self, stamp_ns, q=Q0, dq=np.zeros(4), names=NAMES, wrench=(0.0, 0.0, 0.0)):
        pos = [*q, math.pi][: len(names)]
        vel = [*dq, 0.0][: len(names)]
        self.pub_state.publish(
            contract.joint_state_msg(stamp_ns, names, pos, vel, [0.0] * len(names))
        )
        if wrench is not None:
            self.pub_wrench.publish(contract.wrench_msg(stamp_ns, wrench))
