"""
Where the runs of a sweep execute: in this process, in forked worker processes, on Dask.

A backend takes chunks of :class:`~pendimpact_ros.sweep.tasks.Task` and yields their
outcomes as they finish (:class:`Backend`); :func:`chunk_size` sizes the chunks.
"""

from __future__ import annotations

import collections
import importlib
import itertools
import math
import multiprocessing
from multiprocessing import connection as mp_connection
import os
import signal
from typing import Any, Iterator, Protocol, Sequence

from pendimpact_ros.core.errors import ConfigError, PendimpactError
from pendimpact_ros.sweep.tasks import Outcome, run_task, run_tasks, Task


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
    """Runs every task in this process, one at a time."""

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


def _worker_main(conn: mp_connection.Connection,
                 inherited: Sequence[mp_connection.Connection]) -> None:
    # The parent handles Ctrl-C (the terminal sends it to the whole process group) and
    # stops the workers itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Close the parent's ends of the other workers' pipes, inherited by fork: while a
    # copy stays open here, a worker would not see EOF when the parent dies.
    for other in inherited:
        other.close()
    while True:
        try:
            chunk = conn.recv()
        except (EOFError, OSError):
            return
        if chunk is None:
            return
        try:
            conn.send(run_tasks(chunk))
        except (BrokenPipeError, OSError):
            return


class _Worker:
    def __init__(self, context: Any, others: Sequence[_Worker]) -> None:
        parent, child = context.Pipe()
        self.conn: mp_connection.Connection = parent
        inherited = [parent] + [w.conn for w in others]
        self.process = context.Process(target=_worker_main, args=(child, inherited),
                                       daemon=True)
        self.process.start()
        child.close()
        self.chunk: list[Task] | None = None

    def stop(self) -> None:
        if self.process.is_alive():
            self.process.terminate()
        self.process.join(timeout=5.0)
        self.conn.close()


class ForkBackend:
    """
    Runs chunks in ``jobs`` worker processes forked from this one, started once.

    The workers inherit the imported, compiled engine (see :func:`warm_up`); each chunk
    is one message there and one back. A worker that dies (a crash inside a run) is
    replaced; its chunk is retried one task at a time, and a task that kills a worker
    on its own becomes a failed outcome.
    """

    def __init__(self, jobs: int) -> None:
        if jobs < 1:
            raise ConfigError(f'--jobs {jobs} is invalid: allowed is an integer >= 1')
        self.slots = jobs
        self._context = multiprocessing.get_context('fork')
        self._workers: list[_Worker] = []

    def start(self) -> None:
        """Fork the workers that are not running yet."""
        while len(self._workers) < self.slots:
            self._workers.append(_Worker(self._context, self._workers))

    def run(self, chunks: Iterator[list[Task]]) -> Iterator[list[Outcome]]:
        """Keep every worker busy with one chunk until the chunks run out."""
        self.start()
        retry: collections.deque[list[Task]] = collections.deque()
        exhausted = False
        while True:
            for worker in self._workers:
                if worker.chunk is not None:
                    continue
                chunk = retry.popleft() if retry else None
                if chunk is None and not exhausted:
                    chunk = next(chunks, None)
                    exhausted = chunk is None
                if chunk is None:
                    break
                worker.chunk = chunk
                worker.conn.send(chunk)
            busy = {w.conn: w for w in self._workers if w.chunk is not None}
            if not busy:
                return
            for conn in mp_connection.wait(list(busy)):
                worker = busy[conn]  # type: ignore[index]
                try:
                    outcomes: list[Outcome] = worker.conn.recv()
                except (EOFError, OSError):
                    outcomes = self._replace(worker, retry)
                else:
                    worker.chunk = None
                if outcomes:
                    yield outcomes

    def _replace(self, worker: _Worker, retry: collections.deque[list[Task]]) -> list[
            Outcome]:
        chunk = worker.chunk or []
        worker.process.join(timeout=5.0)
        code = worker.process.exitcode
        worker.stop()
        position = self._workers.index(worker)
        others = [w for w in self._workers if w is not worker]
        self._workers[position] = _Worker(self._context, others)
        if len(chunk) > 1:
            retry.extend([task] for task in chunk)
            return []
        how = f'signal {-code}' if code is not None and code < 0 else f'exit code {code}'
        return [Outcome(task.table, task.index, None,
                        f'the worker process died during this run ({how})')
                for task in chunk]

    def close(self) -> None:
        """Stop the workers: ask politely when idle, terminate them otherwise."""
        workers, self._workers = self._workers, []
        for worker in workers:
            if worker.chunk is None and worker.process.is_alive():
                try:
                    worker.conn.send(None)
                except OSError:
                    pass
                worker.process.join(timeout=1.0)
            worker.stop()


class DaskBackend:
    """
    Runs chunks on a Dask distributed cluster.

    Parameters
    ----------
    scheduler
        Address of the scheduler, e.g. ``tcp://127.0.0.1:8786``; the workers must be
        able to import pendimpact_ros. Runs are pure Python and numba code that holds
        the GIL: give the workers one thread each and as many processes as cores.
    timeout
        Seconds to wait for the scheduler [s].

    """

    def __init__(self, scheduler: str, *, timeout: float = 10.0) -> None:
        try:
            distributed = importlib.import_module('distributed')
        except ImportError:
            raise ConfigError('--executor dask needs the dask extra: pip install '
                              '"pendimpact_ros[dask]" (dask[distributed])') from None
        self._distributed = distributed
        try:
            self._client = distributed.Client(scheduler, timeout=timeout,
                                              set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f'--scheduler {scheduler}: cannot reach a Dask scheduler '
                              f'there ({" ".join(str(exc).split())})') from None
        threads = sum(self._client.nthreads().values())
        self.slots = max(1, int(threads))

    def start(self) -> None:
        """Do nothing: the cluster's workers are already running."""

    def run(self, chunks: Iterator[list[Task]]) -> Iterator[list[Outcome]]:
        """Keep a few chunks per worker thread queued on the cluster."""
        pending = self._distributed.as_completed(loop=self._client.loop)
        in_flight = 0
        for first in itertools.islice(chunks, 2 * self.slots):
            pending.add(self._client.submit(run_tasks, first, pure=False))
            in_flight += 1
        while in_flight:
            future = next(pending)
            in_flight -= 1
            try:
                outcomes: list[Outcome] = future.result()
            except Exception as exc:  # noqa: B902 - any worker-side failure ends here
                raise PendimpactError(f'the Dask cluster failed a chunk of runs: '
                                      f'{type(exc).__name__}: {exc}') from None
            chunk: list[Task] | None = next(chunks, None)
            if chunk is not None:
                pending.add(self._client.submit(run_tasks, chunk, pure=False))
                in_flight += 1
            yield outcomes

    def close(self) -> None:
        """Disconnect from the scheduler; the cluster keeps running."""
        client, self._client = self._client, None
        if client is not None:
            client.close()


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
