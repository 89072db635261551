"""
The node's pacing arithmetic on made-up wall-clock readings: no ROS, no clock, no DDS.

Sample k of a run at ``rate`` Hz and real-time factor ``f`` is due at the wall time
anchor + (k - k_anchor) / (rate f): every expectation below is that closed form, or a
count of the slots and chunks a scenario was built with.
"""

from __future__ import annotations

from fractions import Fraction
import math
from typing import Sequence

from pendimpact_ros.node.pacing import CHUNK, MAX_BACKLOG, MIN_TICK, Pacer, TICK_BUDGET
import pytest

MS = 1_000_000
S = 1000 * MS


def tick(pacer: Pacer, slot_ns: int, *, late_ns: int = 0,
         clock: Sequence[int] = ()) -> list[int]:
    """
    Run one tick as the node does; return the sample indices reached, in order.

    The tick stands for ``slot_ns`` and begins ``late_ns`` after it; ``clock`` gives the
    wall time read before each chunk after the first (default: no time passes).
    """
    now = slot_ns + late_ns
    pacer.start_tick(slot_ns, now)
    pacer.plan()
    readings = iter(clock)
    reached: list[int] = []
    while (k := pacer.next_sample(next(readings, now) if reached else now)) is not None:
        pacer.reached(k)
        reached.append(k)
        assert len(reached) < 10_000, 'the tick never ends'
    return reached


def due_by_closed_form(elapsed_ns: int, rate: float, factor: float) -> int:
    """
    Return the last sample index due ``elapsed_ns`` after the anchor, in exact rationals.

    A sample a millionth of a sample period away counts as due: slots are whole
    nanoseconds, sample times are not.
    """
    due = Fraction(elapsed_ns) * Fraction(rate) * Fraction(factor) / S
    return math.floor(due + Fraction(1, 1_000_000))


@pytest.mark.parametrize('rate, factor, period_ms', [
    (100.0, 1.0, 10.0), (100.0, 0.5, 20.0), (100.0, 5.0, 2.0), (1000.0, 1.0, 1.0),
    (1000.0, 5.0, MIN_TICK * 1e3), (10000.0, 1.0, MIN_TICK * 1e3), (100.0, 0.0, MIN_TICK * 1e3)])
def test_the_tick_period_is_one_sample_of_wall_time_or_the_shortest_tick(
        rate: float, factor: float, period_ms: float) -> None:
    assert Pacer(rate, factor).period_ns == round(period_ms * MS)


@pytest.mark.parametrize('rate, factor', [(100.0, 1.0), (1000.0, 2.5), (50.0, 0.3),
                                          (3.0, 1.0), (10000.0, 1.0)])
def test_each_tick_on_time_reaches_the_samples_due_by_then(rate: float, factor: float) -> None:
    pacer = Pacer(rate, factor)
    period = pacer.period_ns
    reached: list[int] = []
    for n in range(200):
        reached += tick(pacer, n * period, late_ns=n % 7 * 10_000)
        assert pacer.k == due_by_closed_form(n * period, rate, factor), n
    # Each chunk goes on from where the last one ended: every sample once, in order.
    assert all(b > a for a, b in zip(reached, reached[1:])) and reached[-1] == pacer.k
    assert pacer.overruns == 0 and pacer.backlog_ticks == 0 and pacer.slips == 0
    assert pacer.ticks == 200


def test_a_slot_at_a_sample_time_rounded_down_to_the_nanosecond_counts_that_sample() -> None:
    # 1/3 s is 333333333.33 ns: the slot is a third of a nanosecond before the sample.
    pacer = Pacer(3.0, 1.0)
    tick(pacer, 0)
    tick(pacer, 333_333_333)
    assert pacer.k == 1


def test_a_late_tick_counts_the_slots_it_missed_and_catches_up() -> None:
    pacer = Pacer(100.0, 1.0)
    for n in range(3):
        tick(pacer, n * 10 * MS)
    # The slots at 30 and 40 ms pass without a tick; the next runs at 50 ms.
    assert tick(pacer, 50 * MS, late_ns=2 * MS) == [5]
    assert pacer.overruns == 2 and pacer.k == 5
    assert pacer.take_lateness_max_ns() == 2 * MS
    assert pacer.lateness_max_ns == 0


