"""
CDR payloads of many messages at once, for the state the node publishes at every sample.

A type whose payloads differ only in some float64 fields and the stamps (JointState with
fixed joint names, Imu, Clock, TFMessage with fixed frames) has a fixed layout: the
bytes of one message, with the values written at known offsets. :class:`FixedLayout`
finds those offsets by encoding two messages of marker values with rosbags' serializer
and then fills a whole batch with numpy, giving the bytes the serializer gives for each
row. It is there for speed: ``bench/bench_cdr.py`` measures it about a hundred times
faster than building and serializing each message, which takes several times the 17 us
a sample a free-running node leaves the writer.

:class:`StateEncoder` gives the payloads of joint_states, main_mass/accel and /clock of
sample rows, with the content the node publishes (:mod:`pendimpact_ros.node.messages`;
the tests compare the two).
"""

from __future__ import annotations

import struct
from typing import Callable, Mapping, Sequence

import numpy as np
import numpy.typing as npt

from pendimpact_ros.core import geometry
from pendimpact_ros.core.errors import RecorderError
from pendimpact_ros.core.records import NS_PER_S
from pendimpact_ros.core.topics import ACCEL_COLUMN, JOINT_STATE_COLUMNS
from pendimpact_ros.recording import typestore

FloatArray = npt.NDArray[np.float64]

# Marker values used to find where a float lands in a payload: bit patterns no other
# field of these messages has.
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


Values = Mapping[str, float]


class StateEncoder:
    """
    The joint_states, main_mass/accel and /clock payloads of sample rows, in bulk.

    JointState: the joints of :func:`~pendimpact_ros.core.geometry.joint_names`, with the
    columns :data:`~pendimpact_ros.core.topics.JOINT_STATE_COLUMNS` as position, velocity
    and effort. Imu, in the main mass's frame: linear_acceleration.x the column
    :data:`~pendimpact_ros.core.topics.ACCEL_COLUMN`; orientation and angular velocity not
    provided (covariance[0] = -1, the orientation the message's default, w = 1), the
    acceleration covariance unknown (zeros). Clock: the sample time.

    Parameters
    ----------
    absorber_type
        ``absorber.type``: which joints joint_states names.

    """

    def __init__(self, absorber_type: str) -> None:
        self.joint_names = geometry.joint_names(absorber_type)
        self._joint_columns = JOINT_STATE_COLUMNS[:len(self.joint_names)]
        names = sorted({str(c) for columns in self._joint_columns for c in columns})
        self.joint_states = FixedLayout(self.joint_state_message, names)
        self.accel = FixedLayout(self.accel_message, [str(ACCEL_COLUMN)])
        self.clock = FixedLayout(self.clock_message, [])

    def joint_state_message(self, values: Values, t_ns: int) -> bytes:
        """Return one joint_states payload: ``values`` by sample column (as a string)."""
        def column(k: int) -> FloatArray:
            return np.array([values[str(c[k])] for c in self._joint_columns])

        return typestore.encode(typestore.types()['sensor_msgs/msg/JointState'](
            header=typestore.header('', t_ns), name=list(self.joint_names),
            position=column(0), velocity=column(1), effort=column(2)))

    def accel_message(self, values: Values, t_ns: int) -> bytes:
        """Return one main_mass/accel payload: ``values`` by sample column (as a string)."""
        msg = typestore.types()
        not_provided = np.zeros(9)
        not_provided[0] = -1.0
        return typestore.encode(msg['sensor_msgs/msg/Imu'](
            header=typestore.header(geometry.MAIN_MASS_LINK, t_ns),
            orientation=msg['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=not_provided,
            angular_velocity=msg['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
            angular_velocity_covariance=not_provided,
            linear_acceleration=msg['geometry_msgs/msg/Vector3'](
                x=values[str(ACCEL_COLUMN)], y=0.0, z=0.0),
            linear_acceleration_covariance=np.zeros(9)))

    def clock_message(self, values: Values, t_ns: int) -> bytes:
        """Return one /clock payload (``values`` unused)."""
        return typestore.encode(typestore.types()['rosgraph_msgs/msg/Clock'](
            clock=typestore.stamp(t_ns)))

    def encode(self, samples: FloatArray,
               t_ns: npt.NDArray[np.int64]) -> tuple[list[bytes], list[bytes], list[bytes]]:
        """Return the joint_states, main_mass/accel and /clock payloads of every row."""
        columns = {name: samples[:, int(name)]
                   for name in (*self.joint_states.names, *self.accel.names)}
        return (self.joint_states.encode(columns, t_ns), self.accel.encode(columns, t_ns),
                self.clock.encode({}, t_ns))
