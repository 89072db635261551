"""
What a run writes besides its topics: the MCAP log and the live Rerun view.

``record.path`` (with ``record.overwrite``) opens a
:class:`~pendimpact_ros.recording.recorder.Recorder` and ``rerun.mode`` (with
``rerun.url``, ``rerun.path``) a :class:`~pendimpact_ros.viz.visualiser.Visualiser`, each
in a process of its own (:mod:`pendimpact_ros.sinks.worker`), so that neither the
encoding and compression of the log nor the Rerun SDK's work delays the node's timer.
Both take the node's sink interface (``on_output``, ``on_command``, ``close``; the
recorder also ``on_published`` for what the node publishes besides the core output).
rerun-sdk is imported only in the view's process. Each also reports how it keeps up
(``status``, a :class:`~pendimpact_ros.sinks.worker.SinkStatus`) for the diagnostics.

Paths that cannot work are refused before anything is opened
(:func:`check_output_paths`): a folder, or the same file for the log and the view.
"""

from __future__ import annotations

import os
from typing import Any

from pendimpact_ros.cli.extras import require_output
from pendimpact_ros.core.errors import ConfigError, OutputExistsError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import Output
from pendimpact_ros.sinks.pipe import WhenFull
from pendimpact_ros.sinks.worker import Handover, SinkStatus, VIEW_QUEUE_BYTES, WorkerClient


class RemoteVisualiser:
    """
    The live Rerun view, run in a process of its own: the node's sink.

    Raises
    ------
    RecorderError
        If the view cannot be opened (an .rrd that exists, a bad address); the message
        is the view's own.

    """

    def __init__(self, params: Params, *, overwrite: bool = False,
                 queue_bytes: int = VIEW_QUEUE_BYTES) -> None:
        self._params = params
        self._closed = False
        # A live view shows now: when it falls behind, the oldest batches go.
        self._client = WorkerClient('pendimpact_ros.viz.visualiser:open_child',
                                    [params.to_flat(), overwrite], name='the Rerun view process',
                                    status_name='rerun view', queue_bytes=queue_bytes,
                                    when_full=WhenFull.DROP_OLDEST)
        self._handover = Handover(self._client)
        self._dropped = 0

    @property
    def pid(self) -> int:
        """Return the process id of the view's process."""
        return self._client.pid

    def on_output(self, output: Output, params: Params, episode: int) -> None:
        """Hand one core output to the view (the parameters only when they change)."""
        flat = None
        # After a drop the view may have missed a new parameter set: send it again.
        dropped = self._client.dropped
        if params is not self._params or dropped != self._dropped:
            self._params = params
            self._dropped = dropped
            flat = params.to_flat()
        self._handover.put(('output', output.samples.data, output.impacts.data, flat, episode))

    def on_command(self, topic: str, message: Any, sim_time: float) -> None:
        """Hand a command the node received to the view's event log."""
        self._handover.put(('command', topic, message, sim_time))

    def status(self) -> SinkStatus:
        """Return how the view keeps up (for the node's diagnostics)."""
        return self._client.status()

    def close(self) -> None:
        """Send what is left and wait for the view to finish; again does nothing."""
        if not self._closed:
            self._closed = True
            self._handover.close()


def open_sinks(params: Params, *, namespace: str = '', description: str | None = None,
               start_time: float = 0.0) -> list[Any]:
    """
    Open the recorder and the visualiser that ``params`` ask for (possibly none).

    Parameters
    ----------
    params
        The parameters the run starts with (``record.*``, ``rerun.*``, ``sim.*``).
    namespace
        The node's namespace: the log's relative topics resolve in it.
    description
        The URDF the node publishes on robot_description.
    start_time
        Simulated time [s] the run starts at.

    Raises
    ------
    OutputExistsError
        If a file exists and ``record.overwrite`` is false.
    RecorderError
        If a file cannot be created.
    ConfigError
        If ``rerun.*`` is inconsistent (``save`` without a path, a bad address), a
        path is a folder or the same for both (:func:`check_output_paths`), or the extra
        a sink needs is not installed.

    """
    check_output_paths(str(params['record.path']),
                       str(params['rerun.path']) if params['rerun.mode'] == 'save' else '',
                       split=(int(params['record.max_size']),
                              float(params['record.max_duration'])))
    # Both import their libraries late (the view in its own process): look them up now.
    if params['record.path']:
        require_output('record', 'record.path')
    if params['rerun.mode'] != 'off':
        require_output('rerun', f'rerun.mode {params["rerun.mode"]}')
    # The log's writer opens its file in its own process, whose refusal would come back
    # as a string: an existing file is refused here, as the input error it is.
    _refuse_existing(params)
    sinks: list[Any] = []
    try:
        if params['record.path']:
            from pendimpact_ros.recording.recorder import Recorder

            sinks.append(Recorder(
                str(params['record.path']), params, overwrite=bool(params['record.overwrite']),
                namespace=namespace, sample_rate=float(params['sim.publish_rate']),
                robot_description=description, start_time=start_time,
                max_size=int(params['record.max_size']),
                max_duration=float(params['record.max_duration']), background=True))
        if params['rerun.mode'] != 'off':
            sinks.append(RemoteVisualiser(params, overwrite=bool(params['record.overwrite'])))
    except BaseException:
        for sink in sinks:
            sink.close()
        raise
    return sinks


def check_output_paths(record: str, rerun: str, *,
                       names: tuple[str, str] = ('record.path', 'rerun.path'),
                       split: tuple[int, float] = (0, 0.0)) -> None:
    """
    Refuse output files that cannot be written, before either is opened.

    Parameters
    ----------
    record
        The MCAP log to write ('' for none).
    rerun
        The .rrd file the view saves to ('' for none).
    names
        What the two are called where the user gave them (``('--record', '--rerun')``).
    split
        ``record.max_size`` and ``record.max_duration``: a split log writes
        ``NAME_0.mcap``, ... instead of ``record``.

    Raises
    ------
    ConfigError
        If either is a folder, or both name the same file.

    """
    for name, path, example in ((names[0], record, 'run.mcap'), (names[1], rerun, 'run.rrd')):
        if path and os.path.isdir(path):
            raise ConfigError(f'{name} = {path!r} is a folder: it names the file to write, '
                              f'such as {os.path.join(path, example)!r}')
    if record and rerun:
        from pendimpact_ros.recording.split_log import is_member

        same = os.path.realpath(rerun) == os.path.realpath(record)
        if same or ((split[0] or split[1]) and is_member(record, rerun)):
            raise ConfigError(f'{names[0]} and {names[1]} are the same file ({rerun!r}): the '
                              'MCAP log and the Rerun view need a file each')


def _refuse_existing(params: Params) -> None:
    if params['record.overwrite']:
        return
    if params['record.path'] and (params['record.max_size'] or params['record.max_duration']):
        from pendimpact_ros.recording.split_log import existing_member

        found = existing_member(str(params['record.path']))
        if found is not None:
            raise OutputExistsError(found)
    for path in (params['record.path'],
                 params['rerun.path'] if params['rerun.mode'] == 'save' else ''):
        if path and os.path.lexists(str(path)):
            raise OutputExistsError(path)
