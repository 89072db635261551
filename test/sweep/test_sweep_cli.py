"""The installed ``sweep`` program, run as a user runs it: tables, plots, resume."""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
import pty
import signal
import subprocess
import time

from helpers.files import rows, SINGLE, write
from helpers.installed import program
from pendimpact_ros.core.metrics import CONTACT_METRIC_NAMES, METRIC_NAMES
import pytest


PNG = b'\x89PNG\r\n\x1a\n'


def sweep(*args: str | Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """Run the installed ``sweep`` with ``args``."""
    return subprocess.run([str(program('sweep')), *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, check=False)


SMALL = f"""\
    base: {SINGLE}
    duration: 30
    steady_periods: 4
    vary:
      excitation.frequency: [1.23, 1.5, 1.77]
      absorber.mass_ratio: [0.02, 0.045]
    """


def test_small_sweep_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / 'out'
    done = sweep(write(tmp_path, SMALL), '--out', out, '--jobs', '2')
    assert done.returncode == 0, done.stderr
    assert done.stdout == ''
    # Not a terminal: no progress bar, one final line.
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith('sweep: 6 runs (+3 bare) in ') and '2 jobs' in lines[0]
    # Rigid stops: the contact metrics are in the table, not drawn.
    drawn = [m for m in METRIC_NAMES if m not in CONTACT_METRIC_NAMES]
    assert str(out / 'results.csv') in lines[0] and f'{len(drawn)} plots' in lines[0]
    table = rows(out / 'results.csv')
    assert table[0] == ['excitation.frequency', 'absorber.mass_ratio', *METRIC_NAMES,
                        'status']
    assert [row[:2] for row in table[1:]] == [
        ['1.23', '0.02'], ['1.23', '0.045'], ['1.5', '0.02'], ['1.5', '0.045'],
        ['1.77', '0.02'], ['1.77', '0.045']]
    assert all(row[-1] == 'ok' for row in table[1:])
    assert all(float(row[2]) > 0 for row in table[1:])
    bare = rows(out / 'bare.csv')
    assert bare[0][0] == 'excitation.frequency' and len(bare) == 4
    for metric in drawn:
        assert (out / f'{metric}.png').read_bytes()[:8] == PNG, metric
    assert not any((out / f'{m}.png').exists() for m in CONTACT_METRIC_NAMES)
    manifest = json.loads((out / 'sweep.json').read_text())
    assert manifest['runs'] == 6 and len(manifest['fingerprint']) == 64

    # Again: nothing left to run, the plots are drawn again, the table is unchanged.
    before = (out / 'results.csv').read_bytes()
    again = sweep(write(tmp_path, SMALL), '--out', out)
    assert again.returncode == 0, again.stderr
    assert 'sweep: 0 runs' in again.stderr and '(6 done before)' in again.stderr
    assert (out / 'results.csv').read_bytes() == before


def test_results_equal_single_simulate_runs(tmp_path: Path) -> None:
    out = tmp_path / 'out'
    text = f"""\
        base: {SINGLE}
        set: {{absorber.restitution: 0.55}}
        duration: 40
        steady_periods: 5
        sets:
          - {{excitation.frequency: 1.37, absorber.pendulum_frequency: 0.71}}
          - {{excitation.frequency: 1.52, absorber.type: double,
              absorber.clearance_angle: 0.08}}
          - {{excitation.frequency: 1.61, absorber.type: classical, absorber.gap: 0.9}}
        """
    done = sweep(write(tmp_path, text), '--out', out, '--no-plots')
    assert done.returncode == 0, done.stderr
    table = rows(out / 'results.csv')
    header = table[0]
    assert header[:5] == ['excitation.frequency', 'absorber.pendulum_frequency',
                          'absorber.type', 'absorber.clearance_angle', 'absorber.gap']
    assert len(table) == 4
    for row in table[1:]:
        sets = [f'{name}={value}' for name, value in zip(header[:5], row[:5])]
        single = subprocess.run(
            [str(program('simulate')), str(SINGLE), '--set', 'absorber.restitution=0.55',
             *[arg for s in sets for arg in ('--set', s)], '--duration', '40',
             '--steady-periods', '5', '--json'],
            capture_output=True, text=True, timeout=120, check=True)
        report = json.loads(single.stdout)
        for name, value in zip(header[5:-1], row[5:-1]):
            # A metric that does not apply (rigid stops) is nan here and null in JSON.
            if report[name] is None:
                assert math.isnan(float(value)), (row[:5], name)
            else:
                assert float(value) == report[name], (row[:5], name)
        assert row[-1] == report['status'] == 'ok'


def test_a_failing_set_is_a_status_row(tmp_path: Path) -> None:
    text = f"""\
        base: {SINGLE}
        duration: 20
        sets:
          - {{excitation.frequency: 1.4}}
          - {{excitation.frequency: 1.5, model.integrator: euler, model.euler_step: 0.1,
              structure.natural_frequency: 100.0}}
          - {{excitation.frequency: 1.6}}
        """
    out = tmp_path / 'out'
    done = sweep(write(tmp_path, text), '--out', out)
    assert done.returncode == 0, done.stderr
    assert '1 failed' in done.stderr
    table = rows(out / 'results.csv')
    assert [row[-1] == 'ok' for row in table[1:]] == [True, False, True]
    assert 'the state became non-finite' in table[2][-1]
    width = len(METRIC_NAMES)
    assert table[2][len(table[0]) - width - 1:-1] == [''] * width
    assert (out / 'a_max.png').read_bytes()[:8] == PNG


def test_an_interrupted_sweep_resumes_without_redoing_rows(tmp_path: Path) -> None:
    # 120 runs of 5000 s take a few seconds: time enough to interrupt.
    text = f"""\
        base: {SINGLE}
        duration: 5000
        steady_periods: 5
        vary:
          absorber.restitution: {{start: 0.3, stop: 0.9, num: 12}}
          absorber.mass_ratio: {{start: 0.01, stop: 0.1, num: 10, spacing: log}}
        """
    path = write(tmp_path, text)
    out = tmp_path / 'out'
    results = out / 'results.csv'
    first = subprocess.Popen([str(program('sweep')), str(path), '--out', str(out),
                              '--jobs', '2'], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and first.poll() is None:
        if results.exists() and len(rows(results)) > 8:
            break
        time.sleep(0.02)
    first.send_signal(signal.SIGINT)
    _, stderr = first.communicate(timeout=60)
    assert first.returncode == 130, stderr
    assert 'interrupted after' in stderr and 'run the same command again' in stderr
    kept = rows(results)
    done_before = len(kept) - 1
    assert 8 <= done_before < 120, stderr
    assert f'interrupted after {done_before} of 120 runs' in stderr

    # Mark a finished row: if the second call redid it, the mark would be gone.
    kept[1][2] = '12345.0'
    with open(results, 'w', newline='') as f:
        csv.writer(f, lineterminator='\n').writerows(kept)

    second = sweep(path, '--out', out, '--jobs', '2')
    assert second.returncode == 0, second.stderr
    assert f'sweep: {120 - done_before} runs' in second.stderr
    assert f'({done_before} done before)' in second.stderr
    final = rows(results)
    assert len(final) == 121 and final[0] == kept[0]
    keys = [tuple(row[:2]) for row in final[1:]]
    assert len(set(keys)) == 120
    by_key = {tuple(row[:2]): row for row in final[1:]}
    for row in kept[1:]:
        assert by_key[tuple(row[:2])] == row
    assert by_key[tuple(kept[1][:2])][2] == '12345.0'


def test_ctrl_c_on_a_terminal_stops_the_workers_without_a_traceback(tmp_path: Path) -> None:
    # A terminal sends SIGINT to the whole process group, the workers included.
    text = f"""\
        base: {SINGLE}
        duration: 5000
        steady_periods: 5
        vary:
          absorber.restitution: {{start: 0.3, stop: 0.9, num: 12}}
          absorber.mass_ratio: {{start: 0.01, stop: 0.1, num: 10, spacing: log}}
        """
    out = tmp_path / 'out'
    results = out / 'results.csv'
    process = subprocess.Popen([str(program('sweep')), str(write(tmp_path, text)), '--out',
                                str(out), '--jobs', '2'], stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        if results.exists() and len(rows(results)) > 4:
            break
        time.sleep(0.02)
    os.killpg(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('sweep: interrupted after'), stderr
    done = len(rows(results)) - 1
    assert f'interrupted after {done} of 120 runs' in lines[0]


def test_a_changed_sweep_file_is_refused_for_the_same_out(tmp_path: Path) -> None:
    out = tmp_path / 'out'
    path = write(tmp_path, SMALL)
    assert sweep(path, '--out', out, '--no-plots').returncode == 0
    path.write_text(path.read_text().replace('duration: 30', 'duration: 31'))
    done = sweep(path, '--out', out)
    assert done.returncode == 2
    assert 'holds results of a different sweep (duration was 30.0, now 31.0)' in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize('text, words', [
    ('vary: {absorber.restitutoin: [0.5]}\n', "did you mean 'absorber.restitution'"),
    ('vary: {excitation.frequency: {start: 1, stop: 2, num: -3}}\n', 'num: -3 is invalid'),
    ('duration: soon\nvary: {absorber.restitution: [0.5]}\n', "duration: 'soon' is invalid"),
])
def test_a_bad_file_is_refused_before_anything_runs(tmp_path: Path, text: str,
                                                    words: str) -> None:
    path = write(tmp_path, text)
    done = sweep(path, '--out', tmp_path / 'out', timeout=60)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'sweep: error: {path}: '), done.stderr
    assert words in lines[0]
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('args, words', [
    (['--executor', 'dask'], '--executor dask needs --scheduler'),
    (['--scheduler', 'tcp://127.0.0.1:1'], '--scheduler goes with --executor dask'),
    (['--jobs', '0'], '--jobs 0'),
    (['--executor', 'dask', '--scheduler', 'tcp://127.0.0.1:9', '--jobs', '2'],
     '--jobs is for local offline runs'),
])
def test_bad_options(tmp_path: Path, args: list[str], words: str) -> None:
    done = sweep(write(tmp_path, SMALL), '--out', tmp_path / 'out', *args, timeout=60)
    assert done.returncode == 2
    assert words in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_check_says_what_would_run(tmp_path: Path) -> None:
    done = sweep(write(tmp_path, SMALL), '--out', tmp_path / 'out', '--check', timeout=60)
    assert done.returncode == 0, done.stderr
    assert '6 runs of 30 s' in done.stdout
    assert 'excitation.frequency: 3 values: 1.23, 1.5, 1.77' in done.stdout
    assert 'and 3 bare-structure runs' in done.stdout
    assert not (tmp_path / 'out').exists()


def test_progress_bar_on_a_terminal(tmp_path: Path) -> None:
    main, secondary = pty.openpty()
    text = SMALL.replace('duration: 30', 'duration: 2000')
    process = subprocess.Popen(
        [str(program('sweep')), str(write(tmp_path, text)), '--out', str(tmp_path / 'out'),
         '--no-plots', '--jobs', '1'], stderr=secondary, stdout=subprocess.DEVNULL)
    os.close(secondary)
    output = b''
    while True:
        try:
            data = os.read(main, 4096)
        except OSError:
            break
        if not data:
            break
        output += data
    os.close(main)
    assert process.wait(timeout=120) == 0
    shown = output.decode()
    assert '\r' in shown and 'runs/s' in shown and 'left' in shown and '/6 runs' in shown
    assert shown.rstrip().splitlines()[-1].lstrip('\r\x1b[K').startswith('sweep: 6 runs')
