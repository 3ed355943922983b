"""A publisher or a subscriber of many states, for test_dds: run as a process.

python dds_peer.py sub N     # prints "ready", "first" when the first state came, then
                             # "done COUNT MONOTONIC_TIME" once it has N + 1
python dds_peer.py pub N     # prints "matched"; on a line of stdin publishes one state,
                             # on the next N more
"""

import sys
import time

import rclpy
from sensor_msgs.msg import JointState

import ric_msgs_py as contract
from ric_msgs_py import cdr

TOPIC = "/test_dds/states"


def sub(n: int) -> None:
    node = rclpy.create_node("dds_peer_sub")
    got = []
    node.create_subscription(JointState, TOPIC, lambda m: got.append(1), contract.RECORD_QOS)
    print("ready", flush=True)
    end = time.monotonic() + 60
    while not got and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.01)
    print("first", flush=True)  # matched on this side too: what follows is not lost
    n += 1
    while len(got) < n and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.001)
    print(f"done {len(got)} {time.monotonic():.6f}", flush=True)


def pub(n: int) -> None:
    node = rclpy.create_node("dds_peer_pub")
    pub = node.create_publisher(JointState, TOPIC, contract.STATE_PUB_QOS)
    end = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.01)
    print("matched", flush=True)
    writer = cdr.JointStateWriter(["a", "b", "c", "d", "e"])
    sys.stdin.readline()
    pub.publish(writer.write(0, [0.0] * 5, [0.0] * 5, [0.0] * 5))
    sys.stdin.readline()
    for k in range(n):
        pub.publish(writer.write(k, [0.0] * 5, [0.0] * 5, [0.0] * 5))
    print("sent", flush=True)
    sys.stdin.readline()  # stay, so the writer can repair what the reader missed


if __name__ == "__main__":
    rclpy.init()
    {"sub": sub, "pub": pub}[sys.argv[1]](int(sys.argv[2]))
