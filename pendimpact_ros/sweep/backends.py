"""
Where runs execute: worker processes forked from this one, or a Dask cluster.

Both are :class:`concurrent.futures.Executor` objects (a
:class:`~concurrent.futures.ProcessPoolExecutor` here, the executor of a Dask
``distributed.Client`` there), wrapped as a :class:`Pool` that also knows how to tell,
and survive, the death of a worker. The sweep and other tools that evaluate many
parameter sets (an optimizer, an analysis tool) share them through a small API:

``open_executor(*, jobs=None, dask=None, timeout=10.0, initializer=None, initargs=())``
    A context manager yielding a :class:`Pool`: ``jobs`` worker processes (default: the
    cores this process may use, :func:`default_jobs`) forked from this one, so that
    they inherit what is loaded here (the engine's compiled code: call
    :func:`~pendimpact_ros.sweep.tasks.warm_up` or a short run first); or, with
    ``dask='tcp://HOST:8786'``, the workers of that Dask scheduler, whose processes must
    be able to import pendimpact_ros. Workers ignore SIGINT (Ctrl-C is the caller's)
    and die quietly on SIGTERM. Leaving the block normally waits for the workers to
    stop; leaving it by an exception (Ctrl-C included) stops them at once, work in
    flight lost. ``initializer(*initargs)`` runs in each local worker as it starts.
    Raises ConfigError for ``jobs < 1``, a missing Dask or an unreachable scheduler.

``map_tasks(executor, fn, tasks, *, chunk=None, progress=None, on_crash=None)``
    Return ``[fn(task) for task in tasks]``, computed on ``executor``, in task order.
    ``fn`` and the tasks must pickle (``fn`` a module-level function). Tasks go in
    chunks of ``chunk`` (default :func:`chunk_size`), a few chunks per worker in
    flight; ``progress`` (a :class:`~pendimpact_ros.sweep.progress.Progress`) advances
    as chunks finish. An exception raised by ``fn`` propagates (catch inside ``fn`` to
    make a failed task a result). A task whose worker process dies (a crash in
    compiled code, the OOM killer) does not end the map: the pool is rebuilt, what was
    in flight is run again, the suspects one at a time, so that exactly the task that
    kills a worker on its own is found; its result is ``on_crash(task, reason)``
    (``reason`` e.g. 'signal 9'), or, without ``on_crash``, :class:`WorkerDied` is
    raised. Results do not depend on ``jobs`` or on the order tasks finish in.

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
from concurrent.futures.process import BrokenProcessPool
import contextlib
import functools
import importlib
import math
from multiprocessing.context import ForkContext, ForkProcess
import os
import signal
import threading
import time
from typing import Any, Callable, Iterable, Iterator, ParamSpec, Protocol, Sequence, TypeVar

from pendimpact_ros.core.errors import ConfigError, PendimpactError
from pendimpact_ros.sweep.progress import Progress
from pendimpact_ros.sweep.tasks import Outcome, run_task, run_tasks, Task

T = TypeVar('T')
R = TypeVar('R')
P = ParamSpec('P')

#: How often a worker checks that its parent is still there [s].
_ORPHAN_CHECK = 1.0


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


# -- pools ----------------------------------------------------------------------------


class Pool(cf.Executor):
    """
    An executor whose workers may die: what :func:`map_tasks` needs beyond submit().

    ``slots`` is the number of tasks that run at once.
    """

    slots: int = 1

    def start(self) -> None:
        """Start the workers now rather than at the first submit (idempotent)."""

    def died(self, error: BaseException) -> bool:
        """Return True if ``error``, from a future, means that its worker died."""
        return False

    def recover(self, error: BaseException) -> str:
        """Make the pool usable after ``error`` (:meth:`died`); say how the worker died."""
        return str(error)

    def terminate(self) -> None:
        """Stop the workers at once, dropping the work in flight."""
        self.shutdown(wait=False, cancel_futures=True)


class _WorkerContext(ForkContext):
    """The fork context, keeping the processes it makes: to read how a worker died."""

    def __init__(self) -> None:
        self.processes: list[ForkProcess] = []

    # The name and signature the executor calls (a class in the base context).
    def Process(self, *args: Any, **kwargs: Any) -> ForkProcess:  # type: ignore[override]
        process = ForkProcess(*args, **kwargs)
        self.processes.append(process)
        return process


#: Signals blocked while workers are forked: a worker must not take them with the
#: parent's handlers before it has its own.
_FORK_BLOCKED = {signal.SIGINT, signal.SIGTERM}


def _start_worker(parent: int, initializer: Callable[..., object] | None,
                  initargs: tuple[Any, ...]) -> None:
    # Ctrl-C goes to the whole process group: the parent handles it and stops the
    # workers. SIGTERM (from the pool, stopping a worker) ends a worker without the
    # handler it may have inherited from the parent, so without a traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _FORK_BLOCKED)
    # A worker inherits the parent's end of the task queue, so it would wait for tasks
    # forever if the parent were killed: it leaves when its parent has gone.
    threading.Thread(target=_leave_with, args=(parent,), daemon=True).start()
    if initializer is not None:
        initializer(*initargs)


def _leave_with(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(_ORPHAN_CHECK)
    os._exit(1)


class ProcessPool(Pool):
    """
    Worker processes forked from this one: a ProcessPoolExecutor, renewed if one dies.

    A worker that dies breaks the executor (every future in flight fails with
    BrokenProcessPool); :meth:`recover` puts a new one in its place. The workers
    inherit this process's modules and data (initializer arguments are not pickled),
    so load what they need before they start (:meth:`start`, or the first submit).
    """

    def __init__(self, jobs: int, *, initializer: Callable[..., object] | None = None,
                 initargs: tuple[Any, ...] = ()) -> None:
        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
            raise ConfigError(f'--jobs {jobs} is invalid: allowed is an integer >= 1')
        self.slots = jobs
        self._initializer = initializer
        self._initargs = initargs
        self._context = _WorkerContext()
        self._executor = self._new_executor()
        self._started = False

    def _new_executor(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(
            self.slots, mp_context=self._context, initializer=_start_worker,
            initargs=(os.getpid(), self._initializer, self._initargs))

    def submit(self, fn: Callable[P, R], /, *args: P.args,
               **kwargs: P.kwargs) -> cf.Future[R]:
        """Schedule ``fn(*args, **kwargs)`` in a worker (starting the workers first)."""
        self.start()
        return self._executor.submit(fn, *args, **kwargs)

    def start(self) -> None:
        """Fork the workers now (all of them: a fork pool starts them together)."""
        if self._started:
            return
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, _FORK_BLOCKED)
        try:
            self._executor.submit(os.getpid).result()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        self._started = True

    def died(self, error: BaseException) -> bool:
        """Return True for BrokenProcessPool: a worker died."""
        return isinstance(error, BrokenProcessPool)

    def recover(self, error: BaseException) -> str:
        """Replace the broken executor; return how its first dead worker ended."""
        # The broken executor has stopped its other workers (SIGTERM) on its way out.
        self._executor.shutdown(wait=True)
        codes = [process.exitcode for process in self._context.processes]
        self._context.processes.clear()
        self._executor = self._new_executor()
        self._started = False
        self.start()
        killed = [c for c in codes if c not in (None, 0, -signal.SIGTERM)]
        code = killed[0] if killed else -signal.SIGTERM
        return f'signal {-code}' if code < 0 else f'exit code {code}'

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Let the workers finish what they run and stop; with ``wait``, join them."""
        self._executor.shutdown(wait=wait, cancel_futures=cancel_futures)

    def terminate(self) -> None:
        """Stop the workers at once (SIGTERM), dropping what they run, and join them."""
        for process in self._context.processes:
            if process.is_alive():
                process.terminate()
        self._executor.shutdown(wait=True, cancel_futures=True)


