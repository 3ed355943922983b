"""What both recorders write alike: one MCAP file of raw CDR messages, one channel per
topic, chunks compressed with zstd (a chunk that zstd does not make smaller stored as it
is), and the run's own metadata record.

:class:`~ric_bringup.record.bag.BagRecorder` (a run's rosbag2 bag) and
:class:`~ric_bringup.record.recording.McapRecorder` (a lone MCAP file) build on it; each
registers its topics and flushes in its own way.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import zstandard
from mcap.writer import CompressionType, IndexType, Writer

FLUSH_PERIOD_S = 0.5
METADATA_NAME = "ric_run"  # the run's own metadata record (parameters, duration, mode)
# a chunk below this is compressed on trial first: only a small one can come out larger
TRIAL_BELOW_BYTES = 64 * 1024


class _Writer(Writer):
    """mcap's Writer, but a chunk that zstd would not make smaller is stored uncompressed
    (MCAP gives each chunk its own compression). A flush twice a second, or the close, can
    leave a chunk of a few small messages, which zstd's frame makes larger: a validator
    flags that. (Overrides the Writer's private chunk finaliser, of mcap 1.6.0 as pinned.)"""

    def _Writer__finalize_chunk(self) -> None:
        builder = self._Writer__chunk_builder  # type: ignore[attr-defined]
        raw = b""
        if builder is not None and builder.num_messages and builder.count < TRIAL_BELOW_BYTES:
            raw = builder.record_writer._buffer.getvalue()
        if raw and len(zstandard.compress(raw)) >= len(raw):
            kept = self._Writer__compression  # type: ignore[has-type]
            self._Writer__compression = CompressionType.NONE
            try:
                super()._Writer__finalize_chunk()  # type: ignore[misc]
            finally:
                self._Writer__compression = kept
        else:
            super()._Writer__finalize_chunk()  # type: ignore[misc]


class McapFile:
    """Writes raw CDR messages of several topics to one MCAP file.

    ``metadata``: the run's own description, stored as an MCAP metadata record (values
    JSON-encoded); ``index_types``: the indexes the file's summary holds. A subclass
    registers each topic's channel in ``_channels`` and sets its ``counts`` to 0.
    """

    def __init__(
        self,
        path: str | Path,
        metadata: dict | None = None,
        index_types: IndexType = IndexType.ALL,
    ) -> None:
        self.path = Path(path)
        self._file = open(self.path, "wb")
        self._writer = _Writer(
            self._file,
            chunk_size=256 * 1024,
            compression=CompressionType.ZSTD,
            index_types=index_types,
        )
        self._writer.start(profile="ros2", library="ric")
        self._channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self._first_ns: int | None = None  # the span of the log times written [ns]
        self._last_ns = 0
        self._last_flush = time.monotonic()
        self._closed = False
        if metadata:
            self._writer.add_metadata(
                METADATA_NAME,
                {k: json.dumps(v) if not isinstance(v, str) else v for k, v in metadata.items()},
            )

    def write(
        self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None:
        if self._closed:
            return
        self._writer.add_message(
            self._channels[topic],
            log_time=log_time_ns,
            data=data,
            publish_time=publish_time_ns or log_time_ns,
            sequence=self.counts[topic],
        )
        self.counts[topic] += 1
        if self._first_ns is None:
            self._first_ns = log_time_ns
        self._last_ns = max(self._last_ns, log_time_ns)
