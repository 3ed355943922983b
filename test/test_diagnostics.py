"""The reusable /diagnostics report: what it carries after each fill, as a message built
afresh would (the nodes' reports are checked on the ROS graph in test_sim_node,
test_controller_node and test_faults)."""

import ctypes

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import deserialize_message, serialize_message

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


def dirty_freed_heap(marker: int) -> None:
    """Leave the C heap's freed blocks of small sizes (16-1024 bytes, a report's CDR buffer
    among them) filled with the byte ``marker``. rclpy's serializer takes its buffer from
    malloc and writes no alignment padding (the 3 bytes after the empty frame_id, bytes
    17-19, and more), so those bytes are whatever the block held: what earlier code in a
    long process left there. This makes that deterministic."""
    libc = ctypes.CDLL(None)
    libc.malloc.restype = ctypes.c_void_p
    libc.free.argtypes = [ctypes.c_void_p]
    for size in range(16, 1025, 16):
        blocks = [libc.malloc(size) for _ in range(8)]
        for b in blocks:
            ctypes.memset(b, marker, size)
        for b in blocks:
            libc.free(b)


def wire(msg) -> DiagnosticArray:
    """``msg`` as a subscriber reads it: serialized, then read back (the serializer's
    padding bytes are not the message's, so two serializations are compared as read)."""
    return deserialize_message(serialize_message(msg), DiagnosticArray)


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
        # each serialization on a heap left dirty differently, as after other tests
        dirty_freed_heap(ord("{"))
        got = wire(msg)
        dirty_freed_heap(0x03)
        assert got == wire(fresh("node: loop", "hw", level, message, values, stamp))
        assert [kv.key for kv in msg.status[0].values] == list(values)
