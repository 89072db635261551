"""
What ``simulate`` says and exits with when asked something it cannot do as asked.

1 is a run that failed; 2 is input refused before anything ran (an output file that
exists, a steady window longer than the run); both are said in --help.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import subprocess

from helpers.installed import program
from pendimpact_ros.core.params import Params

# config/paper_single.yaml's excitation (the built-in defaults): Omega = 1.5 rad/s.
PERIOD = 2.0 * math.pi / Params({})['excitation.frequency']


def simulate(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(program('simulate')), *args], capture_output=True, text=True,
                          timeout=300, check=False)


def test_help_tells_the_exit_codes_apart() -> None:
    text = ' '.join(simulate('--help').stdout.split())
    assert '1 the integration failed' in text
    assert '2 invalid input, an output file that exists or a missing extra' in text


def test_an_existing_file_is_bad_input_not_a_failure(tmp_path: Path) -> None:
    sections = tmp_path / 'sections.png'
    sections.write_bytes(b'precious')
    for option in ('--record', '--rerun', '--sections'):
        path = tmp_path / f'out{option}'
        path.write_bytes(b'precious')
        done = simulate('--duration', '30', option, str(path))
        assert done.returncode == 2, (option, done.stderr)
        assert len(done.stderr.splitlines()) == 1 and '--overwrite' in done.stderr
        assert path.read_bytes() == b'precious'


def test_a_steady_window_longer_than_the_run_is_refused() -> None:
    done = simulate('--duration', '30', '--steady-periods', '20')
    assert done.returncode == 2 and done.stdout == ''
    (line,) = done.stderr.splitlines()
    fit = math.floor(30 / PERIOD)
    assert line.startswith('simulate: error: --steady-periods 20: ')
    assert f'at most {fit} fit' in line
    done = simulate('--duration', '30', '--steady-periods', str(fit), '--json')
    assert done.returncode == 0 and done.stderr == ''
    assert json.loads(done.stdout)['steady_window_periods'] == fit


def test_a_run_shorter_than_the_default_window_says_so() -> None:
    done = simulate('--duration', '30', '--json')
    assert done.returncode == 0
    (note,) = done.stderr.splitlines()
    assert note.startswith('simulate: note: the run (30 s) is shorter than the default')
    report = json.loads(done.stdout)
    assert report['steady_periods'] == 20
    assert math.isclose(report['steady_window_periods'], 30 / PERIOD)
    # Long enough: no note.
    done = simulate('--duration', str(21 * PERIOD), '--json')
    assert done.returncode == 0 and done.stderr == ''
    assert math.isclose(json.loads(done.stdout)['steady_window_periods'], 20)
