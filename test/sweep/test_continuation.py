"""A sweep file's ``continuation:``: the branches of ``analyze continuation``, from a file."""

from __future__ import annotations

from pathlib import Path
import subprocess

from helpers.files import CONFIG, write
from helpers.installed import program
from pendimpact_ros.analysis import continuation as cont
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.params import load
from pendimpact_ros.sweep.continuation import run_continuation
from pendimpact_ros.sweep.schema import load_sweep
import pytest

CLASSICAL = CONFIG / 'paper_classical.yaml'

SMALL = f"""\
    base: {CLASSICAL}
    continuation: both
    settle_periods: 40
    steady_periods: 8
    vary:
      excitation.frequency: [1.3, 1.1, 1.2]
    """


def test_the_file_gives_the_points_of_the_analysis(tmp_path: Path) -> None:
    sweep = load_sweep(write(tmp_path, SMALL))
    assert (sweep.continuation, sweep.settle_periods, sweep.steady_periods) == ('both', 40, 8)
    points = run_continuation(sweep, tmp_path / 'out', plots=False)
    # The same as the analysis run directly on the base: the values sorted, up then down
    # from where the way up ended.
    direct = cont.continuation(load(CLASSICAL), 'excitation.frequency', [1.1, 1.2, 1.3],
                               direction='both', settle_periods=40, steady_periods=8)
    assert [(p.value, p.direction) for p in points] == [
        (1.1, 'up'), (1.2, 'up'), (1.3, 'up'), (1.3, 'down'), (1.2, 'down'), (1.1, 'down')]
    for mine, theirs in zip(points, direct):
        assert (mine.a_ss, mine.period, mine.jump) == (theirs.a_ss, theirs.period,
                                                       theirs.jump)
        assert (mine.strobe == theirs.strobe).all()
    assert (tmp_path / 'out' / 'continuation.csv').exists()
    assert not (tmp_path / 'out' / 'results.csv').exists()


def test_the_sweep_program_writes_what_analyze_writes(tmp_path: Path) -> None:
    path = write(tmp_path, SMALL.replace('[1.3, 1.1, 1.2]', '{start: 1.1, stop: 1.3, num: 3}'))
    swept = subprocess.run([str(program('sweep')), str(path), '--out', str(tmp_path / 's'),
                            '--no-plots'], capture_output=True, text=True, timeout=120,
                           check=False)
    assert swept.returncode == 0, swept.stderr
    assert 'continuation both over 3 values of excitation.frequency: 6 points' in (
        swept.stderr)
    analyzed = subprocess.run(
        [str(program('analyze')), 'continuation', str(CLASSICAL), '--vary',
         'excitation.frequency=1.1:1.3:3', '--settle-periods', '40', '--steady-periods', '8',
         '--out', str(tmp_path / 'a'), '--no-plots'],
        capture_output=True, text=True, timeout=120, check=False)
    assert analyzed.returncode == 0, analyzed.stderr
    assert (tmp_path / 's' / 'continuation.csv').read_bytes() == (
        tmp_path / 'a' / 'continuation.csv').read_bytes()
    # Its points follow each other: no workers to choose.
    refused = subprocess.run([str(program('sweep')), str(path), '--out', str(tmp_path / 'j'),
                              '--jobs', '2'], capture_output=True, text=True, timeout=60,
                             check=False)
    assert refused.returncode == 2 and 'one after the other' in refused.stderr
    assert not (tmp_path / 'j').exists()


@pytest.mark.parametrize('changes, words', [
    ('continuation: sideways', "continuation: 'sideways' is invalid: allowed is up, down"),
    ('vary: {excitation.frequency: [1, 2], absorber.mass_ratio: [0.1, 0.2]}',
     'a continuation steps one parameter'),
    ('sets: [{absorber.restitution: 0.5}]', 'a continuation steps one parameter'),
    ('duration: 100', 'continuation: duration: not for a continuation'),
    ('record: true', 'continuation: record: not for a continuation'),
    ('vary: {model.rtol: [1.0e-9, 1.0e-8]}', 'model.rtol cannot vary along a continuation'),
    ('steady_periods: 50', 'steady_periods: 50 is invalid: allowed is at most '
                           'settle_periods = 40'),
    ('settle_periods: 0', 'settle_periods: 0 is invalid'),
])
def test_what_a_continuation_cannot_do_is_refused(tmp_path: Path, changes: str,
                                                  words: str) -> None:
    key = changes.split(':')[0]
    lines = [line for line in SMALL.splitlines()
             if not line.strip().startswith(key + ':') and not (
                 key == 'vary' and line.startswith('      '))]
    text = '\n'.join(lines) + '\n    ' + changes + '\n'
    with pytest.raises(ConfigError) as caught:
        load_sweep(write(tmp_path, text))
    assert words in str(caught.value) and '\n' not in str(caught.value)


def test_settle_periods_without_continuation_is_refused(tmp_path: Path) -> None:
    text = SMALL.replace('    continuation: both\n', '')
    with pytest.raises(ConfigError, match='settle_periods: goes with `continuation`'):
        load_sweep(write(tmp_path, text))


def test_the_shipped_hysteresis_file_is_a_continuation() -> None:
    sweep = load_sweep(CONFIG / 'sweeps' / 'classical_hysteresis.yaml')
    assert sweep.continuation == 'both' and sweep.columns == ('excitation.frequency',)
    assert len(sweep) == 51
