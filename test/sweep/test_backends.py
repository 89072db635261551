"""The pools of worker processes: mapping in order, crash isolation, signals, orphans."""

from __future__ import annotations

import faulthandler
import io
import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap
import time

from helpers.files import SINGLE, write
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.sweep import tasks
from pendimpact_ros.sweep.backends import chunk_size, ForkBackend, map_tasks, open_executor
from pendimpact_ros.sweep.backends import SerialBackend, WorkerDied
from pendimpact_ros.sweep.execution import execute
from pendimpact_ros.sweep.progress import Progress
from pendimpact_ros.sweep.schema import load_sweep
from pendimpact_ros.sweep.tasks import Outcome, Task
import pytest

#: The tasks that kill the worker process running them.
DEADLY = {7, 8, 30}


def square_or_die(n: int) -> int:
    """Return n squared, or die by SIGKILL for a deadly n (as a crash in compiled code)."""
    if n in DEADLY:
        os.kill(os.getpid(), signal.SIGKILL)
    return n * n


def refuse_three(n: int) -> int:
    """Return n, but raise for 3: an error of the task itself, not a crash."""
    if n == 3:
        raise ValueError('three is refused')
    return n


def died(n: int, reason: str) -> int:
    """Stand for the result of a task that killed its worker."""
    assert reason == 'signal 9', reason
    return -n


@pytest.mark.parametrize('jobs, chunk', [(1, 4), (2, 1), (2, 5), (3, 40)])
def test_exactly_the_deadly_tasks_fail_whatever_the_jobs_and_chunks(jobs: int,
                                                                    chunk: int) -> None:
    # 7 and 8 are neighbours, so with chunks of 4 or 5 they share one: each must still
    # be found on its own, and no other task blamed.
    numbers = list(range(40))
    progress = Progress(len(numbers), stream=io.StringIO(), live=False)
    with open_executor(jobs=jobs) as pool:
        results = map_tasks(pool, square_or_die, numbers, chunk=chunk, progress=progress,
                            on_crash=died)
    assert results == [-n if n in DEADLY else n * n for n in numbers]
    assert progress.done == 40 and progress.failed == len(DEADLY)


def test_a_deadly_task_without_on_crash_raises_naming_it() -> None:
    with open_executor(jobs=2) as pool:
        with pytest.raises(WorkerDied, match=r'task 2 killed the worker process .*signal 9'):
            map_tasks(pool, square_or_die, [1, 2, 30, 4], chunk=2)
        # The pool was rebuilt: it still works.
        assert map_tasks(pool, square_or_die, [5, 6]) == [25, 36]


def test_an_error_of_the_task_propagates_and_results_keep_task_order() -> None:
    with open_executor(jobs=2) as pool:
        with pytest.raises(ValueError, match='three is refused'):
            map_tasks(pool, refuse_three, range(6))
        numbers = list(range(100, 3, -1))
        assert map_tasks(pool, refuse_three, numbers, chunk=7) == numbers
        assert map_tasks(pool, refuse_three, []) == []


def test_workers_ignore_sigint_and_die_quietly_on_sigterm(
        capfd: pytest.CaptureFixture[str]) -> None:
    with open_executor(jobs=2) as pool:
        pids = set(map_tasks(pool, _pid_after, [0.1] * 8, chunk=1))
        assert pids and os.getpid() not in pids
        for pid in pids:
            os.kill(pid, signal.SIGINT)  # as Ctrl-C does, to the whole process group
        time.sleep(0.2)
        # The same workers go on.
        assert set(map_tasks(pool, _pid_after, [0.1] * 8, chunk=1)) <= pids
        os.kill(min(pids), signal.SIGTERM)
        time.sleep(0.2)
        # The pool is broken by that death; the next map finds it out and rebuilds it.
        assert len(map_tasks(pool, _pid_after, [0.0] * 8)) == 8
    captured = capfd.readouterr()
    assert 'Traceback' not in captured.err and 'KeyboardInterrupt' not in captured.err, (
        captured.err)


