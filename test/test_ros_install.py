"""The installed ROS 2 (rclpy + Fast DDS + common_interfaces) works in this virtualenv."""

import time

import pytest


def test_rclpy_imports_and_uses_fastrtps():
    import rclpy

    assert rclpy.get_rmw_implementation_identifier() == "rmw_fastrtps_cpp"


def test_discovery_is_local_and_domain_private(domain_id):
    import os

    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert os.environ["ROS_DOMAIN_ID"] == str(domain_id)


def test_joint_state_round_trip(ros_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    node = rclpy.create_node("ric_round_trip", context=ros_context)
    received = []
    node.create_subscription(JointState, "round_trip", received.append, 10)
    pub = node.create_publisher(JointState, "round_trip", 10)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    msg = JointState(name=["a", "b"], position=[1.5, -2.25], effort=[0.5, 7.0])
    deadline = time.monotonic() + 10.0
    try:
        while not received and time.monotonic() < deadline:
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
    if not received:
        pytest.fail("no JointState came back within 10 s: the ROS 2 install is broken")
    got = received[0]
    assert list(got.name) == ["a", "b"]
    assert list(got.position) == [1.5, -2.25]
    assert list(got.effort) == [0.5, 7.0]
