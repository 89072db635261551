"""
Run a sink of the node in a process of its own, fed through a pipe.

The node's timer must not wait for a disk, a compressor or a viewer: the MCAP recorder
and the live Rerun view each run in a child process (another core), and the node only
pickles numpy arrays down a pipe every :data:`HANDOVER_INTERVAL` seconds. If the node
dies, the child sees its pipe close and finishes (an MCAP file gets its summary).

The child is ``python -P -c`` importing this module (``-P``: the current directory is
not put on ``sys.path``, so the child imports the package the node runs, not a copy
that happens to be where the node was started). It builds its sink with a factory
named ``'module:function'`` and called with the arguments sent first, replies
``ready`` (or the error, as one line), then hands every batch of items to the sink's
``handle(items)``; when the sink's ``timeout()`` (seconds, or None) passes without data
it calls ``tick()``, and at the end ``close()``. The child ignores SIGINT and runs in a
session of its own: Ctrl-C in a terminal reaches the node, which then closes its sinks
in order; the child must not die first.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
import pickle
import select
import signal
import struct
import subprocess
import sys
import time
from typing import Any, IO, Protocol, Sequence

import numpy as np

from pendimpact_ros.core.errors import RecorderError

#: How often [s of wall time] a node hands its data to a child.
HANDOVER_INTERVAL = 0.05
#: How much lower than the node the children run (added to their nice value).
CHILD_NICENESS = 10

_FRAME = struct.Struct('<Q')


class ChildSink(Protocol):
    """What a factory run in the child returns."""

    def handle(self, items: Sequence[tuple[Any, ...]]) -> None:
        """Take one batch of items, in the order the node queued them."""

    def timeout(self) -> float | None:
        """Return the seconds until :meth:`tick` is wanted if no data comes (None: never)."""

    def tick(self) -> None:
        """Do what is due while no data comes (write out, send)."""

    def close(self) -> None:
        """Finish."""


def coalesce_outputs(items: list[tuple[Any, ...]]) -> list[tuple[Any, ...]]:
    """
    Merge adjacent ``('output', samples, impacts, *rest)`` items into one.

    At 1 kHz a handover holds about fifty one-row outputs; pickling them one by one costs
    some 170 us of the node's time, one concatenated array 5 us. Two outputs merge when
    nothing else about them differs: every further field of the later one is None (no
    change, such as no new parameter set) or equal to the earlier one's (the episode).
    """
    merged: list[tuple[Any, ...]] = []
    run: list[tuple[Any, ...]] = []

    def flush() -> None:
        if len(run) == 1:
            merged.append(run[0])
        elif run:
            head = run[0]
            merged.append((head[0], np.concatenate([item[1] for item in run]),
                           np.concatenate([item[2] for item in run]), *head[3:]))
        run.clear()

    for item in items:
        if item[0] == 'output' and run and len(item) == len(run[0]) and all(
                item[k] is None or _same(item[k], run[0][k]) for k in range(3, len(item))):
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


def _read_frame(fd: int) -> Any:
    header = _read_exact(fd, _FRAME.size)
    if header is None:
        return None
    body = _read_exact(fd, _FRAME.unpack(header)[0])
    return None if body is None else pickle.loads(body)


def child_command() -> list[str]:
    """Return the command line of a child: this interpreter, the cwd not on sys.path."""
    if sys.version_info >= (3, 11):
        return [sys.executable, '-P', '-c', 'from pendimpact_ros.sinks.worker import main; main()']
    # Before -P: with -c, sys.path[0] is '' (the current directory); take it off first.
    return [sys.executable, '-c', 'import sys; del sys.path[0]; '
            'from pendimpact_ros.sinks.worker import main; main()']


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
        What the child is, for error messages (``'the recorder process'``).

    Raises
    ------
    RecorderError
        If the child cannot build its sink (the factory's error, as one line).

    """

    def __init__(self, target: str, args: Sequence[Any], *, name: str) -> None:
        self.name = name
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
        self._stdin = self._process.stdin
        self._stdout = self._process.stdout
        self._failed: str | None = None
        try:
            _send_frame(self._stdin, (target, list(args)))
        except OSError:
            pass
        reply = self._reply()
        if reply != 'ready':
            self._process.wait()
            raise RecorderError(reply)

    def _reply(self) -> str:
        reply = _read_frame(self._stdout.fileno())
        if reply is None:
            return f'{self.name} ended (exit code {self._process.poll()})'
        return str(reply)

    def send(self, items: list[tuple[Any, ...]]) -> None:
        """Hand a batch of items to the child; raise RecorderError if it has gone."""
        if self._failed is not None:
            raise RecorderError(self._failed)
        try:
            _send_frame(self._stdin, coalesce_outputs(items))
        except OSError:
            self._failed = f'{self.name} ended: {self._reply()}'
            raise RecorderError(self._failed) from None

    def close(self) -> None:
        """Close the pipe and wait for the child to finish; raise if it failed."""
        try:
            self._stdin.close()
        except OSError:
            pass
        reply = self._reply()
        code = self._process.wait()
        self._stdout.close()
        if self._failed is None and (reply != 'closed' or code != 0):
            raise RecorderError(f'{self.name} failed: {reply}')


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


def main() -> None:
    """Run the child: build the sink, feed it until the pipe closes, then close it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Writing the log or the view can wait a few milliseconds; the node's 1 kHz timer
    # cannot. Yield the CPU to it when the two compete.
    os.nice(CHILD_NICENESS)
    stdin = sys.stdin.buffer.fileno()
    # Replies go on the original stdout; anything else printed goes to stderr, so that a
    # stray warning cannot break the framing.
    out = os.fdopen(os.dup(1), 'wb')
    os.dup2(2, 1)
    first = _read_frame(stdin)
    if first is None:
        return
    target, args = first
    module, _, function = str(target).partition(':')
    try:
        sink: ChildSink = getattr(importlib.import_module(module), function)(*args)
    except Exception as exc:  # noqa: B902 - any failure is the answer, as one line
        message = str(exc) if isinstance(exc, RecorderError) else f'{type(exc).__name__}: {exc}'
        _send_frame(out, ' '.join(message.split()))
        return
    _send_frame(out, 'ready')
    try:
        while True:
            ready, _, _ = select.select([stdin], [], [], sink.timeout())
            if not ready:
                sink.tick()
                continue
            items = _read_frame(stdin)
            if items is None:
                break
            sink.handle(items)
    except Exception as exc:  # noqa: B902 - reported to the node, then the file is finished
        try:
            sink.close()
        finally:
            _send_frame(out, f'{type(exc).__name__}: {exc}')
        sys.exit(1)
    sink.close()
    _send_frame(out, 'closed')
