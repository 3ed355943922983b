"""Reading and writing the control path's messages as serialized (CDR) bytes.

Why: turning a sensor_msgs/JointState into a Python message object costs more than the
rest of the take (on this machine about 17 µs of a 20 µs take, and several times that
with cold caches in a 1 kHz loop). The nodes take /joint_states, /ft_sensor/wrench and
/effort_commands raw and read the few fields they need with numpy views.

A publisher sends the same names, frame and value counts in every message: once one of
its messages has been parsed in full, the next ones whose other bytes are the same are
read as one numpy view at known offsets (:class:`MessageLayout`; 12 → 4 µs for a
state here, 5 → 2 µs for a wrench).

Writing is the mirror image: a publisher of fixed names keeps the serialized message as a
template and writes the stamp and the values into it (:class:`JointStateWriter`,
:class:`WrenchWriter`); publishing those bytes skips rclpy's conversion of the message
object, about 10 µs per message here.

The bytes read come from the network, so nothing in them is trusted: every length and offset
is checked against the buffer, and anything that does not fit is a
:class:`~ric_msgs_py.contract.ContractError` of kind ``malformed``, never another
exception. Layout: the 4-byte encapsulation header (CDR, little or big endian), then the
fields in order, each aligned to its own size counted from the end of that header (XCDR1,
as Fast DDS writes ROS 2 messages).
"""

from __future__ import annotations

import struct
from typing import NoReturn

import numpy as np

from .errors import ContractError

# encapsulation id (big-endian uint16) -> byte order of the body
_BYTE_ORDER = {0x0000: ">", 0x0001: "<"}
_MAX_NAME_BYTES = 256
_MAX_COUNT = 1024  # joints in a message: far beyond any arm, small enough to bound work


class _Reader:
    __slots__ = ("buf", "pos", "order", "what")

    def __init__(self, data: bytes, what: str) -> None:
        self.what = what
        if len(data) < 4:
            self.fail(f"{len(data)} bytes, shorter than the CDR header")
        order = _BYTE_ORDER.get(int.from_bytes(data[:2], "big"))
        if order is None:
            self.fail(f"unknown CDR encapsulation 0x{data[:2].hex()}")
        self.buf = memoryview(data)[4:]
        self.pos = 0
        self.order = order

    def fail(self, why: str) -> NoReturn:
        raise ContractError("malformed", f"{self.what}: {why}")

    def _align(self, size: int) -> None:
        self.pos += -self.pos % size

    def u32(self) -> int:
        self._align(4)
        end = self.pos + 4
        if end > len(self.buf):
            self.fail("truncated")
        (v,) = struct.unpack_from(self.order + "I", self.buf, self.pos)
        self.pos = end
        return v

    def i32(self) -> int:
        v = self.u32()
        return v - (1 << 32) if v >= 1 << 31 else v

    def string(self) -> str:
        n = self.u32()  # bytes including the terminating NUL
        if n == 0 or n > _MAX_NAME_BYTES or self.pos + n > len(self.buf):
            self.fail(f"string of {n} bytes")
        raw = bytes(self.buf[self.pos : self.pos + n - 1])
        self.pos += n
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            self.fail("string is not UTF-8")

    def doubles(self, count: int) -> np.ndarray:
        if count == 0:  # nothing to align to: an empty last sequence ends the buffer
            return np.empty(0)
        self._align(8)
        end = self.pos + 8 * count
        if end > len(self.buf):
            self.fail("truncated")
        out = np.frombuffer(self.buf, dtype=self.order + "f8", count=count, offset=self.pos)
        self.pos = end
        return out

    def double_sequence(self) -> np.ndarray:
        n = self.u32()
        if n > _MAX_COUNT:
            self.fail(f"sequence of {n} values")
        return self.doubles(n)

    def header(self) -> tuple[int, str]:
        sec = self.i32()
        nanosec = self.u32()
        return sec * 1_000_000_000 + nanosec, self.string()


# what -> (serialized name list, names, its length): a publisher sends the same names in
# every message, so one comparison of bytes replaces decoding them.
_names_seen: dict = {}


