"""
Warnings held to one a period per kind, so that a flood of bad input cannot flood the log.

A controller that sends a refused command at 1 kHz would otherwise write a thousand
warnings a second; the count held back is said with the next one, and /diagnostics
counts every refusal anyway.
"""

from __future__ import annotations

import math
import time
from typing import Callable


class Throttle:
    """At most one message per key and period, saying how many were held back."""

    def __init__(self, log: Callable[[str], None], period: float) -> None:
        self._log = log
        self._period = period
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def __call__(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) < self._period:
            self._held[key] = self._held.get(key, 0) + 1
            return
        held = self._held.pop(key, 0)
        self._last[key] = now
        self._log(text + (f' ({held} more like it since the last warning)' if held else ''))
