"""
The driver of a sweep: run what is not in the results table yet, append as runs finish.

:func:`execute` runs a validated sweep with a backend
(:mod:`pendimpact_ros.sweep.backends`) and appends each finished run to ``results.csv``
(:class:`~pendimpact_ros.sweep.results.ResultsTable`), so that a second call with the
same output folder resumes. It imports no ROS and no plotting library.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path
import time
from typing import Callable, IO, Iterable, Iterator

from pendimpact_ros.sweep.backends import Backend, chunk_size
from pendimpact_ros.sweep.bare import bare_columns, bare_runs
from pendimpact_ros.sweep.progress import Progress
from pendimpact_ros.sweep.results import BARE_FILE, prepare_output, RESULTS_FILE, ResultsTable
from pendimpact_ros.sweep.schema import Sweep
from pendimpact_ros.sweep.tasks import OK, Run, Task, warm_up


@dataclasses.dataclass(frozen=True)
class Summary:
    """
    What :func:`execute` did.

    ``ran`` runs (and ``bare_ran`` bare-structure runs) were done now, ``resumed`` were
    in the table before, ``failed`` rows of the table (old and new) have an error
    status; ``complete`` is False if the sweep was interrupted (Ctrl-C), with what was
    done kept. ``startup_time`` [s] is spent loading
    the engine and starting the workers, ``wall_time`` [s] running (the bare-structure
    runs included).
    """

    runs: int
    ran: int
    bare_ran: int
    resumed: int
    failed: int
    wall_time: float
    startup_time: float
    complete: bool


def tasks_for(sweep: Sweep, out: Path, runs: Iterable[Run], table: str) -> Iterator[Task]:
    """Turn runs into tasks; per-run output files are named inside ``out``."""
    for run in runs:
        outputs = ({key: str(out / pattern.format(index=run.index))
                    for key, pattern in sweep.outputs.items()} if table == 'results'
                   else {})
        yield Task(table, run.index, run.params.to_flat(), sweep.duration,
                   sweep.steady_periods, outputs)


#: Wall time [s] a chunk of runs should take in a worker: what an interrupt may lose.
CHUNK_SECONDS = 0.5


class Chunks:
    """
    The tasks in chunks sized on the runs' measured speed, for a backend to take lazily.

    A chunk's results come back only when all of it is done, so a chunk in flight is
    lost to an interrupt (a 13-run chunk of 1 s runs lost a 5 s old sweep's every run).
    The first chunks hold one task each; then each holds as many as the slots did in
    :data:`CHUNK_SECONDS`, by the throughput so far (slot-seconds per finished task),
    never more than ``most`` (:func:`~pendimpact_ros.sweep.backends.chunk_size`).
    """

    def __init__(self, tasks: Iterable[Task], *, most: int, slots: int,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._tasks = iter(tasks)
        self._most = max(1, most)
        self._slots = max(1, slots)
        self._clock = clock
        self._start: float | None = None
        self._finished = 0

    def finished(self, count: int) -> None:
        """Note that ``count`` more tasks are done."""
        self._finished += count

    def size(self) -> int:
        """Return the size of the next chunk."""
        if self._start is None or self._finished == 0:
            return 1
        per_task = (self._clock() - self._start) * self._slots / self._finished
        if per_task <= 0.0:
            return self._most
        return max(1, min(self._most, int(CHUNK_SECONDS / per_task)))

    def __iter__(self) -> Iterator[list[Task]]:
        """Yield the chunks, each sized when it is taken."""
        if self._start is None:
            self._start = self._clock()
        while True:
            chunk = list(itertools.islice(self._tasks, self.size()))
            if not chunk:
                return
            yield chunk


def execute(sweep: Sweep, out: Path, backend: Backend, *, bare: bool = True,
            stream: IO[str] | None = None, bar: bool | None = None,
            mode: str = 'offline', preload: bool = False,
            on_start: Callable[[], None] | None = None) -> Summary:
    """
    Run the runs of ``sweep`` not yet in ``out/results.csv`` and append their rows.

    Parameters
    ----------
    sweep
        A validated sweep.
    out
        The output folder: ``results.csv``, ``bare.csv`` (the bare-structure runs the
        plots compare with, if ``bare``) and ``sweep.json`` (the fingerprint).
    backend
        Where the runs are done.
    bare
        Also run the bare structure for the plots.
    stream, bar
        Where the progress bar goes (default stderr) and whether to draw it (default:
        when ``stream`` is a terminal).
    mode
        'offline' or 'live', part of the fingerprint: rows of one are not rows of the
        other.
    preload
        Load the engine in this process before the backend starts its workers (for
        :class:`ForkBackend`, whose workers then inherit it).
    on_start
        Called once the backend's workers run, to do something meanwhile in this
        process (``sweep`` imports matplotlib then).

    Returns
    -------
    Summary
        Counts and time; ``complete`` is False if the sweep was interrupted.

    """
    prepare_output(out, sweep, mode=mode)
    results = ResultsTable(out / RESULTS_FILE, sweep.columns, sweep.runs)
    tables = {'results': results}
    reference = bare_runs(sweep) if bare else ()
    if reference:
        tables['bare'] = ResultsTable(out / BARE_FILE, bare_columns(sweep), reference)
    work: list[Task] = []
    for name, table in tables.items():
        work.extend(tasks_for(sweep, out, table.pending, name))
    resumed = len(results.done)
    progress = Progress(len(work), stream=stream, live=bar)
    ran = bare_ran = 0
    start = started = time.monotonic()
    complete = False
    try:
        if work:
            if preload:
                warm_up(work)
            backend.start()
            started = time.monotonic()
            progress.start = started
            if on_start is not None:
                on_start()
            chunks = Chunks(work, most=chunk_size(len(work), backend.slots),
                            slots=backend.slots)
            for outcomes in backend.run(iter(chunks)):
                chunks.finished(len(outcomes))
                for outcome in outcomes:
                    tables[outcome.table].append(outcome)
                    ran += outcome.table == 'results'
                    bare_ran += outcome.table == 'bare'
                for table in tables.values():
                    table.flush()
                progress.update(outcomes)
        complete = True
    except KeyboardInterrupt:
        # What is done is in the tables; the caller says how to resume.
        pass
    finally:
        progress.close()
        backend.close()
        for table in tables.values():
            table.close()
    failed = sum(1 for row in results.done.values() if row[-1] != OK)
    return Summary(runs=len(sweep), ran=ran, bare_ran=bare_ran, resumed=resumed,
                   failed=failed, wall_time=time.monotonic() - started,
                   startup_time=started - start, complete=complete)
