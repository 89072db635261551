"""``sweep --executor dask``: the same table from a Dask cluster as from local workers."""

from __future__ import annotations

import logging
from pathlib import Path
import socket
import subprocess
import textwrap
from typing import Iterator

import dask
from distributed import LocalCluster
from helpers.files import SINGLE
from helpers.installed import program
from pendimpact_ros.sweep.backends import map_tasks, open_executor
import pytest


@pytest.fixture(scope='module')
def scheduler() -> Iterator[str]:
    """Start a two-worker cluster on loopback and return its scheduler's address."""
    # One thread per worker: the runs hold the GIL.  Worker processes inherit this
    # environment, so they import the installed package as the tests do.
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           host='127.0.0.1', dashboard_address=None,
                           silence_logs=logging.ERROR)
    try:
        yield str(cluster.scheduler_address)
    finally:
        cluster.close()


def test_dask_gives_the_local_table(tmp_path: Path, scheduler: str) -> None:
    path = tmp_path / 'sweep.yaml'
    path.write_text(textwrap.dedent(f"""\
        base: {SINGLE}
        duration: 60
        steady_periods: 5
        vary:
          excitation.frequency: {{start: 1.2, stop: 1.8, num: 7}}
          absorber.type: [single, double, classical]
        sets:
          - {{}}
          - {{model.integrator: euler, model.euler_step: 0.1,
              structure.natural_frequency: 100.0}}
        """))
    local = subprocess.run([str(program('sweep')), str(path), '--out', str(tmp_path / 'local'),
                            '--jobs', '2'], capture_output=True, text=True, timeout=300)
    assert local.returncode == 0, local.stderr
    remote = subprocess.run([str(program('sweep')), str(path), '--out',
                             str(tmp_path / 'dask'), '--executor', 'dask', '--scheduler',
                             scheduler], capture_output=True, text=True, timeout=300)
    assert remote.returncode == 0, remote.stderr
    assert f'on the Dask cluster at {scheduler} (2 threads)' in remote.stderr
    assert '21 failed' in remote.stderr
    for name in ('results.csv', 'bare.csv'):
        local_table = (tmp_path / 'local' / name).read_text()
        assert local_table.count('\n') > 1
        assert (tmp_path / 'dask' / name).read_text() == local_table, name


def test_an_unreachable_scheduler_is_one_line(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    path = tmp_path / 'sweep.yaml'
    path.write_text(f'base: {SINGLE}\nvary: {{absorber.restitution: [0.5]}}\n')
    done = subprocess.run([str(program('sweep')), str(path), '--out', str(tmp_path / 'out'),
                           '--executor', 'dask', '--scheduler', f'tcp://127.0.0.1:{port}',
                           '--connect-timeout', '2'], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and 'cannot reach a Dask scheduler' in lines[0], done.stderr


def test_a_task_that_kills_dask_workers_is_found_alone() -> None:
    # The scheduler gives up on a task after the first worker it kills, not the fourth:
    # a cluster survives a few worker deaths only (dask/distributed#3196).
    with dask.config.set({'distributed.scheduler.allowed-failures': 0}):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               host='127.0.0.1', dashboard_address=':0',
                               silence_logs=logging.CRITICAL)
    # The cluster's worker processes do not import the tests: the tasks are
    # expressions, `eval` the function; one of them ends its worker.
    expressions = [f'{n} * {n}' for n in range(6)]
    expressions[4] = '__import__("os")._exit(3)'
    try:
        with open_executor(dask=str(cluster.scheduler_address)) as pool:
            assert pool.slots == 2
            results = map_tasks(pool, eval, expressions, chunk=3,
                                on_crash=lambda task, reason: reason)
    finally:
        cluster.close()
    assert results[:4] == [0, 1, 4, 9] and results[5] == 25
    assert results[4] == '1 Dask worker died running it'
