"""A plain rclpy ping-pong between two processes: the crank loop's messages, QoS and way
of taking messages (:class:`~ric_msgs_py.process.ControlInputs`), and no physics and no
law: the ceiling of a lockstep loop on this machine.

Each round trip: ping publishes a wrench and a state (and a /clock every
``clock_every``-th round, as the simulator does), pong answers with an effort command once
it holds both, ping waits for it.

    python -m ric_lab.bench.pingpong pong [RT_PRIORITY [CPU]]
    python -m ric_lab.bench.pingpong ping N [CLOCK_EVERY [RT_PRIORITY [CPU]]]   # round trips/s

RT_PRIORITY > 0 runs the process at SCHED_FIFO, as the nodes do with ``rt_priority``;
CPU >= 0 keeps it on that CPU, as the nodes do with ``cpu``.
"""

from __future__ import annotations

import sys
import time
from array import array

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

import ric_msgs_py as contract
from ric_msgs_py.process import ControlInputs, StopFlag, apply_schedule

NAMES = ["joint1", "joint2", "joint3", "joint4", contract.CRANK_JOINT]
STATE, WRENCH, CLOCK, CMD = (
    "/pingpong/state",
    "/pingpong/wrench",
    "/pingpong/clock",
    "/pingpong/cmd",
)


# as the nodes run: no ROS log files of their own (~/.ros/log)
NO_LOG_FILES = ["pingpong", "--ros-args", "--disable-external-lib-logs"]


def pong(rt_priority: int = 0, cpu: int = -1) -> int:
    """Answer every state, once the wrench of the same stamp is in, with a command."""
    stop = StopFlag()
    rclpy.init(args=NO_LOG_FILES, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("pong")
    apply_schedule(node.get_logger(), rt_priority, cpu)
    pub = node.create_publisher(JointState, CMD, contract.COMMAND_QOS)
    inputs = ControlInputs(
        node,
        [(JointState, STATE, contract.CONTROL_QOS), (WrenchStamped, WRENCH, contract.CONTROL_QOS)],
    )
    cmd = contract.effort_command_msg(0, NAMES[:4], [0.0] * 4)
    state = wrench = None
    while not stop and rclpy.ok():
        # as the controller: woken by states, by the wrench only if it is still missing
        ready = inputs.wait(0.05, (0,) if state is None else (0, 1))
        if 0 in ready:
            while (msg := inputs.take(0)) is not None:
                q, dq, _ = contract.parse_joint_state(msg, NAMES[:4])
                state = contract.stamp_to_ns(msg.header.stamp)
        while state is not None and (wrench is None or wrench != state):
            if (msg := inputs.take(1)) is None:
                break
            wrench = contract.stamp_to_ns(msg.header.stamp)
        if state is not None and state == wrench:
            contract.set_stamp(cmd.header, state)
            pub.publish(cmd)
            state = None
    inputs.destroy()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def ping(n: int, clock_every: int = 10, rt_priority: int = 0, cpu: int = -1) -> int:
    """Send n states (wrench, state, every clock_every-th a clock), each after the answer
    to the previous one; print round trips per second."""
    rclpy.init(args=NO_LOG_FILES, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("ping")
    apply_schedule(node.get_logger(), rt_priority, cpu)
    q = contract.STATE_PUB_QOS
    pub_clock = node.create_publisher(Clock, CLOCK, q)
    pub_state = node.create_publisher(JointState, STATE, q)
    pub_wrench = node.create_publisher(WrenchStamped, WRENCH, q)
    inputs = ControlInputs(node, [(JointState, CMD, contract.CONTROL_QOS)])
    end = time.monotonic() + 30
    while (
        pub_state.get_subscription_count() == 0
        or pub_wrench.get_subscription_count() == 0
        or node.count_publishers(CMD) == 0
    ) and time.monotonic() < end:
        time.sleep(0.05)
    time.sleep(0.5)  # let the matching finish on both sides
    state = contract.joint_state_msg(0, NAMES, [0.0] * 5, [0.0] * 5, [0.0] * 5)
    wrench = contract.wrench_msg(0, (0.0, 0.0, 0.0))
    values = (0.0,) * 5

    def round_trip(k) -> bool:
        ns = k * 1_000_000
        contract.set_stamp(wrench.header, ns)
        contract.set_stamp(state.header, ns)
        # the simulator's per-step message work: three arrays and a stamp per message
        state.position = array("d", values)
        state.velocity = array("d", values)
        state.effort = array("d", values)
        pub_wrench.publish(wrench)
        pub_state.publish(state)
        if k % clock_every == 0:
            pub_clock.publish(Clock(clock=contract.ns_to_stamp(ns)))
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            if inputs.wait(0.05) and (msg := inputs.take(0)) is not None:
                if contract.stamp_to_ns(msg.header.stamp) == ns:
                    return True
        return False

    k = 0
    for phase, count in (("warm", 300), ("timed", n)):
        t0 = time.perf_counter()
        for _ in range(count):
            if not round_trip(k):
                print("no answer within 5 s", file=sys.stderr)
                return 1
            k += 1
        if phase == "timed":
            print(f"{count / (time.perf_counter() - t0):.1f}")
    inputs.destroy()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    args = sys.argv[1:]
    if args[0] == "pong":
        sys.exit(pong(*map(int, args[1:3])))
    sys.exit(ping(*map(int, args[1:5])))
