"""The sweep core: sweep files, tables, resume, and the local backends, in process."""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
import signal
import sys
import textwrap
import types
from typing import Any

from helpers import mcap_readers
from helpers.files import REPO, SINGLE, write
import numpy as np
from pendimpact_ros.core.errors import ConfigError, IntegrationError
from pendimpact_ros.core.metrics import METRIC_NAMES
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import to_nanoseconds_array
from pendimpact_ros.core.simulator import run, Simulator
from pendimpact_ros.sweep import outputs, tasks
from pendimpact_ros.sweep.backends import chunk_size, ForkBackend, SerialBackend
from pendimpact_ros.sweep.bare import bare_columns, bare_runs
from pendimpact_ros.sweep.execution import execute
from pendimpact_ros.sweep.progress import format_duration, Progress
from pendimpact_ros.sweep.results import prepare_output, read_results, ResultsTable
from pendimpact_ros.sweep.schema import DEFAULT_DURATION, DEFAULT_STEADY_PERIODS, load_sweep
from pendimpact_ros.sweep.tasks import format_value, Outcome, parse_value, Task
import pytest


def small(folder: Path, extra: str = '', *, duration: float = 20.0) -> Path:
    """Write a 6-run sweep of the paper's single-stop case."""
    head = textwrap.dedent(f"""\
        base: {SINGLE}
        duration: {duration}
        steady_periods: 3
        vary:
          excitation.frequency: [1.2, 1.5, 1.8]
          absorber.restitution: [0.4, 0.8]
        """)
    return write(folder, head + textwrap.dedent(extra))


# -- parsing ---------------------------------------------------------------------------


def test_vary_is_a_cartesian_product_in_file_order(tmp_path: Path) -> None:
    sweep = load_sweep(small(tmp_path))
    assert sweep.columns == ('excitation.frequency', 'absorber.restitution')
    assert [run.values for run in sweep.runs] == [
        (1.2, 0.4), (1.2, 0.8), (1.5, 0.4), (1.5, 0.8), (1.8, 0.4), (1.8, 0.8)]
    assert [run.index for run in sweep.runs] == list(range(6))
    assert sweep.base == SINGLE
    assert sweep.duration == 20.0 and sweep.steady_periods == 3
    run3 = sweep.runs[3].params
    assert run3['excitation.frequency'] == 1.5 and run3['absorber.restitution'] == 0.8
    # Everything else comes from the base file.
    assert run3 == Params.from_yaml(SINGLE).with_overrides(
        {'excitation.frequency': 1.5, 'absorber.restitution': 0.8})


def test_ranges_linear_and_log(tmp_path: Path) -> None:
    sweep = load_sweep(write(tmp_path, """\
        vary:
          excitation.frequency: {start: 0.5, stop: 2.5, num: 5}
          absorber.mass_ratio: {start: 0.01, stop: 1.0, num: 3, spacing: log}
        """))
    omegas = list(dict.fromkeys(run.values[0] for run in sweep.runs))
    mus = list(dict.fromkeys(run.values[1] for run in sweep.runs))
    assert omegas == [0.5, 1.0, 1.5, 2.0, 2.5]
    assert mus == pytest.approx([0.01, 0.1, 1.0], rel=1e-15)
    assert mus[0] == 0.01 and mus[-1] == 1.0
    assert sweep.log_columns == {'absorber.mass_ratio'}
    assert sweep.base is None
    assert sweep.duration == DEFAULT_DURATION
    assert sweep.steady_periods == DEFAULT_STEADY_PERIODS


def test_base_is_relative_to_the_sweep_file(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / 'configs').mkdir()
    (tmp_path / 'sweeps').mkdir()
    (tmp_path / 'configs' / 'mine.yaml').write_text(
        'pendimpact_sim:\n  ros__parameters:\n    absorber:\n      mass_ratio: 0.07\n')
    path = write(tmp_path / 'sweeps', """\
        base: ../configs/mine.yaml
        set: {absorber: {restitution: 0.5}}
        vary: {excitation.frequency: [1.0]}
        """)
    monkeypatch.chdir('/')  # the base is found from the file, not the working directory
    sweep = load_sweep(path)
    params = sweep.runs[0].params
    assert params['absorber.mass_ratio'] == 0.07 and params['absorber.restitution'] == 0.5


