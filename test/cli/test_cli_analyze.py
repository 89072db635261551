"""The installed ``analyze`` program, run as a user runs it."""

from __future__ import annotations

import json
from pathlib import Path
import subprocess

from helpers.files import CONFIG
from helpers.installed import program
from pendimpact_ros.analysis.orbit import find_orbit, JSON_FIELDS
from pendimpact_ros.cli.analyze import main as analyze_main
from pendimpact_ros.core.params import load
import pytest


def analyze(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """Run the installed ``analyze`` with ``args``."""
    return subprocess.run([str(program('analyze')), *args], capture_output=True, text=True,
                          timeout=timeout, check=False)


def test_orbit_json_has_the_issues_fields_and_the_libraries_values(tmp_path: Path) -> None:
    done = analyze('orbit', str(CONFIG / 'paper_double.yaml'), '--json', '--out',
                   str(tmp_path))
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert tuple(report) == JSON_FIELDS
    direct = find_orbit(load(CONFIG / 'paper_double.yaml')).to_dict()
    assert report == json.loads(json.dumps(direct))
    assert report['period'] == 2 and len(report['multipliers']) == 4
    assert json.loads((tmp_path / 'orbit.json').read_text()) == report


def test_orbit_table_and_a_given_state() -> None:
    done = analyze('orbit', str(CONFIG / 'bare.yaml'), '--from-state', '-3,0,0,0',
                   '--set', 'excitation.frequency=1.5')
    assert done.returncode == 0, done.stderr
    lines = dict(line.split(None, 1) for line in done.stdout.splitlines() if line[:1] != ' ')
    assert lines['period'] == '1' and lines['stable'] == 'yes'
    assert float(lines['a_ss'].split()[0]) == pytest.approx(10.0 / 3.0, rel=1e-7)


@pytest.mark.parametrize('args, words', [
    (['orbit', '--from-state', '1,2,3'], "--from-state '1,2,3' is invalid"),
    (['orbit', '--from-state', '0,0,-1,0'], 'the single stop needs'),
    (['orbit', '--period', '0'], '--period 0 is invalid'),
    (['orbit', '--settle-periods', '0'], '--settle-periods 0 is invalid'),
    (['orbit', '--set', 'absorber.restitution=2'], 'absorber.restitution = 2'),
    (['orbit', str(CONFIG / 'missing.yaml')], 'cannot read the parameter file'),
    (['wobble'], "invalid choice: 'wobble'"),
    ([], 'the following arguments are required: COMMAND'),
])
def test_bad_input_is_one_line_and_exit_2(args: list[str], words: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    # In this process (the installed module): a program start per case costs a second.
    try:
        code = analyze_main(args)
    except SystemExit as exc:   # argparse's errors
        code = exc.code
    captured = capsys.readouterr()
    assert code == 2, captured.err
    assert words in captured.err and len(captured.err.strip().splitlines()) == 1
    assert captured.out == ''


def test_the_installed_program_exits_2_on_bad_input() -> None:
    done = analyze('orbit', '--period', '-1')
    assert done.returncode == 2 and done.stderr.startswith('analyze orbit: error: ')
    assert '--period -1 is invalid' in done.stderr and done.stdout == ''
