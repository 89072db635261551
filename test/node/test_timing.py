"""
The timing thread (node/timing.py): deadlines, slots, the lock, priorities. No rclpy.

No timing thresholds: what is checked holds on a machine however busy (a sleep never
ends before its deadline, a late tick stands for a slot of its grid, a waiting callback
gets the lock before the next tick).
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

from pendimpact_ros.node import timing
from pendimpact_ros.node.timing import (
    AT_ONCE, grid_slot, sleep_relative_until, sleep_until, StateLock, TimingThread)
import pytest

PERIOD = 2_000_000


@pytest.mark.parametrize('sleep', [sleep_until, sleep_relative_until])
def test_a_sleep_never_ends_before_its_deadline(sleep) -> None:
    for ahead in (0, 1, 1000, 300_000, 2_000_000):
        deadline = time.monotonic_ns() + ahead
        sleep(deadline)
        assert time.monotonic_ns() >= deadline
    sleep(time.monotonic_ns() - 10_000_000)      # passed: returns at once


def test_the_libc_sleep_is_the_one_used_here() -> None:
    assert timing._LIBC is not None, 'glibc has clock_nanosleep; the fallback is for others'


@pytest.mark.parametrize('now, slot', [
    (1000, 1000),                        # on time
    (1000 + PERIOD - 1, 1000),           # late by less than a period
    (1000 + 3 * PERIOD + 7, 1000 + 3 * PERIOD),   # three slots missed
    (500, 1000),                         # woken early: stands for its deadline
])
def test_a_late_tick_stands_for_the_latest_slot_of_its_grid(now: int, slot: int) -> None:
    assert grid_slot(1000, now, PERIOD) == slot


def test_a_waiting_callback_gets_the_lock_before_the_next_tick() -> None:
    lock = StateLock()
    order: list[str] = []
    lock.__enter__()
    callback = threading.Thread(target=lambda: _hold(lock, order, 'callback'))
    callback.start()
    end = time.monotonic() + 10.0
    while not lock.waiting:
        assert time.monotonic() < end
        time.sleep(0.001)
    lock.__exit__()
    lock.let_waiters_in(limit=10.0)
    _hold(lock, order, 'tick')
    callback.join()
    assert order == ['callback', 'tick'] and lock.waiting == 0


def _hold(lock: StateLock, order: list[str], name: str) -> None:
    with lock:
        order.append(name)


def test_the_lock_is_reentrant() -> None:
    lock = StateLock()
    with lock:
        with lock:
            pass
    assert lock.waiting == 0


class Ticks:
    """A tick that records what it was called with; next deadlines on a grid."""

    def __init__(self, count: int, deadlines: bool = True) -> None:
        self.calls: list[tuple[int, int]] = []
        self.deadlines: list[int | None] = []
        self.count = count
        self.use_deadlines = deadlines
        self.done = threading.Event()

    def tick(self, slot: int, now: int) -> None:
        self.calls.append((slot, now))
        if len(self.calls) >= self.count:
            self.done.set()

    def next_deadline(self) -> int | None:
        if not self.use_deadlines:
            return None
        slot = self.calls[-1][0]
        deadline = slot + PERIOD
        self.deadlines.append(deadline)
        return deadline


def _thread(ticks: Ticks, **kwargs) -> TimingThread:
    return TimingThread(tick=ticks.tick, next_deadline=ticks.next_deadline,
                        period_ns=lambda: PERIOD, lock=StateLock(),
                        on_error=kwargs.pop('on_error', lambda exc: None), **kwargs)


def test_ticks_come_at_their_deadlines_or_at_a_slot_of_their_grid() -> None:
    ticks = Ticks(30)
    thread = _thread(ticks)
    thread.start()
    assert ticks.done.wait(30.0)
    thread.stop()
    assert not thread.alive
    calls = ticks.calls[:30]
    first_slot = calls[0][0]
    for (slot, now), deadline in zip(calls[1:], ticks.deadlines):
        assert now >= slot >= deadline, 'never before its deadline'
        assert (slot - first_slot) % PERIOD == 0, 'on the grid of the deadlines'
    slots = [slot for slot, _ in calls]
    assert slots == sorted(set(slots)), 'each slot once, in order'


def test_without_a_deadline_a_wake_makes_it_tick() -> None:
    ticks = Ticks(3, deadlines=False)
    thread = _thread(ticks)
    thread.start()
    for count in (1, 2, 3):
        end = time.monotonic() + 30.0
        while len(ticks.calls) < count:
            thread.wake()
            assert time.monotonic() < end
            time.sleep(0.001)
    thread.stop()
    assert not thread.alive


def test_at_once_ticks_without_waiting_for_the_period() -> None:
    calls: list[int] = []
    done = threading.Event()

    def tick(slot: int, now: int) -> None:
        calls.append(slot)
        if len(calls) == 50:
            done.set()

    thread = TimingThread(tick=tick, next_deadline=lambda: AT_ONCE,
                          period_ns=lambda: 10 * timing._NS_PER_S, lock=StateLock(),
                          on_error=lambda exc: None)
    thread.start()
    # 50 ticks with a period of 10 s: only if AT_ONCE does not wait for the grid.
    assert done.wait(60.0)
    thread.stop()


def test_a_tick_that_raises_is_reported_and_ends_the_thread() -> None:
    errors: list[BaseException] = []
    reported = threading.Event()

    def tick(slot: int, now: int) -> None:
        raise RuntimeError('a bug in the tick')

    def on_error(exc: BaseException) -> None:
        errors.append(exc)
        reported.set()

    thread = TimingThread(tick=tick, next_deadline=lambda: None, period_ns=lambda: PERIOD,
                          lock=StateLock(), on_error=on_error)
    thread.start()
    assert reported.wait(30.0)
    thread.stop()
    assert not thread.alive
    assert len(errors) == 1 and str(errors[0]) == 'a bug in the tick'


def test_stop_before_start_means_it_never_starts() -> None:
    ticks = Ticks(1)
    thread = _thread(ticks)
    thread.stop()
    thread.start()
    assert not thread.alive and not ticks.calls


FIFO = """
import os, threading
from pendimpact_ros.node.timing import set_fifo_priority
other = threading.Thread(target=threading.Event().wait, daemon=True)
other.start()
refused = set_fifo_priority(1)
policies = {os.sched_getscheduler(int(t)) for t in os.listdir('/proc/self/task')}
print('refused' if refused else 'done', *sorted(policies))
print(refused or '')
"""


def test_fifo_is_set_for_every_thread_or_refused_in_words() -> None:
    # In a process of its own: it would change this one's scheduling.
    result = subprocess.run([sys.executable, '-P', '-c', FIFO], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    outcome, reason = result.stdout.splitlines()[:2]
    if outcome.startswith('done'):
        assert outcome.split()[1:] == [str(os.SCHED_FIFO)], 'every thread, none left out'
    else:
        assert outcome.split()[1:] == [str(os.SCHED_OTHER)], 'all or nothing'
        assert 'refused' in reason and 'normal priority' in reason