def test_sets_combine_with_vary(tmp_path: Path) -> None:
    sweep = load_sweep(write(tmp_path, """\
        set: {absorber.clearance_angle: 0.05}
        vary:
          absorber.mass_ratio: [0.02, 0.04]
        sets:
          - {absorber.type: single}
          - {absorber.type: double, absorber.restitution: 0.5}
        """))
    assert sweep.columns == ('absorber.mass_ratio', 'absorber.type', 'absorber.restitution')
    assert [run.values for run in sweep.runs] == [
        (0.02, 'single', 0.6), (0.04, 'single', 0.6),
        (0.02, 'double', 0.5), (0.04, 'double', 0.5)]
    assert all(run.params['absorber.clearance_angle'] == 0.05 for run in sweep.runs)


def test_sets_alone(tmp_path: Path) -> None:
    sweep = load_sweep(write(tmp_path, """\
        sets:
          - {excitation.frequency: 1}
          - {excitation.frequency: 2, absorber: {type: classical}}
        """))
    assert sweep.columns == ('excitation.frequency', 'absorber.type')
    # The integer 1 is the float parameter's 1.0; the first set keeps the default type.
    assert [run.values for run in sweep.runs] == [(1.0, 'single'), (2.0, 'classical')]


def test_numbers_read_as_in_parameter_files(tmp_path: Path) -> None:
    # YAML 1.1 makes 1e-10 a string; a ROS 2 parameter file, and so a sweep file, a number.
    sweep = load_sweep(write(tmp_path, """\
        set: {model.rtol: 1e-10}
        vary:
          model.atol: [1e-12, 1E-13]
          absorber.mass_ratio: {start: 1e-2, stop: 4e-2, num: 2}
        """))
    assert sweep.common['model.rtol'] == 1e-10
    assert [run.values for run in sweep.runs] == [
        (1e-12, 0.01), (1e-12, 0.04), (1e-13, 0.01), (1e-13, 0.04)]


