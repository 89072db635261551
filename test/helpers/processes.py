"""Processes seen through /proc: the children of a process, whether one still runs."""

from __future__ import annotations

import os
import time


def children(pid: int) -> list[int]:
    """Return the process ids whose parent is ``pid``, oldest first."""
    found = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat', encoding='utf-8') as stat:
                fields = stat.read().rsplit(') ', 1)[1].split()
        except (FileNotFoundError, ProcessLookupError, IndexError):
            continue
        # After the command: state, ppid, ..., and field 22 of stat, the start time.
        if int(fields[1]) == pid:
            found.append((int(fields[19]), int(entry)))
    return [child for _, child in sorted(found)]


def alive(pid: int) -> bool:
    """Tell whether ``pid`` runs (a zombie nobody has reaped yet does not)."""
    try:
        with open(f'/proc/{pid}/stat', encoding='utf-8') as stat:
            return stat.read().rsplit(') ', 1)[1][0] != 'Z'
    except FileNotFoundError:
        return False


def wait_gone(pids: list[int], timeout: float) -> None:
    """Wait until none of ``pids`` runs; fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while any(alive(pid) for pid in pids):
        assert time.monotonic() < deadline, f'still running after {timeout} s: {pids}'
        time.sleep(0.05)
