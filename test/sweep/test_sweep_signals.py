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

from helpers.files import write
from helpers.installed import program

LONG_SWEEP = """
duration: 3000
steady_periods: 20
vary:
  absorber.restitution: {start: 0.0, stop: 1.0, num: 401}
"""


def test_ctrl_c_stops_the_workers_without_a_word(tmp_path: Path) -> None:
    sweep = write(tmp_path, LONG_SWEEP)
    results = tmp_path / 'out' / 'results.csv'
    process = subprocess.Popen(
        [str(program('sweep')), str(sweep), '--out', str(tmp_path / 'out'), '--jobs', '2',
         '--no-plots'], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True)
    try:
        # Stopped while both workers run: after the first rows are in.
        end = time.monotonic() + 120
        while not (results.exists() and len(results.read_text().splitlines()) > 2):
            assert process.poll() is None and time.monotonic() < end
            time.sleep(0.05)
        os.killpg(process.pid, signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 130, err
    assert 'Traceback' not in err and 'KeyboardInterrupt' not in err, err
    (line,) = err.splitlines()
    done = len(results.read_text().splitlines()) - 1
    assert line.startswith(f'sweep: interrupted after {done} of 401 runs'), line


# Runs of about 1 s each: the chunks of a fixed size (13 runs for 401 on 2 workers) were
# in flight for 13 s or more, and an interrupt lost them all.
SLOW_SWEEP = """
duration: 60000
steady_periods: 20
vary:
  absorber.restitution: {start: 0.0, stop: 1.0, num: 401}
set: {absorber.type: single}
"""


def test_an_interrupt_keeps_the_runs_that_finished(tmp_path: Path) -> None:
    sweep = write(tmp_path, SLOW_SWEEP)
    results = tmp_path / 'out' / 'results.csv'
    process = subprocess.Popen(
        [str(program('sweep')), str(sweep), '--out', str(tmp_path / 'out'), '--jobs', '2',
         '--no-plots'], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True)
    try:
        end = time.monotonic() + 120
        while not results.exists():
            assert process.poll() is None and time.monotonic() < end
            time.sleep(0.05)
        time.sleep(8.0)
        os.killpg(process.pid, signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 130, err
    done = len(results.read_text().splitlines()) - 1
    assert done >= 2, err
    assert err.startswith(f'sweep: interrupted after {done} of 401 runs'), err
