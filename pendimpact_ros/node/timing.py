"""
The node's timing thread: *when* a free-running tick happens. No rclpy.

The node's tick (apply the queued commands, advance the simulation to what is due,
publish) used to run from an rclpy timer, so that every tick waited for the executor:
its wait-set rebuild, and every callback ahead of it. The :class:`TimingThread` runs
the tick from a thread of its own instead, sleeping to absolute deadlines on
CLOCK_MONOTONIC, while subscriptions, services and parameter sets stay on the
executor. The thread decides only when a tick happens; what a tick does is the node's
(one method, which a lockstep driver can call as well).

How it sleeps
    To an absolute deadline with ``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)``
    from libc through ctypes (which releases the GIL for the call), with the thread's
    timer slack set to 1 ns (``prctl(PR_SET_TIMERSLACK)``): Linux otherwise lets a
    normal thread's timer fire up to 50 us late so as to batch wake-ups. An absolute
    deadline does not drift by the time spent between reading the clock and sleeping,
    and a sleep cut short by a signal is resumed to the same deadline. Python's
    ``time.sleep`` takes a relative time (it too calls clock_nanosleep, with a deadline
    of its own making); without libc the thread falls back to it. No busy-wait: on a
    machine of two shared cores a spinning thread takes a core from someone else.
    bench/bench_timing.py measures the three against each other.

Priority
    ``priority`` > 0 asks for SCHED_FIFO at that priority for the node's process (every
    thread: see :func:`set_fifo_priority`). Where that is not permitted (no
    CAP_SYS_NICE, no rtprio limit) it is refused with a warning and the node runs at
    normal priority.

The hand-over
    Everything the tick touches is guarded by one :class:`StateLock`, held by the
    thread for the whole of a tick and by every callback of the node for the whole of
    its body: a callback sees the state between two ticks, never in the middle of one,
    so its reply (the episode a reset starts, the time a step reaches) is consistent
    with what the tick will do. The lock is reentrant, since the tick itself sets
    parameters (an excitation switch) through rclpy's machinery, which calls the
    node's parameter callbacks. After a tick the thread lets a waiting callback in
    first (:meth:`StateLock.let_waiters_in`), so that catching up or running free
    cannot starve the executor.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import threading
import time
from typing import Callable

#: Longest wait without a deadline (paused, failed) [s]: the tick still runs this often,
#: for the diagnostics and the /clock of a paused rig. A command wakes it at once.
IDLE_WAIT = 0.05
#: A wait longer than this [ns] is done on the wake-up event first, so that a command
#: or a stop gets in; the last part of it is a precise sleep to the deadline.
INTERRUPTIBLE_NS = 2_000_000
#: The timer slack asked for the timing thread [ns].
TIMER_SLACK_NS = 1
#: How long the thread waits at most for waiting callbacks after a tick [s].
LET_IN_MAX = 0.002

#: What ``next_deadline`` returns to have the next tick at once.
AT_ONCE = 0

_CLOCK_MONOTONIC = 1
_TIMER_ABSTIME = 1
_EINTR = 4
_PR_SET_NAME = 15
_PR_SET_TIMERSLACK = 29
_NS_PER_S = 1_000_000_000


class _Timespec(ctypes.Structure):
    _fields_ = [('tv_sec', ctypes.c_long), ('tv_nsec', ctypes.c_long)]


def _libc() -> ctypes.CDLL | None:
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
        libc.clock_nanosleep.argtypes = [ctypes.c_int, ctypes.c_int,
                                         ctypes.POINTER(_Timespec), ctypes.c_void_p]
        libc.clock_nanosleep.restype = ctypes.c_int
        return libc
    except (OSError, AttributeError):
        return None


_LIBC = _libc()


def sleep_until(deadline_ns: int) -> None:
    """
    Sleep until CLOCK_MONOTONIC (``time.monotonic_ns``) reads ``deadline_ns`` [ns].

    Returns at once if the deadline has passed. With libc: clock_nanosleep to the
    absolute deadline, resumed after a signal; else ``time.sleep`` of what is left.
    """
    if _LIBC is None:
        sleep_relative_until(deadline_ns)
        return
    spec = _Timespec(deadline_ns // _NS_PER_S, deadline_ns % _NS_PER_S)
    while _LIBC.clock_nanosleep(_CLOCK_MONOTONIC, _TIMER_ABSTIME, ctypes.byref(spec),
                                None) == _EINTR:
        pass


def sleep_relative_until(deadline_ns: int) -> None:
    """Sleep until ``deadline_ns`` [ns] with ``time.sleep`` of the time left: the peer."""
    left = deadline_ns - time.monotonic_ns()
    if left > 0:
        time.sleep(left / _NS_PER_S)


def set_timer_slack(slack_ns: int) -> bool:
    """Set the calling thread's timer slack [ns] (Linux); return whether it was set."""
    if _LIBC is None:
        return False
    try:
        return bool(_LIBC.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(slack_ns), 0, 0, 0) == 0)
    except AttributeError:
        return False


