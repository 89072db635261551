"""
A log read for a replay: the run's inputs and its recorded state, as plain records.

The file is read front to back, record by record, the way ``mcap-recover`` reads it, so
that a complete log, one ``mcap-recover`` rebuilt and one cut short (a writer killed, a
copy interrupted) all read, the last up to its last whole chunk. Payloads are decoded
with rosbags' typestore (:mod:`pendimpact_ros.recording.typestore`).

What a replay takes from a log (docs/replay.md): the ``pendimpact`` metadata record (the
parameters the run started with, the sample rate), ``pendimpact.parameters`` records (a
set and the exact time it was applied), ``replay/advance_times`` (the times the engine
was advanced to), the commands (``external_force``, ``joint_commands``) and the
``~/reset`` service events, at their log times; and to compare, ``joint_states`` and
``impacts``. ``excitation`` commands act through the parameter sets they make, and
``~/pause`` and ``~/step`` through the advance times, so neither is read here.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Callable

import numpy as np

from pendimpact_ros.core import records as R
from pendimpact_ros.core.errors import RecorderError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.replay_inputs import (
    Command, ExternalForce, JointCommand, LogInputs, ParameterSet, Recorded, Reset)
from pendimpact_ros.core.topics import resolve, SERVICE_EVENT_TOPICS, TOPICS
from pendimpact_ros.recording import typestore
from pendimpact_ros.recording.recorder import METADATA_NAME

#: The event of a service call that tells it was received: service_msgs' REQUEST_RECEIVED.
REQUEST_RECEIVED = 1


class LogRead:
    """
    What :func:`read` found.

    ``inputs`` and ``recorded`` for :func:`pendimpact_ros.core.replay.replay`;
    ``version``: the package version that wrote the log; ``complete``: the file had its
    end (else it ends where ``stopped`` says); ``topics``: messages read per topic.
    """

    def __init__(self, inputs: LogInputs, recorded: Recorded, *, version: str,
                 complete: bool, stopped: str, topics: dict[str, int]) -> None:
        self.inputs = inputs
        self.recorded = recorded
        self.version = version
        self.complete = complete
        self.stopped = stopped
        self.topics = topics


def read(path: str | os.PathLike[str]) -> LogRead:
    """
    Read the log at ``path`` for a replay (see the module's notes).

    Raises
    ------
    RecorderError
        If the file cannot be read, is no MCAP file, or was not written by this project
        (no ``pendimpact`` metadata, no ``replay/advance_times``: a log of an older
        version, which did not record them).

    """
    try:
        stream = open(path, 'rb')
    except OSError as exc:
        raise RecorderError(f'cannot read {path}: {exc.strerror}') from None
    with stream:
        records, complete, stopped = _records(stream, path)
    return _interpret(path, records, complete=complete, stopped=stopped)


def _records(stream: Any, path: str | os.PathLike[str]) -> tuple[list[Any], bool, str]:
    """Return the records of the file in order (chunks opened), and how it ended."""
    from mcap.records import Chunk, DataEnd, Footer, Header
    from mcap.stream_reader import breakup_chunk, StreamReader

    found: list[Any] = []
    reader = StreamReader(stream, skip_magic=False, emit_chunks=True, validate_crcs=True)
    try:
        for record in reader.records:
            if isinstance(record, (DataEnd, Footer)):
                return found, True, ''
            if isinstance(record, Chunk):
                # Decompressed and checked whole before any of it is kept.
                found.extend(breakup_chunk(record, validate_crc=True))
            else:
                found.append(record)
            if not isinstance(found[0], Header):
                break
    # A file may end anywhere; every reader error means the same: the rest is lost.
    except Exception as exc:  # noqa: B902
        if not found:
            raise RecorderError(f'{path}: not an MCAP file ({type(exc).__name__})') from None
        return found, False, f'{type(exc).__name__}: {" ".join(str(exc).split())}'[:200]
    return found, False, 'the file ends without its summary'


def _interpret(path: str | os.PathLike[str], records: list[Any], *, complete: bool,
               stopped: str) -> LogRead:
    from mcap.records import Channel, Message, Metadata

    metadata: list[Any] = [r for r in records if isinstance(r, Metadata)]
    head = next((m.metadata for m in metadata if m.name == METADATA_NAME), None)
    if head is None:
        raise RecorderError(f'{path}: no {METADATA_NAME!r} metadata record: not a log this '
                            'project wrote (or cut short before it)')
    try:
        params = Params(json.loads(head['parameters']))
        rate = float(head['sample_rate'])
        sets = [ParameterSet(float(m.metadata['applied']),
                             Params(json.loads(m.metadata['parameters'])))
                for m in metadata if m.name == f'{METADATA_NAME}.parameters']
    except (KeyError, ValueError, TypeError) as exc:
        raise RecorderError(f'{path}: its {METADATA_NAME!r} metadata cannot be read '
                            f'({type(exc).__name__}: {exc}); a log of a version before '
                            'replay cannot be replayed') from None
    if not (math.isfinite(rate) and rate > 0.0):
        raise RecorderError(f'{path}: sample rate {rate!r}: a log without samples')
    namespace = head.get('namespace', '')
    # Log time is simulated time plus this (record.log_time; 0 in logs without the key).
    offset = int(head.get('log_time_offset', '0'))
    wanted = {resolve(name, namespace): name for name in (
        'joint_states', 'impacts', 'replay/advance_times', 'external_force',
        'joint_commands', SERVICE_EVENT_TOPICS['~/reset'])}
    channels: dict[int, str] = {}
    reading: _Reading = {name: [] for name in wanted.values()}
    decode: Callable[[bytes, str], Any] = typestore.store().deserialize_cdr
    try:
        for index, record in enumerate(records):
            if isinstance(record, Channel) and record.topic in wanted:
                channels[record.id] = wanted[record.topic]
            elif isinstance(record, Message) and record.channel_id in channels:
                name = channels[record.channel_id]
                typename = TOPICS[name].typename if name in TOPICS else _TYPES[name]
                reading[name].append((record.log_time - offset, index,
                                      decode(record.data, typename)))
    except Exception as exc:  # noqa: B902 - a payload rosbags cannot decode
        raise RecorderError(f'{path}: a message cannot be decoded ({type(exc).__name__}: '
                            f'{" ".join(str(exc).split())})') from None
    if not reading['replay/advance_times'] and reading['joint_states']:
        raise RecorderError(f'{path}: no replay/advance_times: written by a version before '
                            'replay (it cannot be replayed to round-off)')
    advances = [float(t) for _, _, msg in reading['replay/advance_times'] for t in msg.data]
    inputs = LogInputs(params=params, sample_rate=rate, advances=advances,
                       parameter_sets=sets, commands=_commands(reading))
    return LogRead(inputs, _recorded(reading), version=head.get('version', ''),
                   complete=complete, stopped=stopped,
                   topics={name: len(items) for name, items in reading.items()})


#: Topics a log of another branch's node may hold, not in TOPICS here.
_TYPES = {'joint_commands': 'sensor_msgs/msg/JointState'}
#: Per topic: (log time [ns], position in the file, decoded message).
_Reading = dict[str, list[tuple[int, int, Any]]]


def _commands(reading: _Reading) -> list[Command]:
    """Return the commands of the log in the order received (log time, then file order)."""
    found: list[tuple[int, int, Command]] = []
    for t_ns, index, msg in reading['external_force']:
        found.append((t_ns, index, ExternalForce(t_ns, float(msg.wrench.force.x),
                                                 _seconds(msg.header.stamp))))
    for t_ns, index, msg in reading['joint_commands']:
        found.append((t_ns, index, JointCommand(
            t_ns, tuple(msg.name), tuple(float(v) for v in msg.position),
            tuple(float(v) for v in msg.velocity), tuple(float(v) for v in msg.effort),
            _seconds(msg.header.stamp))))
    for t_ns, index, msg in reading[SERVICE_EVENT_TOPICS['~/reset']]:
        if msg.info.event_type == REQUEST_RECEIVED:
            found.append((t_ns, index, Reset(t_ns)))
    found.sort(key=lambda item: (item[0], item[1]))
    return [command for _, _, command in found]


def _seconds(stamp: Any) -> float:
    # As the node reads a stamp (node.messages.stamp_seconds), to the same bits.
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def _recorded(reading: _Reading) -> Recorded:
    states = reading['joint_states']
    joints = tuple(states[0][2].name) if states else ()
    t_ns = np.array([t for t, _, _ in states], dtype=np.int64)
    values = np.full((len(states), 3 * len(joints)), np.nan)
    for row, (_, _, msg) in zip(values, states):
        for j in range(len(joints)):
            for q, series in enumerate((msg.position, msg.velocity, msg.effort)):
                if j < len(series):
                    row[3 * j + q] = series[j]
    impacts = R.impact_rows([list(msg.data) for _, _, msg in reading['impacts']])
    return Recorded(t_ns=t_ns, values=values, joints=joints,
                    impacts=impacts[:, :R.MESSAGE_FIELDS])
