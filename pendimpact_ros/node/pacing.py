"""
Pacing: which sample times are due, from readings of a wall clock. No rclpy, no clock.

The node samples the simulation at the times k / ``sim.publish_rate`` and wakes up
periodically (a tick, from the timing thread of node/timing.py). At each tick
a :class:`Pacer` says up to which sample index k the simulation must advance, given the
wall time the tick stands for (its timer slot, in integer nanoseconds of a steady clock)
and ``sim.real_time_factor``. It reads no clock itself: the caller passes every reading,
so that the arithmetic can be tested on made-up times.

How time goes
    An anchor pairs a wall time with a sample index: it is set by the first tick that
    runs, and again after a resume, a change of the real-time factor, a reset or a slip.
    Sample k is due when the wall time since the anchor, times the real-time factor,
    reaches (k - k_anchor) / rate. A tick advances to the last sample due, in chunks of
    ``CHUNK`` of simulated time, and stops early when it has used its wall-time budget
    (``TICK_BUDGET``), so that the executor serves services and parameter sets in
    between: the rest is due at the next tick (a backlog tick). A timer slot that passes
    without a tick of its own (the tick before ran long, the process was held up) is an
    overrun; its samples are published by the next tick. A backlog of more than
    ``MAX_BACKLOG`` wall seconds (the next sample was due that long ago) is dropped by
    moving the anchor (a slip) rather than carried on for ever. With a real-time factor
    of 0 the simulation runs as fast as it can: chunk after chunk until the budget is
    used.

Pause, step, halt, reset
    Nothing is due while paused; :meth:`Pacer.step` gives the one sample a ``~/step``
    advances to. After a failure (:meth:`Pacer.halt`) nothing is due until
    :meth:`Pacer.reset`, which goes on from the next sample time after the reset.

One tick, in order::

    pacer.start_tick(slot_ns, now_ns)    # counts the tick, overruns, lateness
    ...                                  # apply the queued commands (pause, reset, ...)
    behind = pacer.plan()                # what is due now; a slip says how far behind
    while (k := pacer.next_sample(clock_ns())) is not None:
        if simulate_to(k / rate):        # False: failed, and pacer.halt(t) was called
            pacer.reached(k)
"""

from __future__ import annotations

import math

from pendimpact_ros.core.records import NS_PER_S

#: Shortest tick period [s]. Faster rates publish several samples per tick.
MIN_TICK = 1e-3
#: Wall time one tick may spend advancing and publishing before it yields to the
#: executor, so that services and parameter sets are served in between [s].
TICK_BUDGET = 0.01
#: Simulated time advanced by one call to the simulator when catching up or running
#: free [s]; short enough to check the budget often, long enough to amortise the call.
CHUNK = 0.1
#: A backlog larger than this much wall time is dropped (a slip) rather than caught up
#: [s]: after a stall of the process, the rig resumes at real time.
MAX_BACKLOG = 1.0

# A due index is floor(elapsed * samples per ns + this): a millionth of a sample absorbs
# the round-off of the product, so that a slot that is exactly a sample time counts that
# sample as due.
_DUE_ROUND_OFF = 1e-6
# The sample index of a simulated time t is floor(t * rate + this): t at a sample time
# may be a little below k / rate.
_INDEX_ROUND_OFF = 1e-9


