"""
Where runs execute: worker processes forked from this one, or a Dask cluster.

Both are :class:`concurrent.futures.Executor` objects (a
:class:`~concurrent.futures.ProcessPoolExecutor` here, a Dask ``distributed.Client``'s
workers there), as a :class:`~pendimpact_ros.sweep.pools.Pool` that also tells, and
survives, the death of a worker (:mod:`pendimpact_ros.sweep.pools`). The sweep and
other tools that evaluate many parameter sets (an optimizer, an analysis tool) share
them through a small API:

``open_executor(*, jobs=None, dask=None, timeout=10.0, initializer=None, initargs=())``
    A context manager yielding a :class:`~pendimpact_ros.sweep.pools.Pool`: ``jobs``
    worker processes (default: the cores this process may use, :func:`default_jobs`)
    forked from this one, so that they inherit what is loaded here (the engine's
    compiled code: call :func:`~pendimpact_ros.sweep.tasks.warm_up` or a short run
    first); or, with ``dask='tcp://HOST:8786'``, the workers of that Dask scheduler,
    whose processes must be able to import pendimpact_ros. Workers ignore SIGINT
    (Ctrl-C is the caller's) and die quietly on SIGTERM. Leaving the block normally
    waits for the workers to stop; leaving it by an exception (Ctrl-C included) stops
    them at once, work in flight lost. ``initializer(*initargs)`` runs in each local
    worker as it starts (its arguments are inherited, not pickled).
    Raises ConfigError for ``jobs < 1``, ``jobs`` or ``initializer`` with ``dask``, a
    missing Dask or an unreachable scheduler.

``map_tasks(executor, fn, tasks, *, chunk=None, progress=None, on_crash=None)``
    Return ``[fn(task) for task in tasks]``, computed on ``executor``, in task order.
    ``fn`` and the tasks must pickle (``fn`` a module-level function). Tasks go in
    chunks of ``chunk`` (default :func:`chunk_size`), a few chunks per worker in
    flight; ``progress`` (a :class:`~pendimpact_ros.sweep.progress.Progress`) advances
    as chunks finish. An exception raised by ``fn`` propagates (catch inside ``fn`` to
    make a failed task a result). A task whose worker process dies (a crash in
    compiled code, the OOM killer) does not end the map: the pool is rebuilt and the
    tasks that were in flight and did not finish are run again, one at a time, so that
    exactly the task that kills a worker on its own is found; its result is
    ``on_crash(task, reason)``, called here (``reason`` e.g. 'signal 11'), or, without
    ``on_crash``, :class:`WorkerDied` is raised. Results do not depend on ``jobs`` or
    on the order tasks finish in.

``imap_tasks(executor, fn, tasks, *, chunk=None, on_crash=None)``
    The same as an iterator of ``(position, result)`` pairs in the order they finish,
    to keep results as they come (a resumable table).

For example::

    from pendimpact_ros.sweep import backends

    with backends.open_executor(jobs=args.jobs, dask=args.dask) as pool:
        metrics = backends.map_tasks(pool, evaluate, designs, on_crash=failed_design)

The sweep's own :class:`Backend` classes (:class:`SerialBackend` in this process,
:class:`ForkBackend`, :class:`DaskBackend`) run chunks of
:class:`~pendimpact_ros.sweep.tasks.Task` through the same machinery; a run that kills
its worker becomes a failed row.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import functools
import math
import os
from typing import Any, Callable, Iterable, Iterator, Protocol, Sequence, TypeVar

from pendimpact_ros.core.errors import ConfigError, PendimpactError
from pendimpact_ros.sweep.pools import DaskPool, Pool, ProcessPool
from pendimpact_ros.sweep.progress import Progress
from pendimpact_ros.sweep.tasks import Outcome, run_task, run_tasks, Task

T = TypeVar('T')
R = TypeVar('R')


class WorkerDied(PendimpactError):
    """
    A task killed the worker process running it, and :func:`map_tasks` had no on_crash.

    ``position`` is the task's place among the tasks, ``reason`` how the worker died
    ('signal 11').
    """

    def __init__(self, position: int, reason: str) -> None:
        super().__init__(f'task {position} killed the worker process running it '
                         f'({reason})')
        self.position = position
        self.reason = reason


@contextlib.contextmanager
def open_executor(*, jobs: int | None = None, dask: str | None = None,
                  timeout: float = 10.0, initializer: Callable[..., object] | None = None,
                  initargs: tuple[Any, ...] = ()) -> Iterator[Pool]:
    """
    Yield a pool of workers: ``jobs`` local processes, or the Dask cluster at ``dask``.

    See the module's docstring. Leaving the block normally waits for the workers;
    leaving it by an exception (KeyboardInterrupt included) stops them at once.
    """
    pool: Pool
    if dask is not None:
        if jobs is not None or initializer is not None:
            raise ConfigError('a Dask cluster has its own workers: give jobs and an '
                              'initializer for local processes only')
        pool = DaskPool(dask, timeout=timeout)
    else:
        pool = ProcessPool(default_jobs() if jobs is None else jobs,
                           initializer=initializer, initargs=initargs)
    try:
        pool.start()
        yield pool
    except BaseException:
        pool.terminate()
        raise
    pool.shutdown(wait=True)


# -- mapping over a pool, isolating crashes ------------------------------------------


def run_chunks(executor: cf.Executor, fn: Callable[[list[T]], list[R]],
               chunks: Iterable[list[T]], *, window: int,
               on_crash: Callable[[T, str], R]) -> Iterator[tuple[list[T], list[R]]]:
    """
    Run ``fn(chunk)`` for every chunk; yield each chunk with its results as it finishes.

    ``window`` chunks are in flight at a time. When a future fails because its worker
    died (:meth:`Pool.died`), nothing more is submitted until what is in flight has
    ended; the pool is then recovered and every task of the failed chunks run again
    alone, one after the other, so that a task that kills its worker by itself is known
    for sure: its result is ``on_crash(task, reason)``. Any other exception from a
    future propagates.
    """
    pool = executor if isinstance(executor, Pool) else None
    pending = iter(chunks)
    running: dict[cf.Future[list[R]], list[T]] = {}
    suspects: list[T] = []
    crash: BaseException | None = None
    exhausted = False
    while True:
        while crash is None and not exhausted and len(running) < window:
            chunk = next(pending, None)
            if chunk is None:
                exhausted = True
                break
            try:
                running[executor.submit(fn, chunk)] = chunk
            except Exception as refused:  # noqa: B902 - a pool broken since the last wait
                if pool is None or not pool.died(refused):
                    raise
                crash = refused
                suspects.extend(chunk)
        if not running:
            if crash is None:
                return
            assert pool is not None
            pool.recover(crash)
            crash = None
            yield from _one_at_a_time(pool, fn, suspects, on_crash)
            suspects = []
            continue
        done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
        for future in done:
            chunk = running.pop(future)
            error = future.exception()
            if error is None:
                yield chunk, future.result()
            elif pool is not None and pool.died(error):
                crash = error
                suspects.extend(chunk)
            else:
                raise error


def _one_at_a_time(pool: Pool, fn: Callable[[list[T]], list[R]], tasks: Sequence[T],
                   on_crash: Callable[[T, str], R]) -> Iterator[tuple[list[T], list[R]]]:
    for task in tasks:
        future = pool.submit(fn, [task])
        error = future.exception()
        if error is None:
            yield [task], future.result()
        elif pool.died(error):
            yield [task], [on_crash(task, pool.recover(error))]
        else:
            raise error


def _call_each(fn: Callable[[T], R], items: list[tuple[int, T]]) -> list[tuple[int, R]]:
    return [(position, fn(task)) for position, task in items]


def imap_tasks(executor: cf.Executor, fn: Callable[[T], R], tasks: Iterable[T], *,
               chunk: int | None = None,
               on_crash: Callable[[T, str], R] | None = None) -> Iterator[tuple[int, R]]:
    """
    Yield ``(position, fn(task))`` for every task, in the order they finish.

    See :func:`map_tasks` (and the module's docstring) for the arguments.
    """
    items = list(enumerate(tasks))
    slots = getattr(executor, 'slots', default_jobs())
    size = chunk if chunk is not None else chunk_size(len(items), slots)
    if size < 1:
        raise ValueError(f'chunk {size}: allowed is an integer >= 1')

    def crashed(item: tuple[int, T], reason: str) -> tuple[int, R]:
        position, task = item
        if on_crash is None:
            raise WorkerDied(position, reason)
        return position, on_crash(task, reason)

    chunks = (items[i:i + size] for i in range(0, len(items), size))
    for _, results in run_chunks(executor, functools.partial(_call_each, fn), chunks,
                                 window=2 * slots, on_crash=crashed):
        yield from results


def map_tasks(executor: cf.Executor, fn: Callable[[T], R], tasks: Iterable[T], *,
              chunk: int | None = None, progress: Progress | None = None,
              on_crash: Callable[[T, str], R] | None = None) -> list[R]:
    """
    Return ``[fn(task) for task in tasks]``, computed on ``executor``, in task order.

    ``executor`` is a :class:`Pool` from :func:`open_executor` (another Executor works
    too, without the crash isolation); ``fn`` (a module-level function) and the tasks
    must pickle. See the module's docstring for ``chunk``, ``progress`` and
    ``on_crash``.
    """
    items = list(tasks)
    results: list[Any] = [None] * len(items)
    crashed: list[T] = []

    def crash(task: T, reason: str) -> R:
        assert on_crash is not None
        crashed.append(task)
        return on_crash(task, reason)

    for position, result in imap_tasks(executor, fn, items, chunk=chunk,
                                       on_crash=crash if on_crash is not None else None):
        results[position] = result
        if progress is not None:
            progress.advance(1, failed=len(crashed))
            crashed.clear()
    return results


# -- the sweep's backends -------------------------------------------------------------


class Backend(Protocol):
    """Runs chunks of tasks and yields their outcomes as they finish."""

    #: Tasks that can run at once, to size the chunks.
    slots: int

    def start(self) -> None:
        """Start the workers, if the backend has its own (idempotent)."""
        ...

    def run(self, chunks: Iterator[list[Task]]) -> Iterator[list[Outcome]]:
        """Run every chunk; yield each one's outcomes when it is done."""
        ...

    def close(self) -> None:
        """Stop the workers (idempotent)."""
        ...


class SerialBackend:
    """Runs every task in this process, one at a time (a crash ends the sweep)."""

    slots = 1

    def start(self) -> None:
        """Nothing to start."""

    def run(self, chunks: Iterator[list[Task]]) -> Iterator[list[Outcome]]:
        """Run the chunks here, in order."""
        for chunk in chunks:
            for task in chunk:
                yield [run_task(task)]

    def close(self) -> None:
        """Nothing to stop."""


def _died_outcome(task: Task, reason: str) -> Outcome:
    return Outcome(task.table, task.index, None,
                   f'the worker process died during this run ({reason})')


class _PoolBackend:
    """Runs chunks of tasks on a :class:`Pool`; a run that kills its worker is a row."""

    slots = 1
    where = 'the worker processes'

    def __init__(self) -> None:
        self._pool: Pool | None = None
        self._busy = False

    def _open(self) -> Pool:
        raise NotImplementedError

    def start(self) -> None:
        """Start the workers (idempotent)."""
        if self._pool is None:
            self._pool = self._open()
        self._pool.start()

    def run(self, chunks: Iterator[list[Task]]) -> Iterator[list[Outcome]]:
        """Keep every worker busy (two chunks per slot in flight) until the chunks run out."""
        self.start()
        assert self._pool is not None
        self._busy = True
        try:
            for _, outcomes in run_chunks(self._pool, run_tasks, chunks,
                                          window=2 * self.slots, on_crash=_died_outcome):
                yield outcomes
        except PendimpactError:
            raise
        except Exception as exc:  # noqa: B902 - run_tasks catches the runs' own errors
            raise PendimpactError(f'{self.where} failed a chunk of runs: '
                                  f'{type(exc).__name__}: {exc}') from None
        self._busy = False

    def close(self) -> None:
        """Stop the workers: let idle ones finish, stop busy ones (interrupted) at once."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        if self._busy:
            pool.terminate()
        else:
            pool.shutdown(wait=True)
        self._busy = False


class ForkBackend(_PoolBackend):
    """
    Runs chunks in ``jobs`` worker processes forked from this one (:class:`ProcessPool`).

    The workers inherit the imported, compiled engine (see
    :func:`~pendimpact_ros.sweep.tasks.warm_up`); each chunk is one message there and
    one back. A worker that dies (a crash inside a run) is replaced; the runs in flight
    are run again, the suspects alone, and a run that kills a worker on its own becomes
    a failed outcome.
    """

    def __init__(self, jobs: int) -> None:
        super().__init__()
        if jobs < 1:
            raise ConfigError(f'--jobs {jobs} is invalid: allowed is an integer >= 1')
        self.slots = jobs

    def _open(self) -> Pool:
        return ProcessPool(self.slots)


class DaskBackend(_PoolBackend):
    """
    Runs chunks on a Dask distributed cluster (:class:`DaskPool`), connected at once.

    A run that kills the workers it is given becomes a failed outcome.
    """

    where = 'the Dask cluster'

    def __init__(self, scheduler: str, *, timeout: float = 10.0) -> None:
        super().__init__()
        self._dask = DaskPool(scheduler, timeout=timeout)
        self.slots = self._dask.slots

    def _open(self) -> Pool:
        return self._dask


def default_jobs() -> int:
    """Return the number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def chunk_size(tasks: int, slots: int) -> int:
    """
    Return how many tasks go into one message to a worker.

    About 16 chunks per worker: few enough messages that their cost (a fraction of a
    millisecond) is lost in the runs, small enough that the last chunks finish close
    together and that an interrupted sweep loses little work.
    """
    return max(1, min(32, math.ceil(tasks / (16 * max(1, slots)))))
