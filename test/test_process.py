"""The control path's process helpers: a wait set over a chosen subset of the control
topics, and CPU pinning refused with a warning instead of a crash."""

import os
import time

import rclpy
from std_msgs.msg import String

import ric_msgs_py as contract
from ric_msgs_py.process import ControlInputs, pin_to_cpu

A, B = "/process_test/a", "/process_test/b"


class Log:
    def __init__(self):
        self.warnings, self.infos = [], []

    def warning(self, text, **_):
        self.warnings.append(text)

    def info(self, text, **_):
        self.infos.append(text)


def _matched(pub, timeout=5.0):
    end = time.monotonic() + timeout
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.01)
    return pub.get_subscription_count() > 0


def test_wait_on_a_subset_of_topics(ros_context):
    node = rclpy.create_node("process_test", context=ros_context)
    inputs = ControlInputs(
        node, [(String, A, contract.CONTROL_QOS), (String, B, contract.CONTROL_QOS)]
    )
    try:
        pub_a = node.create_publisher(String, A, contract.STATE_PUB_QOS)
        pub_b = node.create_publisher(String, B, contract.STATE_PUB_QOS)
        assert _matched(pub_a) and _matched(pub_b)
        pub_b.publish(String(data="on b"))
        time.sleep(0.2)  # delivered by now
        t0 = time.monotonic()
        assert inputs.wait(0.3, (0,)) == []  # a message on b does not end a wait on a
        assert time.monotonic() - t0 >= 0.25
        assert inputs.wait(0.3) == [1]  # waiting on both, it does at once
        assert inputs.take(1).data == "on b"  # and it is still there to take
        assert inputs.take(1) is None
        pub_a.publish(String(data="on a"))
        assert inputs.wait(5.0, (0,)) == [0]
        assert inputs.take(0).data == "on a"
    finally:
        inputs.destroy()
        node.destroy_node()


def test_a_cpu_the_process_may_not_use_is_refused_with_a_warning():
    allowed = os.sched_getaffinity(0)
    cpu = max(allowed) + 64  # a CPU this process may not run on
    log = Log()
    assert pin_to_cpu(log, cpu) is False
    assert log.warnings and f"cpu {cpu}" in log.warnings[0]
    assert os.sched_getaffinity(0) == allowed  # nothing changed
