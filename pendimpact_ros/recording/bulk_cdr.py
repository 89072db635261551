"""
CDR payloads of many messages at once, for the state the node publishes at every sample.

A type whose payloads differ only in some float64 fields and the stamps (JointState with
fixed joint names, Imu, Clock, TFMessage with fixed frames) has a fixed layout: the
bytes of one message, with the values written at known offsets. :class:`FixedLayout`
finds those offsets by encoding two messages of marker values and then fills a whole
batch with numpy, giving the bytes the one-message encoder gives for each row.
"""

from __future__ import annotations

import struct
from typing import Callable, Mapping, Sequence

import numpy as np
import numpy.typing as npt

from pendimpact_ros.core.errors import RecorderError
from pendimpact_ros.core.records import NS_PER_S

FloatArray = npt.NDArray[np.float64]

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
