"""
The pools of workers runs execute on: processes forked from this one, or a Dask cluster.

Each is a :class:`concurrent.futures.Executor` (:class:`ProcessPool` wraps a
:class:`~concurrent.futures.ProcessPoolExecutor`, :class:`DaskPool` a Dask
``distributed.Client``) that also tells, and survives, the death of a worker
(:meth:`Pool.died`, :meth:`Pool.recover`): what
:func:`pendimpact_ros.sweep.backends.map_tasks` needs to isolate a crashing task. Open
one with :func:`pendimpact_ros.sweep.backends.open_executor`.

Local workers ignore SIGINT (a terminal sends it to the whole process group: the parent
handles it and stops them), die quietly on SIGTERM, and leave when their parent has
been killed.
"""

from __future__ import annotations

import concurrent.futures as cf
from concurrent.futures.process import BrokenProcessPool
import functools
import importlib
from multiprocessing.context import ForkContext, ForkProcess
import os
import signal
import threading
import time
from typing import Any, Callable, ParamSpec, TypeVar

from pendimpact_ros.core.errors import ConfigError

R = TypeVar('R')
P = ParamSpec('P')

#: How often a worker checks that its parent is still there [s].
_ORPHAN_CHECK = 1.0


class Pool(cf.Executor):
    """
    An executor whose workers may die: what ``map_tasks`` needs beyond submit().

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
