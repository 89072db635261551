"""
The one place where the analysis runs work in parallel.

A map over independent tasks in local worker processes. The sweep's execution backends
(local processes or a Dask cluster) will take its place; until then every parallel run
of the analysis goes through :func:`parallel_map`, so that the swap is one function.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
import multiprocessing
import os
from typing import Callable, Sequence, TypeVar

T = TypeVar('T')
R = TypeVar('R')


def default_jobs() -> int:
    """Return the number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:   # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def parallel_map(function: Callable[[T], R], items: Sequence[T], jobs: int) -> list[R]:
    """
    Return ``[function(item) for item in items]``, computed in ``jobs`` processes.

    ``function`` and the items must pickle (a module-level function, plain data). The
    workers are forked from this process, so the compiled engine and the imported
    modules come with them instead of loading again; one job runs here, in order.
    """
    if jobs <= 1 or len(items) <= 1:
        return [function(item) for item in items]
    context = multiprocessing.get_context('fork')
    with ProcessPoolExecutor(max_workers=min(jobs, len(items)), mp_context=context) as pool:
        return list(pool.map(function, items))
