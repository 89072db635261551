"""The chunks a sweep hands its workers: small while the runs are slow, so little is lost."""

from __future__ import annotations

from pendimpact_ros.sweep.execution import CHUNK_SECONDS, Chunks
from pendimpact_ros.sweep.tasks import Task


def tasks(n: int) -> list[Task]:
    return [Task('results', i, {}, 1.0, 1, {}) for i in range(n)]


class Clock:
    """A clock moved by hand [s]."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_slow_runs_go_one_at_a_time_fast_ones_in_big_chunks() -> None:
    clock = Clock()
    chunks = Chunks(tasks(400), most=13, slots=2, clock=clock)
    taken = iter(chunks)
    # Nothing measured yet: one run a chunk, whatever the runs cost.
    first = [next(taken) for _ in range(4)]
    assert [len(c) for c in first] == [1, 1, 1, 1]
    # Two slots finished two 1 s runs in 1 s: a 1-run chunk takes 1 s, more than wanted.
    clock.now = 1.0
    chunks.finished(2)
    assert len(next(taken)) == 1
    # Runs of 1 ms: as many as fit in CHUNK_SECONDS, capped at `most`.
    clock.now = 1.5
    chunks.finished(498)
    per_task = 1.5 * 2 / 500
    assert chunks.size() == min(13, int(CHUNK_SECONDS / per_task)) == 13
    rest = list(taken)
    assert sum(len(c) for c in first) + 1 + sum(len(c) for c in rest) == 400
    assert [t.index for c in [*first, *rest] for t in c][-1] == 399


def test_the_size_follows_the_throughput() -> None:
    clock = Clock()
    chunks = Chunks(tasks(10), most=1000, slots=1, clock=clock)
    iter(chunks).__next__()
    clock.now = 10.0
    chunks.finished(100)   # 0.1 s a run
    assert chunks.size() == round(CHUNK_SECONDS / 0.1)
