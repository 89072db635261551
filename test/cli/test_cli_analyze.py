"""The installed ``analyze`` program, run as a user runs it."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
import subprocess

from helpers.files import CONFIG, rows
from helpers.installed import program
from pendimpact_ros.analysis.continuation import COLUMNS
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


def test_continuation_writes_the_table_the_plots_and_prints_the_rows(tmp_path: Path) -> None:
    done = analyze('continuation', str(CONFIG / 'paper_classical.yaml'), '--vary',
                   'excitation.frequency=1.1:1.2:3', '--settle-periods', '60',
                   '--steady-periods', '6', '--json', '--out', str(tmp_path))
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report['parameter'] == 'excitation.frequency'
    table = rows(tmp_path / 'continuation.csv')
    assert table[0] == ['excitation.frequency', *COLUMNS,
                        *(f'strobe_x_{k}' for k in range(1, 7))]
    assert [r[1] for r in table[1:]] == ['up'] * 3 + ['down'] * 3
    for line, row in zip(table[1:], report['rows']):
        assert float(line[0]) == row['excitation.frequency']
        assert float(line[2]) == row['a_ss'] and int(line[6]) == row['period']
        assert [float(v) for v in line[9:]] == row['strobe_x']
        assert row['state'][0] == row['strobe_x'][-1] and row['status'] == 'ok'
    for name in ('response.png', 'bifurcation.png', 'sections.png'):
        assert (tmp_path / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', name


def test_attractors_json_and_files_and_each_rerun_by_simulate(tmp_path: Path) -> None:
    frequency = 'excitation.frequency=1.2'
    done = analyze('attractors', str(CONFIG / 'paper_classical.yaml'), '--set', frequency,
                   '--grid', '4', '--jobs', '2', '--json', '--out', str(tmp_path))
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert json.loads((tmp_path / 'attractors.json').read_text()) == report
    assert report and sum(a['share'] for a in report) == pytest.approx(1.0)
    for a in report:
        assert set(a) >= {'a_ss', 'period', 'impacts_per_period', 'impact_speed_max',
                          'share', 'initial_state'}
    table = rows(tmp_path / 'basins.csv')
    assert table[0][:3] == ['s', 'sd', 'attractor'] and len(table) == 17
    assert {int(r[2]) for r in table[1:]} == set(range(len(report)))
    for name in ('basins.png', 'sections.png'):
        assert (tmp_path / name).read_bytes()[:4] == b'\x89PNG', name
    # Rerun by `simulate` from its initial state, for twice the settling, each attractor
    # ends on the same motion.
    period = 2 * math.pi / 1.2
    for a in report:
        state = ','.join(repr(v) for v in a['initial_state'])
        rerun = subprocess.run(
            [str(program('simulate')), str(CONFIG / 'paper_classical.yaml'), '--set',
             frequency, '--set', f'initial.state=[{state}]', '--duration',
             repr(400 * period), '--steady-periods', '20', '--json'],
            capture_output=True, text=True, timeout=60, check=False)
        assert rerun.returncode == 0, rerun.stderr
        metrics = json.loads(rerun.stdout)
        assert metrics['a_ss'] == pytest.approx(a['a_ss'], rel=1e-6)
        assert metrics['impacts_per_period'] == pytest.approx(a['impacts_per_period'])


def test_attractors_on_a_dask_cluster_give_the_local_answer(tmp_path: Path) -> None:
    distributed = pytest.importorskip('distributed')
    common = ['attractors', str(CONFIG / 'paper_classical.yaml'), '--set',
              'excitation.frequency=1.2', '--grid', '3', '--settle-periods', '50',
              '--no-plots']
    local = analyze(*common, '--jobs', '1', '--out', str(tmp_path / 'local'))
    assert local.returncode == 0, local.stderr
    # One thread per worker: the runs hold the GIL. The workers inherit this
    # environment, so they import the installed package as the tests do.
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host='127.0.0.1', dashboard_address=None,
                                       silence_logs=logging.ERROR)
    try:
        remote = analyze(*common, '--dask', str(cluster.scheduler_address), '--out',
                         str(tmp_path / 'dask'), timeout=300)
    finally:
        cluster.close()
    assert remote.returncode == 0, remote.stderr
    for name in ('attractors.json', 'basins.csv'):
        assert (tmp_path / 'dask' / name).read_bytes() == (
            tmp_path / 'local' / name).read_bytes(), name


@pytest.mark.parametrize('args, words', [
    (['orbit', '--from-state', '1,2,3'], "--from-state '1,2,3' is invalid"),
    (['orbit', '--from-state', '0,0,-1,0'], 'the single stop needs'),
    (['orbit', '--period', '0'], '--period 0 is invalid'),
    (['orbit', '--settle-periods', '0'], '--settle-periods 0 is invalid'),
    (['orbit', '--set', 'absorber.restitution=2'], 'absorber.restitution = 2'),
    (['orbit', str(CONFIG / 'missing.yaml')], 'cannot read the parameter file'),
    (['continuation', '--vary', 'excitation.frequency=1:2', '--out', '/tmp'],
     'expected NAME=FROM:TO:STEPS'),
    (['continuation', '--vary', 'absorber.type=1:2:3', '--out', '/tmp'],
     'absorber.type cannot vary'),
    (['continuation', '--vary', 'excitation.frequency=1:2:3', '--out', '/tmp',
      '--steady-periods', '30', '--settle-periods', '20'], '--steady-periods 30 is invalid'),
    (['continuation', '--vary', 'excitation.frequency=1:2:3', '--out', '/tmp',
      '--direction', 'sideways'], "invalid choice: 'sideways'"),
    (['continuation', '--vary', 'excitation.frequency=1:2:3'], 'required: --out'),
    (['continuation', '--vary', 'excitation.frequency=1:2:3', '--out',
      str(CONFIG / 'bare.yaml')], 'exists and is not a folder'),
    (['attractors', '--grid', '1', '--out', '/tmp'], 'grid 1 is invalid'),
    (['attractors', '--over', 's=0:1', '--out', '/tmp'], 'give it twice'),
    (['attractors', '--jobs', '0', '--out', '/tmp'], '--jobs 0 is invalid'),
    (['attractors', '--jobs', '2', '--dask', 'tcp://127.0.0.1:1', '--out', '/tmp'],
     '--jobs is for local workers'),
    (['attractors', '--max-periods', '10', '--out', '/tmp'], '--max-periods 10 is invalid'),
    (['attractors'], 'required: --out'),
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