BAD_FILES = [
    # (the file's text, words its error must contain: the key and the reason)
    ('vary: {excitation.frequency: [1.0]}\nsteady_period: 3\n',
     ['steady_period: unknown key', "did you mean 'steady_periods'"]),
    ('vary: {absorber.restitutoin: [0.5]}\n',
     ['vary.absorber.restitutoin', "did you mean 'absorber.restitution'"]),
    ('set: {absorber.mass_ration: 0.1}\nvary: {excitation.frequency: [1.0]}\n',
     ['set: unknown parameter', "did you mean 'absorber.mass_ratio'"]),
    ('sets: [{excitation.frequency: 1.0}, {excitaton.frequency: 2.0}]\n',
     ['sets[1]: unknown parameter', "'excitation.frequency'"]),
    ('vary: {excitation.frequency: {start: 1, stop: 2, num: 0}}\n',
     ['vary.excitation.frequency: num: 0 is invalid', 'integer >= 1']),
    ('vary: {excitation.frequency: {start: 1, stop: 2, num: 2.5}}\n',
     ['vary.excitation.frequency: num: 2.5 is invalid']),
    ('vary: {excitation.frequency: {start: 1, stop: 1, num: 5}}\n',
     ['vary.excitation.frequency', 'start and stop are both 1']),
    ('vary: {excitation.frequency: {start: 0, stop: 2, num: 5, spacing: log}}\n',
     ['vary.excitation.frequency', 'log range needs start > 0']),
    ('vary: {excitation.frequency: {start: 1, stop: 2, step: 0.1}}\n',
     ['vary.excitation.frequency', "unknown range key 'step'"]),
    ('vary: {excitation.frequency: {start: 1, stop: 2}}\n',
     ['vary.excitation.frequency', 'the range lacks num']),
    ('vary: {excitation.frequency: {start: 1, stop: 2, num: 3, spacing: cubic}}\n',
     ['vary.excitation.frequency: spacing', 'linear or log']),
    ('vary: {absorber.restitution: {start: 0.5, stop: 1.5, num: 3}}\n',
     ['vary.absorber.restitution: stop', 'absorber.restitution = 1.5 is invalid',
      'in [0, 1]']),
    ('vary: {absorber.type: {start: 0, stop: 1, num: 2}}\n',
     ['vary.absorber.type', 'a range needs a numeric parameter']),
    ('vary: {absorber.restitution: [0.5, high]}\n',
     ['vary.absorber.restitution[1]', "'high' is invalid"]),
    ('vary: {absorber.restitution: []}\n', ['vary.absorber.restitution', 'empty']),
    ('vary: {absorber.restitution: 0.5}\n',
     ['vary.absorber.restitution', 'a single value belongs in `set`']),
    ('vary: {absorber.restitution: [0.5, 0.5]}\n',
     ['vary.absorber.restitution', '0.5 is given more than once']),
    ('vary: {absorber.type: [single, triple]}\n',
     ['vary.absorber.type[1]', "one of 'none', 'single'"]),
    ('duration: long\nvary: {absorber.restitution: [0.5]}\n',
     ['duration: ', "'long' is invalid", '> 0 [s]']),
    ('duration: -5\nvary: {absorber.restitution: [0.5]}\n', ['duration: -5 is invalid']),
    ('steady_periods: 2.5\nvary: {absorber.restitution: [0.5]}\n',
     ['steady_periods: 2.5 is invalid', 'integer >= 1']),
    ('set: {absorber.restitution: 0.5}\nvary: {absorber.restitution: [0.4, 0.6]}\n',
     ['vary.absorber.restitution', 'both in `set` and in `vary`']),
    ('vary: {absorber.restitution: [0.5]}\nsets: [{absorber.restitution: 0.4}]\n',
     ['sets[0].absorber.restitution', 'also in `vary`']),
    ('set: {sim.real_time_factor: 0}\nvary: {absorber.restitution: [0.5]}\n',
     ['set.sim.real_time_factor', 'belongs to the node']),
    ('base: no_such.yaml\nvary: {absorber.restitution: [0.5]}\n',
     ['base: no parameter file', 'no_such.yaml']),
    ('vary: {absorber.restitution: [0.5]}\nvary: {absorber.mass_ratio: [0.1]}\n',
     ["'vary' is given twice (line 2)"]),
    ('vary: {absorber.restitution: [0.5\n', ['not valid YAML']),
    ('set: {absorber.restitution: 0.5}\n', ['nothing to sweep']),
    ('- 1\n- 2\n', ['expected a mapping']),
    ('sets: [{initial.state: [0, 0, -0.1, 0]}]\n',
     ['run 0', 'initial.state', 'single stop needs the pendulum angle']),
    ('vary: {absorber.type: [single, double]}\nsets: [{}, {}]\n',
     ['runs 0 and 2 are the same parameter set']),
    ('vary: {absorber.restitution: [0.5]}\nrecord: runs/same.mcap\n',
     ['record: ', 'gives every run the same file']),
    ('vary: {absorber.restitution: [0.5]}\nrecord: runs/{index}.bag\n',
     ['record: ', 'must end in .mcap']),
    ('vary: {absorber.restitution: [0.5]}\nrerun: runs/{name}.rrd\n',
     ['rerun: ', 'not a valid pattern']),
]


@pytest.mark.parametrize('text, words', BAD_FILES)
def test_bad_files_are_refused_with_file_key_and_reason(tmp_path: Path, text: str,
                                                        words: list[str]) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as caught:
        load_sweep(path)
    message = str(caught.value)
    assert message.startswith(f'{path}: '), message
    for word in words:
        assert word in message, message


def test_missing_sweep_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match='cannot read the sweep file'):
        load_sweep(tmp_path / 'nothing.yaml')


