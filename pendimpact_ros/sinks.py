"""
What a run writes besides its topics: the MCAP log and the live Rerun view.

``record.path`` (with ``record.overwrite``) opens a :class:`~pendimpact_ros.recorder.Recorder`
in a writer process of its own, ``rerun.mode`` (with ``rerun.url``, ``rerun.path``) a
:class:`~pendimpact_ros.visualiser.Visualiser`. Both take the node's sink interface
(``on_output``, ``on_command``, ``close``; the recorder also ``on_published`` for
what the node publishes besides the core output). Each is imported only when asked
for: rerun-sdk is large, and neither is needed to run the node without them.
"""

from __future__ import annotations

from typing import Any

from pendimpact_ros.params import Params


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
    RecorderError
        If a file exists (and overwriting was not allowed) or cannot be created.
    ConfigError
        If ``rerun.*`` is inconsistent (``save`` without a path, a bad address).

    """
    sinks: list[Any] = []
    try:
        if params['record.path']:
            from pendimpact_ros.recorder import Recorder

            sinks.append(Recorder(
                str(params['record.path']), params, overwrite=bool(params['record.overwrite']),
                namespace=namespace, sample_rate=float(params['sim.publish_rate']),
                robot_description=description, start_time=start_time, background=True))
        if params['rerun.mode'] != 'off':
            from pendimpact_ros.visualiser import from_params

            sinks.append(from_params(params, overwrite=bool(params['record.overwrite'])))
    except BaseException:
        for sink in sinks:
            sink.close()
        raise
    return sinks
