"""MCAP recording of a run, in the layout ``ros2 bag`` writes: one channel per topic with
``cdr`` messages and a ``ros2msg`` schema built from the installed message definitions,
so Foxglove, PlotJuggler and ``ros2 bag`` open it.

The recorder stores the serialized bytes it receives unchanged. Chunks are flushed to
disk about twice a second, so a run that ends in any way leaves a file readable up to
its last flush; a normal end, Ctrl-C, SIGTERM or a node crash write the summary too.
"""

from __future__ import annotations

import importlib
import json
import re
import sys
import time
from pathlib import Path

from .mcapfile import FLUSH_PERIOD_S, METADATA_NAME, McapFile

SEPARATOR = "=" * 80
BUILTINS = {
    "bool",
    "byte",
    "char",
    "float32",
    "float64",
    "int8",
    "uint8",
    "int16",
    "uint16",
    "int32",
    "uint32",
    "int64",
    "uint64",
    "string",
    "wstring",
}

ERR_NO_DEFINITION = "no message definition for {type} (looked in {where})"


def _share_dirs() -> list[Path]:
    dirs = [Path(sys.prefix) / "share"]
    try:
        from ament_index_python.packages import get_packages_with_prefixes

        dirs += [Path(p) / "share" for p in set(get_packages_with_prefixes().values())]
    except Exception:  # the index is optional: the virtualenv's share/ is enough
        pass
    return dirs


def _definition(pkg: str, kind: str, name: str) -> str:
    for d in _share_dirs():
        f = d / pkg / kind / f"{name}.msg"
        if f.is_file():
            return f.read_text()
    raise FileNotFoundError(
        ERR_NO_DEFINITION.format(type=f"{pkg}/{kind}/{name}", where=[str(d) for d in _share_dirs()])
    )


def _field_types(text: str, pkg: str) -> list[str]:
    """Complex types used by the fields of a definition, as ``pkg/Name``."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line or "=" in line.split()[0] or len(line.split()) < 2:
            continue
        t = re.sub(r"\[.*?\]$", "", line.split()[0])
        t = re.sub(r"<=\d+$", "", t)
        if t in BUILTINS or "=" in line.split()[1]:
            continue
        if "/" not in t:
            t = "std_msgs/Header" if t == "Header" else f"{pkg}/{t}"
        out.append(t.replace("/msg/", "/"))
    return out


def schema_text(type_name: str) -> str:
    """The ``ros2msg`` schema of ``pkg/msg/Type``: its definition followed by every type
    it depends on, each after a separator line and ``MSG: pkg/Type``."""
    pkg, _, name = type_name.split("/")
    main = _definition(pkg, "msg", name)
    parts, seen = [main], set()
    todo = _field_types(main, pkg)
    while todo:
        dep = todo.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        dpkg, dname = dep.split("/")
        text = _definition(dpkg, "msg", dname)
        parts.append(f"{SEPARATOR}\nMSG: {dep}\n{text}")
        todo += _field_types(text, dpkg)
    return "\n".join(p.rstrip("\n") for p in parts) + "\n"


def type_name_of(msg_class) -> str:
    """``pkg/msg/Type`` of a generated rclpy message class."""
    module = msg_class.__module__.split(".")
    return f"{module[0]}/msg/{msg_class.__name__}"


def message_class(type_name: str):
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


class McapRecorder(McapFile):
    """Writes raw CDR messages of several topics to one MCAP file (see
    :class:`~ric_bringup.record.mcapfile.McapFile`), each topic's schema from the installed
    message definitions (:func:`schema_text`)."""

    def add_topic(self, topic: str, type_name: str, qos_yaml: str = "") -> None:
        schema_id = self._writer.register_schema(
            name=type_name, encoding="ros2msg", data=schema_text(type_name).encode()
        )
        self._channels[topic] = self._writer.register_channel(
            topic=topic,
            message_encoding="cdr",
            schema_id=schema_id,
            metadata={"offered_qos_profiles": qos_yaml},
        )
        self.counts[topic] = 0

    def maybe_flush(self) -> None:
        now = time.monotonic()
        if now - self._last_flush >= FLUSH_PERIOD_S:
            self._writer.flush()
            self._last_flush = now

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.finish()
            self._file.close()


def read_recording(path: str | Path) -> tuple[dict, dict]:
    """({topic: (type name, [(log time ns, bytes), ...])}, metadata) of a recording: a
    run's rosbag2 folder or an MCAP file.

    Reads records in order and stops at the first incomplete one, so a file whose writer
    was killed gives every message up to its last flushed chunk.
    """
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    from .bag import bag_file

    schemas, channels, topics, metadata = {}, {}, {}, {}
    with open(bag_file(path), "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = record.topic
                    topics.setdefault(record.topic, (schemas.get(record.schema_id, ""), []))
                elif isinstance(record, Message):
                    topics[channels[record.channel_id]][1].append(
                        (record.log_time, bytes(record.data))
                    )
                elif isinstance(record, Metadata) and record.name == METADATA_NAME:
                    metadata = {k: _json_or_text(v) for k, v in record.metadata.items()}
        except (McapError, EOFError, ValueError, KeyError, struct_error()):
            pass  # truncated: everything before the damage has been read
    return topics, metadata


def struct_error():
    import struct

    return struct.error


def _json_or_text(v: str):
    try:
        return json.loads(v)
    except ValueError:
        return v


def deserialize(topics: dict, topic: str) -> list:
    """(log time ns, message) of ``topic`` in a :func:`read_recording` result."""
    from rclpy.serialization import deserialize_message

    if topic not in topics:
        return []
    type_name, rows = topics[topic]
    cls = message_class(type_name)
    return [(t, deserialize_message(d, cls)) for t, d in rows]
