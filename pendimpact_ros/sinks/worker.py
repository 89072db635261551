"""
Run a sink of the node in a process of its own, fed through a pipe by a thread.

The node's timer must not wait for a disk, a compressor or a viewer: the MCAP recorder
and the live Rerun view each run in a child process (another core). The node queues
items in a :class:`Handover`, which every :data:`HANDOVER_INTERVAL` seconds pickles them
into one batch and puts it in the :class:`WorkerClient`'s bounded queue; a writer thread
of the client's own writes the queue down the pipe. Only that thread ever waits for
the child: a child that is slow, stopped (SIGSTOP) or stuck on its disk makes the queue
grow, never the tick late.

When a batch would take the queue over its bound (bytes), the client's :class:`WhenFull`
policy decides:

* the live view (:data:`VIEW_QUEUE_BYTES`, :attr:`WhenFull.DROP_OLDEST`) drops the
  oldest queued batches and counts them: what a live view is for is now;
* the log (:data:`LOG_QUEUE_BYTES`, :attr:`WhenFull.STOP`) is stopped: the batch is
  refused, :meth:`WorkerClient.send` raises (the node logs one ERROR line and drops
  the sink), and the child is handed what was queued, a note of why it was stopped
  and the end, so the file ends complete at a stated point. A hole in a log would be
  read as continuous data by every reader; a log that ends early says so. The bound
  holds minutes of data at the publish rates the node allows, so only a writer that is
  stuck, not one that hiccups, reaches it.

:meth:`WorkerClient.status` says, as data, how each sink keeps up (for diagnostics).

The child is ``python -P -c`` running :func:`pendimpact_ros.sinks.child.main`
(``-P``: the current directory is not put on ``sys.path``, so the child imports the
package the node runs, not a copy that happens to be where the node was started); the
frames and the writer thread are :mod:`pendimpact_ros.sinks.pipe`.
"""

from __future__ import annotations

import atexit
import contextlib
import dataclasses
import fcntl
import os
from pathlib import Path
import select
import subprocess
import sys
import threading
import time
from typing import Any, Protocol, Sequence

import numpy as np

from pendimpact_ros.core.errors import RecorderError
from pendimpact_ros.sinks.pipe import CLOSE, frame, Outbox, read_frame, send_frame, WhenFull

#: How often [s of wall time] a node hands its data to a child.
HANDOVER_INTERVAL = 0.05
#: How much lower than the node the children run (added to their nice value).
CHILD_NICENESS = 10
#: Bound of the log's queue [bytes]: some 9 minutes at 1 kHz, a minute running free.
LOG_QUEUE_BYTES = 64 << 20
#: Bound of the live view's queue [bytes]: about a minute at 1 kHz.
VIEW_QUEUE_BYTES = 8 << 20
#: How long [s] closing waits for a child that makes no progress before killing it.
CLOSE_TIMEOUT = 30.0
#: A sink whose oldest queued batch has waited longer than this [s] is reported behind.
BEHIND_WARNING = 1.0

# Bytes the pipe to a child holds (Linux; elsewhere the system's default): a batch or
# two at 1 kHz, so that what waits for a child waits in the queue, counted.
_PIPE_SIZE = 16 << 10
_MIB = 1 << 20
_CHILD_MAIN = 'from pendimpact_ros.sinks.child import main; main()'


class ChildSink(Protocol):
    """What a factory run in the child returns."""

    def handle(self, items: Sequence[tuple[Any, ...]]) -> None:
        """Take one batch of items, in the order the node queued them."""

    def timeout(self) -> float | None:
        """Return the seconds until :meth:`tick` is wanted if no data comes (None: never)."""

    def tick(self) -> None:
        """Do what is due while no data comes (write out, send)."""

    def close(self) -> str | None:
        """Finish; return what was left behind, for a message (or None)."""

    # A sink may also have stopped(reason): the node stopped feeding it (WhenFull.STOP),
    # called before close().


