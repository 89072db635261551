"""
The sink's child process (``python -P -c`` running :func:`main`).

It builds its sink with a factory named ``'module:function'`` and called with the
arguments sent first, replies ``ready`` (or the error, as one line), then hands every
batch of items to the sink's ``handle(items)``; when the sink's ``timeout()`` (seconds,
or None) passes without data it calls ``tick()``, and at the end ``close()``. The node
ends with a close frame; a pipe that closes without one means the node died, and the
child finishes its sink and says so in one ERROR line on stderr (the node's log). A
failing sink is finished as far as it can be and its error goes back to the node as one
line, never as a traceback. The child ignores SIGINT and runs in a session of its own:
Ctrl-C in a terminal reaches the node, which then closes its sinks in order; the child
must not die first.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import select
import signal
import sys

from pendimpact_ros.core.errors import PendimpactError
from pendimpact_ros.sinks.pipe import CLOSE, read_frame, send_frame
from pendimpact_ros.sinks.worker import CHILD_NICENESS, ChildSink, complain


def _one_line(exc: BaseException) -> str:
    message = str(exc) if isinstance(exc, PendimpactError) else f'{type(exc).__name__}: {exc}'
    return ' '.join(message.split())


def _feed(sink: ChildSink, stdin: int) -> bool:
    """Hand the sink every batch; return True at a close frame, False if the pipe closed."""
    while True:
        ready, _, _ = select.select([stdin], [], [], sink.timeout())
        if not ready:
            sink.tick()
            continue
        frame = read_frame(stdin)
        if frame is None:
            return False
        if frame == CLOSE:
            return True
        if isinstance(frame, tuple):
            _, reason = frame
            stopped = getattr(sink, 'stopped', None)
            if stopped is not None:
                stopped(reason)
            continue
        sink.handle(frame)


def main() -> None:
    """Run the child: build the sink, feed it until the stream ends, then close it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Writing the log or the view can wait a few milliseconds; the node's 1 kHz timer
    # cannot. Yield the CPU to it when the two compete.
    os.nice(CHILD_NICENESS)
    stdin = sys.stdin.buffer.fileno()
    # Replies go on the original stdout; anything else printed goes to stderr, so that a
    # stray warning cannot break the framing.
    out = os.fdopen(os.dup(1), 'wb')
    os.dup2(2, 1)
    first = read_frame(stdin)
    if first is None:
        return
    target, args, name = first
    module, _, function = str(target).partition(':')
    try:
        sink: ChildSink = getattr(importlib.import_module(module), function)(*args)
    except Exception as exc:  # noqa: B902 - any failure is the answer, as one line
        send_frame(out, _one_line(exc))
        return
    send_frame(out, 'ready')
    try:
        closed_in_order = _feed(sink, stdin)
    except Exception as exc:  # noqa: B902 - reported to the node, once, as one line
        message = _one_line(exc)
        # Finish what can be finished; the first error is the one that matters.
        with contextlib.suppress(Exception):
            sink.close()
        if not send_frame(out, message):
            complain('pendimpact_ros', f'{name}: {message}')
        sys.exit(1)
    try:
        left = sink.close()
    except Exception as exc:  # noqa: B902 - as above
        message = _one_line(exc)
        if not closed_in_order:
            message = f'the node ended without closing it (was it killed?), and {message}'
        if not (closed_in_order and send_frame(out, message)):
            complain('pendimpact_ros', f'{name}: {message}')
        sys.exit(1)
    if not closed_in_order:
        complain('pendimpact_ros', f'{name}: the node ended without closing it (was it '
                 f'killed?); {left or "it finished what it had"}')
        return
    send_frame(out, 'closed')
