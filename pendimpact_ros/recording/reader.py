"""
Replay a log this project wrote in the live views, offline and without ROS.

The MCAP file is decoded with ``mcap`` and ``mcap-ros2-support`` (its schemas travel in
the file), turned back into the core's samples and impact events, and fed to the same
:class:`~pendimpact_ros.viz.visualiser.Visualiser` the node uses, so ``review`` shows what the
live view showed.

What a log gives back: from ``joint_states`` the time, x, dx/dt, the force on the main
mass (effort 0), s and ds/dt (the second joint); from ``main_mass/accel`` d2x/dt2; from
``impacts`` the impact events; from the ``pendimpact`` metadata record the parameters
(and ``pendimpact.parameters`` records for sets changed during the run). A sample time
that comes again marks a reset (a new episode). Received commands go to the event log.
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Any, Iterator

import numpy as np
import numpy.typing as npt
from pendimpact_ros.core import records as R
from pendimpact_ros.core.errors import RecorderError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import ImpactEvents, NS_PER_S, Output, Samples
from pendimpact_ros.core.topics import ACCEL_COLUMN, JOINT_STATE_COLUMNS, resolve
from pendimpact_ros.recording.recorder import METADATA_NAME

FloatArray = npt.NDArray[np.float64]

_COMMANDS = ('excitation', 'external_force', 'joint_commands')


@dataclasses.dataclass
class Run:
    """
    A run read back from a log.

    Attributes
    ----------
    params
        The parameters the run started with.
    samples
        Rows of columns ``records.S_*``; the columns a log does not hold are NaN.
    impacts
        Rows of columns ``records.E_*``; the same for the engine's own columns.
    episodes
        Episode of each sample row (0 first, + 1 at each reset).
    changes
        (time [s], parameters) of each parameter set that came into force later.
    commands
        (time [s], topic, message) of each command received, as decoded.
    version
        Version of the package that wrote the log.
    files
        The files it was read from, in order (several for a split recording).

    """

    params: Params
    samples: FloatArray
    impacts: FloatArray
    episodes: npt.NDArray[np.int64]
    changes: list[tuple[float, Params]]
    commands: list[tuple[float, str, Any]]
    version: str
    files: list[str] = dataclasses.field(default_factory=list)


def read(path: str | os.PathLike[str]) -> Run:
    """
    Read the run in an MCAP log written by the node or ``simulate --record``.

    ``path`` is a file, or a split recording: its first file (``NAME_0.mcap``), the
    ``record.path`` it was recorded with, or a folder that holds it; the files are read
    in order, as one run (:func:`pendimpact_ros.recording.split_log.split_set`).

    Raises
    ------
    RecorderError
        If a file cannot be read or was not written by this project.

    """
    from pendimpact_ros.recording.split_log import split_set

    files = split_set(path)
    parts = [_read_file(file) for file in files]
    meta = parts[0].meta
    params = Params(json.loads(meta['parameters']))
    # Every file of a split set repeats the set of parameters in force at its start.
    changes: list[tuple[float, Params]] = []
    seen: set[tuple[str, str]] = set()
    for part in parts:
        for when, text in part.changes:
            if (when, text) not in seen:
                seen.add((when, text))
                changes.append((float(when), Params(json.loads(text))))
    joints = [row for part in parts for row in part.joints]
    accel = {t_ns: value for part in parts for t_ns, value in part.accel.items()}
    impacts = [row for part in parts for row in part.impacts]
    commands = [command for part in parts for command in part.commands]
    run = _run(params, joints, accel, impacts, changes, commands, meta.get('version', ''))
    run.files = [str(file) for file in files]
    return run


@dataclasses.dataclass
class _File:
    """What one file of a log holds, as read."""

    meta: dict[str, str]
    changes: list[tuple[str, str]]
    joints: list[tuple[int, list[float]]]
    accel: dict[int, float]
    impacts: list[list[float]]
    commands: list[tuple[float, str, Any]]


def _read_file(path: str | os.PathLike[str]) -> _File:
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    try:
        stream = open(path, 'rb')
    except OSError as exc:
        raise RecorderError(f'cannot read {path}: {exc.strerror}') from None
    with stream:
        try:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            records = {m.name: m.metadata for m in reader.iter_metadata()}
            if METADATA_NAME not in records:
                raise RecorderError(f'{path}: no {METADATA_NAME!r} metadata record: not a log '
                                    'this project wrote')
            meta = dict(records[METADATA_NAME])
            namespace = meta.get('namespace', '')
            # Log time is simulated time plus this (0 in logs written before it was kept).
            offset = int(meta.get('log_time_offset', '0'))
            changes = [(m.metadata['t'], m.metadata['parameters'])
                       for m in reader.iter_metadata()
                       if m.name == f'{METADATA_NAME}.parameters']
            topics = {resolve(name, namespace): name for name in
                      ('joint_states', 'main_mass/accel', 'impacts', *_COMMANDS)}
            part = _File(meta=meta, changes=changes, joints=[], accel={}, impacts=[],
                         commands=[])
            for _, channel, message, decoded in reader.iter_decoded_messages(
                    topics=list(topics), log_time_order=True):
                name = topics[channel.topic]
                if name == 'joint_states':
                    part.joints.append((message.log_time, _joint_row(decoded)))
                elif name == 'main_mass/accel':
                    part.accel[message.log_time] = float(decoded.linear_acceleration.x)
                elif name == 'impacts':
                    part.impacts.append(list(decoded.data))
                else:
                    part.commands.append(((message.log_time - offset) / NS_PER_S, name,
                                          decoded))
        except (McapError, OSError, ValueError, KeyError) as exc:
            raise RecorderError(f'cannot read {path}: {type(exc).__name__}: {exc} (a log cut '
                                f'short by a crash: try mcap-recover {path} FIXED.mcap)'
                                ) from None
    return part


def _run(params: Params, joints: list[tuple[int, list[float]]], accel: dict[int, float],
         impacts: list[list[float]], changes: list[tuple[float, Params]],
         commands: list[tuple[float, str, Any]], version: str) -> Run:
    samples = np.full((len(joints), R.NS), np.nan)
    if joints:
        samples[:, [R.S_T, *(c for joint in JOINT_STATE_COLUMNS for c in joint)]] = [
            row for _, row in joints]
        samples[:, ACCEL_COLUMN] = [accel.get(t_ns, np.nan) for t_ns, _ in joints]
    times = samples[:, R.S_T]
    # A time that does not move on is a reset: the node publishes the reset state again.
    episodes = np.concatenate([[0], np.cumsum(np.diff(times) <= 0.0)]).astype(np.int64) \
        if len(times) else np.zeros(0, dtype=np.int64)
    events = R.impact_rows(impacts)
    return Run(params=params, samples=samples, impacts=events, episodes=episodes,
               changes=changes, commands=commands, version=version)


def _joint_row(msg: Any) -> list[float]:
    # Time, then position, velocity and effort of each joint of JOINT_STATE_COLUMNS; a
    # joint the message lacks (no absorber) reads 0.
    row = [msg.header.stamp.sec + msg.header.stamp.nanosec / NS_PER_S]
    for i in range(len(JOINT_STATE_COLUMNS)):
        for values in (msg.position, msg.velocity, msg.effort):
            row.append(float(values[i]) if len(values) > i else 0.0)
    return row


def outputs(run: Run) -> Iterator[tuple[Output, Params, int]]:
    """
    Yield the run as the node gave it to its sinks: (output, params in force, episode).

    The samples are cut at resets and at parameter changes; each impact goes with the
    piece its time falls in.
    """
    t = run.samples[:, R.S_T]
    cuts: set[int] = {int(c) + 1 for c in np.flatnonzero(np.diff(run.episodes))}
    for when, _ in run.changes:
        cuts.add(int(np.searchsorted(t, when, side='left')))
    bounds = [0, *sorted(c for c in cuts if 0 < c < len(t)), len(t)]
    impact_t = run.impacts[:, R.E_T]
    taken = np.zeros(len(impact_t), dtype=bool)
    for a, b in zip(bounds[:-1], bounds[1:]):
        if a == b:
            continue
        piece = run.samples[a:b]
        end = piece[-1, R.S_T]
        mine = (~taken) & (impact_t <= end) if b < len(t) else ~taken
        taken |= mine
        params = run.params
        for when, changed in run.changes:
            if when <= piece[0, R.S_T]:
                params = changed
        yield (Output(Samples(piece), ImpactEvents(run.impacts[mine])), params,
               int(run.episodes[a]))
    if len(t) == 0 and len(impact_t):
        yield Output(Samples(run.samples), ImpactEvents(run.impacts)), run.params, 0


def review(path: str | os.PathLike[str], *, mode: str, url: str = '', out: str = '',
           overwrite: bool = False) -> Run:
    """
    Show the log at ``path`` in the Rerun views: ``mode`` save (to ``out``), spawn, connect.

    Returns the run that was read.
    """
    from pendimpact_ros.viz.visualiser import Visualiser

    run = read(path)
    visualiser = Visualiser(run.params, mode=mode, url=url, path=out, overwrite=overwrite)
    try:
        commands = sorted(run.commands, key=lambda c: c[0])
        for output, params, episode in outputs(run):
            end = output.samples.t[-1] if len(output.samples) else np.inf
            while commands and commands[0][0] <= end:
                when, topic, message = commands.pop(0)
                visualiser.on_command(topic, message, when)
            visualiser.on_output(output, params, episode)
        for when, topic, message in commands:
            visualiser.on_command(topic, message, when)
    finally:
        visualiser.close()
    return run
