"""
The MCAP recorder: the node's topics, as rosbag2 would record them, in one bare file.

Or in several: ``max_size`` and ``max_duration`` split a long recording into files
``NAME_0.mcap``, ``NAME_1.mcap``, ..., each complete alone
(:mod:`pendimpact_ros.recording.split_log`, which writes the files).

The file is laid out as rosbag2 Jazzy writes it (docs/recording.md;
:mod:`pendimpact_ros.recording.mcap_log`), with CDR payloads encoded by rosbags
(:mod:`pendimpact_ros.recording.typestore`; the state at every sample in bulk,
:mod:`pendimpact_ros.recording.bulk_cdr`). Every header stamp is the simulated time;
log and publish time are the simulated time in nanoseconds plus the offset
``record.log_time`` chooses (by default the wall-clock time the recording began, so that
viewers show the run's date; the ``pendimpact`` metadata record holds the offset).

What goes in: the state at every sample (``joint_states``, ``main_mass/accel``),
``/tf`` computed from it as robot_state_publisher would (``/tf_static`` for fixed
joints; :mod:`pendimpact_ros.recording.tf`), ``/clock``, one ``impacts`` message per
impact, ``impacts/fields`` and ``robot_description`` once, and whatever else the node
publishes or receives (``/diagnostics``, the ``excitation`` and ``external_force``
commands), plus a ``pendimpact`` metadata record with every parameter, the package
version and the impact fields. The messages have the content of those the node
publishes (:mod:`pendimpact_ros.node.messages`; the tests compare them), so a log holds
what the topics carry, and recording needs neither rclpy nor the ROS message packages
(nor, in the node's process, rosbags: the writer encodes).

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
:data:`~pendimpact_ros.recording.mcap_log.FLUSH_INTERVAL` seconds of wall time, so a
writer killed with SIGKILL loses at most that much; ``mcap-recover``
(:mod:`pendimpact_ros.recording.recover`) rebuilds the rest into a valid file.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import time
from typing import Any, Mapping, Sequence

import numpy as np
import numpy.typing as npt

from pendimpact_ros import __version__
from pendimpact_ros.core import geometry
from pendimpact_ros.core import records as R
from pendimpact_ros.core.errors import OutputExistsError, RecorderError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import (
    impact_fields_json, ImpactEvent, ImpactEvents, NS_PER_S, Output, to_nanoseconds,
    to_nanoseconds_array)
from pendimpact_ros.core.topics import impacts_label, TOPICS
from pendimpact_ros.recording import typestore
from pendimpact_ros.recording.bulk_cdr import StateEncoder
from pendimpact_ros.recording.split_log import describe, existing_member, split_path, SplitLog
from pendimpact_ros.recording.tf import TransformBuilder
from pendimpact_ros.sinks.pipe import WhenFull
from pendimpact_ros.sinks.worker import (
    Client, CLOSE_TIMEOUT, Handover, HANDOVER_INTERVAL, LocalClient, LOG_QUEUE_BYTES,
    SinkStatus, WorkerClient)

FloatArray = npt.NDArray[np.float64]

#: Name of the metadata record with the run's parameters.
METADATA_NAME = 'pendimpact'


class MessageFactory:
    """
    The payloads of one run's log: what the node publishes, encoded with rosbags.

    The state at every sample in bulk
    (:class:`~pendimpact_ros.recording.bulk_cdr.StateEncoder`,
    :class:`~pendimpact_ros.recording.tf.TransformBuilder`), the rest one message at a
    time.
    """

    def __init__(self, params: Params, robot_description: str | None = None) -> None:
        self.params = params
        self.robot_description = (geometry.robot_description(params)
                                  if robot_description is None else robot_description)
        self.state_encoder = StateEncoder(params.absorber_type)
        self.tf = TransformBuilder(params)

    def state(self, samples: FloatArray, t_ns: npt.NDArray[np.int64]) -> list[list[bytes]]:
        """Return, per sample, the payloads of joint_states, main_mass/accel, /tf, /clock."""
        joint_states, accel, clock = self.state_encoder.encode(samples, t_ns)
        return [joint_states, accel, self.tf.encode(samples, t_ns), clock]

    def impact(self, event: ImpactEvent) -> bytes:
        """Return the ``impacts`` payload of one event: its message values, labelled."""
        msg = typestore.types()
        values = event.message_values()
        # The node's layout (pendimpact_ros.node.messages.labelled_layout): one dimension
        # whose label names the fields.
        dim = msg['std_msgs/msg/MultiArrayDimension'](label=impacts_label(), size=len(values),
                                                      stride=len(values))
        return typestore.encode(msg['std_msgs/msg/Float64MultiArray'](
            layout=msg['std_msgs/msg/MultiArrayLayout'](dim=[dim], data_offset=0),
            data=np.array(values, dtype=np.float64)))

    def times(self, times: Sequence[float]) -> bytes:
        """Return a ``replay/advance_times`` payload: ``times`` [s] as float64, exactly."""
        msg = typestore.types()
        return typestore.encode(msg['std_msgs/msg/Float64MultiArray'](
            layout=msg['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
            data=np.array(times, dtype=np.float64)))

    def impact_fields(self) -> bytes:
        """Return the ``impacts/fields`` payload."""
        return _string(impact_fields_json())

    def description(self) -> bytes:
        """Return the ``robot_description`` payload."""
        return _string(self.robot_description)


def _string(text: str) -> bytes:
    return typestore.encode(typestore.types()['std_msgs/msg/String'](data=text))


def metadata(params: Params, *, sample_rate: float, namespace: str = '',
             log_time_offset: int = 0) -> dict[str, str]:
    """
    Return the ``pendimpact`` metadata record of a run (all values strings).

    ``log_time_offset`` [ns]: what the log time of every message adds to its simulated
    time (:func:`log_time_offset`); a reader subtracts it. Logs written before it was
    recorded have none, and their offset is 0.
    """
    return {
        'version': __version__,
        'parameters': json.dumps(params.to_flat(), sort_keys=True),
        'impact_fields': impact_fields_json(),
        'sample_rate': repr(float(sample_rate)),
        'namespace': namespace,
        'log_time_offset': str(int(log_time_offset)),
    }


def log_time_offset(params: Params, *, start_time: float = 0.0,
                    wall_ns: int | None = None) -> int:
    """
    Return the offset [ns] of a log's times from simulated time, as ``record.log_time`` says.

    ``sim``: 0, log time is simulated time (1970 in a viewer that reads it as a date).
    ``wall``: the wall-clock time ``wall_ns`` (default: now) at which the recording
    begins, at simulated time ``start_time`` [s]; simulated time is then counted on from
    there, so a viewer shows the date and hour of the run, and at a real-time factor of
    1 each message near the wall-clock time it was published.
    """
    if params['record.log_time'] == 'sim':
        return 0
    now = time.time_ns() if wall_ns is None else wall_ns
    return now - to_nanoseconds(start_time)


class _Writer:
    """What runs where the file is written: core output in, payloads out to the log."""

    def __init__(self, log: SplitLog, params: Params, *, sample_rate: float,
                 robot_description: str | None, start_time: float, namespace: str) -> None:
        self.log = log
        self.factory = MessageFactory(params, robot_description)
        # Repeated at the start of every file of a split recording, as are the latched
        # messages below (SplitLog).
        log.add_metadata(METADATA_NAME, metadata(
            params, sample_rate=sample_rate, namespace=namespace,
            log_time_offset=log.log_time_offset), repeat=True)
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
        self._reached = start_time      # the last time the engine was advanced to

    def output(self, samples: FloatArray, impacts: FloatArray,
               extra: Sequence[tuple[int, str, bytes]] = (),
               ends: Sequence[float] = ()) -> None:
        """
        Write samples (rows ``records.S_*``), impacts (rows ``records.E_*``) and ``extra``.

        ``extra`` holds ready payloads ``(t_ns, topic, payload)``; ``ends`` the times [s]
        the outputs of these samples advanced to, in order: one ``replay/advance_times``
        message stamped where they start, so that it comes before their samples in the
        file (a file cut short loses samples before it loses their times). Everything is
        written in time order (stable), so chunks never overlap in time.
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
            t_ns = to_nanoseconds_array(samples[:, R.S_T])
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
        known = [end for end in ends if end == end]
        if known:
            add([to_nanoseconds(self._reached)], 5, self.log.channel('replay/advance_times'),
                [self.factory.times(known)])
            self._reached = known[-1]
        if not payloads:
            return
        t_all, rank_all = np.concatenate(times), np.concatenate(ranks)
        # In time order, so that chunks never overlap in time; at one time the state
        # messages of a sample come first, in the order joint_states, accel, tf, clock.
        order = np.lexsort((rank_all, t_all))
        self.log.write_batch(t_all[order], np.concatenate(channels)[order],
                             [payloads[i] for i in order.tolist()])
        self.log.flush_if_due()

    def parameters(self, params: Params, t_ns: int, applied: float) -> None:
        """
        Note a new parameter set in force from the sample at ``t_ns`` on.

        ``applied`` [s] is the exact simulated time the engine took it (NaN: unknown),
        often between that sample and the one before (an excitation switch at a phase).
        """
        record = {'t': repr(t_ns / NS_PER_S),
                  'parameters': json.dumps(params.to_flat(), sort_keys=True)}
        if applied == applied:
            record['applied'] = repr(float(applied))
        self.log.add_metadata(f'{METADATA_NAME}.parameters', record, repeat=True)


