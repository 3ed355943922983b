"""A plain rclpy ping-pong between two processes with the crank loop's message types and
QoS, and no physics and no law: the ceiling of a lockstep loop on this machine.

    python -m ric_bringup.pingpong pong
    python -m ric_bringup.pingpong ping N     # prints round trips per second
"""

from __future__ import annotations

import sys
import time

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

import ric_msgs_py as contract
from ric_msgs_py.process import StopFlag, make_executor

NAMES = ["joint1", "joint2", "joint3", "joint4", contract.CRANK_JOINT]
STATE, WRENCH, CLOCK, CMD = "/pingpong/state", "/pingpong/wrench", "/pingpong/clock", \
    "/pingpong/cmd"


def pong() -> int:
    """Answer every state (once its wrench of the same stamp is in) with a command."""
    stop = StopFlag()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("pong")
    pub = node.create_publisher(JointState, CMD, contract.COMMAND_QOS)
    pending = {"state": None, "wrench": None}

    def answer():
        s, w = pending["state"], pending["wrench"]
        if s is not None and w is not None and s == w:
            pub.publish(contract.effort_command_msg(s, NAMES[:4], [0.0] * 4))
            pending["state"] = None

    def on_state(msg):
        pending["state"] = contract.stamp_to_ns(msg.header.stamp)
        answer()

    def on_wrench(msg):
        pending["wrench"] = contract.stamp_to_ns(msg.header.stamp)
        answer()

    node.create_subscription(JointState, STATE, on_state, contract.CONTROL_QOS)
    node.create_subscription(WrenchStamped, WRENCH, on_wrench, contract.CONTROL_QOS)
    ex = make_executor()
    ex.add_node(node)
    while not stop and rclpy.ok():
        ex.spin_once(timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def ping(n: int) -> int:
    """Send n states (clock, state, wrench), each after the answer to the previous one."""
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("ping")
    q = contract.STATE_PUB_QOS
    pub_clock = node.create_publisher(Clock, CLOCK, q)
    pub_state = node.create_publisher(JointState, STATE, q)
    pub_wrench = node.create_publisher(WrenchStamped, WRENCH, q)
    answered = []
    node.create_subscription(JointState, CMD, lambda m: answered.append(1),
                             contract.COMMAND_QOS)
    ex = make_executor()
    ex.add_node(node)
    end = time.monotonic() + 30
    while (pub_state.get_subscription_count() == 0 or pub_wrench.get_subscription_count() == 0
           or node.count_publishers(CMD) == 0) and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)

    def send(k):
        ns = k * 1_000_000
        pub_clock.publish(Clock(clock=contract.ns_to_stamp(ns)))
        pub_state.publish(contract.joint_state_msg(ns, NAMES, [0.0] * 5, [0.0] * 5, [0.0] * 5))
        pub_wrench.publish(contract.wrench_msg(ns, (0.0, 0.0, 0.0)))

    # warm up, then time n round trips
    for phase, count in (("warm", 200), ("timed", n)):
        answered.clear()
        t0 = time.perf_counter()
        for k in range(count):
            send(k)
            deadline = time.monotonic() + 5.0
            while len(answered) <= k and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.01)
            if len(answered) <= k:
                print("no answer within 5 s", file=sys.stderr)
                return 1
        if phase == "timed":
            print(f"{count / (time.perf_counter() - t0):.1f}")
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    if sys.argv[1] == "pong":
        sys.exit(pong())
    sys.exit(ping(int(sys.argv[2])))