def test_catching_up_goes_in_chunks_and_stops_when_the_budget_is_used() -> None:
    pacer = Pacer(100.0, 1.0)
    chunk = round(CHUNK * 100.0)
    tick(pacer, 0)
    # 0.35 s late, with time to spare: every sample due, a chunk at a time.
    assert tick(pacer, 350 * MS) == [chunk, 2 * chunk, 3 * chunk, 35]
    assert pacer.backlog_ticks == 0
    # 0.35 s late again, and the first chunk uses up the budget.
    budget = round(TICK_BUDGET * S)
    assert tick(pacer, 700 * MS, clock=[700 * MS + budget]) == [35 + chunk]
    assert pacer.backlog_ticks == 1
    # The next tick, on time, goes on with what is still due.
    assert tick(pacer, 710 * MS)[-1] == 71 and pacer.backlog_ticks == 1


def test_a_backlog_beyond_max_backlog_is_dropped_and_real_time_goes_on_from_there() -> None:
    pacer = Pacer(100.0, 1.0)
    for n in range(10):
        tick(pacer, n * 10 * MS)
    stall = round((MAX_BACKLOG + 0.5) * S)
    slot = 90 * MS + stall
    pacer.start_tick(slot, slot)
    behind = pacer.plan()
    # Sample 10 was due at 100 ms.
    assert behind == pytest.approx(MAX_BACKLOG + 0.5 - 0.01, abs=1e-9)
    assert pacer.next_sample(slot) is None and pacer.slips == 1 and pacer.k == 9
    # The anchor moved to the slot of the slip: one period later, one sample more.
    assert tick(pacer, slot + 10 * MS) == [10]
    # A backlog of just under MAX_BACKLOG is caught up instead.
    k = pacer.k
    slot += 10 * MS + round((MAX_BACKLOG - 0.05) * S)
    assert tick(pacer, slot)[-1] == k + 95 and pacer.slips == 1


@pytest.mark.parametrize('rate, factor', [(1.0, 0.5), (10.0, 0.05), (0.5, 1.0)])
def test_less_than_a_sample_a_second_is_paced_too(rate: float, factor: float) -> None:
    # One sample due is more than MAX_BACKLOG of wall time: it is still no backlog.
    pacer = Pacer(rate, factor)
    period = pacer.period_ns
    for n in range(20):
        tick(pacer, n * period)
        assert pacer.k == n
    assert pacer.slips == 0 and pacer.overruns == 0


def test_nothing_is_due_while_paused_and_a_step_is_one_sample() -> None:
    pacer = Pacer(100.0, 1.0, paused=True)
    for n in range(5):
        assert tick(pacer, n * 10 * MS) == []
    assert pacer.k == 0 and pacer.step() == 1
    pacer.reached(1)
    assert pacer.step() == 2
    # Resumed at 100 ms: counting starts there, from sample 1.
    pacer.start_tick(100 * MS, 100 * MS)
    pacer.pause(False)
    pacer.plan()
    assert pacer.next_sample(100 * MS) is None
    assert pacer.step() is None, 'no step while running'
    assert tick(pacer, 110 * MS) == [2]
    assert tick(pacer, 150 * MS) == [6], 'samples 3 to 6, in one chunk'
    assert pacer.overruns == 3, 'the slots at 120, 130 and 140 ms'


def test_overruns_are_not_counted_while_paused_or_free_running() -> None:
    paused = Pacer(100.0, 1.0, paused=True)
    free = Pacer(100.0, 0.0)
    budget = round(TICK_BUDGET * S)
    for slot in (0, 10 * MS, 200 * MS, 210 * MS, 900 * MS):
        tick(paused, slot)
        tick(free, slot, clock=[slot + budget])
    assert paused.overruns == 0 and free.overruns == 0


def test_free_run_advances_chunk_after_chunk_until_the_budget_is_used() -> None:
    pacer = Pacer(100.0, 0.0)
    chunk = round(CHUNK * 100.0)
    budget = round(TICK_BUDGET * S)
    # Before each chunk after the first: 3 ms, 7 ms, then past the budget.
    assert tick(pacer, 0, clock=[3 * MS, 7 * MS, budget]) == [chunk, 2 * chunk, 3 * chunk]
    # At least one chunk a tick, however late it begins.
    assert tick(pacer, 50 * MS, clock=[50 * MS + budget]) == [4 * chunk]
    assert pacer.backlog_ticks == 0 and pacer.due_ns(pacer.k + 1) is None


