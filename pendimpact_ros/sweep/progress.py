"""A progress bar for a sweep: runs done, rate, time left."""

from __future__ import annotations

import math
import shutil
import sys
import time
from typing import IO, Sequence

from pendimpact_ros.sweep.tasks import OK, Outcome


class Progress:
    """
    A progress bar on a stream (stderr): runs (or other ``unit``) done, rate, time left.

    Drawn in place on a terminal, at most ten times a second; elsewhere (a log file, a
    pipe) only the final line is written.
    """

    def __init__(self, total: int, *, stream: IO[str] | None = None,
                 live: bool | None = None, label: str = 'sweep', unit: str = 'runs') -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.live = self.stream.isatty() if live is None else live
        self.total = total
        self.label = label
        self.unit = unit
        self.done = 0
        self.failed = 0
        self.start = time.monotonic()
        self._drawn = 0.0

    def update(self, outcomes: Sequence[Outcome]) -> None:
        """Count finished runs (failed: status not ok) and redraw if it is time."""
        self.advance(len(outcomes), failed=sum(1 for o in outcomes if o.status != OK))

    def advance(self, done: int, *, failed: int = 0) -> None:
        """Count ``done`` more finished tasks, ``failed`` of them failed; redraw if due."""
        self.done += done
        self.failed += failed
        now = time.monotonic()
        if self.live and (now - self._drawn >= 0.1 or self.done == self.total):
            self._drawn = now
            self.stream.write('\r' + self._line(now) + '\x1b[K')
            self.stream.flush()

    def _line(self, now: float) -> str:
        elapsed = max(now - self.start, 1e-9)
        rate = self.done / elapsed
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        width = max(10, min(30, shutil.get_terminal_size((80, 20)).columns - 60))
        filled = int(width * self.done / self.total) if self.total else width
        failed = f', {self.failed} failed' if self.failed else ''
        return (f'{self.label}: [{"#" * filled}{"." * (width - filled)}] '
                f'{self.done}/{self.total} {self.unit}{failed}  {rate:.1f} {self.unit}/s  '
                f'{format_duration(left)} left')

    def close(self) -> None:
        """Clear the bar, leaving the line to the caller's final message."""
        if self.live and self._drawn:
            self.stream.write('\r\x1b[K')
            self.stream.flush()
            self._drawn = 0.0


def format_duration(seconds: float) -> str:
    """Format a time span for people: 2.4 s, 3 min 10 s, 1 h 05 min."""
    if not math.isfinite(seconds):
        return '?'
    if seconds < 60:
        return f'{seconds:.1f} s'
    if seconds < 3600:
        return f'{int(seconds // 60)} min {int(seconds % 60):02d} s'
    return f'{int(seconds // 3600)} h {int(seconds % 3600 // 60):02d} min'
