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
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.metrics import METRIC_NAMES
from pendimpact_ros.optimize.problem import column, REDUCES
from pendimpact_ros.sweep import backends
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


@contextlib.contextmanager
def open_executor(jobs: int = 1, dask: str | None = None, *,
                  timeout: float = 10.0) -> Iterator[Executor | None]:
    """
    Yield where :func:`evaluate_many` runs designs; None means in this process.

    The sweep's workers (:func:`pendimpact_ros.sweep.backends.open_executor`): ``jobs``
    forked local processes (load the engine first, e.g. with
    :func:`pendimpact_ros.sweep.tasks.warm_up`, so that they inherit it; 1 runs here),
    or the workers of the Dask scheduler at ``dask`` (they must import pendimpact_ros),
    waited for ``timeout`` seconds.

    Raises
    ------
    ConfigError
        If ``jobs`` < 1, distributed is not installed or the scheduler is unreachable.

    """
    if dask is None and jobs < 1:
        raise ConfigError(f'--jobs {jobs} is invalid: allowed is an integer >= 1')
    if dask is None and jobs == 1:
        yield None
        return
    with backends.open_executor(jobs=None if dask is not None else jobs, dask=dask,
                                timeout=timeout) as pool:
        yield pool


def _worker_died(tasks: Sequence[Task], reason: str) -> list[Outcome]:
    # Called in this process by the sweep's crash isolation: the design whose runs took
    # a worker down alone fails, with the reason, and the optimization goes on.
    return [Outcome(task.table, task.index, None, f'its worker process died ({reason})')
            for task in tasks]


def evaluate_many(designs: Sequence[Sequence[Task]],
                  executor: Executor | None) -> Iterator[list[Outcome]]:
    """
    Run the tasks of each design; yield each design's outcomes, in the order given.

    A failed run is an outcome with its error (the sweep's
    :func:`~pendimpact_ros.sweep.tasks.run_task` catches it); a design whose runs kill
    their worker process fails with that reason, and the others go on.
    """
    if executor is None:
        for tasks in designs:
            yield run_tasks(tasks)
        return
    # The sweep's map isolates a crashing design; results come as they finish and are
    # handed on in the order given.
    done: dict[int, list[Outcome]] = {}
    following = 0
    for position, outcomes in backends.imap_tasks(executor, run_tasks, designs, chunk=1,
                                                  on_crash=_worker_died):
        done[position] = outcomes
        while following in done:
            yield done.pop(following)
            following += 1
