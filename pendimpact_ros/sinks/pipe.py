"""
The pipe to a sink's child: framed pickles, and the queue a thread writes down it.

A frame is a little-endian u64 length and a pickle. :class:`Outbox` holds the frames on
their way to a child in a bounded queue, written by a thread of its own, so that the
thread that queues them (the node's tick) never waits for the child.
"""

from __future__ import annotations

import collections
import contextlib
import enum
import os
import pickle
import struct
import threading
import time
from typing import Any, IO

_FRAME = struct.Struct('<Q')
# Pieces the writer thread writes at a time: progress is seen between them.
_WRITE_PIECE = 1 << 16
#: The frame that ends the stream in order (a pipe that closes without it: a death).
CLOSE = 'close'


class WhenFull(enum.Enum):
    """What an :class:`Outbox` does with a frame that does not fit in its queue."""

    #: Drop the oldest queued frames until it fits, and count them (a live view).
    DROP_OLDEST = 'drop the oldest'
    #: Refuse it (the caller then stops the sink: a log).
    STOP = 'stop'


def frame(obj: object) -> bytes:
    """Return ``obj`` as one frame."""
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    return _FRAME.pack(len(data)) + data


def send_frame(stream: IO[bytes], obj: object) -> bool:
    """Write one frame; False if the reader has gone."""
    try:
        stream.write(frame(obj))
        stream.flush()
    except OSError:
        return False
    return True


def _read_exact(fd: int, n: int) -> bytes | None:
    parts, left = [], n
    while left:
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            return None
        parts.append(chunk)
        left -= len(chunk)
    return b''.join(parts)


def read_frame(fd: int) -> Any:
    """Read one frame from ``fd``; None at the end of the stream."""
    header = _read_exact(fd, _FRAME.size)
    if header is None:
        return None
    body = _read_exact(fd, _FRAME.unpack(header)[0])
    return None if body is None else pickle.loads(body)


class Outbox:
    """
    Frames on their way down a pipe: a bounded queue, and the thread that writes it.

    Parameters
    ----------
    stream
        The pipe's writing end; the thread closes it after the end of the stream.
    limit
        Most bytes queued (a frame being written no longer counts).
    when_full
        What :meth:`put` does with a frame that would take the queue over ``limit``.
    name
        What is at the other end, for the thread's name.

    Attributes
    ----------
    dropped
        Frames dropped to make room (:attr:`WhenFull.DROP_OLDEST`).
    broken
        The pipe closed under a write: the reader has gone.
    progress
        Wall time (time.monotonic) of the last write.

    """

    def __init__(self, stream: IO[bytes], *, limit: int, when_full: WhenFull,
                 name: str) -> None:
        self._stream = stream
        self._limit = limit
        self._when_full = when_full
        self._ready = threading.Condition()
        # (wall time queued [s], frame); None ends the stream.
        self._frames: collections.deque[tuple[float, bytes | None]] = collections.deque()
        self._count = 0
        self._bytes = 0
        self._ended = False
        self._writing_since: float | None = None
        self.dropped = 0
        self.broken = False
        self.progress = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=f'handover to {name}',
                                        daemon=True)
        self._thread.start()

    def put(self, data: bytes) -> bool:
        """Queue a frame without waiting; False if it does not fit (:attr:`WhenFull.STOP`)."""
        with self._ready:
            if self._ended:
                return True
            if self._bytes + len(data) > self._limit:
                if self._when_full is WhenFull.STOP:
                    return False
                while self._frames and self._bytes + len(data) > self._limit:
                    _, old = self._frames.popleft()
                    self._bytes -= len(old or b'')
                    self._count -= 1
                    self.dropped += 1
            self._frames.append((time.monotonic(), data))
            self._count += 1
            self._bytes += len(data)
            self._ready.notify()
        return True

    def end(self, *last: bytes) -> None:
        """Queue the frames ``last`` (whatever the bound), then the end of the stream."""
        with self._ready:
            if self._ended:
                return
            self._ended = True
            now = time.monotonic()
            for data in last:
                self._frames.append((now, data))
                self._count += 1
                self._bytes += len(data)
            self._frames.append((now, None))
            self._ready.notify()

    def status(self) -> tuple[int, int, float]:
        """Return the frames and bytes queued and the age [s] of the oldest not written."""
        with self._ready:
            oldest = self._writing_since
            if oldest is None and self._frames:
                oldest = self._frames[0][0]
            behind = 0.0 if oldest is None else time.monotonic() - oldest
            return self._count, self._bytes, behind

    def join(self, timeout: float) -> bool:
        """Wait for the thread to write the end; False after ``timeout`` s without progress."""
        start = time.monotonic()
        while self._thread.is_alive():
            self._thread.join(0.1)
            if time.monotonic() - max(start, self.progress) > timeout:
                return False
        return True

    def _run(self) -> None:
        while True:
            with self._ready:
                while not self._frames:
                    self._ready.wait()
                queued, data = self._frames.popleft()
                if data is None:
                    break
                self._count -= 1
                self._bytes -= len(data)
                self._writing_since = queued
            try:
                self._write(data)
            except OSError:
                # The child has gone (or closed its end): what is queued has nowhere to go.
                with self._ready:
                    self.broken = self._ended = True
                    self._frames.clear()
                    self._count = self._bytes = 0
                break
            finally:
                self._writing_since = None
        with contextlib.suppress(OSError):
            self._stream.close()
        self.progress = time.monotonic()

    def _write(self, data: bytes) -> None:
        fd = self._stream.fileno()
        view = memoryview(data)
        while view:
            written = os.write(fd, view[:_WRITE_PIECE])
            view = view[written:]
            self.progress = time.monotonic()