class DaskPool(Pool):
    """
    The workers of a Dask distributed cluster, as an executor.

    Parameters
    ----------
    address
        Address of the scheduler, e.g. ``tcp://127.0.0.1:8786``; the workers must be
        able to import pendimpact_ros. Runs are pure Python and numba code that holds
        the GIL: give the workers one thread each and as many processes as cores.
    timeout
        Seconds to wait for the scheduler [s].

    Notes
    -----
    A task that kills the workers running it is retried by the scheduler on others
    (``distributed.scheduler.allowed-failures``, 3 by default), then fails with
    KilledWorker: that is the death :meth:`died` reports. The futures are fed here
    rather than by ``Client.get_executor()``: its executor leaves a future pending for
    ever when the result of a finished task is lost with its worker and the task then
    fails where it is run again (distributed 2026.11), which a crashing run makes likely.

    """

    def __init__(self, address: str, *, timeout: float = 10.0) -> None:
        try:
            distributed = importlib.import_module('distributed')
        except ImportError:
            raise ConfigError('--executor dask needs the dask extra: pip install '
                              '"pendimpact_ros[dask]" (dask[distributed])') from None
        try:
            self._client = distributed.Client(address, timeout=timeout,
                                              set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f'--scheduler {address}: cannot reach a Dask scheduler '
                              f'there ({" ".join(str(exc).split())})') from None
        self._killed: type[BaseException] = distributed.KilledWorker
        self._running: set[Any] = set()
        self._lock = threading.Lock()
        self.slots = max(1, int(sum(self._client.nthreads().values())))

    def submit(self, fn: Callable[P, R], /, *args: P.args,
               **kwargs: P.kwargs) -> cf.Future[R]:
        """Schedule ``fn(*args, **kwargs)`` on the cluster."""
        future: cf.Future[R] = cf.Future()
        future.set_running_or_notify_cancel()
        # Not pure: two tasks with the same arguments are still two runs.
        task = self._client.submit(fn, *args, pure=False, **kwargs)
        with self._lock:
            self._running.add(task)
        task.add_done_callback(functools.partial(self._done, future))
        return future

    def _done(self, future: cf.Future[Any], task: Any) -> None:
        # In the client's callback thread. result() fetches the value, computing the
        # task again if its worker died meanwhile, and raises what ended the task.
        try:
            future.set_result(task.result())
        except BaseException as exc:  # noqa: B902 - any end of the task is the future's
            future.set_exception(exc)
        with self._lock:
            self._running.discard(task)

    def died(self, error: BaseException) -> bool:
        """Return True for KilledWorker."""
        return isinstance(error, self._killed)

    def recover(self, error: BaseException) -> str:
        """Nothing to rebuild (the cluster replaces its workers); say what happened."""
        tries = getattr(error, 'allowed_failures', None)
        if not isinstance(tries, int):
            return 'the Dask workers running it died'
        return f'{tries + 1} Dask worker{"s" if tries else ""} died running it'

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Wait for (or cancel) what was submitted; disconnect, the cluster keeps running."""
        with self._lock:
            running = list(self._running)
        if running and cancel_futures:
            self._client.cancel(running)
        elif running and wait:
            distributed = importlib.import_module('distributed')
            distributed.wait(running)
        self._client.close()

    def terminate(self) -> None:
        """Cancel what was submitted and disconnect."""
        self.shutdown(wait=False, cancel_futures=True)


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

    Parameters
    ----------
    executor
        A :class:`Pool` from :func:`open_executor` (any other Executor works too, without
        the crash isolation).
    fn
        A picklable callable (a module-level function) of one task.
    tasks
        Picklable tasks.
    chunk
        Tasks per message to a worker (default: :func:`chunk_size`).
    progress
        Advanced by the tasks of each chunk as it finishes.
    on_crash
        ``on_crash(task, reason)`` is the result of a task that killed its worker;
        without it, such a task raises :class:`WorkerDied`.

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
