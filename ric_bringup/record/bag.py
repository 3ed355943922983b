"""A run's recording as a rosbag2 bag: a folder holding ``metadata.yaml`` and one MCAP file
named as ``ros2 bag record -o NAME -s mcap`` names it (``NAME/NAME_0.mcap``), so
``ros2 bag info``, ``ros2 bag play``, rosbags, Foxglove and PlotJuggler open it.

What each library does: rosbags' Jazzy type store gives every type's message definition
and its type hash (RIHS01) and the QoS layout of the metadata; the ``mcap`` writer writes
the file (one schema per type, chunks compressed with zstd, no empty index group).
Messages are stored as the serialized CDR bytes received, unchanged.

Nothing recorded is lost when a run ends early: about twice a second the writer flushes
its chunk to disk and ``metadata.yaml`` is rewritten (atomically) with the counts of what
is on disk by then, so even a recorder killed outright leaves a bag that opens with every
message up to its last flush; any other end (normal, Ctrl-C, SIGTERM, a node crash) closes
the file with its summary and index.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from mcap.writer import IndexType

from .mcapfile import FLUSH_PERIOD_S, McapFile

ROSBAG2_VERSION = 9  # the metadata layout of Jazzy's rosbag2
ERR_EXISTS = "{folder} holds a bag already ({what}): a bag is never written over"


def typestore():
    """rosbags' type store of ROS 2 Jazzy (every standard message type)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def qos_from_rclpy(profile) -> object:
    """The rosbags ``Qos`` of an rclpy ``QoSProfile`` (what metadata.yaml lists as a
    publisher's offered QoS)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def t(duration) -> QosTime:
        ns = duration.nanoseconds
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=t(profile.deadline),
        lifespan=t(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=t(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def refuse_existing_bag(folder: str | Path) -> None:
    """Raise FileExistsError when ``folder`` holds a bag (its metadata.yaml or its
    ``<folder name>_0.mcap``): a run checks this before it writes anything there."""
    folder = Path(folder).resolve()
    for existing in (folder / "metadata.yaml", folder / f"{folder.name}_0.mcap"):
        if existing.exists():
            raise FileExistsError(ERR_EXISTS.format(folder=folder, what=existing.name))


class BagRecorder(McapFile):
    """Writes raw CDR messages of several topics into a rosbag2 bag folder.

    ``folder`` is created if needed (a run's folder holds its other files beside the bag);
    the MCAP file is ``folder/<folder name>_0.mcap``. ``metadata``: the run's own
    description, stored as an MCAP metadata record (values JSON-encoded).
    """

    def __init__(self, folder: str | Path, metadata: dict | None = None) -> None:
        self.folder = Path(folder).resolve()
        refuse_existing_bag(self.folder)
        path = self.folder / f"{self.folder.name}_0.mcap"
        self.folder.mkdir(parents=True, exist_ok=True)
        self._store = typestore()
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, dict] = {}  # topic -> its metadata.yaml entry
        self._flushed: dict[str, int] = {}
        self._flushed_span = (None, 0)
        # No attachment index: the bag has no attachments, and an empty index group with
        # its summary offset is what MCAP validators report as an error.
        index = IndexType.CHUNK | IndexType.MESSAGE | IndexType.METADATA
        super().__init__(path, metadata, index_types=index)
        self._write_metadata_yaml()

    def add_topic(self, topic: str, type_name: str, offered_qos=()) -> None:
        """Register ``topic`` of ``pkg/msg/Type``; ``offered_qos``: rosbags ``Qos`` of its
        publishers (see :func:`qos_from_rclpy`)."""
        from rosbags.rosbag2.metadata import dump_qos_v9

        if type_name not in self._schemas:
            msgdef, _ = self._store.generate_msgdef(type_name, ros_version=2)
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding="ros2msg", data=msgdef.encode()
            )
        qos = dump_qos_v9(list(offered_qos))
        self._channels[topic] = self._writer.register_channel(
            topic=topic,
            message_encoding="cdr",
            schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": _yaml(qos) if qos else ""},
        )
        self._topics[topic] = {
            "name": topic,
            "type": type_name,
            "serialization_format": "cdr",
            "offered_qos_profiles": qos,
            "type_description_hash": self._store.hash_rihs01(type_name),
        }
        self.counts[topic] = 0
        self._flushed[topic] = 0

    def maybe_flush(self) -> None:
        """Flush to disk if the last flush is FLUSH_PERIOD_S old (call it often)."""
        now = time.monotonic()
        if not self._closed and now - self._last_flush >= FLUSH_PERIOD_S:
            self.flush()
            self._last_flush = now

    def flush(self) -> None:
        """Everything written so far onto the disk, and metadata.yaml to match it."""
        self._writer.flush()
        self._file.flush()
        self._flushed = dict(self.counts)
        self._flushed_span = (self._first_ns, self._last_ns)
        self._write_metadata_yaml()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._flushed = dict(self.counts)
        self._flushed_span = (self._first_ns, self._last_ns)
        # as rosbag2 does, the bag's metadata also inside the file
        self._writer.add_metadata("rosbag2", {"serialized_metadata": _yaml(self._info())})
        self._writer.finish()
        self._file.close()
        self._write_metadata_yaml()

    def _info(self) -> dict:
        """The ``rosbag2_bagfile_information`` of what is on disk."""
        first, last = self._flushed_span
        start = first or 0
        duration = max(0, last - start) if first is not None else 0
        count = sum(self._flushed.values())
        name = self.path.name
        return {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": meta, "message_count": self._flushed.get(t, 0)}
                for t, meta in self._topics.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [name],
            "files": [
                {
                    "path": name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": None,
            "ros_distro": "jazzy",
        }

    def _write_metadata_yaml(self) -> None:
        target = self.folder / "metadata.yaml"
        tmp = target.with_name("metadata.yaml.tmp")
        tmp.write_text(_yaml({"rosbag2_bagfile_information": self._info()}))
        os.replace(tmp, target)  # a reader never sees half a file


def _yaml(data) -> str:
    import yaml

    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)


def bag_file(path: str | Path) -> Path:
    """The MCAP file of a recording given as a bag folder or as the file itself."""
    path = Path(path)
    if path.is_dir():
        meta = path / "metadata.yaml"
        if meta.is_file():
            import yaml

            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            return path / info["relative_file_paths"][0]
        files = sorted(path.glob("*.mcap"))
        if files:
            return files[0]
        raise FileNotFoundError(
            f"{path}: neither a rosbag2 bag (no metadata.yaml) nor a folder holding an MCAP file"
        )
    return path


class Fanout:
    """Several recorder-like sinks fed as one (the bag and a live view, say); ``counts``
    are the first one's."""

    def __init__(self, *sinks) -> None:
        self.sinks = sinks
        self.counts = sinks[0].counts

    def add_topic(self, *args) -> None:
        for s in self.sinks:
            s.add_topic(*args)

    def write(self, *args) -> None:
        for s in self.sinks:
            s.write(*args)

    def maybe_flush(self) -> None:
        for s in self.sinks:
            s.maybe_flush()

    def close(self) -> None:
        for s in self.sinks:
            s.close()
