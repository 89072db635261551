"""
The node's sink interface, and the fan-out that hands each sink what the node produces.

Whatever consumes a run as it happens (the MCAP recorder, the live Rerun view, a test's
recording sink) is a :class:`Sink`. The node keeps its sinks in a :class:`SinkFanout`,
which gives every sink every core output, every command received and, to the sinks
that want it, every other message the node publishes. A sink that raises is logged and
dropped; the simulation goes on. No rclpy: the sinks that implement the interface need
not import the node.
"""

from __future__ import annotations

from typing import Any, Callable, Protocol

from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import Output
from pendimpact_ros.sinks.worker import SinkStatus


class Sink(Protocol):
    """
    Something that consumes the run as it happens: a recorder, a live view.

    The node calls a sink from its tick, so a sink must not block (buffer and write
    elsewhere if writing is slow). Add sinks with ``SimNode.add_sink`` before the node
    spins to receive everything from t = 0. A sink that raises is logged and dropped;
    the simulation goes on.
    """

    def on_output(self, output: Output, params: Params, episode: int) -> None:
        """
        Take one core output: samples at k / ``sim.publish_rate`` and impacts.

        ``params`` were in force for the whole of it; ``episode`` counts resets.
        Outputs arrive in simulated-time order and do not overlap, across resets too.
        """

    def on_command(self, topic: str, message: Any, sim_time: float) -> None:
        """
        Take one command as received, valid or not, before it is checked.

        ``topic`` is the name in docs/node.md (``excitation``,
        ``external_force``, ``~/reset``, ``~/pause``, ``~/step``), ``message`` the
        message or service request, ``sim_time`` [s] the simulated time it takes effect
        at if valid: the time it arrived at, or after the ``~/step`` calls queued before
        it (``excitation`` with a phase: when the phase is reached).
        """

    def close(self) -> None:
        """Finish; the node calls it once, when it shuts down."""

    # A sink may also have on_published(topic, message, sim_time): it then receives what
    # the node publishes besides the core output (/diagnostics, and the service events
    # of every call, ~/reset/_service_event and so on), e.g. to record it; and
    # status() -> pendimpact_ros.sinks.worker.SinkStatus, reported in /diagnostics.


class SinkFanout:
    """
    The sinks of one node, each given everything; ``log_error`` reports a dropped one.

    ``sink in fanout`` tells whether a sink is still there.
    """

    def __init__(self, log_error: Callable[[str], None]) -> None:
        self._log_error = log_error
        self._sinks: list[Sink] = []
        self._closed = False

    def add(self, sink: Sink) -> None:
        """Give everything from now on to ``sink`` too."""
        self._sinks.append(sink)

    def __contains__(self, sink: object) -> bool:
        return sink in self._sinks

    def statuses(self) -> list[SinkStatus]:
        """Return how each sink that says so keeps up, for the node's diagnostics."""
        statuses: list[SinkStatus] = []
        for sink in self._sinks:
            status = getattr(sink, 'status', None)
            if status is not None:
                statuses.append(status())
        return statuses

    def output(self, output: Output, params: Params, episode: int) -> None:
        """Hand one core output to every sink (see :meth:`Sink.on_output`)."""
        for sink in list(self._sinks):
            try:
                sink.on_output(output, params, episode)
            except Exception as exc:  # noqa: B902 - a broken sink must not stop the rig
                self._drop(sink, exc)

    def command(self, topic: str, message: Any, sim_time: float) -> None:
        """Hand one command received to every sink (see :meth:`Sink.on_command`)."""
        for sink in list(self._sinks):
            try:
                sink.on_command(topic, message, sim_time)
            except Exception as exc:  # noqa: B902 - a broken sink must not stop the rig
                self._drop(sink, exc)

    def published(self, topic: str, message: Any, sim_time: float) -> None:
        """Hand a message the node published to the sinks that take them."""
        for sink in list(self._sinks):
            take = getattr(sink, 'on_published', None)
            if take is not None:
                try:
                    take(topic, message, sim_time)
                except Exception as exc:  # noqa: B902 - a broken sink must not stop the rig
                    self._drop(sink, exc)

    def close(self) -> None:
        """Close every sink, in the order they were added; again does nothing."""
        if self._closed:
            return
        self._closed = True
        for sink in self._sinks:
            try:
                sink.close()
            except Exception as exc:  # noqa: B902 - close the others all the same
                self._log_error(f'{type(sink).__name__} failed to close: {exc}')
        self._sinks.clear()

    def _drop(self, sink: Sink, exc: Exception) -> None:
        self._log_error(f'{type(sink).__name__} failed and was removed: {exc}')
        self._sinks.remove(sink)