def _read_joint_state(data: bytes, what: str):
    """(byte order, stamp_ns, frame_id, names, blocks) of a serialized JointState;
    blocks: (values, offset of the values in ``data``) of position, velocity, effort."""
    r = _Reader(data, what)
    stamp, frame = r.header()
    r._align(4)
    start = r.pos
    seen = _names_seen.get(what)
    if seen is not None and r.buf[start : start + seen[2]] == seen[0]:
        names = seen[1]
        r.pos = start + seen[2]
    else:
        n = r.u32()
        if n > _MAX_COUNT:
            r.fail(f"{n} joint names")
        names = [r.string() for _ in range(n)]
        _names_seen[what] = (bytes(r.buf[start : r.pos]), names, r.pos - start)
    blocks = []
    for _ in range(3):
        values = r.double_sequence()
        blocks.append((values, r.pos - 8 * len(values) + 4))  # +4: the CDR header
    return r.order, stamp, frame, list(names), blocks  # names: the caller's own list


def joint_state_fields(data: bytes, what: str = "joint state"):
    """(stamp_ns, frame_id, names, position, velocity, effort) of a serialized
    sensor_msgs/JointState; the arrays are read-only views of ``data``."""
    _, stamp, frame, names, blocks = _read_joint_state(data, what)
    return (stamp, frame, names, *(values for values, _ in blocks))


