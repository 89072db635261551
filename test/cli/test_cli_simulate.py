"""The installed ``simulate`` program, run as a user runs it."""

from __future__ import annotations

import json
import math
from pathlib import Path
import subprocess

from helpers import mcap_readers
from helpers.installed import program
import numpy as np
from pendimpact_ros.core.errors import IntegrationError
from pendimpact_ros.core.metrics import bare_amplitude, METRIC_NAMES
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import to_nanoseconds_array
from pendimpact_ros.core.simulator import run, Simulator
import pytest

REPO = Path(__file__).resolve().parents[2]


def simulate(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """Run the installed ``simulate`` with ``args``."""
    return subprocess.run([str(program('simulate')), *args], capture_output=True, text=True,
                          timeout=timeout, check=False)


@pytest.mark.parametrize('config', ['paper_single', 'paper_double', 'paper_classical', 'bare'])
def test_json_metrics_equal_the_engine(config: str) -> None:
    path = REPO / 'config' / f'{config}.yaml'
    done = simulate(str(path), '--duration', '120', '--steady-periods', '10', '--json')
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    direct = run(Params.from_yaml(path), 120.0, steady_periods=10).metrics.to_dict()
    assert list(report)[:len(METRIC_NAMES)] == list(METRIC_NAMES)
    for name in METRIC_NAMES:
        # JSON has no NaN: a metric that does not apply (rigid stops) is null.
        expected = None if math.isnan(direct[name]) else direct[name]
        assert report[name] == expected, name
    assert report['status'] == 'ok' and report['absorber'] == Params.from_yaml(path).absorber_type


def test_set_overrides_the_file_and_table_output() -> None:
    done = simulate(str(REPO / 'config' / 'bare.yaml'), '--set', 'excitation.frequency=2.5',
                    '--duration', '500', '--steady-periods', '10')
    assert done.returncode == 0, done.stderr
    rows = dict(line.split()[:2] for line in done.stdout.splitlines()
                if line.split() and line.split()[0] in METRIC_NAMES)
    amp = bare_amplitude(Params({'absorber.type': 'none', 'excitation.frequency': 2.5}))
    assert float(rows['a_ss']) == pytest.approx(amp, rel=1e-6)


def test_without_config_runs_the_papers_default_case() -> None:
    done = simulate('--duration', '60', '--json')
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)['absorber'] == 'single'


@pytest.mark.parametrize('args, words', [
    (['--set', 'absorber.restitution=1.5'], 'absorber.restitution = 1.5 is invalid'),
    (['--set', 'absorber.restitutio=0.5'], "did you mean 'absorber.restitution'"),
    (['--set', 'absorber.restitution'], 'NAME=VALUE'),
    (['--duration', '-1'], '--duration -1.0 is invalid'),
    (['--duration', 'nan'], '--duration nan is invalid'),
    (['--duration', 'soon'], "invalid float value: 'soon'"),
    (['--steady-periods', '0'], 'steady_periods = 0 is invalid'),
    (['/nonexistent/params.yaml'], 'cannot read the parameter file'),
    (['--set', 'initial.state=[0, 0, -0.1, 0]'], 'single stop needs the pendulum angle'),
    (['--set', 'absorber.type=triple'], "one of 'none', 'single', 'double', 'classical'"),
    (['--no-such-option'], 'unrecognized arguments'),
])
def test_bad_input_is_one_line_and_exit_code_2(args: list[str], words: str) -> None:
    done = simulate(*args, timeout=60)
    assert done.returncode == 2
    assert done.stdout == ''
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('simulate: error: '), done.stderr
    assert words in lines[0]
    assert 'Traceback' not in done.stderr


def test_bad_yaml_file(tmp_path: Path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('pendimpact_sim:\n  ros__parameters:\n    structure: {mass: [1, 2}\n')
    done = simulate(str(bad), timeout=60)
    assert done.returncode == 2 and 'not valid YAML' in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_help_and_version() -> None:
    done = simulate('--help', timeout=60)
    assert done.returncode == 0
    for name in METRIC_NAMES:
        assert name in done.stdout
    version = simulate('--version', timeout=60)
    assert version.returncode == 0 and version.stdout.startswith('simulate ')


def test_nan_metrics_are_json_null_not_invalid_json() -> None:
    # A run shorter than the window still gives valid JSON.
    done = simulate('--set', 'absorber.type=none', '--duration', '1e-3', '--json', timeout=60)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert all(v is None or (isinstance(v, (int, float)) and math.isfinite(v))
               for k, v in report.items() if k in METRIC_NAMES)


def test_a_failed_run_exits_1_and_records_what_it_simulated(tmp_path: Path) -> None:
    # Explicit Euler with lambda dt = 10 is unstable: the state overflows after ~30 s.
    values = {'model.integrator': 'euler', 'model.euler_step': 0.1,
              'structure.natural_frequency': 100.0}
    log = tmp_path / 'run.mcap'
    done = simulate(*[a for k, v in values.items() for a in ('--set', f'{k}={v}')],
                    '--duration', '100', '--record', str(log))
    assert done.returncode == 1, done.stderr
    assert 'the state became non-finite' in done.stderr
    # The same run in this process: the log holds the samples its error carries.
    with pytest.raises(IntegrationError) as caught:
        Simulator(Params(values), sample_rate=100.0).run(100.0)
    expected = caught.value.output.samples
    assert 0 < len(expected) < 100 * 100
    content = mcap_readers.read_rosbags(log)
    assert content.times['/joint_states'] == to_nanoseconds_array(expected.t).tolist()
    positions = [m.position[0] for m in content.messages['/joint_states']]
    np.testing.assert_array_equal(positions, expected.x)