@dataclasses.dataclass(frozen=True)
class SinkStatus:
    """
    How a sink keeps up with the node, for diagnostics.

    Attributes
    ----------
    name
        What the sink is (``'recorder'``, ``'rerun view'``).
    alive
        It takes data: its process runs and it was neither stopped nor failed.
    queued_batches, queued_bytes
        Batches waiting for the pipe, and their size [bytes].
    dropped_batches
        Batches dropped because the queue was full (:attr:`WhenFull.DROP_OLDEST`).
    behind
        Wall time [s] the oldest batch not yet in the pipe has waited (0: none waits).
    problem
        Why it no longer takes data ('' while it does).

    """

    name: str
    alive: bool = True
    queued_batches: int = 0
    queued_bytes: int = 0
    dropped_batches: int = 0
    behind: float = 0.0
    problem: str = ''

    @property
    def level(self) -> str:
        """Return ``'ok'``, ``'warn'`` (behind) or ``'error'`` (no longer takes data)."""
        if not self.alive:
            return 'error'
        return 'warn' if self.behind > BEHIND_WARNING else 'ok'

    @property
    def message(self) -> str:
        """Return one line for a diagnostic status."""
        if not self.alive:
            return self.problem or 'not running'
        text = (f'behind by {self.behind:.1f} s ({self.queued_batches} batches, '
                f'{self.queued_bytes / _MIB:.1f} MiB queued)' if self.level == 'warn'
                else 'keeping up')
        if self.dropped_batches:
            text += f'; {self.dropped_batches} batches dropped so far'
        return text

    def values(self) -> dict[str, str]:
        """Return the fields as the key-value strings of a diagnostic status."""
        return {'alive': str(self.alive).lower(), 'queued_batches': str(self.queued_batches),
                'queued_bytes': str(self.queued_bytes),
                'dropped_batches': str(self.dropped_batches),
                'behind_s': f'{self.behind:.3f}', 'problem': self.problem}


def coalesce_outputs(items: list[tuple[Any, ...]]) -> list[tuple[Any, ...]]:
    """
    Merge adjacent ``('output', samples, impacts, *rest)`` items into one.

    At 1 kHz a handover holds about fifty one-row outputs; pickling them one by one costs
    some 170 us of the node's time, one concatenated array 5 us. Two outputs merge when
    nothing else about them differs: every further field of the later one is None (no
    change, such as no new parameter set) or equal to the earlier one's (the episode);
    a further field that is an array (the recorder's advance times) is concatenated too.
    """
    merged: list[tuple[Any, ...]] = []
    run: list[tuple[Any, ...]] = []

    def flush() -> None:
        if len(run) == 1:
            merged.append(run[0])
        elif run:
            head = run[0]
            merged.append((head[0], *(
                np.concatenate([item[k] for item in run])
                if k < 3 or isinstance(head[k], np.ndarray) else head[k]
                for k in range(1, len(head)))))
        run.clear()

    for item in items:
        if item[0] == 'output' and run and len(item) == len(run[0]) and all(
                item[k] is None or _same(item[k], run[0][k])
                or isinstance(item[k], np.ndarray) and isinstance(run[0][k], np.ndarray)
                for k in range(3, len(item))):
            run.append(item)
            continue
        flush()
        if item[0] == 'output':
            run.append(item)
        else:
            merged.append(item)
    flush()
    return merged


def _same(a: Any, b: Any) -> bool:
    return bool(a is b or (type(a) is type(b) and a == b))


def child_command() -> list[str]:
    """Return the command line of a child: this interpreter, the cwd not on sys.path."""
    if sys.version_info >= (3, 11):
        return [sys.executable, '-P', '-c', _CHILD_MAIN]
    # Before -P: with -c, sys.path[0] is '' (the current directory); take it off first.
    return [sys.executable, '-c', f'import sys; del sys.path[0]; {_CHILD_MAIN}']


# Clients not closed yet: closed at exit, so that a sink the node dropped still gets what
# was queued for it, and its end (the writer thread is a daemon and would die silently).
_OPEN: set[WorkerClient] = set()


