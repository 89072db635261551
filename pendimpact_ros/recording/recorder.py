"""
The MCAP recorder: the node's topics, as rosbag2 would record them, in one bare file.

Layout (DESIGN.md section 4): profile ``ros2``; one ``ros2msg`` schema per type with the
texts of its dependencies (:mod:`pendimpact_ros.recording.msgdefs`); ``cdr`` payloads
(:mod:`pendimpact_ros.recording.cdr`); per channel the offered QoS profile and the type hash in the
metadata, as rosbag2 Jazzy writes them; zstd chunks. Log and publish time are the
simulated time in nanoseconds, and every header stamp is that time too.

What goes in: the state at every sample (``joint_states``, ``main_mass/accel``), ``/tf``
computed from it and the URDF as robot_state_publisher would (``/tf_static`` for fixed
joints), ``/clock``, one ``impacts`` message per impact, ``impacts/fields`` and
``robot_description`` once, and whatever else the node publishes or receives
(``/diagnostics``, the ``excitation`` and ``external_force`` commands), plus a
``pendimpact`` metadata record with every parameter, the package version and the impact
fields. The messages are the ones :mod:`pendimpact_ros.node.messages` builds for the node's
publishers, so a log holds what the topics carry.

Two ways to run it:

* in the caller's thread (``background=False``): ``simulate --record``;
* in a writer process of its own (``background=True``): the node. The timer then only
  hands over numpy arrays every few tens of milliseconds; encoding, compression and disk
  I/O happen on another core, so recording does not slow the real-time loop. If the
  node dies, the writer sees its pipe close and finishes the file. A writer that falls
  :data:`~pendimpact_ros.sinks.worker.LOG_QUEUE_BYTES` behind (stopped, its disk stuck)
  is stopped rather than made to leave a hole: the file ends complete where it was
  stopped, with a ``pendimpact.stopped`` metadata record that says why.

A write that fails (a full disk, a file size limit) ends the recording with one error
that names the file, which is then left without its summary: ``mcap-recover`` rebuilds
what was written.

Either way the file is flushed (the open chunk closed and written) at least every
:data:`FLUSH_INTERVAL` seconds of wall time, so a writer killed with SIGKILL loses at
most that much; ``mcap-recover`` rebuilds the rest into a valid file.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
from pathlib import Path
import struct
import time
from types import SimpleNamespace
from typing import Any, BinaryIO, Callable, Mapping, Sequence
from xml.etree import ElementTree
import zlib

import numpy as np
import numpy.typing as npt

from pendimpact_ros import __version__
from pendimpact_ros.core import records as R
from pendimpact_ros.core.errors import RecorderError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import (
    impact_fields_json, ImpactEvent, ImpactEvents, NS_PER_S, Output, to_nanoseconds)
from pendimpact_ros.recording import cdr
from pendimpact_ros.recording import msgdefs
from pendimpact_ros.sinks.pipe import WhenFull
from pendimpact_ros.sinks.worker import (
    Client, CLOSE_TIMEOUT, Handover, HANDOVER_INTERVAL, LocalClient, LOG_QUEUE_BYTES,
    SinkStatus, WorkerClient)

FloatArray = npt.NDArray[np.float64]

#: Uncompressed bytes per chunk. rosbag2's default is 768 KiB; smaller chunks cost a
#: little compression and bound what a crash can lose when the data rate is high.
CHUNK_SIZE = 256 * 1024
#: Longest wall time [s] that recorded data stays in memory before it is written.
FLUSH_INTERVAL = 1.0
#: Name of the metadata record with the run's parameters.
METADATA_NAME = 'pendimpact'

_MAGIC = b'\x89MCAP0\r\n'
# A message record up to its payload: opcode, record length, channel id, sequence, log
# and publish time, packed.
_MESSAGE_HEAD = np.dtype([('opcode', 'u1'), ('length', '<u8'), ('channel', '<u2'),
                          ('sequence', '<u4'), ('log_time', '<u8'), ('publish_time', '<u8')])
# RMW_DURATION_INFINITE, as rosbag2 writes it in offered_qos_profiles.
_INFINITE = '\n    sec: 9223372036\n    nsec: 854775807'


@dataclasses.dataclass(frozen=True)
class Topic:
    """
    A topic of the log: its type and the QoS its publisher offers.

    Attributes
    ----------
    typename
        Full ROS type name, ``pkg/msg/Type``.
    depth
        History depth (keep last).
    latched
        True for transient local durability (sent once, kept for late subscribers).

    """

    typename: str
    depth: int
    latched: bool = False

    def qos_yaml(self) -> str:
        """Return the ``offered_qos_profiles`` text rosbag2 Jazzy writes for this QoS."""
        durability = 'transient_local' if self.latched else 'volatile'
        return (f'- history: keep_last\n  depth: {self.depth}\n  reliability: reliable\n'
                f'  durability: {durability}\n  deadline:{_INFINITE}\n'
                f'  lifespan:{_INFINITE}\n  liveliness: automatic\n'
                f'  liveliness_lease_duration:{_INFINITE}\n'
                f'  avoid_ros_namespace_conventions: false')


#: Every topic a log may hold, by the name the node uses (relative names resolve in the
#: node's namespace). The QoS is that of DESIGN.md section 4 and pendimpact_ros.node.qos, which
#: needs rclpy; the tests check that the two agree.
TOPICS: dict[str, Topic] = {
    'joint_states': Topic('sensor_msgs/msg/JointState', 10),
    'main_mass/accel': Topic('sensor_msgs/msg/Imu', 10),
    'impacts': Topic('std_msgs/msg/Float64MultiArray', 100),
    'impacts/fields': Topic('std_msgs/msg/String', 1, latched=True),
    'robot_description': Topic('std_msgs/msg/String', 1, latched=True),
    '/clock': Topic('rosgraph_msgs/msg/Clock', 1),
    '/diagnostics': Topic('diagnostic_msgs/msg/DiagnosticArray', 10),
    'excitation': Topic('std_msgs/msg/Float64MultiArray', 10),
    'external_force': Topic('geometry_msgs/msg/WrenchStamped', 10),
    # tf2's broadcasters: depth 100; static transforms are latched.
    '/tf': Topic('tf2_msgs/msg/TFMessage', 100),
    '/tf_static': Topic('tf2_msgs/msg/TFMessage', 1, latched=True),
}


def resolve(name: str, namespace: str = '') -> str:
    """Return the absolute topic name of ``name`` in ``namespace`` (``'/rig1'`` or ``''``)."""
    if name.startswith('/'):
        return name
    ns = namespace.strip('/')
    return f'/{ns}/{name}' if ns else f'/{name}'


# -- the file -------------------------------------------------------------------------


class McapLog:
    """
    One MCAP file in rosbag2's layout, written in batches.

    The records are those of the MCAP format (magic, header, schemas and channels,
    zstd chunks each followed by its message indexes, metadata, data end, a summary with
    the schemas, channels, statistics, chunk and metadata indexes and their offsets,
    footer, magic). mcap's own records serialise all but the two there are many of:
    message records and message index entries are built for whole batches with numpy,
    because mcap's writer, at about 3 us a message in Python, would make the writer the
    bottleneck of a free-running node. Channels are registered when a topic first
    appears. Not thread-safe.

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

    Raises
    ------
    RecorderError
        If the file exists (and ``overwrite`` is false) or cannot be created.

    """

    def __init__(self, path: str | os.PathLike[str], *, overwrite: bool = False,
                 namespace: str = '', chunk_size: int = CHUNK_SIZE,
                 flush_interval: float = FLUSH_INTERVAL) -> None:
        import zstandard  # mcap's own dependency, so the `record` extra's

        self.path = Path(path)
        self._namespace = namespace
        self._chunk_size = chunk_size
        self._flush_interval = flush_interval
        self._closed = False
        self._broken = False
        if self.path.is_dir():
            raise RecorderError(f'cannot record to {self.path}: it is a folder; name the .mcap '
                                f'file to write, such as {self.path / "run.mcap"}')
        # 'x' refuses an existing file atomically: no window between a check and the open.
        try:
            self._file: BinaryIO = open(self.path, 'wb' if overwrite else 'xb')
        except FileExistsError:
            raise RecorderError(f'{self.path} exists: refusing to overwrite it (allow it with '
                                '--overwrite or record.overwrite)') from None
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
        self._emit(_MAGIC)
        self._emit(self._serialise(records.Header(
            profile='ros2', library=f'pendimpact_ros {__version__}; mcap {mcap_version}')))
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
        definition = msgdefs.definition(topic.typename)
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
            metadata={'offered_qos_profiles': topic.qos_yaml(),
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
        """Write messages: log time [ns], channel id and payload of each, in time order."""
        n = len(payloads)
        if n == 0:
            return
        sizes = np.fromiter(map(len, payloads), dtype=np.int64, count=n) + _MESSAGE_HEAD.itemsize
        ends = np.cumsum(sizes)
        start = 0
        while start < n:
            room = self._chunk_size - self._chunk_bytes
            base = int(ends[start - 1]) if start else 0
            fit = int(np.searchsorted(ends, base + room, side='right')) - start
            if fit == 0 and self._chunk_bytes:
                self._finish_chunk()
                continue
            stop = start + max(fit, 1)
            self._append(t_ns[start:stop], channels[start:stop], payloads[start:stop],
                         sizes[start:stop])
            start = stop
            if self._chunk_bytes >= self._chunk_size:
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


# -- messages -------------------------------------------------------------------------

# Marker values used to find where a float lands in a payload. They are finite, so that
# message setters accept them, and have bit patterns no other field of these messages
# has.
_MARK_BASE = (-7.291_358_246_913_5e17, 3.141_592_653_589_793e-211)
# Stamps are computed from seconds as round(t * 1e9): these survive the round trip.
_MARK_T_NS = (123_456_789_012_345, 98_765_432_101_234)


class FixedLayout:
    """
    A message type whose payloads differ only in some float64 fields and the stamps.

    Built from an encoder of one message (``make(values, t_ns) -> payload``, with
    ``values`` a mapping of field names to floats): the positions of the named floats and
    of the stamps are found by encoding two sets of marker values. A batch is then
    encoded at once with numpy, giving the same bytes ``make`` gives for each row, for a
    fraction of the cost.

    Raises
    ------
    RecorderError
        If the payload does not have a fixed layout (its length or its other bytes change
        with the values), or a marker is not found exactly once.

    """

    def __init__(self, make: Callable[[Mapping[str, float], int], bytes],
                 names: Sequence[str]) -> None:
        self.names = tuple(names)
        payloads = []
        for base, t_ns in zip(_MARK_BASE, _MARK_T_NS):
            values = {name: base * (1.0 + 0.001 * (i + 1)) for i, name in enumerate(names)}
            payloads.append((make(values, t_ns), values, t_ns))
        (first, values0, t0), (second, values1, t1) = payloads
        if len(first) != len(second):
            raise RecorderError('payload length depends on the values: no fixed layout')
        self.template = np.frombuffer(first, dtype=np.uint8)
        fields: list[tuple[str, int]] = []
        for name in names:
            offset = self._find(first, struct.pack('<d', values0[name]), name)
            if second[offset:offset + 8] != struct.pack('<d', values1[name]):
                raise RecorderError(f'field {name} moves with the values: no fixed layout')
            fields.append((name, offset))
        self.stamps = self._find_all(first, _stamp_bytes(t0))
        if any(second[o:o + 8] != _stamp_bytes(t1) for o in self.stamps):
            raise RecorderError('stamps move with the values: no fixed layout')
        self.fields = fields
        mask = np.ones(len(first), dtype=bool)
        for _, offset in fields:
            mask[offset:offset + 8] = False
        for offset in self.stamps:
            mask[offset:offset + 8] = False
        if not np.array_equal(self.template[mask],
                              np.frombuffer(second, dtype=np.uint8)[mask]):
            raise RecorderError('bytes other than the named fields change: no fixed layout')
        offsets = [offset for _, offset in fields]
        formats: list[str] = ['<f8'] * len(fields)
        names_dt = [name for name, _ in fields]
        for i, offset in enumerate(self.stamps):
            names_dt += [f'__sec{i}', f'__nsec{i}']
            offsets += [offset, offset + 4]
            formats += ['<i4', '<u4']
        self._dtype = np.dtype({'names': names_dt, 'formats': formats, 'offsets': offsets,
                                'itemsize': len(first)})

    @staticmethod
    def _find(payload: bytes, pattern: bytes, name: str) -> int:
        offset = payload.find(pattern)
        if offset < 0 or payload.find(pattern, offset + 1) >= 0:
            raise RecorderError(f'field {name} is not found exactly once in its payload')
        return offset

    @staticmethod
    def _find_all(payload: bytes, pattern: bytes) -> list[int]:
        found, offset = [], payload.find(pattern)
        while offset >= 0:
            found.append(offset)
            offset = payload.find(pattern, offset + 1)
        return found

    def encode(self, columns: Mapping[str, FloatArray],
               t_ns: npt.NDArray[np.int64]) -> list[bytes]:
        """Return one payload per row: ``columns[name][i]`` in each field, ``t_ns[i]`` stamps."""
        n = len(t_ns)
        size = self.template.size
        raw = np.empty((n, size), dtype=np.uint8)
        raw[:] = self.template
        rows = raw.reshape(-1).view(self._dtype)
        for name, _ in self.fields:
            rows[name] = columns[name]
        if self.stamps:
            sec, nsec = np.divmod(t_ns, NS_PER_S)
            for i in range(len(self.stamps)):
                rows[f'__sec{i}'] = sec
                rows[f'__nsec{i}'] = nsec
        flat = raw.tobytes()
        return [flat[i * size:(i + 1) * size] for i in range(n)]


def _stamp_bytes(t_ns: int) -> bytes:
    sec, nsec = divmod(t_ns, NS_PER_S)
    return struct.pack('<iI', sec, nsec)


def _sample_row(values: Mapping[str, float], t_ns: int) -> list[float]:
    row = [0.0] * R.NS
    row[R.S_T] = t_ns / NS_PER_S
    for name, value in values.items():
        row[int(name)] = value
    return row


@dataclasses.dataclass(frozen=True)
class _Joint:
    name: str
    kind: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]  # x, y, z, w of the origin's rpy
    axis: tuple[float, float, float]


def _floats(text: str | None, default: tuple[float, float, float]) -> tuple[float, float, float]:
    if not text:
        return default
    a, b, c = (float(v) for v in text.split())
    return a, b, c


def _rpy_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    # URDF's rpy: fixed axes x, y, z, i.e. R = Rz(yaw) Ry(pitch) Rx(roll).
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def urdf_joints(description: str) -> list[_Joint]:
    """Return the joints of a URDF document (origin, axis), in document order."""
    robot = ElementTree.fromstring(description)
    joints = []
    for joint in robot.iter('joint'):
        origin = joint.find('origin')
        axis = joint.find('axis')
        parent, child = joint.find('parent'), joint.find('child')
        if parent is None or child is None:
            raise RecorderError(f'URDF joint {joint.get("name")!r} lacks a parent or child')
        joints.append(_Joint(
            name=str(joint.get('name')), kind=str(joint.get('type')),
            parent=str(parent.get('link')), child=str(child.get('link')),
            xyz=_floats(None if origin is None else origin.get('xyz'), (0.0, 0.0, 0.0)),
            quaternion=_rpy_quaternion(*_floats(None if origin is None else origin.get('rpy'),
                                                (0.0, 0.0, 0.0))),
            axis=_floats(None if axis is None else axis.get('axis') or axis.get('xyz'),
                         (1.0, 0.0, 0.0))))
    return joints


def _rotate(q: tuple[float, float, float, float], v: FloatArray) -> FloatArray:
    # v' = q v q*, for a batch of vectors v of shape (n, 3).
    u = np.array(q[:3])
    w = q[3]
    t = 2.0 * np.cross(u, v)
    return np.asarray(v + w * t + np.cross(u, t), dtype=np.float64)


def _multiply(a: tuple[float, float, float, float], b: FloatArray) -> FloatArray:
    # Hamilton product a * b for a fixed a and a batch b of shape (n, 4), (x, y, z, w).
    ax, ay, az, aw = a
    bx, by, bz, bw = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=1)


def _stamped(frame: str, t_ns: int) -> SimpleNamespace:
    sec, nsec = divmod(t_ns, NS_PER_S)
    return SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nsec), frame_id=frame)


def _transform(joint: _Joint, t_ns: int, xyz: Sequence[float],
               quat: Sequence[float]) -> SimpleNamespace:
    return SimpleNamespace(
        header=_stamped(joint.parent, t_ns), child_frame_id=joint.child,
        transform=SimpleNamespace(
            translation=SimpleNamespace(x=xyz[0], y=xyz[1], z=xyz[2]),
            rotation=SimpleNamespace(x=quat[0], y=quat[1], z=quat[2], w=quat[3])))


class TransformBuilder:
    """
    ``/tf`` and ``/tf_static`` from joint positions, as robot_state_publisher makes them.

    Each moving joint gives parent -> child = origin * motion(q): a translation q * axis
    for a prismatic joint, a rotation by q about the axis for a revolute one; fixed
    joints go to ``/tf_static`` once.

    Parameters
    ----------
    description
        The URDF (``robot_description``).
    positions
        Which sample column drives each moving joint, by joint name.

    """

    def __init__(self, description: str, positions: Mapping[str, int]) -> None:
        joints = urdf_joints(description)
        self.fixed = [j for j in joints if j.kind == 'fixed']
        self.moving = [j for j in joints if j.kind != 'fixed' and j.name in positions]
        for joint in self.moving:
            if joint.kind not in ('prismatic', 'revolute', 'continuous'):
                raise RecorderError(f'URDF joint {joint.name} is {joint.kind}: only prismatic, '
                                    'revolute, continuous and fixed joints are supported')
        self._columns = [positions[j.name] for j in self.moving]
        names = [f'{i}.{c}' for i in range(len(self.moving))
                 for c in ('tx', 'ty', 'tz', 'X', 'Y', 'Z', 'W')]
        self.layout = FixedLayout(self._make, names) if self.moving else None

    def _make(self, values: Mapping[str, float], t_ns: int) -> bytes:
        transforms = []
        for i, joint in enumerate(self.moving):
            xyz = [values[f'{i}.t{c}'] for c in 'xyz']
            quat = [values[f'{i}.{c}'] for c in 'XYZW']
            transforms.append(_transform(joint, t_ns, xyz, quat))
        return cdr.tf_message(SimpleNamespace(transforms=transforms))

    def static_message(self, t_ns: int) -> bytes | None:
        """Return the ``/tf_static`` payload of the fixed joints, or None if there are none."""
        if not self.fixed:
            return None
        return cdr.tf_message(SimpleNamespace(transforms=[
            _transform(j, t_ns, j.xyz, j.quaternion) for j in self.fixed]))

    def encode(self, samples: FloatArray, t_ns: npt.NDArray[np.int64]) -> list[bytes]:
        """Return the ``/tf`` payload of every sample row."""
        if self.layout is None:
            return []
        columns: dict[str, FloatArray] = {}
        n = len(samples)
        for i, (joint, col) in enumerate(zip(self.moving, self._columns)):
            q = samples[:, col]
            axis = np.array(joint.axis, dtype=np.float64)
            axis = axis / np.linalg.norm(axis)
            origin = np.broadcast_to(np.array(joint.xyz), (n, 3))
            motion = np.zeros((n, 4))
            motion[:, 3] = 1.0
            if joint.kind == 'prismatic':
                xyz = origin + _rotate(joint.quaternion, q[:, None] * axis[None, :])
            else:
                xyz = np.array(origin)
                motion[:, :3] = np.sin(0.5 * q)[:, None] * axis[None, :]
                motion[:, 3] = np.cos(0.5 * q)
            quat = _multiply(joint.quaternion, motion)
            for k, c in enumerate('xyz'):
                columns[f'{i}.t{c}'] = xyz[:, k]
            for k, c in enumerate('XYZW'):
                columns[f'{i}.{c}'] = quat[:, k]
        return self.layout.encode(columns, t_ns)


class MessageFactory:
    """
    The payloads of one run's log, built with :mod:`pendimpact_ros.node.messages`.

    The state messages are filled per sample by the node's own :class:`StateMessages`
    once, to learn their layout, and then in bulk (:class:`FixedLayout`).
    """

    def __init__(self, params: Params, robot_description: str | None = None) -> None:
        # The ROS message packages (not rclpy): a ROS install or the `ros` extra.
        from pendimpact_ros.node import messages as ros_messages
        from pendimpact_ros.core import geometry as urdf

        self._ros = ros_messages
        self.params = params
        self.robot_description = (urdf.robot_description(params)
                                  if robot_description is None else robot_description)
        state = ros_messages.StateMessages(params.absorber_type)
        columns = [str(c) for c in range(R.NS) if c != R.S_T]

        def make(which: str) -> Callable[[Mapping[str, float], int], bytes]:
            def encode(values: Mapping[str, float], t_ns: int) -> bytes:
                state.fill(_sample_row(values, t_ns))
                if which == 'joint_states':
                    return cdr.joint_state(state.joint_state)
                return cdr.imu(state.imu)
            return encode

        # A column the message does not carry is simply not found: keep those it does.
        self.joint_states = self._layout(make('joint_states'), columns)
        self.accel = self._layout(make('accel'), columns)
        self.clock = FixedLayout(lambda values, t_ns: cdr.clock(
            ros_messages.clock_message(t_ns / NS_PER_S)), [])
        names = ros_messages.joint_names(params.absorber_type)
        positions = {names[0]: R.S_X}
        if len(names) > 1:
            positions[names[1]] = R.S_S
        self.tf = TransformBuilder(self.robot_description, positions)

    @staticmethod
    def _layout(make: Callable[[Mapping[str, float], int], bytes],
                columns: Sequence[str]) -> FixedLayout:
        reference = make({}, 0)
        used = []
        for name in columns:
            # A column counts if marking it changes the payload.
            probe = make({name: _MARK_BASE[0]}, 0)
            if probe != reference:
                used.append(name)
        return FixedLayout(make, used)

    def state(self, samples: FloatArray, t_ns: npt.NDArray[np.int64]) -> list[list[bytes]]:
        """Return, per sample, the payloads of joint_states, main_mass/accel, /tf, /clock."""
        cols = {name: samples[:, int(name)] for name in self.joint_states.names}
        cols.update({name: samples[:, int(name)] for name in self.accel.names})
        return [self.joint_states.encode(cols, t_ns), self.accel.encode(cols, t_ns),
                self.tf.encode(samples, t_ns), self.clock.encode({}, t_ns)]

    def impact(self, event: ImpactEvent) -> bytes:
        """Return the ``impacts`` payload of one impact."""
        return cdr.float64_multi_array(self._ros.impact_message(event))

    def impact_fields(self) -> bytes:
        """Return the ``impacts/fields`` payload."""
        return cdr.string(self._ros.impact_fields_message())

    def description(self) -> bytes:
        """Return the ``robot_description`` payload."""
        return cdr.string(SimpleNamespace(data=self.robot_description))


def metadata(params: Params, *, sample_rate: float, namespace: str = '') -> dict[str, str]:
    """Return the ``pendimpact`` metadata record of a run (all values strings)."""
    return {
        'version': __version__,
        'parameters': json.dumps(params.to_flat(), sort_keys=True),
        'impact_fields': impact_fields_json(),
        'sample_rate': repr(float(sample_rate)),
        'namespace': namespace,
    }


class _Writer:
    """What runs where the file is written: core output in, payloads out to the log."""

    def __init__(self, log: McapLog, params: Params, *, sample_rate: float,
                 robot_description: str | None, start_time: float, namespace: str) -> None:
        self.log = log
        self.factory = MessageFactory(params, robot_description)
        log.add_metadata(METADATA_NAME, metadata(params, sample_rate=sample_rate,
                                                 namespace=namespace))
        t_ns = to_nanoseconds(start_time)
        log.write('robot_description', self.factory.description(), t_ns)
        log.write('impacts/fields', self.factory.impact_fields(), t_ns)
        static = self.factory.tf.static_message(t_ns)
        if static is not None:
            log.write('/tf_static', static, t_ns)
        # /clock only if the node publishes it; /tf only if the URDF has moving joints.
        wanted = {'joint_states': True, 'main_mass/accel': True,
                  '/tf': self.factory.tf.layout is not None,
                  '/clock': bool(params['sim.publish_clock'])}
        self._cids = [log.channel(name) if on else -1 for name, on in wanted.items()]

    def output(self, samples: FloatArray, impacts: FloatArray,
               extra: Sequence[tuple[int, str, bytes]] = ()) -> None:
        """
        Write samples (rows ``records.S_*``), impacts (rows ``records.E_*``) and ``extra``.

        ``extra`` holds ready payloads ``(t_ns, topic, payload)``. Everything is written
        in time order (stable), so chunks never overlap in time.
        """
        times: list[npt.NDArray[np.int64]] = []
        ranks: list[npt.NDArray[np.int64]] = []
        channels: list[npt.NDArray[np.int64]] = []
        payloads: list[bytes] = []

        def add(t_ns: Sequence[int] | npt.NDArray[np.int64], rank: int, cid: int,
                data: Sequence[bytes]) -> None:
            times.append(np.asarray(t_ns, dtype=np.int64))
            ranks.append(np.full(len(data), rank, dtype=np.int64))
            channels.append(np.full(len(data), cid, dtype=np.int64))
            payloads.extend(data)

        if len(samples):
            t_ns = np.rint(samples[:, R.S_T] * NS_PER_S).astype(np.int64)
            streams = self.factory.state(samples, t_ns)
            for rank, (cid, stream) in enumerate(zip(self._cids, streams)):
                if cid > 0:
                    add(t_ns, rank, cid, stream)
        if len(impacts):
            events = list(ImpactEvents(impacts))
            add([to_nanoseconds(e.t) for e in events], 4, self.log.channel('impacts'),
                [self.factory.impact(e) for e in events])
        for t_ns_extra, name, payload in extra:
            add([t_ns_extra], 5, self.log.channel(name), [payload])
        if not payloads:
            return
        t_all, rank_all = np.concatenate(times), np.concatenate(ranks)
        # In time order, so that chunks never overlap in time; at one time the state
        # messages of a sample come first, in the order joint_states, accel, tf, clock.
        order = np.lexsort((rank_all, t_all))
        self.log.write_batch(t_all[order], np.concatenate(channels)[order],
                             [payloads[i] for i in order.tolist()])
        self.log.flush_if_due()

    def parameters(self, params: Params, t_ns: int) -> None:
        """Note a new parameter set in force from ``t_ns`` on."""
        self.log.add_metadata(f'{METADATA_NAME}.parameters', {
            't': repr(t_ns / NS_PER_S),
            'parameters': json.dumps(params.to_flat(), sort_keys=True)})


# -- the recorder the node and simulate use -------------------------------------------


class Recorder:
    """
    Records one run to an MCAP file.

    Parameters
    ----------
    path
        The ``.mcap`` file to create.
    params
        The parameters the run starts with (the ``pendimpact`` metadata record).
    overwrite
        Replace an existing file instead of refusing it.
    namespace
        The node's namespace (``'/rig1'``); relative topics resolve in it.
    sample_rate
        Samples per simulated second, recorded in the metadata [Hz].
    robot_description
        The URDF; default: :func:`pendimpact_ros.core.geometry.robot_description` of ``params``.
    start_time
        Simulated time [s] of the latched messages written first.
    background
        Write in a process of its own (see the module's notes), for the node.
    queue_bytes, close_timeout
        ``background``: how far [bytes] the writer may fall behind before it is stopped,
        and how long [s] closing waits for a writer that makes no progress.

    Raises
    ------
    RecorderError
        If the file exists and ``overwrite`` is false, cannot be created, or the writer
        process fails.

    """

    def __init__(self, path: str | os.PathLike[str], params: Params, *,
                 overwrite: bool = False, namespace: str = '', sample_rate: float = 0.0,
                 robot_description: str | None = None, start_time: float = 0.0,
                 background: bool = False, queue_bytes: int = LOG_QUEUE_BYTES,
                 close_timeout: float = CLOSE_TIMEOUT) -> None:
        self.path = Path(path)
        self._params = params
        self._closed = False
        options = {'overwrite': overwrite, 'namespace': namespace, 'sample_rate': sample_rate,
                   'robot_description': robot_description, 'start_time': start_time}
        # The same sink either way: in a writer process, or here (written at every call).
        self._worker: WorkerClient | None = None
        self._local: _WriterSink | None = None
        client: Client
        if background:
            client = self._worker = WorkerClient(
                'pendimpact_ros.recording.recorder:open_writer',
                [str(self.path), params.to_flat(), options], name='the recorder process',
                status_name='recorder', queue_bytes=queue_bytes, when_full=WhenFull.STOP,
                stopped_note=f'; {self.path} ends there, complete',
                killed_note=f'; {_left_partial(self.path)}', close_timeout=close_timeout)
        else:
            self._local = _WriterSink(str(self.path), params, options)
            client = LocalClient(self._local)
        self._handover = Handover(client, HANDOVER_INTERVAL if background else 0.0)

    @property
    def closed(self) -> bool:
        """Tell whether :meth:`close` has run."""
        return self._closed

    @property
    def worker_pid(self) -> int | None:
        """Process id of the background writer, or None."""
        return None if self._worker is None else self._worker.pid

    def status(self) -> SinkStatus:
        """Return how the writer keeps up (for the node's diagnostics)."""
        if self._worker is None:
            return SinkStatus(name='recorder', alive=not self._closed)
        return self._worker.status()

    def record_output(self, output: Output) -> None:
        """Record what one :meth:`Simulator.advance_to` produced (samples and impacts)."""
        if self._closed:
            return
        self._handover.put(('output', output.samples.data, output.impacts.data))

    def record_message(self, topic: str, msg: Any, t: float) -> None:
        """
        Record a message the node published or received (``msg`` of the topic's type).

        Parameters
        ----------
        topic
            A name of :data:`TOPICS`, e.g. ``'excitation'`` or ``'/diagnostics'``.
        msg
            The message (rclpy or any object with the ROS field names).
        t
            Simulated time [s] it was published or received at.

        """
        if self._closed:
            return
        if topic not in TOPICS:
            raise RecorderError(f'cannot record topic {topic!r}: not one of '
                                + ', '.join(TOPICS))
        payload = cdr.encode(TOPICS[topic].typename, msg)
        self._handover.put(('message', to_nanoseconds(t), topic, payload))

    def record_parameters(self, params: Params, t: float) -> None:
        """Record that a new parameter set is in force from simulated time ``t`` [s] on."""
        if self._closed:
            return
        self._handover.put(('parameters', params.to_flat(), to_nanoseconds(t)))

    # -- the node's sink interface (pendimpact_ros.node.sim_node.Sink) --------------------------

    def on_output(self, output: Output, params: Params, episode: int) -> None:
        """Record one core output; a new parameter set in force is noted first."""
        # Noted at the first sample it is in force for: an output without samples leaves
        # it for the next one.
        if params is not self._params and len(output.samples):
            if params != self._params:
                self.record_parameters(params, float(output.samples.t[0]))
            self._params = params
        self.record_output(output)

    def on_command(self, topic: str, message: Any, sim_time: float) -> None:
        """Record a command the node received (services are not topics: left out)."""
        if topic in TOPICS:
            self.record_message(topic, message, sim_time)

    def on_published(self, topic: str, message: Any, sim_time: float) -> None:
        """Record a message the node published besides the core output (/diagnostics)."""
        if topic in TOPICS:
            self.record_message(topic, message, sim_time)

    def flush(self) -> None:
        """Write out (or hand to the writer process) everything recorded so far."""
        self._handover.hand_over()
        if self._local is not None:
            self._local.log.flush()

    def close(self) -> None:
        """Write what is left and finish the file; calling it again does nothing."""
        if self._closed:
            return
        self._closed = True
        self._handover.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _apply(writer: _Writer, items: Sequence[tuple[Any, ...]]) -> None:
    """Write queued items: outputs with the messages that came with them, in time order."""
    samples: list[FloatArray] = []
    impacts: list[FloatArray] = []
    extra: list[tuple[int, str, bytes]] = []

    def write() -> None:
        if samples or impacts or extra:
            writer.output(np.concatenate(samples) if samples else np.empty((0, R.NS)),
                          np.concatenate(impacts) if impacts else np.empty((0, R.NE)),
                          extra)
        samples.clear()
        impacts.clear()
        extra.clear()

    for item in items:
        kind = item[0]
        if kind == 'output':
            samples.append(item[1])
            impacts.append(item[2])
        elif kind == 'message':
            extra.append((item[1], item[2], item[3]))
        elif kind == 'parameters':
            write()
            writer.parameters(Params(item[1]), item[2])
    write()


# -- the writer's sink, in its process or in the caller's -----------------------------


class _WriterSink:
    """The end of the recorder that writes: a :class:`pendimpact_ros.sinks.worker.ChildSink`."""

    def __init__(self, path: str, params: Params, options: Mapping[str, Any]) -> None:
        options = dict(options)
        self.log = McapLog(path, overwrite=options.pop('overwrite'),
                           namespace=options['namespace'])
        try:
            self.writer = _Writer(self.log, params, **options)
        except BaseException:
            self.log.close()
            raise

    def handle(self, items: Sequence[tuple[Any, ...]]) -> None:
        try:
            _apply(self.writer, items)
        except OSError as exc:
            raise self._failed(exc) from None

    def timeout(self) -> float:
        # Wake up to flush when the node is quiet (paused), not only when data comes.
        return self.log.seconds_to_flush()

    def tick(self) -> None:
        try:
            self.log.flush()
        except OSError as exc:
            raise self._failed(exc) from None

    def stopped(self, reason: str) -> None:
        """Note in the file why it ends here (the node stopped feeding it)."""
        try:
            self.log.add_metadata(f'{METADATA_NAME}.stopped', {'reason': reason})
        except OSError as exc:
            raise self._failed(exc) from None

    def close(self) -> str:
        """Finish the file; return what was left, for a message."""
        try:
            self.log.close()
        except OSError as exc:
            raise self._failed(exc) from None
        return f'finished {self.log.path}: it is complete'

    def _failed(self, exc: OSError) -> RecorderError:
        """Give up the file after a failed write: the error, where it is, what to do."""
        self.log.abandon()
        return RecorderError(f'cannot write {self.log.path}: {exc.strerror or exc}; '
                             f'{_left_partial(self.log.path)}')


def _left_partial(path: Path) -> str:
    return (f'{path} is left without its summary: `mcap-recover {path} FIXED.mcap` rebuilds '
            'what was written')


def open_writer(path: str, flat: Mapping[str, Any], options: Mapping[str, Any]) -> _WriterSink:
    """Build the writer of a background recorder (called in its process)."""
    return _WriterSink(path, Params(flat), options)
