"""
The installed ``sweep`` interrupted as a terminal does: Ctrl-C to the process group.

The workers ignore SIGINT and the sweep stops them itself; what they print on the way
out is nothing (they used to inherit the sweep's SIGTERM handler and print a traceback
each). The runs finished are kept, and the sweep says so.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import time
from typing import Callable

from helpers.files import write
from helpers.installed import program

LONG_SWEEP = """
duration: 3000
steady_periods: 20
vary:
  absorber.restitution: {start: 0.0, stop: 1.0, num: 401}
"""

# Runs of about 1 s each: the chunks of a fixed size (13 runs for 401 on 2 workers) were
# in flight for 13 s or more, and an interrupt lost them all.
SLOW_SWEEP = """
duration: 60000
steady_periods: 20
vary:
  absorber.restitution: {start: 0.0, stop: 1.0, num: 401}
set: {absorber.type: single}
"""


def _interrupted(tmp_path: Path, text: str, ready: Callable[[Path], bool],
                 wait: float = 0.0) -> tuple[int, str, int]:
    """
    Run the sweep ``text`` on 2 workers, Ctrl-C it once ``ready(results.csv)`` and ``wait``.

    Returns its exit code, its stderr and the rows of results it kept.
    """
    sweep = write(tmp_path, text)
    results = tmp_path / 'out' / 'results.csv'
    process = subprocess.Popen(
        [str(program('sweep')), str(sweep), '--out', str(tmp_path / 'out'), '--jobs', '2',
         '--no-plots'], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True)
    try:
        end = time.monotonic() + 120
        while not ready(results):
            assert process.poll() is None and time.monotonic() < end
            time.sleep(0.05)
        time.sleep(wait)
        os.killpg(process.pid, signal.SIGINT)       # as a terminal's Ctrl-C
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    return process.returncode, err, len(results.read_text().splitlines()) - 1


def test_ctrl_c_stops_the_workers_without_a_word(tmp_path: Path) -> None:
    # Stopped while both workers run: after the first rows are in.
    code, err, done = _interrupted(
        tmp_path, LONG_SWEEP,
        lambda results: results.exists() and len(results.read_text().splitlines()) > 2)
    assert code == 130, err
    assert 'Traceback' not in err and 'KeyboardInterrupt' not in err, err
    (line,) = err.splitlines()
    assert line.startswith(f'sweep: interrupted after {done} of 401 runs'), line


def test_an_interrupt_keeps_the_runs_that_finished(tmp_path: Path) -> None:
    # 8 s in, with runs of about 1 s: several have finished, and every chunk in flight
    # holds one or two runs at most.
    code, err, done = _interrupted(tmp_path, SLOW_SWEEP, Path.exists, wait=8.0)
    assert code == 130, err
    assert done >= 2, err
    assert err.startswith(f'sweep: interrupted after {done} of 401 runs'), err
