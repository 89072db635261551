"""
Spinning an executor in the tests: until a condition holds, or for a while.

Shared by the in-process node tests (test_node.py) and the observers of the node as a
process (test_node_process.py and the modules that use its helpers).
"""

from __future__ import annotations

import time
from typing import Callable

from rclpy.executors import Executor


def spin_until(executor: Executor, done: Callable[[], bool], timeout: float = 10.0) -> None:
    """Spin until ``done()``; fail after ``timeout`` s of wall time."""
    end = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < end, f'timed out after {timeout} s'
        executor.spin_once(timeout_sec=0.01)


def spin_for(executor: Executor, seconds: float) -> None:
    """Spin for ``seconds`` of wall time."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