def set_thread_name(name: str) -> None:
    """Name the calling thread for ``top -H`` and ``ps -L`` (Linux; 15 bytes at most)."""
    if _LIBC is not None:
        try:
            _LIBC.prctl(_PR_SET_NAME, ctypes.c_char_p(name.encode()[:15]), 0, 0, 0)
        except AttributeError:
            pass


def set_fifo_priority(priority: int) -> str | None:
    """
    Put every thread of this process under SCHED_FIFO at ``priority`` (1..99).

    Every thread, as ``chrt --fifo`` would, not the timing thread alone: the tick waits
    for the GIL and for DDS's own threads (Fast DDS sends from a thread of its own), and
    a real-time thread that waits for one at normal priority, preempted by the load, is
    no better off (priority inversion). Threads started later inherit it from the thread
    that starts them. Returns None if done, else why not, in words; never raises (a
    refusal leaves the process at normal priority).
    """
    try:
        tasks = [int(task) for task in os.listdir('/proc/self/task')]
    except OSError:
        tasks = [0]
    done: list[int] = []
    try:
        for task in tasks:
            try:
                os.sched_setscheduler(task, os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:
                continue            # ended in the meantime
            done.append(task)
    except (OSError, AttributeError, ValueError) as exc:
        for task in done:           # all or nothing
            try:
                os.sched_setscheduler(task, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        return (f'SCHED_FIFO priority {priority} refused ({reason}): the node runs at '
                'normal priority (it needs CAP_SYS_NICE or an rtprio limit, see '
                'docs/node.md)')
    return None


def grid_slot(deadline_ns: int, now_ns: int, period_ns: int) -> int:
    """
    Return the slot a tick that woke at ``now_ns`` for ``deadline_ns`` stands for [ns].

    The latest point of the grid deadline + j * ``period_ns`` (j >= 0) at or before
    now: a thread that wakes late has missed the slots in between (the pacer counts them
    as overruns) and keeps its grid, as a timer does.
    """
    if now_ns <= deadline_ns or period_ns <= 0:
        return deadline_ns
    return deadline_ns + (now_ns - deadline_ns) // period_ns * period_ns


class StateLock:
    """
    A reentrant lock that knows whether a thread is waiting for it.

    ``with lock:`` as for :class:`threading.RLock`. :meth:`let_waiters_in` is for the
    timing thread, between two ticks: Python's locks are not fair, and a thread that
    releases and at once takes the lock again would keep a callback out.
    """

    def __init__(self) -> None:
        self._lock = threading.RLock()
        self._count = threading.Lock()
        self._waiting = 0

    def __enter__(self) -> StateLock:
        if self._lock.acquire(blocking=False):
            return self
        with self._count:
            self._waiting += 1
        try:
            self._lock.acquire()
        finally:
            with self._count:
                self._waiting -= 1
        return self

    def __exit__(self, *exc: object) -> None:
        self._lock.release()

    @property
    def waiting(self) -> int:
        """Return how many threads wait for the lock."""
        return self._waiting

    def let_waiters_in(self, limit: float = LET_IN_MAX) -> None:
        """Wait (up to ``limit`` s) until no thread waits for the lock; hold it not."""
        end = time.monotonic() + limit
        while self._waiting and time.monotonic() < end:
            time.sleep(20e-6)


class TimingThread:
    """
    Runs ``tick(slot_ns, now_ns)`` at the deadlines ``next_deadline()`` gives.

    Parameters
    ----------
    tick
        One tick, called with the lock held: ``slot_ns`` is the wall time it stands for
        (its deadline, or the latest slot of the deadline's grid if it woke late, or the
        wake-up time when no deadline made it run), ``now_ns`` when it began [ns of
        CLOCK_MONOTONIC].
    next_deadline
        Called with the lock held after each tick: the time the next sample is due [ns]
        (at or before now: late, tick as soon as the period allows), ``AT_ONCE`` to tick
        again at once (running free), or None to wait (paused, failed) until
        :meth:`wake` or ``IDLE_WAIT``.
    period_ns
        Called with the lock held: the tick period [ns], for the grid of a late tick.
    lock
        The lock of the state the tick and the callbacks share.
    on_error
        Called (in the thread) with an exception that a tick raised; the thread ends.
    priority
        SCHED_FIFO priority of the thread, 0: normal scheduling.
    warn
        Called with the reason if the priority is refused.

    """

    def __init__(self, *, tick: Callable[[int, int], None],
                 next_deadline: Callable[[], int | None], period_ns: Callable[[], int],
                 lock: StateLock, on_error: Callable[[BaseException], None],
                 priority: int = 0, warn: Callable[[str], None] = print) -> None:
        self._tick = tick
        self._next_deadline = next_deadline
        self._period_ns = period_ns
        self._lock = lock
        self._on_error = on_error
        self._priority = priority
        self._warn = warn
        self._wake = threading.Event()
        self._stopping = False
        self._thread: threading.Thread | None = None

    @property
    def alive(self) -> bool:
        """Return True while the thread runs."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Start the thread (once)."""
        if self._thread is not None or self._stopping:
            return
        self._thread = threading.Thread(target=self._run, name='pendimpact timing',
                                        daemon=True)
        self._thread.start()

    def wake(self) -> None:
        """Have the thread tick soon: a command was queued."""
        self._wake.set()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread after the tick it may be in; safe to call more than once."""
        self._stopping = True
        self._wake.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout)

    def _run(self) -> None:
        set_thread_name('pendimpact tick')
        set_timer_slack(TIMER_SLACK_NS)
        if self._priority > 0:
            refused = set_fifo_priority(self._priority)
            if refused is not None:
                self._warn(refused)
        deadline: int | None = None     # of the tick to come; None: woken, tick now
        grid: int | None = None         # slot of the last tick that had a deadline
        while not self._stopping:
            try:
                with self._lock:
                    if self._stopping:
                        return
                    self._wake.clear()
                    now = time.monotonic_ns()
                    if deadline is not None and AT_ONCE < deadline <= now:
                        slot = grid = grid_slot(deadline, now, self._period_ns())
                    else:
                        slot = now
                    self._tick(slot, now)
                    deadline = self._next_deadline()
                    if deadline is not None and deadline != AT_ONCE and grid is not None:
                        # No faster than the period: several samples in one tick above it.
                        deadline = max(deadline, grid + self._period_ns())
            except BaseException as exc:  # noqa: B036: reported, the thread ends
                self._on_error(exc)
                return
            self._lock.let_waiters_in()
            self._wait(deadline)

    def _wait(self, deadline: int | None) -> None:
        if deadline is None:
            self._wake.wait(IDLE_WAIT)
            return
        if deadline == AT_ONCE:
            return
        left = deadline - time.monotonic_ns()
        if left > INTERRUPTIBLE_NS:
            if self._wake.wait((left - INTERRUPTIBLE_NS) / _NS_PER_S):
                return
        if not self._stopping:
            sleep_until(deadline)