# -- the recorder the node and simulate use -------------------------------------------


class Recorder:
    """
    Records one run to an MCAP file.

    Parameters
    ----------
    path
        The ``.mcap`` file to create; with a limit, the name of the files of the split
        set, ``NAME_0.mcap``, ... (:mod:`pendimpact_ros.recording.split_log`).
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
    max_size, max_duration
        Begin a new file when one holds this many bytes, or this much simulated time
        [s] (0: no limit; ``record.max_size``, ``record.max_duration``).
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
                 max_size: int = 0, max_duration: float = 0.0,
                 background: bool = False, queue_bytes: int = LOG_QUEUE_BYTES,
                 close_timeout: float = CLOSE_TIMEOUT) -> None:
        self.path = Path(path)
        self._params = params
        self._pending: tuple[Params, float] | None = None   # a set not noted yet
        self._reached = start_time      # the time the last output advanced to
        self._closed = False
        # Taken here, where the run is, not in the writer process (which starts later).
        offset = log_time_offset(params, start_time=start_time)
        options = {'overwrite': overwrite, 'namespace': namespace, 'sample_rate': sample_rate,
                   'robot_description': robot_description, 'start_time': start_time,
                   'log_time_offset': offset, 'max_size': max_size,
                   'max_duration': max_duration}
        files = describe(self.path, max_size=max_size, max_duration=max_duration)
        if (max_size or max_duration) and not overwrite:
            # Refused here, before the writer process opens anything: a file of an earlier
            # set would otherwise stop this one where it came to that file's name.
            found = existing_member(self.path)
            if found is not None:
                raise OutputExistsError(found)
        # The same sink either way: in a writer process, or here (written at every call).
        self._worker: WorkerClient | None = None
        self._local: _WriterSink | None = None
        client: Client
        if background:
            client = self._worker = WorkerClient(
                'pendimpact_ros.recording.recorder:open_writer',
                [str(self.path), params.to_flat(), options], name='the recorder process',
                status_name='recorder', queue_bytes=queue_bytes, when_full=WhenFull.STOP,
                stopped_note=f'; {files} ends there, complete',
                killed_note='; ' + (_left_partial(files) if files == str(self.path)
                                    else _left_last(files)),
                close_timeout=close_timeout)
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
        # The end as an array, so that the handover merges outputs (coalesce_outputs).
        self._handover.put(('output', output.samples.data, output.impacts.data,
                            np.array([output.end])))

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
        # Encoded where the file is written: here it is only copied (see typestore.plain).
        self._handover.put(('message', to_nanoseconds(t), topic, typestore.plain(msg)))

    def record_parameters(self, params: Params, t: float, *,
                          applied: float = float('nan')) -> None:
        """
        Record that a new parameter set is in force from the sample at ``t`` [s] on.

        ``applied``: the exact simulated time [s] the engine took it, if known.
        """
        if self._closed:
            return
        self._handover.put(('parameters', params.to_flat(), to_nanoseconds(t), applied))

    # -- the node's sink interface (pendimpact_ros.sinks.fanout.Sink) -------------------------

    def on_output(self, output: Output, params: Params, episode: int) -> None:
        """Record one core output; a new parameter set in force is noted first."""
        # The engine took it where the output before ended; it is noted at the first
        # sample it is in force for (an output without samples leaves it for the next).
        if params is not self._params:
            if params != self._params:
                self._pending = (params, self._reached)
            self._params = params
        if self._pending is not None and len(output.samples):
            changed, applied = self._pending
            self._pending = None
            self.record_parameters(changed, float(output.samples.t[0]), applied=applied)
        self._reached = output.end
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
            self._local.tick()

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
    ends: list[float] = []

    def write() -> None:
        if samples or impacts or extra or ends:
            writer.output(np.concatenate(samples) if samples else np.empty((0, R.NS)),
                          np.concatenate(impacts) if impacts else np.empty((0, R.NE)),
                          extra, ends)
        samples.clear()
        impacts.clear()
        extra.clear()
        ends.clear()

    for item in items:
        kind = item[0]
        if kind == 'output':
            samples.append(item[1])
            impacts.append(item[2])
            ends.extend(item[3].tolist())
        elif kind == 'message':
            _, t_ns, topic, message = item
            extra.append((t_ns, topic, typestore.serialize(TOPICS[topic].typename, message)))
        elif kind == 'parameters':
            write()
            writer.parameters(Params(item[1]), item[2], item[3])
    write()


# -- the writer's sink, in its process or in the caller's -----------------------------


class _WriterSink:
    """
    The end of the recorder that writes: a :class:`pendimpact_ros.sinks.worker.ChildSink`.

    The file is created here, so that a refused path fails the recorder's constructor;
    the rest (the message types, the metadata and the latched messages) waits for the
    first data or tick, because the node waits for this constructor and loading the
    message types takes about a tenth of a second.
    """

    def __init__(self, path: str, params: Params, options: Mapping[str, Any]) -> None:
        self._options = dict(options)
        self.log = SplitLog(path, overwrite=self._options.pop('overwrite'),
                            namespace=self._options['namespace'],
                            log_time_offset=self._options.pop('log_time_offset'),
                            max_size=self._options.pop('max_size', 0),
                            max_duration=self._options.pop('max_duration', 0.0))
        self._params = params
        self._writer: _Writer | None = None

    def writer(self) -> _Writer:
        """Return the writer of this file, starting it (metadata, latched messages) once."""
        if self._writer is None:
            self._writer = _Writer(self.log, self._params, **self._options)
        return self._writer

    def handle(self, items: Sequence[tuple[Any, ...]]) -> None:
        try:
            _apply(self.writer(), items)
        except OSError as exc:
            raise self._failed(exc) from None

    def timeout(self) -> float:
        # Wake up to flush when the node is quiet (paused), not only when data comes.
        return self.log.seconds_to_flush()

    def tick(self) -> None:
        try:
            self.writer()  # a node paused from the start still gets its latched messages out
            self.log.flush()
        except OSError as exc:
            raise self._failed(exc) from None

    def stopped(self, reason: str) -> None:
        """Note in the file why it ends here (the node stopped feeding it)."""
        try:
            self.writer()
            self.log.add_metadata(f'{METADATA_NAME}.stopped', {'reason': reason})
        except OSError as exc:
            raise self._failed(exc) from None

    def close(self) -> str:
        """Finish the file (a run without data still gets its metadata); say what is left."""
        try:
            try:
                self.writer()
            finally:
                self.log.close()
        except OSError as exc:
            raise self._failed(exc) from None
        if self.log.files > 1:
            return (f'finished {split_path(self.log.base, 0)} to {self.log.path.name} '
                    f'({self.log.files} files): each is complete')
        return f'finished {self.log.path}: it is complete'

    def _failed(self, exc: OSError) -> RecorderError:
        """Give up the file after a failed write: the error, where it is, what to do."""
        self.log.abandon()
        return RecorderError(f'cannot write {self.log.path}: {exc.strerror or exc}; '
                             f'{_left_partial(self.log.path)}')


def _left_partial(path: Path | str) -> str:
    return (f'{path} is left without its summary: `mcap-recover {path} FIXED.mcap` rebuilds '
            'what was written')


def _left_last(files: str) -> str:
    return (f'the last file of {files} is left without its summary (the others are '
            'complete): `mcap-recover NAME_N.mcap FIXED.mcap` rebuilds what was written')


def open_writer(path: str, flat: Mapping[str, Any], options: Mapping[str, Any]) -> _WriterSink:
    """Build the writer of a background recorder (called in its process)."""
    return _WriterSink(path, Params(flat), options)