def _pid_after(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def test_workers_leave_when_their_parent_is_killed(tmp_path: Path) -> None:
    script = textwrap.dedent("""\
        import os, signal, time
        from pendimpact_ros.sweep.backends import map_tasks, open_executor
        def pid_after(seconds):
            time.sleep(seconds)
            return os.getpid()
        with open_executor(jobs=2) as pool:
            print(*set(map_tasks(pool, pid_after, [0.2] * 6, chunk=1)), flush=True)
            os.kill(os.getpid(), signal.SIGKILL)
        """)
    done = subprocess.run([sys.executable, '-P', '-c', script], capture_output=True,
                          text=True, timeout=60, check=False)
    assert done.returncode == -signal.SIGKILL, done.stderr
    pids = [int(pid) for pid in done.stdout.split()]
    assert pids and os.getpid() not in pids
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and any(_exists(pid) for pid in pids):
        time.sleep(0.1)
    assert not any(_exists(pid) for pid in pids)


def _exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is gone too: its parent (init) has not reaped it yet.
    with open(f'/proc/{pid}/stat', encoding='ascii') as f:
        return f.read().split(') ')[1][0] != 'Z'


def test_bad_pools_are_refused() -> None:
    with pytest.raises(ConfigError, match='--jobs 0 is invalid'):
        with open_executor(jobs=0):
            pass
    with pytest.raises(ConfigError, match='a Dask cluster has its own workers'):
        with open_executor(jobs=2, dask='tcp://127.0.0.1:9'):
            pass


# -- the sweep on the pools -----------------------------------------------------------


def many(folder: Path) -> Path:
    """Write a 48-run sweep of short runs: chunks of several runs at 1 or 2 jobs."""
    return write(folder, textwrap.dedent(f"""\
        base: {SINGLE}
        duration: 2
        steady_periods: 1
        vary:
          excitation.frequency: {{start: 1.0, stop: 2.0, num: 12}}
          absorber.restitution: [0.3, 0.5, 0.7, 0.9]
        """))


def test_a_sweep_table_does_not_depend_on_jobs_even_with_a_crash(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = tasks.run_task

    def deadly(task: Task) -> Outcome:
        if task.table == 'results' and task.index in (5, 6, 40):
            faulthandler.disable()  # pytest's, inherited: no dump of a crash on purpose
            os.kill(os.getpid(), signal.SIGSEGV)
        return real(task)

    sweep = load_sweep(many(tmp_path))
    # A crash in this process would end the sweep: the serial table is the reference
    # without the deadly runs.
    reference = execute(sweep, tmp_path / 'serial', SerialBackend())
    assert reference.failed == 0
    # The forked workers inherit the patched module.
    monkeypatch.setattr(tasks, 'run_task', deadly)
    tables = {}
    for jobs in (1, 2, 3):
        assert chunk_size(len(sweep) + 12, jobs) > 1
        summary = execute(sweep, tmp_path / f'jobs{jobs}', ForkBackend(jobs), preload=True)
        assert summary.complete and summary.ran == 48 and summary.failed == 3
        tables[jobs] = (tmp_path / f'jobs{jobs}' / 'results.csv').read_text()
        assert (tmp_path / f'jobs{jobs}' / 'bare.csv').read_bytes() == (
            tmp_path / 'serial' / 'bare.csv').read_bytes()
    assert tables[1] == tables[2] == tables[3]
    rows = tables[1].splitlines()
    serial = (tmp_path / 'serial' / 'results.csv').read_text().splitlines()
    for index, (row, expected) in enumerate(zip(rows[1:], serial[1:])):
        if index in (5, 6, 40):
            assert row.endswith(',the worker process died during this run (signal 11)')
            assert row.split(',')[:2] == expected.split(',')[:2]
        else:
            assert row == expected
