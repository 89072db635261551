"""``optimize --dask``: the same answer from a Dask cluster as from this process."""

from __future__ import annotations

import logging
from pathlib import Path
import socket
import subprocess

from distributed import LocalCluster
from helpers.files import SINGLE, write
from helpers.installed import program

TINY = f"""\
    base: {SINGLE}
    duration: 30
    steady_periods: 3
    vary: {{absorber.mass_ratio: [0.02, 0.1]}}
    over: {{excitation.frequency: [1.4, 1.6]}}
    minimize: a_ss
    constraints: {{impact_speed_max: {{max: 8.0}}}}
    popsize: 5
    budget: 20
    """


def optimize(*args: str | Path) -> subprocess.CompletedProcess[str]:
    """Run the installed ``optimize`` with ``args``."""
    return subprocess.run([str(program('optimize')), *map(str, args)], capture_output=True,
                          text=True, timeout=300, check=False)


def test_dask_gives_the_local_answer(tmp_path: Path) -> None:
    path = write(tmp_path, TINY, 'design.yaml')
    local = optimize(path, '--out', tmp_path / 'local', '--jobs', '1', '--no-plots')
    assert local.returncode == 0, local.stderr
    # One thread per worker: the runs hold the GIL.  The workers inherit this
    # environment, so they import the installed package as the tests do.
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           host='127.0.0.1', dashboard_address=None,
                           silence_logs=logging.ERROR)
    try:
        address = str(cluster.scheduler_address)
        remote = optimize(path, '--out', tmp_path / 'dask', '--dask', address, '--no-plots')
    finally:
        cluster.close()
    assert remote.returncode == 0, remote.stderr
    assert f'on the Dask cluster at {address}' in remote.stderr
    for name in ('result.json', 'history.csv', 'best.yaml', 'response.csv'):
        assert (tmp_path / 'dask' / name).read_bytes() == (
            tmp_path / 'local' / name).read_bytes(), name


def test_an_unreachable_scheduler_is_one_line(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    done = optimize(write(tmp_path, TINY, 'design.yaml'), '--out', tmp_path / 'out',
                    '--dask', f'tcp://127.0.0.1:{port}', '--connect-timeout', '1')
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and 'cannot reach a Dask scheduler' in lines[0], done.stderr
    assert not (tmp_path / 'out').exists()