def test_a_halt_stops_time_and_a_reset_goes_on_from_the_next_sample() -> None:
    pacer = Pacer(100.0, 1.0)
    for n in range(13):
        tick(pacer, n * 10 * MS)
    assert pacer.k == 12
    pacer.halt(0.1234)                 # failed between samples 12 and 13
    assert pacer.halted and pacer.k == 12
    assert tick(pacer, 130 * MS) == [] and tick(pacer, 500 * MS) == []
    pacer.pause(True)
    assert pacer.step() is None, 'no step after a failure'
    pacer.pause(False)
    assert pacer.overruns == 0, 'halted: no slots are missed'
    pacer.start_tick(510 * MS, 510 * MS)
    pacer.reset(0.1234)
    pacer.plan()
    assert pacer.next_sample(510 * MS) is None and not pacer.halted
    assert tick(pacer, 520 * MS) == [13], 'the next sample time after the reset, 0.13 s'


def test_a_reset_on_the_grid_goes_on_from_the_sample_after_it() -> None:
    pacer = Pacer(100.0, 1.0)
    for n in range(31):
        tick(pacer, n * 10 * MS)
    pacer.reset(pacer.k / 100.0)       # 0.3 s: k / rate is a little off 0.3 * 100
    assert pacer.k == 30


def test_a_new_real_time_factor_counts_from_the_tick_it_takes_effect_at() -> None:
    pacer = Pacer(100.0, 1.0)
    for n in range(10):
        tick(pacer, n * 10 * MS)
    # The node applies the change inside the tick at 100 ms, then resets its timer,
    # whose slots move to 1 ms after that at the new period of 2 ms.
    pacer.start_tick(100 * MS, 100 * MS)
    pacer.set_real_time_factor(5.0)
    pacer.plan()
    assert pacer.next_sample(100 * MS) is None and pacer.period_ns == 2 * MS
    for n in range(1, 51):
        tick(pacer, 101 * MS + n * 2 * MS)
    assert pacer.overruns == 0
    assert pacer.k == 9 + due_by_closed_form(100 * MS, 100.0, 5.0)


@pytest.mark.parametrize('rate, factor', [(100.0, 1.0), (1000.0, 1.0), (3.0, 0.01),
                                          (10000.0, 7.0), (60.0, 0.7)])
def test_due_ns_is_the_first_wall_time_at_which_a_sample_is_due(
        rate: float, factor: float) -> None:
    anchor = 123_456_789
    pacer = Pacer(rate, factor)
    tick(pacer, anchor)
    # Up to the last sample a tick at its due time reaches without a slip.
    last = max(1, math.floor(rate * factor * MAX_BACKLOG * 0.9))
    for k in sorted({min(k, last) for k in (1, 2, 3, last // 3, last // 2, last)} - {0}):
        due = pacer.due_ns(k)
        assert due is not None
        # A millionth of a sample early, as due_by_closed_form counts.
        assert due == pytest.approx(anchor + (k - 1e-6) / (rate * factor) * S, abs=2)
        for slot, reached in ((due - 1, False), (due, True)):
            probe = Pacer(rate, factor)
            tick(probe, anchor)
            tick(probe, slot)
            assert (probe.k >= k) is reached, (k, slot - due)


def test_due_ns_is_unknown_before_the_first_tick_and_while_paused() -> None:
    pacer = Pacer(100.0, 1.0)
    assert pacer.due_ns(1) is None
    tick(pacer, 0)
    assert pacer.due_ns(1) == 10 * MS - 10, 'a millionth of a sample early'
    pacer.pause(True)
    assert pacer.due_ns(1) is None


@pytest.mark.parametrize('rate, factor', [(0.0, 1.0), (-1.0, 1.0), (math.nan, 1.0),
                                          (100.0, -1.0), (100.0, math.inf)])
def test_a_rate_or_factor_that_cannot_pace_is_refused(rate: float, factor: float) -> None:
    with pytest.raises(ValueError):
        Pacer(rate, factor)