class WorkerClient:
    """
    The node's end of a child process running a sink.

    Parameters
    ----------
    target
        The factory of the child's sink, ``'module:function'``.
    args
        Its arguments (picklable).
    name
        What the child is, for messages (``'the recorder process'``).
    status_name
        What the sink is, for diagnostics (``'recorder'``).
    queue_bytes
        Bound of the queue of batches waiting for the pipe [bytes].
    when_full
        What to do with a batch that does not fit.
    stopped_note, killed_note
        What a child stopped (:attr:`WhenFull.STOP`), or killed because it would not
        finish, leaves behind: the end of the message that says so.
    close_timeout
        How long [s] :meth:`close` waits for a child that makes no progress.

    Raises
    ------
    RecorderError
        If the child cannot build its sink (the factory's error, as one line).

    """

    def __init__(self, target: str, args: Sequence[Any], *, name: str, status_name: str = '',
                 queue_bytes: int = VIEW_QUEUE_BYTES,
                 when_full: WhenFull = WhenFull.DROP_OLDEST, stopped_note: str = '',
                 killed_note: str = '', close_timeout: float = CLOSE_TIMEOUT) -> None:
        self.name = name
        self._status_name = status_name or name
        self._limit = queue_bytes
        self._stopped_note = stopped_note
        self._killed_note = killed_note
        self._close_timeout = close_timeout
        package_root = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ)
        # The child must import this same copy of the package.
        env['PYTHONPATH'] = os.pathsep.join(
            [package_root] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
        self._process = subprocess.Popen(
            child_command(), stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env,
            start_new_session=True)
        self.pid = self._process.pid
        assert self._process.stdin is not None and self._process.stdout is not None
        self._stdout = self._process.stdout
        self._lock = threading.Lock()
        self._problem: str | None = None      # why it takes no more data
        self._reported = False                # the problem was raised to the caller
        self._closed = False
        self._reply_read: str | None = None
        send_frame(self._process.stdin, (target, list(args), name))
        try:
            reply = self._reply(None)
        except BaseException:
            # Interrupted (Ctrl-C while the view starts): end the stream in order, so that
            # the child finishes what it made without a word, and do not wait for it.
            send_frame(self._process.stdin, CLOSE)
            with contextlib.suppress(OSError):
                self._process.stdin.close()
            raise
        if reply != 'ready':
            self._process.wait()
            raise RecorderError(f'{self.name} ended: {reply}' if reply.startswith('no reply')
                                else reply)
        self._reply_read = None     # the next reply is the last: closed, or an error
        # A small pipe rather than 64 KiB: what waits, waits in the queue, where it is
        # bounded and counted, and a stopped child shows as behind at once.
        with contextlib.suppress(AttributeError, OSError):
            fcntl.fcntl(self._process.stdin.fileno(), fcntl.F_SETPIPE_SZ, _PIPE_SIZE)
        self._outbox = Outbox(self._process.stdin, limit=queue_bytes, when_full=when_full,
                              name=name)
        _OPEN.add(self)

    def _reply(self, timeout: float | None) -> str:
        """Read the child's reply (once; later calls return the same)."""
        if self._reply_read is None:
            if timeout is not None:
                ready, _, _ = select.select([self._stdout], [], [], timeout)
                if not ready:
                    return ''
            reply = read_frame(self._stdout.fileno())
            self._reply_read = (f'no reply (exit code {self._process.wait()})'
                                if reply is None else str(reply))
        return self._reply_read

    @property
    def dropped(self) -> int:
        """Return the batches dropped so far because the queue was full."""
        return self._outbox.dropped

    def send(self, items: list[tuple[Any, ...]]) -> None:
        """
        Queue a batch of items for the child, without waiting.

        Raises
        ------
        RecorderError
            If the child has gone, or the queue is full and the policy is to stop.

        """
        self._check()
        if not self._outbox.put(frame(coalesce_outputs(items))):
            _, _, behind = self._outbox.status()
            reason = (f'{self.name} fell {self._limit / _MIB:g} MiB behind (its oldest '
                      f'batch waited {behind:.1f} s: is it stopped, or its disk stuck?): '
                      f'stopped it rather than lose data{self._stopped_note}')
            with self._lock:
                self._problem = reason
            self._outbox.end(frame(('stopped', reason)), frame(CLOSE))
            self._check()

    def _check(self) -> None:
        """Raise the problem if there is one; learn of a child that has gone."""
        with self._lock:
            if self._problem is None and (self._outbox.broken
                                          or self._process.poll() is not None):
                # It has exited, or closed its end on the way out: its reply is there.
                self._problem = f'{self.name} ended: {self._reply(0.0) or "no reply"}'
            if self._problem is not None:
                self._reported = True
                raise RecorderError(self._problem)

    def status(self) -> SinkStatus:
        """Return how the child keeps up (taken each second for diagnostics)."""
        batches, size, behind = self._outbox.status()
        problem = self._problem or ''
        if not problem and (self._outbox.broken or self._process.poll() is not None):
            problem = f'{self.name} ended'
        return SinkStatus(name=self._status_name, alive=not problem, queued_batches=batches,
                          queued_bytes=size, dropped_batches=self._outbox.dropped,
                          behind=behind, problem=problem)

    def close(self) -> None:
        """
        Send what is queued, end the stream and wait for the child to finish.

        Waits while the child makes progress; one that makes none for ``close_timeout``
        seconds (stopped, hung on its disk) is killed. Calling it again does nothing.

        Raises
        ------
        RecorderError
            If the child failed (and that was not raised before) or had to be killed.

        """
        if self._closed:
            return
        self._closed = True
        _OPEN.discard(self)
        self._outbox.end(frame(CLOSE))
        code: int | None = None
        reply = ''
        if self._outbox.join(self._close_timeout):
            reply = self._reply(self._close_timeout)
        if reply:
            with contextlib.suppress(subprocess.TimeoutExpired):
                code = self._process.wait(self._close_timeout)
        if code is None:
            self._process.kill()
            self._process.wait()
            self._stdout.close()
            raise RecorderError(f'{self.name} made no progress for {self._close_timeout:g} s '
                                f'(stopped, or stuck on its disk?): killed it{self._killed_note}')
        self._stdout.close()
        if self._reported:
            return
        if self._problem is None and (self._outbox.broken or reply != 'closed' or code != 0):
            self._problem = f'{self.name} failed: {reply}'
        if self._problem is not None:
            self._reported = True
            raise RecorderError(self._problem)


def complain(name: str, message: str) -> None:
    """Write one ERROR line on stderr, as the node's log writes them."""
    with contextlib.suppress(OSError, ValueError):
        print(f'[ERROR] [{time.time():.9f}] [{name}]: {message}', file=sys.stderr, flush=True)


@atexit.register
def _close_open_clients() -> None:
    for client in list(_OPEN):
        try:
            client.close()
        except RecorderError as exc:
            complain('pendimpact_ros', str(exc))


class Client(Protocol):
    """Where a :class:`Handover` sends its items: :class:`WorkerClient`, :class:`LocalClient`."""

    def send(self, items: list[tuple[Any, ...]]) -> None:
        """Hand a batch of items to the sink."""

    def close(self) -> None:
        """Finish the sink."""


class LocalClient:
    """A child's sink run in the caller's own thread, behind the :class:`Client` interface."""

    def __init__(self, sink: ChildSink) -> None:
        self.sink = sink

    def send(self, items: list[tuple[Any, ...]]) -> None:
        """Hand a batch of items to the sink now."""
        self.sink.handle(items)

    def close(self) -> None:
        """Close the sink."""
        self.sink.close()


class Handover:
    """
    Items queued on the node's side, handed to a client at most every interval.

    An interval of 0 hands every item over at once (a :class:`LocalClient` in a program
    that has no timer to protect).
    """

    def __init__(self, client: Client, interval: float = HANDOVER_INTERVAL) -> None:
        self.client = client
        self._interval = interval
        self._pending: list[tuple[Any, ...]] = []
        self._last = time.monotonic()

    def put(self, item: tuple[Any, ...]) -> None:
        """Queue one item; hand the queue over if the interval has passed."""
        self._pending.append(item)
        now = time.monotonic()
        if now - self._last >= self._interval:
            self._last = now
            self.hand_over()

    def hand_over(self) -> None:
        """Hand everything queued to the client now."""
        if self._pending:
            items, self._pending = self._pending, []
            self.client.send(items)

    def close(self) -> None:
        """Hand over what is left, then close the client."""
        try:
            self.hand_over()
        finally:
            self.client.close()