class Pacer:
    """
    The sample times due at each tick, for one publish rate.

    Parameters
    ----------
    rate
        Samples per second of simulated time (``sim.publish_rate``) [Hz].
    real_time_factor
        Simulated seconds per wall second; 0 runs as fast as possible.
    paused
        Start paused.

    Attributes
    ----------
    k
        Index of the last sample reached: simulated time is k / rate between ticks.
    ticks, overruns, backlog_ticks, slips
        Counts since the start: ticks; timer slots that passed without a tick of their
        own, whose samples the next tick published; ticks that used up their budget with
        samples still due; backlogs over ``MAX_BACKLOG`` dropped.
    lateness_max_ns
        Largest delay of a tick after its slot since :meth:`take_lateness_max_ns` [ns].

    """

    def __init__(self, rate: float, real_time_factor: float, *, paused: bool = False
                 ) -> None:
        if not rate > 0.0 or not math.isfinite(rate):
            raise ValueError(f'the publish rate must be a positive number, got {rate!r}')
        self.rate = float(rate)
        self._factor = 0.0
        self._period_ns = 0
        self._budget_ns = round(TICK_BUDGET * NS_PER_S)
        self.set_real_time_factor(real_time_factor)
        self._paused = paused
        self._halted = False
        self.k = 0
        self._chunk = max(1, round(CHUNK * self.rate))
        self._anchor: tuple[int, int] | None = None   # (wall time [ns], sample index)
        self._previous_slot: int | None = None
        self._slot = 0
        self._deadline = 0
        self._target = 0          # the last sample due at this tick (real time only)
        self._advanced = False    # reached a sample in this tick
        self.ticks = 0
        self.overruns = 0
        self.backlog_ticks = 0
        self.slips = 0
        self.lateness_max_ns = 0

    # -- state ------------------------------------------------------------------------

    @property
    def real_time_factor(self) -> float:
        """Return the simulated seconds per wall second; 0: as fast as possible."""
        return self._factor

    @property
    def period_ns(self) -> int:
        """Return the period the ticks should come at [ns]: one sample, or ``MIN_TICK``."""
        return self._period_ns

    @property
    def paused(self) -> bool:
        """Return True while paused."""
        return self._paused

    @property
    def halted(self) -> bool:
        """Return True after :meth:`halt`, until :meth:`reset`."""
        return self._halted

    @property
    def running(self) -> bool:
        """Return True when neither paused nor halted: wall time makes samples due."""
        return not self._paused and not self._halted

    def index_at(self, t: float) -> int:
        """Return the index of the last sample time at or before ``t`` [s]."""
        return math.floor(t * self.rate + _INDEX_ROUND_OFF)

    # -- what changes pacing ----------------------------------------------------------

    def set_real_time_factor(self, factor: float) -> None:
        """Change the real-time factor; counting starts afresh from the next tick."""
        if not factor >= 0.0 or not math.isfinite(factor):
            raise ValueError(f'the real-time factor must be a number >= 0, got {factor!r}')
        self._factor = float(factor)
        period = MIN_TICK if factor == 0.0 else max(MIN_TICK, 1.0 / (self.rate * factor))
        self._period_ns = round(period * NS_PER_S)
        self._anchor = None
        self._previous_slot = None

    def pause(self, paused: bool) -> None:
        """Pause or resume; a resume counts from the tick it happens at."""
        if self._paused and not paused:
            self._anchor = None
        self._paused = paused

    def step(self) -> int | None:
        """Return the sample a step advances to: the next one, if paused and not halted."""
        if self._paused and not self._halted:
            return self.k + 1
        return None

    def halt(self, t: float) -> None:
        """Stop at simulated time ``t`` [s] (the simulation failed there) until a reset."""
        self._halted = True
        self.k = self.index_at(t)

    def reset(self, t: float) -> None:
        """Go on after a reset at simulated time ``t`` [s], from the next sample time."""
        self._halted = False
        self._anchor = None
        self.k = self.index_at(t)

    # -- one tick ---------------------------------------------------------------------

    def start_tick(self, slot_ns: int, now_ns: int) -> None:
        """
        Count a tick that stands for wall time ``slot_ns`` and began at ``now_ns`` [ns].

        ``slot_ns`` is the time the tick was due (its timer slot), ``now_ns`` the time
        it began; both read from the same steady clock. Call it first, then apply the
        commands, then :meth:`plan`.
        """
        self.ticks += 1
        if (not self._paused and not self._halted and self._previous_slot is not None
                and self._factor > 0.0):
            # A late timer skips the slots it missed and keeps its grid: a gap of more
            # than one period is that many slots without a tick of their own.
            skipped = round((slot_ns - self._previous_slot) / self._period_ns) - 1
            if skipped > 0:
                self.overruns += skipped
        self._previous_slot = slot_ns
        self.lateness_max_ns = max(self.lateness_max_ns, now_ns - slot_ns)
        self._slot = slot_ns
        self._deadline = now_ns + self._budget_ns
        self._advanced = False

    def plan(self) -> float | None:
        """
        Work out which samples are due at this tick's slot.

        Returns how late the next sample was [s of wall time] if that was more than
        ``MAX_BACKLOG`` (a slip: the backlog is dropped, nothing is due at this tick),
        else None.
        """
        self._target = self.k
        if not self.running or self._factor == 0.0:
            return None
        if self._anchor is None:
            self._anchor = (self._slot, self.k)
        # How late the next sample is: a backlog is late samples, not samples due (at
        # less than a sample a second, one sample due is more than a second of them).
        anchor_slot, anchor_k = self._anchor
        behind = ((self._slot - anchor_slot) / NS_PER_S
                  - (self.k + 1 - anchor_k) / (self.rate * self._factor))
        if behind > MAX_BACKLOG:
            self.slips += 1
            self._anchor = (self._slot, self.k)
            return behind
        self._target = self._due_index(self._slot)
        return None

    def next_sample(self, now_ns: int) -> int | None:
        """
        Return the sample index to advance to next in this tick, or None: the tick is done.

        ``now_ns`` [ns] is the wall time now: once the budget is used (and something
        was done), the tick is over.
        """
        if self._paused or self._halted:
            return None
        out_of_time = self._advanced and now_ns >= self._deadline
        if self._factor == 0.0:
            return None if out_of_time else self.k + self._chunk
        if self.k >= self._target:
            return None
        if out_of_time:
            self.backlog_ticks += 1
            return None
        return min(self._target, self.k + self._chunk)

    def reached(self, k: int) -> None:
        """Take note that the simulation has reached sample ``k``."""
        self.k = k
        self._advanced = True

    def take_lateness_max_ns(self) -> int:
        """Return :attr:`lateness_max_ns` and start it again from 0."""
        lateness, self.lateness_max_ns = self.lateness_max_ns, 0
        return lateness

    # -- for a caller that sleeps until the next sample is due ------------------------

    def due_ns(self, k: int) -> int | None:
        """
        Return the earliest wall time [ns] at which sample ``k`` is due.

        None when no wall time makes it due: paused, halted, running free, or before
        the first tick (which sets the anchor).
        """
        if self._anchor is None or not self.running or self._factor == 0.0:
            return None
        slot, k0 = self._anchor
        samples_per_ns = self.rate * self._factor / NS_PER_S
        due = slot + math.ceil((k - k0 - _DUE_ROUND_OFF) / samples_per_ns)
        # The division and the product in _due_index round differently: settle it.
        while self._due_index(due) < k:
            due += 1
        while self._due_index(due - 1) >= k:
            due -= 1
        return due

    def _due_index(self, slot_ns: int) -> int:
        assert self._anchor is not None
        anchor_slot, anchor_k = self._anchor
        samples_per_ns = self.rate * self._factor / NS_PER_S
        return anchor_k + math.floor((slot_ns - anchor_slot) * samples_per_ns + _DUE_ROUND_OFF)