# -- per-run output hooks -----------------------------------------------------------


def test_outputs_need_their_writer(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(outputs.OUTPUT_WRITERS, 'record',
                        ('pendimpact_ros.no_such_recorder', 'Recorder', '.mcap', 'record'))
    path = small(tmp_path, 'record: true\n')
    with pytest.raises(ConfigError) as caught:
        load_sweep(path)
    assert str(caught.value).startswith(f'{path}: record: ')
    assert 'not available' in str(caught.value)
    assert 'pendimpact_ros.no_such_recorder' in str(caught.value)
    monkeypatch.setitem(outputs.OUTPUT_WRITERS, 'rerun', ('json', 'Visualiser', '.rrd', 'viz'))
    with pytest.raises(ConfigError, match='rerun: per-run .rrd files are not available: '
                                          'json has no Visualiser'):
        load_sweep(small(tmp_path, 'rerun: true\n'))
    # A writer whose imports are missing names the extra that brings them.
    monkeypatch.setitem(outputs.OUTPUT_WRITERS, 'rerun',
                        ('pendimpact_ros.viz.visualiser', 'Visualiser', '.rrd', 'viz'))
    monkeypatch.setitem(sys.modules, 'rerun', None)      # as if rerun-sdk were absent
    monkeypatch.delitem(sys.modules, 'pendimpact_ros.viz.visualiser', raising=False)
    with pytest.raises(ConfigError, match=r"needs the 'viz' extra, and rerun cannot be "
                                          r"imported here: pip install '\.\[viz\]'"):
        load_sweep(small(tmp_path, 'rerun: true\n'))


class FakeRecorder:
    """Stands for pendimpact_ros.recording.recorder.Recorder, writing down what it is given."""

    made: list[tuple[Path, float, float, int]] = []

    def __init__(self, path: Path, params: Params, *, overwrite: bool,
                 sample_rate: float) -> None:
        self.entry = [path, params['excitation.frequency'], sample_rate, 0]
        assert overwrite

    def record_output(self, output: Any) -> None:
        self.entry[3] += len(output.samples)

    def close(self) -> None:
        FakeRecorder.made.append(tuple(self.entry))  # type: ignore[arg-type]


def test_outputs_go_to_the_writer_per_run(tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    module = types.ModuleType('fake_recorder')
    module.Recorder = FakeRecorder  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, 'fake_recorder', module)
    monkeypatch.setattr(outputs.importlib.util, 'find_spec', lambda name: object())
    monkeypatch.setitem(outputs.OUTPUT_WRITERS, 'record',
                        ('fake_recorder', 'Recorder', '.mcap', 'record'))
    FakeRecorder.made.clear()
    sweep = load_sweep(small(tmp_path, 'record: runs/r{index:02d}.mcap\n'))
    summary = execute(sweep, tmp_path / 'out', SerialBackend(), bare=False)
    assert summary.failed == 0
    made = FakeRecorder.made
    assert [m[0] for m in made] == [tmp_path / 'out' / 'runs' / f'r{i:02d}.mcap'
                                    for i in range(6)]
    assert (tmp_path / 'out' / 'runs').is_dir()
    assert made[2][1] == 1.5
    # Sampled at sim.publish_rate (100 Hz) for 20 s.
    assert all(m[2] == 100.0 and m[3] == 2001 for m in made)


def test_record_writes_an_mcap_per_run(tmp_path: Path) -> None:
    sweep = load_sweep(small(tmp_path, 'record: true\n', duration=5.0))
    summary = execute(sweep, tmp_path / 'out', SerialBackend(), bare=False)
    assert summary.failed == 0, [row['status'] for row in read_results(
        tmp_path / 'out' / 'results.csv').rows]
    for index in range(6):
        data = (tmp_path / 'out' / 'runs' / f'{index:04d}.mcap').read_bytes()
        assert data[:8] == b'\x89MCAP0\r\n' and data[-8:] == b'\x89MCAP0\r\n'


def test_a_failed_run_records_what_it_simulated(tmp_path: Path) -> None:
    # Explicit Euler with lambda dt = 10 is unstable: the run fails after ~30 s, and its
    # log holds the samples up to the failure, those the engine's error carries.
    diverging = {'model.integrator': 'euler', 'model.euler_step': 0.1,
                 'structure.natural_frequency': 100.0}
    path = write(tmp_path, f"""\
        base: {SINGLE}
        duration: 100
        steady_periods: 3
        record: true
        sets:
          - {{model.integrator: euler, model.euler_step: 0.1,
             structure.natural_frequency: 100.0}}
        """)
    summary = execute(load_sweep(path), tmp_path / 'out', SerialBackend(), bare=False)
    assert summary.failed == 1
    params = Params.from_yaml(SINGLE).with_overrides(diverging)
    with pytest.raises(IntegrationError) as caught:
        Simulator(params, sample_rate=params['sim.publish_rate']).run(100.0, steady_periods=3)
    expected = caught.value.output.samples
    assert len(expected) > 100
    content = mcap_readers.read_rosbags(tmp_path / 'out' / 'runs' / '0000.mcap')
    assert content.times['/joint_states'] == to_nanoseconds_array(expected.t).tolist()


# -- values, tables and resume ------------------------------------------------------


@pytest.mark.parametrize('name, value', [
    ('excitation.frequency', 0.1 + 0.2), ('excitation.frequency', 1e-8),
    ('absorber.type', 'classical'), ('sim.publish_clock', True),
    ('initial.state', (0.0, 0.1, 1e-3, -2.5)),
])
def test_values_round_trip_exactly(name: str, value: Any) -> None:
    assert parse_value(name, format_value(value)) == value


def test_results_table_appends_and_sorts_when_complete(tmp_path: Path) -> None:
    sweep = load_sweep(small(tmp_path))
    table = ResultsTable(tmp_path / 'r.csv', sweep.columns, sweep.runs)
    for index in (4, 1, 0, 5, 2):
        table.append(Outcome('results', index, tuple(range(7)), 'ok'))
    table.flush()
    table.close()
    lines = (tmp_path / 'r.csv').read_text().splitlines()
    # Not complete: in the order the runs finished.
    assert [line.split(',')[:2] for line in lines[1:]] == [
        ['1.8', '0.4'], ['1.2', '0.8'], ['1.2', '0.4'], ['1.8', '0.8'], ['1.5', '0.4']]
    again = ResultsTable(tmp_path / 'r.csv', sweep.columns, sweep.runs)
    assert [run.index for run in again.pending] == [3]
    again.append(Outcome('results', 3, None, 'it blew up, badly'))
    again.close()
    table_read = read_results(tmp_path / 'r.csv')
    assert table_read.columns == sweep.columns
    assert [(row['excitation.frequency'], row['absorber.restitution'])
            for row in table_read.rows] == [run.values for run in sweep.runs]
    failed = table_read.rows[3]
    assert failed['status'] == 'it blew up, badly'
    assert all(math.isnan(failed[name]) for name in METRIC_NAMES)


def test_a_row_cut_short_is_dropped(tmp_path: Path) -> None:
    sweep = load_sweep(small(tmp_path))
    path = tmp_path / 'r.csv'
    table = ResultsTable(path, sweep.columns, sweep.runs)
    table.append(Outcome('results', 0, tuple(range(7)), 'ok'))
    table.close()
    with open(path, 'a') as f:
        f.write('1.2,0.8,0.123')  # a kill in the middle of a row
    again = ResultsTable(path, sweep.columns, sweep.runs)
    assert sorted(again.done) == [0]
    assert path.read_text().endswith('ok\n')


def test_rows_of_another_sweep_are_refused(tmp_path: Path) -> None:
    sweep = load_sweep(small(tmp_path))
    path = tmp_path / 'r.csv'
    with open(path, 'w', newline='') as f:
        writer = csv.writer(f, lineterminator='\n')
        writer.writerow([*sweep.columns, *METRIC_NAMES, 'status'])
        writer.writerow(['1.3', '0.4', *['1.0'] * len(METRIC_NAMES), 'ok'])
    with pytest.raises(ConfigError, match=r'r.csv:2: the row excitation.frequency = 1.3'):
        ResultsTable(path, sweep.columns, sweep.runs)
    path.write_text('a,b,status\n')
    with pytest.raises(ConfigError, match='its columns'):
        ResultsTable(path, sweep.columns, sweep.runs)


def test_output_folder_of_another_sweep_is_refused(tmp_path: Path) -> None:
    out = tmp_path / 'out'
    prepare_output(out, load_sweep(small(tmp_path)))
    # More points: the old rows stay valid.
    more = small(tmp_path).read_text().replace('[0.4, 0.8]', '[0.4, 0.8, 0.9]')
    prepare_output(out, load_sweep(write(tmp_path, more, 'more.yaml')))
    longer = small(tmp_path).read_text().replace('duration: 20.0', 'duration: 30')
    with pytest.raises(ConfigError, match='duration was 20.0, now 30.0'):
        prepare_output(out, load_sweep(write(tmp_path, longer, 'longer.yaml')))
    heavier = small(tmp_path, 'set: {absorber.mass_ratio: 0.05}\n')
    with pytest.raises(ConfigError, match='absorber.mass_ratio was 0.04, now 0.05'):
        prepare_output(out, load_sweep(heavier))
    with pytest.raises(ConfigError, match='mode was'):
        prepare_output(out, load_sweep(small(tmp_path)), mode='live')
    stranger = tmp_path / 'stranger'
    stranger.mkdir()
    (stranger / 'results.csv').write_text('x\n')
    with pytest.raises(ConfigError, match='not written by sweep'):
        prepare_output(stranger, load_sweep(small(tmp_path)))


# -- running ------------------------------------------------------------------------


def test_metrics_equal_direct_runs(tmp_path: Path) -> None:
    sweep = load_sweep(small(tmp_path))
    execute(sweep, tmp_path / 'out', SerialBackend(), bare=False)
    table = read_results(tmp_path / 'out' / 'results.csv')
    for run_, row in zip(sweep.runs, table.rows):
        direct = run(run_.params, 20.0, steady_periods=3).metrics.to_dict()
        # NaN (a metric of compliant contacts, with rigid stops) is not equal to itself.
        table_metrics = {name: row[name] for name in METRIC_NAMES}
        assert table_metrics == pytest.approx(direct, rel=0, abs=0, nan_ok=True)
        assert row['status'] == 'ok'


def test_fork_backend_gives_the_serial_table(tmp_path: Path) -> None:
    sweep = load_sweep(small(tmp_path))
    serial = execute(sweep, tmp_path / 'serial', SerialBackend())
    forked = execute(sweep, tmp_path / 'forked', ForkBackend(2), preload=True)
    assert serial.ran == forked.ran == 6 and forked.complete
    for name in ('results.csv', 'bare.csv'):
        assert (tmp_path / 'serial' / name).read_bytes() == (
            tmp_path / 'forked' / name).read_bytes()


def test_a_failing_set_is_a_row_and_the_sweep_goes_on(tmp_path: Path) -> None:
    # The paper's Euler scheme with a 0.1 s step on a stiff structure diverges.
    path = small(tmp_path, """\
        sets:
          - {}
          - {model.integrator: euler, model.euler_step: 0.1,
             structure.natural_frequency: 100.0}
        """)
    sweep = load_sweep(path)
    summary = execute(sweep, tmp_path / 'out', ForkBackend(2), bare=False)
    assert summary.ran == 12 and summary.failed == 6 and summary.complete
    rows = read_results(tmp_path / 'out' / 'results.csv').rows
    assert [row['status'] == 'ok' for row in rows] == [True] * 6 + [False] * 6
    assert 'the state became non-finite' in rows[-1]['status']


def test_a_worker_that_dies_is_replaced(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = tasks.run_task

    def deadly(task: Task) -> Outcome:
        if task.index == 3:
            os.kill(os.getpid(), signal.SIGKILL)
        return real(task)

    # The forked workers inherit the patched module.
    monkeypatch.setattr(tasks, 'run_task', deadly)
    sweep = load_sweep(small(tmp_path))
    summary = execute(sweep, tmp_path / 'out', ForkBackend(2), bare=False)
    rows = read_results(tmp_path / 'out' / 'results.csv').rows
    assert summary.ran == 6
    assert [row['status'] for row in rows].count('ok') == 5
    assert rows[3]['status'] == 'the worker process died during this run (signal 9)'


def test_bare_runs_share_absorber_variations(tmp_path: Path) -> None:
    sweep = load_sweep(small(tmp_path))
    bare = bare_runs(sweep)
    assert bare_columns(sweep) == ('excitation.frequency',)
    assert [run.values for run in bare] == [(1.2,), (1.5,), (1.8,)]
    assert all(run.params.absorber_type == 'none' for run in bare)
    execute(sweep, tmp_path / 'out', SerialBackend())
    rows = read_results(tmp_path / 'out' / 'bare.csv').rows
    direct = run(bare[1].params, 20.0, steady_periods=3).metrics
    assert rows[1]['a_max'] == direct.a_max


def test_the_formulation_does_not_make_another_bare_run(tmp_path: Path) -> None:
    sweep = load_sweep(small(tmp_path, 'sets: [{model.formulation: exact}, '
                                       '{model.formulation: paper}]\n'))
    assert len(sweep) == 12
    assert [run.values for run in bare_runs(sweep)] == [(1.2,), (1.5,), (1.8,)]


def test_chunks_are_few_and_not_too_big() -> None:
    assert chunk_size(1005, 2) == 32
    assert chunk_size(100, 2) == 4
    assert chunk_size(3, 8) == 1


def test_progress_bar_on_a_terminal_only(tmp_path: Path) -> None:
    stream = io.StringIO()
    progress = Progress(10, stream=stream, live=True)
    progress.update([Outcome('results', i, None, 'ok') for i in range(4)])
    progress.update([Outcome('results', 4, None, 'bad')])
    text = stream.getvalue()
    assert '4/10 runs' in text and 'runs/s' in text and 'left' in text
    progress._drawn = 0.0
    progress.update([Outcome('results', 5, None, 'bad')])
    assert '6/10 runs, 2 failed' in stream.getvalue()
    quiet = io.StringIO()
    Progress(10, stream=quiet, live=False).update(
        [Outcome('results', 0, None, 'ok')])
    assert quiet.getvalue() == ''


def test_format_duration() -> None:
    assert format_duration(2.44) == '2.4 s'
    assert format_duration(190) == '3 min 10 s'
    assert format_duration(3900) == '1 h 05 min'
    assert format_duration(math.inf) == '?'


def test_fig7_file_as_shipped() -> None:
    sweep = load_sweep(REPO / 'config' / 'sweeps' / 'fig7_frequency.yaml')
    assert len(sweep) == 1005
    assert sweep.columns == ('excitation.frequency', 'absorber.pendulum_frequency')
    omegas = sorted({run.values[0] for run in sweep.runs})
    assert omegas[0] == 0.5 and omegas[-1] == 2.5 and len(omegas) == 201
    assert np.allclose(np.diff(omegas), 0.01)
    params = sweep.runs[0].params
    assert params['absorber.type'] == 'single'
    assert params['absorber.mass_ratio'] == 0.04 and params['absorber.restitution'] == 0.6
    assert sweep.duration == 300.0


SHIPPED = sorted(p.name for p in (REPO / 'config' / 'sweeps').glob('*.yaml'))


@pytest.mark.parametrize('name', SHIPPED)
def test_shipped_sweep_files_are_valid(name: str) -> None:
    # Their run counts are checked against docs/sweeps.md in test/docs/test_sweeps_doc.py.
    sweep = load_sweep(REPO / 'config' / 'sweeps' / name)
    assert sweep.title
    assert len(sweep) > 0
