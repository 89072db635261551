"""
The MCAP recorder: the node's topics, as rosbag2 would record them, in one bare file.

Layout (DESIGN.md section 4): profile ``ros2``; one ``ros2msg`` schema per type with the
texts of its dependencies (:mod:`pendimpact_ros.msgdefs`); ``cdr`` payloads
(:mod:`pendimpact_ros.cdr`); per channel the offered QoS profile and the type hash in the
metadata, as rosbag2 Jazzy writes them; zstd chunks. Log and publish time are the
simulated time in nanoseconds, and every header stamp is that time too.

What goes in: the state at every sample (``joint_states``, ``main_mass/accel``), ``/tf``
computed from it and the URDF as robot_state_publisher would (``/tf_static`` for fixed
joints), ``/clock``, one ``impacts`` message per impact, ``impacts/fields`` and
``robot_description`` once, and whatever else the node publishes or receives
(``/diagnostics``, the ``excitation`` and ``external_force`` commands), plus a
``pendimpact`` metadata record with every parameter, the package version and the impact
fields. The messages are the ones :mod:`pendimpact_ros.ros_messages` builds for the node's
publishers, so a log holds what the topics carry.

Two ways to run it:

* in the caller's thread (``background=False``): ``simulate --record``;
* in a writer process of its own (``background=True``): the node. The timer then only
  hands over numpy arrays every few tens of milliseconds; encoding, compression and disk
  I/O happen on another core, so recording does not slow the real-time loop. If the
  node dies, the writer sees its pipe close and finishes the file.

Either way the file is flushed (the open chunk closed and written) at least every
:data:`FLUSH_INTERVAL` seconds of wall time, so a writer killed with SIGKILL loses at
most that much; ``mcap-recover`` rebuilds the rest into a valid file.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path
import pickle
import select
import signal
import struct
import subprocess
import sys
import time
from types import SimpleNamespace
from typing import Any, BinaryIO, Callable, IO, Mapping, Sequence
from xml.etree import ElementTree

import numpy as np
import numpy.typing as npt

from pendimpact_ros import __version__
from pendimpact_ros import cdr
from pendimpact_ros import kernel as K
from pendimpact_ros import msgdefs
from pendimpact_ros.errors import RecorderError
from pendimpact_ros.params import Params
from pendimpact_ros.simulator import ImpactEvent, ImpactEvents, Output

FloatArray = npt.NDArray[np.float64]

#: Uncompressed bytes per chunk. rosbag2's default is 768 KiB; smaller chunks cost a
#: little compression and bound what a crash can lose when the data rate is high.
CHUNK_SIZE = 256 * 1024
#: Longest wall time [s] that recorded data stays in memory before it is written.
FLUSH_INTERVAL = 1.0
#: How often [s of wall time] a background recorder hands its data to the writer.
HANDOVER_INTERVAL = 0.05
#: Name of the metadata record with the run's parameters.
METADATA_NAME = 'pendimpact'

_NS_PER_S = 1_000_000_000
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
#: node's namespace). The QoS is that of DESIGN.md section 4 and pendimpact_ros.qos, which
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


def to_nanoseconds(t: float) -> int:
    """Return simulated time ``t`` [s] as integer nanoseconds, rounded to the nearest."""
    return round(t * _NS_PER_S)


# -- the file -------------------------------------------------------------------------


class McapLog:
    """
    One MCAP file in rosbag2's layout, written message by message.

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

    Raises
    ------
    RecorderError
        If the file exists (and ``overwrite`` is false) or cannot be created.

    """

    def __init__(self, path: str | os.PathLike[str], *, overwrite: bool = False,
                 namespace: str = '', chunk_size: int = CHUNK_SIZE,
                 flush_interval: float = FLUSH_INTERVAL) -> None:
        from mcap.writer import CompressionType, Writer  # the `record` extra

        self.path = Path(path)
        self._namespace = namespace
        self._flush_interval = flush_interval
        self._closed = False
        # 'x' refuses an existing file atomically: no window between a check and the open.
        mode = 'wb' if overwrite else 'xb'
        try:
            self._file: BinaryIO = open(self.path, mode)
        except FileExistsError:
            raise RecorderError(f'{self.path} exists: refusing to overwrite it (allow it with '
                                '--overwrite or record.overwrite)') from None
        except OSError as exc:
            raise RecorderError(f'cannot create {self.path}: {exc.strerror}') from None
        from mcap import __version__ as mcap_version

        self._writer = Writer(self._file, chunk_size=chunk_size,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile='ros2',
                           library=f'pendimpact_ros {__version__}; mcap {mcap_version}')
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._last_flush = time.monotonic()
        self.messages = 0

    def channel(self, name: str) -> int:
        """Return the channel id of topic ``name`` (a key of :data:`TOPICS`), registering it."""
        cid = self._channels.get(name)
        if cid is not None:
            return cid
        topic = TOPICS[name]
        definition = msgdefs.definition(topic.typename)
        sid = self._schemas.get(topic.typename)
        if sid is None:
            sid = self._writer.register_schema(name=definition.name,
                                               encoding=definition.encoding,
                                               data=definition.text.encode('utf-8'))
            self._schemas[topic.typename] = sid
        cid = self._writer.register_channel(
            topic=resolve(name, self._namespace), message_encoding='cdr', schema_id=sid,
            metadata={'offered_qos_profiles': topic.qos_yaml(),
                      'topic_type_hash': definition.type_hash})
        self._channels[name] = cid
        return cid

    def write(self, name: str, data: bytes, t_ns: int) -> None:
        """Write one CDR payload on topic ``name`` at simulated time ``t_ns`` [ns]."""
        self._writer.add_message(channel_id=self.channel(name), log_time=t_ns,
                                 publish_time=t_ns, data=data)
        self.messages += 1

    def write_many(self, messages: Sequence[tuple[int, int, bytes]]) -> None:
        """Write ``(t_ns, channel id, payload)`` triples in the order given."""
        add = self._writer.add_message
        for t_ns, cid, data in messages:
            add(cid, t_ns, data, t_ns)
        self.messages += len(messages)

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """Write a metadata record (MCAP wants string values)."""
        self._writer.add_metadata(name, dict(values))

    def flush_if_due(self) -> None:
        """Write out buffered data if :attr:`flush_interval` has passed since the last time."""
        now = time.monotonic()
        if now - self._last_flush >= self._flush_interval:
            self.flush(now)

    def flush(self, now: float | None = None) -> None:
        """Close the open chunk and hand everything written so far to the OS."""
        self._writer.flush()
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
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        finally:
            self._file.close()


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
            sec, nsec = np.divmod(t_ns, _NS_PER_S)
            for i in range(len(self.stamps)):
                rows[f'__sec{i}'] = sec
                rows[f'__nsec{i}'] = nsec
        flat = raw.tobytes()
        return [flat[i * size:(i + 1) * size] for i in range(n)]


def _stamp_bytes(t_ns: int) -> bytes:
    sec, nsec = divmod(t_ns, _NS_PER_S)
    return struct.pack('<iI', sec, nsec)


def _sample_row(values: Mapping[str, float], t_ns: int) -> list[float]:
    row = [0.0] * K.NS
    row[K.S_T] = t_ns / _NS_PER_S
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
    sec, nsec = divmod(t_ns, _NS_PER_S)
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
    The payloads of one run's log, built with :mod:`pendimpact_ros.ros_messages`.

    The state messages are filled per sample by the node's own :class:`StateMessages`
    once, to learn their layout, and then in bulk (:class:`FixedLayout`).
    """

    def __init__(self, params: Params, robot_description: str | None = None) -> None:
        # The ROS message packages (not rclpy): a ROS install or the `ros` extra.
        from pendimpact_ros import ros_messages, urdf

        self._ros = ros_messages
        self.params = params
        self.robot_description = (urdf.robot_description(params)
                                  if robot_description is None else robot_description)
        state = ros_messages.StateMessages(params.absorber_type)
        columns = [str(c) for c in range(K.NS) if c != K.S_T]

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
            ros_messages.clock_message(t_ns / _NS_PER_S)), [])
        names = ros_messages.joint_names(params.absorber_type)
        positions = {names[0]: K.S_X}
        if len(names) > 1:
            positions[names[1]] = K.S_S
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
        'impact_fields': json.dumps([{'name': n, 'unit': u} for n, u in ImpactEvent.FIELDS]),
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
        self._cids = [log.channel(name) for name in
                      ('joint_states', 'main_mass/accel', '/tf', '/clock')]
        if self.factory.tf.layout is None:
            self._cids[2] = -1

    def output(self, samples: FloatArray, impacts: FloatArray,
               extra: Sequence[tuple[int, str, bytes]] = ()) -> None:
        """
        Write samples (rows ``kernel.S_*``), impacts (rows ``kernel.E_*``) and ``extra``.

        ``extra`` holds ready payloads ``(t_ns, topic, payload)``. Everything is written
        in time order (stable), so chunks never overlap in time.
        """
        messages: list[tuple[int, int, int, bytes]] = []
        if len(samples):
            t_ns = np.rint(samples[:, K.S_T] * _NS_PER_S).astype(np.int64)
            streams = self.factory.state(samples, t_ns)
            times = t_ns.tolist()
            for cid, payloads in zip(self._cids, streams):
                if cid > 0:
                    messages.extend(zip(times, [0] * len(times), [cid] * len(times),
                                        payloads))
        if len(impacts):
            cid = self.log.channel('impacts')
            for event in ImpactEvents(impacts):
                messages.append((to_nanoseconds(event.t), 1, cid, self.factory.impact(event)))
        for t_ns_extra, name, payload in extra:
            messages.append((t_ns_extra, 2, self.log.channel(name), payload))
        # Sort on time only; the sample streams keep their order among equal times.
        messages.sort(key=lambda m: (m[0], m[1]))
        self.log.write_many([(t, cid, data) for t, _, cid, data in messages])
        self.log.flush_if_due()

    def parameters(self, params: Params, t_ns: int) -> None:
        """Note a new parameter set in force from ``t_ns`` on."""
        self.log.add_metadata(f'{METADATA_NAME}.parameters', {
            't': repr(t_ns / _NS_PER_S),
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
        The URDF; default: :func:`pendimpact_ros.urdf.robot_description` of ``params``.
    start_time
        Simulated time [s] of the latched messages written first.
    background
        Write in a process of its own (see the module's notes), for the node.

    Raises
    ------
    RecorderError
        If the file exists and ``overwrite`` is false, cannot be created, or the writer
        process fails.

    """

    def __init__(self, path: str | os.PathLike[str], params: Params, *,
                 overwrite: bool = False, namespace: str = '', sample_rate: float = 0.0,
                 robot_description: str | None = None, start_time: float = 0.0,
                 background: bool = False) -> None:
        self.path = Path(path)
        self._params = params
        self._closed = False
        self._pending: list[tuple[Any, ...]] = []
        self._last_handover = time.monotonic()
        self._namespace = namespace
        options = {'overwrite': overwrite, 'namespace': namespace, 'sample_rate': sample_rate,
                   'robot_description': robot_description, 'start_time': start_time}
        self._worker: _WorkerClient | None = None
        self._writer: _Writer | None = None
        if background:
            self._worker = _WorkerClient(self.path, params, options)
        else:
            log = McapLog(self.path, overwrite=overwrite, namespace=namespace)
            try:
                self._writer = _Writer(log, params, sample_rate=sample_rate,
                                       robot_description=robot_description,
                                       start_time=start_time, namespace=namespace)
            except BaseException:
                log.close()
                raise

    @property
    def closed(self) -> bool:
        """Tell whether :meth:`close` has run."""
        return self._closed

    @property
    def worker_pid(self) -> int | None:
        """Process id of the background writer, or None."""
        return None if self._worker is None else self._worker.pid

    def record_output(self, output: Output) -> None:
        """Record what one :meth:`Simulator.advance_to` produced (samples and impacts)."""
        if self._closed:
            return
        self._pending.append(('output', output.samples.data, output.impacts.data))
        self._hand_over_if_due()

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
        self._pending.append(('message', to_nanoseconds(t), topic, payload))
        self._hand_over_if_due()

    def record_parameters(self, params: Params, t: float) -> None:
        """Record that a new parameter set is in force from simulated time ``t`` [s] on."""
        if self._closed:
            return
        self._pending.append(('parameters', params.to_flat(), to_nanoseconds(t)))
        self._hand_over_if_due()

    # -- the node's sink interface (pendimpact_ros.node.Sink) --------------------------

    def on_output(self, output: Output, params: Params, episode: int) -> None:
        """Record one core output; a new parameter set in force is noted first."""
        if params is not self._params:
            if params != self._params and len(output.samples):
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
        self._hand_over()
        if self._writer is not None:
            self._writer.log.flush()

    def close(self) -> None:
        """Write what is left and finish the file; calling it again does nothing."""
        if self._closed:
            return
        self._closed = True
        try:
            self._hand_over()
        finally:
            if self._worker is not None:
                self._worker.close()
            if self._writer is not None:
                self._writer.log.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _hand_over_if_due(self) -> None:
        now = time.monotonic()
        if self._worker is None or now - self._last_handover >= HANDOVER_INTERVAL:
            self._last_handover = now
            self._hand_over()

    def _hand_over(self) -> None:
        if not self._pending:
            return
        items, self._pending = self._pending, []
        if self._worker is not None:
            self._worker.send(items)
        elif self._writer is not None:
            _apply(self._writer, items)


def _apply(writer: _Writer, items: Sequence[tuple[Any, ...]]) -> None:
    """Write queued items: outputs with the messages that came with them, in time order."""
    samples: list[FloatArray] = []
    impacts: list[FloatArray] = []
    extra: list[tuple[int, str, bytes]] = []

    def write() -> None:
        if samples or impacts or extra:
            writer.output(np.concatenate(samples) if samples else np.empty((0, K.NS)),
                          np.concatenate(impacts) if impacts else np.empty((0, K.NE)),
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


# -- the writer process ---------------------------------------------------------------

_FRAME = struct.Struct('<Q')


def _send_frame(stream: IO[bytes], obj: object) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_FRAME.pack(len(data)) + data)
    stream.flush()


def _read_exact(fd: int, n: int) -> bytes | None:
    parts, left = [], n
    while left:
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            return None
        parts.append(chunk)
        left -= len(chunk)
    return b''.join(parts)


class _WorkerClient:
    """The node's end of the writer process: frames of pickled items down a pipe."""

    def __init__(self, path: Path, params: Params, options: Mapping[str, Any]) -> None:
        package_root = str(Path(__file__).resolve().parent.parent)
        env = dict(os.environ)
        # The child must import this same copy of the package.
        env['PYTHONPATH'] = os.pathsep.join(
            [package_root] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
        # A session of its own: Ctrl-C in a terminal reaches the node, which then closes
        # the recorder; the writer must not die first.
        self._process = subprocess.Popen(
            [sys.executable, '-c', 'from pendimpact_ros.recorder import worker_main; '
             'worker_main()'],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, start_new_session=True)
        self.pid = self._process.pid
        assert self._process.stdin is not None and self._process.stdout is not None
        self._stdin = self._process.stdin
        self._stdout = self._process.stdout
        self._failed: str | None = None
        try:
            _send_frame(self._stdin, (str(path), params.to_flat(), dict(options)))
        except OSError:
            pass
        reply = self._reply()
        if reply != 'ready':
            self._process.wait()
            raise RecorderError(reply)

    def _reply(self) -> str:
        header = _read_exact(self._stdout.fileno(), _FRAME.size)
        if header is None:
            return f'the recorder process ended (exit code {self._process.poll()})'
        body = _read_exact(self._stdout.fileno(), _FRAME.unpack(header)[0])
        return 'the recorder process ended' if body is None else str(pickle.loads(body))

    def send(self, items: list[tuple[Any, ...]]) -> None:
        if self._failed is not None:
            return
        try:
            _send_frame(self._stdin, items)
        except OSError:
            self._failed = (f'the recorder process ended (exit code '
                            f'{self._process.poll()}): {self._reply()}')
            raise RecorderError(self._failed) from None

    def close(self) -> None:
        try:
            self._stdin.close()
        except OSError:
            pass
        reply = self._reply()
        code = self._process.wait()
        self._stdout.close()
        if self._failed is None and (reply != 'closed' or code != 0):
            raise RecorderError(f'the recorder process failed: {reply}')


def worker_main() -> None:
    """Run the writer process: read frames on stdin until it closes, then finish the file."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stdin = sys.stdin.buffer.fileno()
    # Replies go on the original stdout; anything else printed goes to stderr, so that a
    # stray warning cannot break the framing.
    out = os.fdopen(os.dup(1), 'wb')
    os.dup2(2, 1)
    header = _read_exact(stdin, _FRAME.size)
    if header is None:
        return
    body = _read_exact(stdin, _FRAME.unpack(header)[0])
    if body is None:
        return
    path, flat, options = pickle.loads(body)
    options = dict(options)
    try:
        log = McapLog(path, overwrite=options.pop('overwrite'),
                      namespace=options['namespace'])
    except RecorderError as exc:
        _send_frame(out, str(exc))
        return
    try:
        writer = _Writer(log, Params(flat), **options)
    except Exception as exc:
        log.close()
        _send_frame(out, f'{type(exc).__name__}: {exc}')
        return
    _send_frame(out, 'ready')
    try:
        while True:
            # Wake up to flush when the node is quiet (paused), not only when data comes.
            ready, _, _ = select.select([stdin], [], [], log.seconds_to_flush())
            if not ready:
                log.flush()
                continue
            header = _read_exact(stdin, _FRAME.size)
            body = None if header is None else _read_exact(stdin, _FRAME.unpack(header)[0])
            if body is None:
                break
            _apply(writer, pickle.loads(body))
    except Exception as exc:
        log.close()
        _send_frame(out, f'{type(exc).__name__}: {exc}')
        sys.exit(1)
    log.close()
    _send_frame(out, 'closed')
