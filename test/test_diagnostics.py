"""The reusable /diagnostics report: what it carries after each fill, as a message built
afresh would (the nodes' reports are checked on the ROS graph in test_sim_node,
test_controller_node and test_faults)."""

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import serialize_message

from ric_msgs_py.diagnostics import OK, WARN, DiagnosticsReport


def fresh(name, hw, level, message, values, stamp):
    arr = DiagnosticArray(
        status=[
            DiagnosticStatus(
                level=level,
                name=name,
                message=message,
                hardware_id=hw,
                values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
            )
        ]
    )
    arr.header.stamp = stamp
    return arr


def test_each_fill_carries_exactly_its_values_as_a_fresh_message_would():
    report = DiagnosticsReport("node: loop", "hw")
    reports = [
        (OK, "running", {"steps": 10, "rate": "999.5", "stale": False}, Time(sec=1)),
        (OK, "running", {"steps": 11, "rate": "1000.1", "stale": False}, Time(sec=2)),
        # a new key (a first rejection of a kind): the value list is built again
        (
            WARN,
            "stale",
            {"steps": 11, "rejected_nan": 1, "rate": "0.0", "stale": True},
            Time(sec=3, nanosec=5),
        ),
        (OK, "running", {"steps": 12}, Time(sec=4)),
    ]
    first = None
    for level, message, values, stamp in reports:
        msg = report.fill(level, message, values, stamp)
        first = first or msg
        assert msg is first  # one object, refilled
        assert serialize_message(msg) == serialize_message(
            fresh("node: loop", "hw", level, message, values, stamp)
        )
        assert [kv.key for kv in msg.status[0].values] == list(values)
