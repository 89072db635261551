"""The installed ``optimize`` program, run as a user runs it: answers, files, resume."""

from __future__ import annotations

import csv
import json
from pathlib import Path
import shutil
import subprocess

from helpers.files import rows, SINGLE, write
from helpers.installed import program
import pytest

PNG = b'\x89PNG\r\n\x1a\n'

#: Two design variables, two load cases, 6 generations of 10 designs: about a second.
SMALL = f"""\
    base: {SINGLE}
    duration: 40
    steady_periods: 4
    vary:
      absorber.pendulum_frequency: [0.5, 1.3]
      absorber.mass_ratio: [0.02, 0.1]
    over:
      excitation.frequency: [1.4, 1.6]
    minimize: {{metric: a_ss, reduce: max}}
    constraints:
      impact_speed_max: {{max: 6.0, reduce: max}}
    seed: 5
    popsize: 5
    budget: 60
    """

SAME_FILES = ('result.json', 'best.yaml', 'response.csv')


def optimize(*args: str | Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """Run the installed ``optimize`` with ``args``."""
    return subprocess.run([str(program('optimize')), *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, check=False)


@pytest.fixture(scope='module')
def small(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Optimize SMALL with 2 jobs and a front through its own bound; return file, out."""
    folder = tmp_path_factory.mktemp('small')
    path = write(folder, SMALL, 'design.yaml')
    out = folder / 'two'
    done = optimize(path, '--out', out, '--jobs', '2', '--front', '6:8:2')
    assert done.returncode == 0, done.stderr
    assert done.stdout == ''
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith('optimize: absorber.pendulum_frequency = ')
    assert '(feasible); 60 designs judged' in lines[0] and '2 jobs' in lines[0]
    return path, out


def test_the_answer_and_its_files(small: tuple[Path, Path]) -> None:
    _, out = small
    result = json.loads((out / 'result.json').read_text())
    assert result['feasible'] is True and result['evaluations'] == 60 and result['seed'] == 5
    assert set(result['best']) == {'absorber.pendulum_frequency', 'absorber.mass_ratio'}
    assert result['constraints']['impact_speed_max'] <= 6.0
    table = list(csv.DictReader(open(out / 'history.csv')))
    assert table[0]['absorber.pendulum_frequency'] == '0.75', 'the base design starts'
    assert result['base']['design'] == {'absorber.pendulum_frequency': 0.75,
                                        'absorber.mass_ratio': 0.04}
    for name in ('convergence.png', 'response.png', 'front.png'):
        assert (out / name).read_bytes()[:8] == PNG, name


def test_jobs_1_gives_the_same_bytes(small: tuple[Path, Path], tmp_path: Path) -> None:
    path, two = small
    one = tmp_path / 'one'
    done = optimize(path, '--out', one, '--jobs', '1', '--no-plots')
    assert done.returncode == 0, done.stderr
    assert '1 job' in done.stderr and not list(one.glob('*.png'))
    for name in SAME_FILES:
        assert (one / name).read_bytes() == (two / name).read_bytes(), name
    # The front's designs come after the main search's in the other history.
    history = (one / 'history.csv').read_text()
    assert (two / 'history.csv').read_text().startswith(history)
    # The answer is the best feasible design the search saw.
    result = json.loads((one / 'result.json').read_text())
    feasible = [float(r['max(a_ss)']) for r in csv.DictReader(open(one / 'history.csv'))
                if float(r['max(impact_speed_max)']) <= 6.0]
    assert result['objective'] == min(feasible)


def test_a_resumed_run_computes_only_what_is_missing(small: tuple[Path, Path],
                                                     tmp_path: Path) -> None:
    path, two = small
    out = tmp_path / 'out'
    shutil.copytree(two, out)
    history = rows(out / 'history.csv')
    designs = len(history) - 1
    kept = 25
    # Cut the history as a kill would: 25 rows and half of the next.
    with open(out / 'history.csv', 'w') as f:
        f.write(''.join(','.join(row) + '\n' for row in history[:kept + 1]))
        f.write(','.join(history[kept + 1])[:20])
    for name in SAME_FILES:
        (out / name).unlink()
    done = optimize(path, '--out', out, '--jobs', '2', '--front', '6:8:2', '--no-plots')
    assert done.returncode == 0, done.stderr
    assert f'{designs - kept} computed' in done.stderr
    assert f'{kept} in the history before' in done.stderr
    for name in (*SAME_FILES, 'history.csv', 'front.csv'):
        assert (out / name).read_bytes() == (two / name).read_bytes(), name
    again = optimize(path, '--out', out, '--no-plots', '--front', '6:8:2')
    assert again.returncode == 0 and ', 0 computed (0 runs' in again.stderr, again.stderr


def test_best_yaml_run_with_simulate_reproduces_the_result(small: tuple[Path, Path]) -> None:
    _, out = small
    result = json.loads((out / 'result.json').read_text())
    reports = []
    for frequency in ('1.4', '1.6'):
        done = subprocess.run(
            [str(program('simulate')), str(out / 'best.yaml'), '--set',
             f'excitation.frequency={frequency}', '--duration', '40', '--steady-periods', '4',
             '--json'], capture_output=True, text=True, timeout=120, check=True)
        reports.append(json.loads(done.stdout))
    assert max(r['a_ss'] for r in reports) == result['objective']
    assert max(r['impact_speed_max'] for r in reports) == result['constraints'][
        'impact_speed_max']


def test_the_front_has_the_main_answer_at_its_bound(small: tuple[Path, Path]) -> None:
    _, out = small
    result = json.loads((out / 'result.json').read_text())
    front = list(csv.DictReader(open(out / 'front.csv')))
    assert [row['bound'] for row in front] == ['6.0', '8.0']
    # The same search as the main one: the same answer, all from the cache.
    assert float(front[0]['max(a_ss)']) == result['objective']
    assert float(front[0]['absorber.mass_ratio']) == result['best']['absorber.mass_ratio']
    for row in front:
        assert row['feasible'] == 'true'
        assert float(row['max(impact_speed_max)']) <= float(row['bound'])
    # A looser limit admits every design the tighter one did: the best is no worse.
    assert float(front[1]['max(a_ss)']) <= float(front[0]['max(a_ss)'])


def test_an_infeasible_problem_says_so(tmp_path: Path) -> None:
    text = f"""\
        base: {SINGLE}
        duration: 40
        steady_periods: 4
        vary: {{absorber.pendulum_frequency: [0.5, 1.3]}}
        over: {{excitation.frequency: [1.4, 1.6]}}
        minimize: a_ss
        constraints: {{impact_speed_max: {{max: 0.01}}}}
        popsize: 5
        budget: 20
        """
    out = tmp_path / 'out'
    done = optimize(write(tmp_path, text, 'design.yaml'), '--out', out, '--no-plots')
    assert done.returncode == 0, done.stderr
    assert 'INFEASIBLE: no design met max(impact_speed_max) <= 0.01' in done.stderr
    result = json.loads((out / 'result.json').read_text())
    assert result['feasible'] is False and result['violation'] > 0
    # The least violating design of all those evaluated.
    speeds = [float(r['max(impact_speed_max)']) for r in csv.DictReader(
        open(out / 'history.csv'))]
    assert min(speeds) > 0.01
    assert result['constraints']['impact_speed_max'] == min(speeds)
    assert 'NOT feasible' in (out / 'best.yaml').read_text().splitlines()[0]


@pytest.mark.parametrize('text, args, words', [
    ('vary: {absorber.mass_ratio: [0.1, 0.01]}\nminimize: a_ss\n', [],
     'allowed is low < high'),
    ('vary: {absorber.mass_ratio: [0.01, 0.1]}\nminimize: a_ss\nattractors: 8\n', [],
     'attractors: 8 is invalid: allowed is a square k x k'),
    ('vary: {absorber.mass_ratio: [0.01, 0.1]}\nminimize: a_ss\n', ['--front', '4:8'],
     'expected LO:HI:STEPS'),
    ('vary: {absorber.mass_ratio: [0.01, 0.1]}\nminimize: a_ss\n', ['--front', '4:8:3'],
     'the file has no constraints'),
    ('vary: {absorber.mass_ratio: [0.01, 0.1]}\nminimize: a_ss\n', ['--jobs', '0'],
     '--jobs 0'),
    ('{', [], 'design.yaml'),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, text: str, args: list[str],
                                          words: str) -> None:
    path = tmp_path / 'design.yaml'
    path.write_text(text)
    done = optimize(path, '--out', tmp_path / 'out', *args)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('optimize: error: '), done.stderr
    assert words in lines[0]
    assert not (tmp_path / 'out').exists()


def test_another_problem_s_folder_is_refused(small: tuple[Path, Path],
                                             tmp_path: Path) -> None:
    _, two = small
    out = tmp_path / 'out'
    shutil.copytree(two, out)
    other = write(tmp_path, SMALL.replace('duration: 40', 'duration: 41'), 'other.yaml')
    done = optimize(other, '--out', out)
    assert done.returncode == 2
    assert 'holds designs judged on other runs (duration was 40.0, now 41.0)' in done.stderr


def test_check_says_what_would_run(tmp_path: Path) -> None:
    done = optimize(write(tmp_path, SMALL, 'design.yaml'), '--out', tmp_path / 'out',
                    '--check')
    assert done.returncode == 0, done.stderr
    assert '6 generations of 10 designs = 60 designs (budget 60), 120 runs' in done.stdout
    assert not (tmp_path / 'out').exists()
