"""
One MCAP file in rosbag2's layout, written in batches: the recorder's file.

The records are those of the MCAP format (magic, header, schemas and channels, zstd
chunks each followed by its message indexes, metadata, data end, a summary with the
schemas, channels, statistics, chunk and metadata indexes and their offsets, footer,
magic), laid out as rosbag2 Jazzy writes them: profile ``ros2``, one ``ros2msg`` schema
per type with the texts of its dependencies, ``cdr`` message encoding, the offered QoS
profile and the type hash in each channel's metadata. mcap's own record classes
serialise all records but the two there are many of: message records and message index
entries are built for whole batches with numpy, because mcap's writer, at about 3 us a
message in Python, would make the writer the bottleneck of a free-running node.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
import struct
import time
from typing import Any, BinaryIO, Mapping, Sequence
import zlib

import numpy as np
import numpy.typing as npt

from pendimpact_ros import __version__
from pendimpact_ros.core.errors import OutputExistsError, RecorderError
from pendimpact_ros.core.topics import resolve, Topic, TOPICS
from pendimpact_ros.recording import typestore

#: Uncompressed bytes per chunk. rosbag2's default is 768 KiB; smaller chunks cost a
#: little compression and bound what a crash can lose when the data rate is high.
CHUNK_SIZE = 256 * 1024
#: Longest wall time [s] that recorded data stays in memory before it is written.
FLUSH_INTERVAL = 1.0
_MAGIC = b'\x89MCAP0\r\n'
# A message record up to its payload: opcode, record length, channel id, sequence, log
# and publish time, packed.
_MESSAGE_HEAD = np.dtype([('opcode', 'u1'), ('length', '<u8'), ('channel', '<u2'),
                          ('sequence', '<u4'), ('log_time', '<u8'), ('publish_time', '<u8')])
# RMW_DURATION_INFINITE, as rosbag2 writes it in offered_qos_profiles.
_INFINITE = '\n    sec: 9223372036\n    nsec: 854775807'


def offered_qos_yaml(topic: Topic) -> str:
    """Return the ``offered_qos_profiles`` text rosbag2 Jazzy writes for ``topic``'s QoS."""
    durability = 'transient_local' if topic.latched else 'volatile'
    return (f'- history: keep_last\n  depth: {topic.depth}\n  reliability: reliable\n'
            f'  durability: {durability}\n  deadline:{_INFINITE}\n'
            f'  lifespan:{_INFINITE}\n  liveliness: automatic\n'
            f'  liveliness_lease_duration:{_INFINITE}\n'
            f'  avoid_ros_namespace_conventions: false')


