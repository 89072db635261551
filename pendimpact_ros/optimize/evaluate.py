"""
Judging designs: every run of a design on the sweep's workers, its metrics reduced.

:func:`evaluate_many` is the one place where runs go to other processes: local worker
processes (concurrent.futures) or a Dask cluster, made by :func:`open_executor`. A
design's runs are one unit of work (a chunk of the sweep's tasks, run by the sweep's
:func:`~pendimpact_ros.sweep.tasks.run_tasks`), and the units come back in the order
they were given, so what a design gets never depends on how many workers there are.
"""

from __future__ import annotations

from concurrent import futures
import contextlib
import dataclasses
import importlib
import multiprocessing
import signal
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
from pendimpact_ros.core.errors import ConfigError, PendimpactError
from pendimpact_ros.core.metrics import METRIC_NAMES
from pendimpact_ros.optimize.problem import column, REDUCES
from pendimpact_ros.sweep.tasks import format_value, OK, Outcome, run_tasks, Task

#: Where designs run: local worker processes or a Dask cluster's executor.
Executor = futures.Executor


@dataclasses.dataclass(frozen=True)
class DesignResult:
    """
    What the runs of one design gave.

    ``values`` maps every column of :data:`~pendimpact_ros.optimize.problem.METRIC_COLUMNS`
    (each metric reduced max, mean and min over the runs) to its value; it is empty when
    a run failed, and ``status`` then says which and why ('ok' otherwise).
    """

    values: Mapping[str, float]
    status: str = OK

    @property
    def ok(self) -> bool:
        """Say whether every run of the design succeeded."""
        return self.status == OK


def reduce_outcomes(outcomes: Sequence[Outcome],
                    labels: Sequence[Mapping[str, Any]] = ()) -> DesignResult:
    """Reduce the outcomes of a design's runs; the first failed run fails the design."""
    for outcome in outcomes:
        if outcome.status != OK or outcome.metrics is None:
            label = labels[outcome.index] if outcome.index < len(labels) else {}
            where = ', '.join(f'{name} = {format_value(value)}'
                              for name, value in label.items())
            return DesignResult({}, f'run {outcome.index}' + (f' ({where})' if where else '')
                                + f': {outcome.status}')
    table = np.array([outcome.metrics for outcome in outcomes], dtype=float)
    values = {}
    for j, metric in enumerate(METRIC_NAMES):
        for reduce in REDUCES:
            values[column(metric, reduce)] = reduce_values(table[:, j], reduce)
    return DesignResult(values)


def reduce_values(values: Any, how: str) -> float:
    """Return max, mean or min (``how``) of ``values``; nan if one is nan."""
    array = np.asarray(values, dtype=float)
    if how == 'max':
        return float(np.max(array))
    if how == 'min':
        return float(np.min(array))
    return float(np.mean(array))


def _ignore_interrupt() -> None:
    # The parent handles Ctrl-C (the terminal sends it to the whole process group) and
    # shuts the workers down itself; a worker keeps its design to the end.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def open_executor(jobs: int = 1, dask: str | None = None, *,
                  timeout: float = 10.0) -> Iterator[Executor | None]:
    """
    Yield where :func:`evaluate_many` runs designs; None means in this process.

    Parameters
    ----------
    jobs
        Local worker processes (forked, so that they inherit the compiled engine: load
        it first, e.g. with :func:`pendimpact_ros.sweep.tasks.warm_up`); 1 runs here.
    dask
        Address of a Dask scheduler instead, e.g. ``tcp://127.0.0.1:8786``; its workers
        must import pendimpact_ros.
    timeout
        Seconds to wait for the scheduler.

    Raises
    ------
    ConfigError
        If ``jobs`` < 1, distributed is not installed or the scheduler is unreachable.

    """
    if dask is not None:
        try:
            distributed = importlib.import_module('distributed')
        except ImportError:
            raise ConfigError('--dask needs the dask extra: pip install '
                              '"pendimpact_ros[dask]" (dask[distributed])') from None
        try:
            client = distributed.Client(dask, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f'--dask {dask}: cannot reach a Dask scheduler there '
                              f'({" ".join(str(exc).split())})') from None
        try:
            # pure=False: a design's runs are not worth hashing to find a repeat.
            yield client.get_executor(pure=False)
        finally:
            client.close()
        return
    if jobs < 1:
        raise ConfigError(f'--jobs {jobs} is invalid: allowed is an integer >= 1')
    if jobs == 1:
        yield None
        return
    pool = futures.ProcessPoolExecutor(max_workers=jobs,
                                       mp_context=multiprocessing.get_context('fork'),
                                       initializer=_ignore_interrupt)
    try:
        yield pool
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def evaluate_many(designs: Sequence[Sequence[Task]],
                  executor: Executor | None) -> Iterator[list[Outcome]]:
    """
    Run the tasks of each design; yield each design's outcomes, in the order given.

    A failed run is an outcome with its error (the sweep's
    :func:`~pendimpact_ros.sweep.tasks.run_task` catches it); a worker process that
    dies ends the optimization with a PendimpactError (what is done is kept).
    """
    if executor is None:
        for tasks in designs:
            yield run_tasks(tasks)
        return
    try:
        yield from executor.map(run_tasks, designs)
    except futures.process.BrokenProcessPool as exc:
        raise PendimpactError(f'a worker process died ({exc}); the designs done so far '
                              'are kept: run the same command again to resume') from None