class MessageLayout:
    """Where the values sit in a well-formed little-endian JointState or WrenchStamped,
    to read the next messages of the same publisher without parsing them again.

    A publisher sends the same frame, names and value counts in every message; only the
    stamp and the values change. A message of the same length whose other bytes all equal
    this one's has, field for field, the same layout: its values are one numpy view away
    (:meth:`values`), and everything a full parse would check about it holds already. Any
    other message gets ``None`` and takes the full parse."""

    __slots__ = ("length", "fixed", "first", "count", "blocks")

    def __init__(self, data: bytes, blocks) -> None:
        """``blocks``: (count, offset in ``data``) of position, velocity, effort."""
        self.length = len(data)
        values = sorted((o, o + 8 * c) for c, o in blocks if c)
        # every byte but the stamp (4-12) and the values: compared for equality
        holes = [(4, 12)] + values
        self.fixed, start = [], 0
        for a, b in holes:
            if a > start:
                self.fixed.append((start, a, bytes(data[start:a])))
            start = b
        if start < len(data):
            self.fixed.append((start, len(data), bytes(data[start:])))
        self.first = values[0][0] if values else len(data)
        self.count = (len(data) - self.first) // 8
        # where each field starts among the doubles read from ``first`` on, and its count
        self.blocks = [(c, (o - self.first) // 8 if c else 0) for c, o in blocks]

    @classmethod
    def of_joint_state(cls, data: bytes, what: str = "joint state"):
        """The layout of a JointState (raises ``malformed`` as :func:`joint_state_fields`);
        None for a big-endian message, which always takes the full parse. Blocks:
        position, velocity, effort."""
        order, *_, blocks = _read_joint_state(data, what)
        if order != "<":
            return None
        return cls(data, [(len(values), offset) for values, offset in blocks])

    @classmethod
    def of_wrench(cls, data: bytes, what: str = "wrench"):
        """The layout of a WrenchStamped (raises ``malformed`` as :func:`wrench_fields`),
        or None for a big-endian one. One block: force and torque, 6 doubles."""
        order, *_, offset = _read_wrench(data, what)
        if order != "<":
            return None
        return cls(data, [(6, offset)])

    def values(self, data: bytes):
        """(stamp_ns, doubles from ``first`` on) of a message with this layout, else
        None. The doubles are a read-only view of ``data``."""
        if len(data) != self.length:
            return None
        for a, b, ref in self.fixed:
            if data[a:b] != ref:
                return None
        sec, nanosec = _STAMP.unpack_from(data, 4)
        return (sec * 1_000_000_000 + nanosec, np.frombuffer(data, "<f8", self.count, self.first))


_STAMP = struct.Struct("<iI")


def _read_wrench(data: bytes, what: str):
    """(byte order, stamp_ns, frame_id, the 6 doubles, their offset in ``data``) of a
    serialized WrenchStamped."""
    r = _Reader(data, what)
    stamp, frame = r.header()
    values = r.doubles(6)
    return r.order, stamp, frame, values, r.pos - 48 + 4  # +4: the CDR header


def wrench_fields(data: bytes, what: str = "wrench"):
    """(stamp_ns, frame_id, force (3,), torque (3,)) of a serialized
    geometry_msgs/WrenchStamped."""
    _, stamp, frame, values, _ = _read_wrench(data, what)
    return stamp, frame, values[:3], values[3:]


def float64_array_fields(data: bytes, what: str = "effort command") -> np.ndarray:
    """The ``data`` values of a serialized std_msgs/Float64MultiArray (a read-only view);
    the layout (dimensions, data_offset) is read past: a forward command controller
    takes the values alone, in its joints' order."""
    r = _Reader(data, what)
    dims = r.u32()
    if dims > _MAX_COUNT:
        r.fail(f"{dims} dimensions")
    for _ in range(dims):
        r.string(), r.u32(), r.u32()  # label, size, stride
    r.u32()  # data_offset
    return r.double_sequence()


def uint32_field(data: bytes, what: str) -> int:
    """The value of a serialized std_msgs/UInt32."""
    return _Reader(data, what).u32()


class _Template:
    """A serialized message (little-endian CDR) with slots for a stamp and doubles."""

    def __init__(self) -> None:
        self.body = bytearray()

    def align(self, size: int) -> None:
        self.body.extend(b"\0" * (-len(self.body) % size))

    def u32(self, v: int) -> None:
        self.align(4)
        self.body.extend(struct.pack("<I", v))

    def string(self, text: str) -> None:
        raw = text.encode("utf-8") + b"\0"
        self.u32(len(raw))
        self.body.extend(raw)

    def header(self, frame_id: str) -> int:
        """Header with a zero stamp; returns the stamp's offset in the message."""
        self.align(4)
        offset = len(self.body)
        self.body.extend(bytes(8))
        self.string(frame_id)
        return 4 + offset

    def doubles(self, count: int) -> int:
        """``count`` zero doubles; returns their offset in the message."""
        if count == 0:
            return 0
        self.align(8)
        offset = len(self.body)
        self.body.extend(bytes(8 * count))
        return 4 + offset

    def message(self) -> bytearray:
        return bytearray(b"\x00\x01\x00\x00") + self.body


def _stamp_into(buf: bytearray, offset: int, stamp_ns: int) -> None:
    struct.pack_into("<iI", buf, offset, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)


class JointStateWriter:
    """Serialized sensor_msgs/JointState messages with fixed ``names`` and frame.

    ``counts``: how many position, velocity and effort values each message carries
    (default: one per name for all three; an effort command carries efforts only)."""

    def __init__(self, names, frame_id: str = "", counts=None) -> None:
        n = len(names)
        counts = (n, n, n) if counts is None else tuple(counts)
        t = _Template()
        self._stamp = t.header(frame_id)
        t.u32(n)
        for name in names:
            t.string(name)
        offsets = []
        for c in counts:
            t.u32(c)
            offsets.append(t.doubles(c))
        self._buf = t.message()
        # an empty field gets an empty view: writing nothing into it is a no-op
        self._views = [
            np.frombuffer(self._buf, "<f8", c, o) if c else np.empty(0)
            for c, o in zip(counts, offsets)
        ]

    def write(self, stamp_ns: int, position=None, velocity=None, effort=None) -> bytes:
        """The message's bytes; each given array fills its field (shape = its count)."""
        _stamp_into(self._buf, self._stamp, stamp_ns)
        for view, values in zip(self._views, (position, velocity, effort)):
            if values is not None:
                view[:] = values
        return bytes(self._buf)


class Float64ArrayWriter:
    """Serialized std_msgs/Float64MultiArray messages of ``count`` values and an empty
    layout, as a forward command controller of ros2_controllers reads them."""

    def __init__(self, count: int) -> None:
        t = _Template()
        t.u32(0)  # layout.dim: none
        t.u32(0)  # layout.data_offset
        t.u32(count)
        offset = t.doubles(count)
        self._buf = t.message()
        self._values = np.frombuffer(self._buf, "<f8", count, offset) if count else None

    def write(self, values) -> bytes:
        if self._values is not None:
            self._values[:] = values
        return bytes(self._buf)


class WrenchWriter:
    """Serialized geometry_msgs/WrenchStamped messages in a fixed frame."""

    def __init__(self, frame_id: str) -> None:
        t = _Template()
        self._stamp = t.header(frame_id)
        offset = t.doubles(6)
        self._buf = t.message()
        self._values = np.frombuffer(self._buf, "<f8", 6, offset)

    def write(self, stamp_ns: int, force, torque=(0.0, 0.0, 0.0)) -> bytes:
        _stamp_into(self._buf, self._stamp, stamp_ns)
        self._values[:3] = force
        self._values[3:] = torque
        return bytes(self._buf)