class McapLog:
    """
    One MCAP file in rosbag2's layout, written in batches (see the module's notes).

    Channels are registered when a topic first appears. Not thread-safe.

    Parameters
    ----------
    path
        The ``.mcap`` file to create.
    overwrite
        Replace ``path`` if it exists; otherwise an existing file is refused.
    namespace
        Namespace relative topic names resolve in.
    chunk_size
        Uncompressed bytes per chunk.
    flush_interval
        Wall time [s] after which buffered data is written out.
    log_time_offset
        Added to every time written [ns]: the log (and publish) time of a message is this
        plus its simulated time (docs/recording.md, ``record.log_time``).

    Raises
    ------
    RecorderError
        If the file exists (and ``overwrite`` is false) or cannot be created.

    """

    def __init__(self, path: str | os.PathLike[str], *, overwrite: bool = False,
                 namespace: str = '', chunk_size: int = CHUNK_SIZE,
                 flush_interval: float = FLUSH_INTERVAL, log_time_offset: int = 0) -> None:
        import zstandard  # mcap's own dependency, so the `record` extra's

        self.path = Path(path)
        self._namespace = namespace
        self._chunk_size = chunk_size
        self._flush_interval = flush_interval
        self.log_time_offset = int(log_time_offset)
        self._closed = False
        self._broken = False
        if self.path.is_dir():
            raise RecorderError(f'cannot record to {self.path}: it is a folder; name the .mcap '
                                f'file to write, such as {self.path / "run.mcap"}')
        # 'x' refuses an existing file atomically: no window between a check and the open.
        try:
            self._file: BinaryIO = open(self.path, 'wb' if overwrite else 'xb')
        except FileExistsError:
            raise OutputExistsError(self.path) from None
        except FileNotFoundError:
            raise RecorderError(f'cannot create {self.path}: the folder {self.path.parent} '
                                'does not exist') from None
        except OSError as exc:
            raise RecorderError(f'cannot create {self.path}: {exc.strerror}') from None
        from mcap import __version__ as mcap_version
        from mcap import records

        self._records = records
        self._compress = zstandard.ZstdCompressor().compress
        self._offset = 0
        self._schemas: dict[str, Any] = {}
        self._channels: dict[str, Any] = {}
        self._chunk_indexes: list[Any] = []
        self._metadata_indexes: list[Any] = []
        self._counts: dict[int, int] = {}
        self._start_time: int | None = None
        self._end_time = 0
        self._metadata_count = 0
        self._new_chunk()
        # The header goes to the OS now: a writer killed before its first flush leaves an
        # MCAP file that mcap-recover rebuilds, not an empty one.
        try:
            self._emit(_MAGIC)
            self._emit(self._serialise(records.Header(
                profile='ros2', library=f'pendimpact_ros {__version__}; mcap {mcap_version}')))
            self._file.flush()
        except OSError as exc:
            self.abandon()
            raise RecorderError(f'cannot write {self.path}: {exc.strerror or exc}') from None
        self._last_flush = time.monotonic()
        self.messages = 0

    def _serialise(self, record: Any) -> bytes:
        from mcap.data_stream import RecordBuilder

        builder = RecordBuilder()
        record.write(builder)
        return bytes(builder.end())  # type: ignore[no-untyped-call]

    def _emit(self, data: bytes) -> None:
        try:
            self._file.write(data)
        except OSError:
            # Part of it may be in the file: every offset from here on would be wrong.
            self._broken = True
            raise
        self._offset += len(data)

    def _new_chunk(self) -> None:
        self._parts: list[bytes] = []
        self._chunk_bytes = 0
        self._chunk_times: list[tuple[int, int]] = []
        self._chunk_index: dict[int, list[tuple[npt.NDArray[np.uint64],
                                                npt.NDArray[np.uint64]]]] = {}

    def channel(self, name: str) -> int:
        """Return the channel id of topic ``name`` (a key of :data:`TOPICS`), registering it."""
        known = self._channels.get(name)
        if known is not None:
            return int(known.id)
        topic = TOPICS[name]
        definition = typestore.definition(topic.typename)
        schema = self._schemas.get(topic.typename)
        if schema is None:
            schema = self._records.Schema(id=len(self._schemas) + 1, name=definition.name,
                                          encoding=definition.encoding,
                                          data=definition.text.encode('utf-8'))
            self._schemas[topic.typename] = schema
            self._emit(self._serialise(schema))
        channel = self._records.Channel(
            id=len(self._channels) + 1, schema_id=schema.id,
            topic=resolve(name, self._namespace), message_encoding='cdr',
            metadata={'offered_qos_profiles': offered_qos_yaml(topic),
                      'topic_type_hash': definition.type_hash})
        self._channels[name] = channel
        self._counts[channel.id] = 0
        # Outside the chunks: it then precedes every chunk that holds its messages.
        self._emit(self._serialise(channel))
        return int(channel.id)

    def write(self, name: str, data: bytes, t_ns: int) -> None:
        """Write one CDR payload on topic ``name`` at simulated time ``t_ns`` [ns]."""
        self.write_batch(np.array([t_ns], dtype=np.int64),
                         np.array([self.channel(name)], dtype=np.int64), [data])

    def write_batch(self, t_ns: npt.NDArray[np.int64], channels: npt.NDArray[np.int64],
                    payloads: Sequence[bytes]) -> None:
        """
        Write messages: simulated time [ns], channel id and payload of each, in time order.

        Each is logged at its simulated time plus the log's ``log_time_offset``.

        A chunk that fills up ends between two log times, never among the messages of
        one time (a sample's joint_states, accel, /tf and /clock), so that whatever a
        crash leaves whole holds whole samples; only one time's messages that exceed a
        chunk on their own are split.
        """
        n = len(payloads)
        if n == 0:
            return
        t_ns = np.asarray(t_ns, dtype=np.int64) + self.log_time_offset
        sizes = np.fromiter(map(len, payloads), dtype=np.int64, count=n) + _MESSAGE_HEAD.itemsize
        ends = np.cumsum(sizes)
        start = 0
        while start < n:
            room = self._chunk_size - self._chunk_bytes
            base = int(ends[start - 1]) if start else 0
            stop = int(np.searchsorted(ends, base + room, side='right'))
            full = stop < n
            if full:
                # The last change of time among the messages that fit (stop > start).
                changes = np.flatnonzero(t_ns[start:stop] != t_ns[start + 1:stop + 1])
                if len(changes):
                    stop = start + int(changes[-1]) + 1
                elif self._chunk_bytes:
                    self._finish_chunk()
                    continue
                else:
                    stop = max(stop, start + 1)
            self._append(t_ns[start:stop], channels[start:stop], payloads[start:stop],
                         sizes[start:stop])
            start = stop
            if full or self._chunk_bytes >= self._chunk_size:
                self._finish_chunk()
        self.messages += n

    def _append(self, t_ns: npt.NDArray[np.int64], channels: npt.NDArray[np.int64],
                payloads: Sequence[bytes], sizes: npt.NDArray[np.int64]) -> None:
        n = len(payloads)
        heads = np.zeros(n, dtype=_MESSAGE_HEAD)
        heads['opcode'] = 0x05
        heads['length'] = sizes - 9
        heads['channel'] = channels
        heads['log_time'] = t_ns
        heads['publish_time'] = t_ns
        raw = heads.tobytes()
        width = _MESSAGE_HEAD.itemsize
        parts = self._parts
        for i, payload in enumerate(payloads):
            parts += (raw[i * width:(i + 1) * width], payload)
        offsets = (self._chunk_bytes + np.cumsum(sizes) - sizes).astype(np.uint64)
        times = t_ns.astype(np.uint64)
        for cid in np.unique(channels).tolist():
            mine = channels == cid
            self._chunk_index.setdefault(cid, []).append((times[mine], offsets[mine]))
            self._counts[cid] += int(np.count_nonzero(mine))
        low, high = int(t_ns.min()), int(t_ns.max())
        self._chunk_times.append((low, high))
        self._start_time = low if self._start_time is None else min(self._start_time, low)
        self._end_time = max(self._end_time, high)
        self._chunk_bytes += int(sizes.sum())

    def _finish_chunk(self) -> None:
        if not self._chunk_bytes:
            return
        records = self._records
        data = b''.join(self._parts)
        compressed = self._compress(data)
        low = min(a for a, _ in self._chunk_times)
        high = max(b for _, b in self._chunk_times)
        chunk = self._serialise(records.Chunk(
            message_start_time=low, message_end_time=high, uncompressed_size=len(data),
            uncompressed_crc=zlib.crc32(data), compression='zstd', data=compressed))
        chunk_start = self._offset
        self._emit(chunk)
        index_start = self._offset
        index_offsets: dict[int, int] = {}
        for cid, pieces in self._chunk_index.items():
            entries = np.stack([np.concatenate([t for t, _ in pieces]),
                                np.concatenate([o for _, o in pieces])], axis=1)
            body = entries.astype('<u8').tobytes()
            index_offsets[cid] = self._offset
            self._emit(struct.pack('<BQHI', 0x07, 2 + 4 + len(body), cid, len(body)) + body)
        self._chunk_indexes.append(records.ChunkIndex(
            message_start_time=low, message_end_time=high, chunk_start_offset=chunk_start,
            chunk_length=len(chunk), message_index_offsets=index_offsets,
            message_index_length=self._offset - index_start, compression='zstd',
            compressed_size=len(compressed), uncompressed_size=len(data)))
        self._new_chunk()

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """Write a metadata record (MCAP wants string values)."""
        record = self._serialise(self._records.Metadata(name=name, metadata=dict(values)))
        self._metadata_indexes.append(self._records.MetadataIndex(
            offset=self._offset, length=len(record), name=name))
        self._emit(record)
        self._metadata_count += 1

    def flush_if_due(self) -> None:
        """Write out buffered data if :attr:`flush_interval` has passed since the last time."""
        now = time.monotonic()
        if now - self._last_flush >= self._flush_interval:
            self.flush(now)

    def flush(self, now: float | None = None) -> None:
        """Close the open chunk and hand everything written so far to the OS."""
        self._finish_chunk()
        try:
            self._file.flush()
        except OSError:
            self._broken = True
            raise
        self._last_flush = time.monotonic() if now is None else now

    def seconds_to_flush(self) -> float:
        """Return the wall time [s] until the next flush is due (0 if overdue)."""
        return max(0.0, self._last_flush + self._flush_interval - time.monotonic())

    @property
    def size(self) -> int:
        """Bytes written to the file so far (the open chunk not included)."""
        return self._offset

    @property
    def closed(self) -> bool:
        """Tell whether :meth:`close` has run."""
        return self._closed

    def close(self) -> None:
        """Write the summary and close the file; calling it again does nothing."""
        if self._broken:
            self.abandon()
        if self._closed:
            return
        self._closed = True
        try:
            self._finish()
        finally:
            self._file.close()

    def abandon(self) -> None:
        """Close the file as it is, without a summary (after a failed write)."""
        self._closed = True
        with contextlib.suppress(OSError):
            self._file.close()

    def _finish(self) -> None:
        records = self._records
        self._finish_chunk()
        self._emit(self._serialise(records.DataEnd(data_section_crc=0)))
        summary_start = self._offset
        groups: list[tuple[int, list[Any]]] = [
            (0x03, list(self._schemas.values())),
            (0x04, list(self._channels.values())),
            (0x0B, [records.Statistics(
                message_count=sum(self._counts.values()), schema_count=len(self._schemas),
                channel_count=len(self._channels), attachment_count=0,
                metadata_count=self._metadata_count, chunk_count=len(self._chunk_indexes),
                message_start_time=self._start_time or 0, message_end_time=self._end_time,
                channel_message_counts=dict(self._counts))]),
            (0x08, self._chunk_indexes),
            (0x0D, self._metadata_indexes),
        ]
        summary = bytearray()
        offsets = []
        for opcode, group in groups:
            if group:
                body = b''.join(self._serialise(record) for record in group)
                offsets.append(records.SummaryOffset(
                    group_opcode=opcode, group_start=summary_start + len(summary),
                    group_length=len(body)))
                summary += body
        summary_offset_start = summary_start + len(summary)
        for offset in offsets:
            summary += self._serialise(offset)
        # The summary CRC covers the summary and the footer up to its own field.
        footer = struct.pack('<BQQQ', 0x02, 20, summary_start, summary_offset_start)
        crc = zlib.crc32(bytes(summary) + footer)
        self._emit(bytes(summary) + footer + struct.pack('<I', crc) + _MAGIC)
