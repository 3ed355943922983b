"""The arm's description on /robot_description, as robot_state_publisher offers it, so
RViz, Foxglove and any other ROS tool can draw the arm of a running system."""

from __future__ import annotations

from pathlib import Path

from . import contract


def urdf_string(urdf: str) -> str:
    """The URDF text of ``urdf``: a file's path, or the text itself (starts with "<")."""
    return urdf if urdf.lstrip().startswith("<") else Path(urdf).read_text()


def publish_robot_description(node, urdf_path: str, text: str | None = None):
    """Publish the URDF ``urdf_path`` (a path, or the text itself; or its ``text``, when
    given) once on
    /robot_description (std_msgs/String, transient local: later subscribers get it too);
    the publisher, to keep alive."""
    from std_msgs.msg import String

    # relative: in a namespace (--ros-args -r __ns:=/left) it is /left/robot_description
    pub = node.create_publisher(
        String, contract.relative(contract.ROBOT_DESCRIPTION), contract.DESCRIPTION_QOS
    )
    pub.publish(String(data=urdf_string(urdf_path) if text is None else text))
    return pub


def description_cdr(urdf_path: str) -> bytes:
    """The serialized std_msgs/String of the URDF ``urdf_path`` (a path or the text), as a
    publisher sends it (for a recording written without ROS)."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    data = serialize_message(String(data=urdf_string(urdf_path)))
    # a string message ends with its terminating NUL, padded to 4 bytes; rclpy's buffer
    # can hold slack past that, which no publisher puts on the wire
    n = 4 + 4 + int.from_bytes(data[4:8], "little")
    return data[: n + (-n % 4)]
