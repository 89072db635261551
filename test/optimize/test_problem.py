"""The optimization file: what it means, and a one-line refusal for every bad entry."""

from __future__ import annotations

import math
from pathlib import Path
import subprocess
import sys
from typing import Mapping

from helpers.files import CONFIG, REPO, SINGLE
from pendimpact_ros.analysis.attractors import default_grid, find_attractors
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.metrics import bare_amplitude
from pendimpact_ros.core.params import load, Params
from pendimpact_ros.optimize.evaluate import evaluate_many, reduce_outcomes
from pendimpact_ros.optimize.problem import load_problem, parse_problem, Problem
import pytest
import yaml

STUDY = CONFIG / 'designs' / 'paper_single_speed_limit.yaml'


def document(**changes: object) -> dict[str, object]:
    """Return a small valid optimization file as a mapping, with ``changes``."""
    doc: dict[str, object] = {
        'base': str(SINGLE), 'duration': 50, 'steady_periods': 5,
        'vary': {'absorber.pendulum_frequency': [0.5, 1.2]},
        'over': {'excitation.frequency': [1.4, 1.6]},
        'minimize': {'metric': 'a_ss', 'reduce': 'max'},
        'constraints': {'impact_speed_max': {'max': 6.0}},
        'seed': 3, 'budget': 40, 'popsize': 5,
    }
    doc.update(changes)
    return {k: v for k, v in doc.items() if v is not None}


def refusal(tmp_path: Path, **changes: object) -> str:
    """Return the ConfigError message of the file with ``changes``, checking its form."""
    with pytest.raises(ConfigError) as caught:
        parse_problem(document(**changes), path=tmp_path / 'design.yaml')
    message = str(caught.value)
    assert '\n' not in message and message.startswith(f'{tmp_path / "design.yaml"}: ')
    return message


def test_the_shipped_study_is_the_issue_s_problem() -> None:
    problem = load_problem(STUDY)
    assert problem.names == ('absorber.pendulum_frequency', 'absorber.mass_ratio')
    assert [(v.low, v.high) for v in problem.variables] == [(0.4, 1.6), (0.02, 0.1)]
    assert len(problem.load_cases) == 21 and problem.case_columns == ('excitation.frequency',)
    assert [c.values[0] for c in problem.load_cases][::10] == [1.3, 1.5, 1.7]
    assert problem.objective.column == 'max(a_ss)' and problem.objective.sense == 'minimize'
    assert [(c.column, c.high) for c in problem.constraints] == [
        ('max(impact_speed_max)', 6.0)]
    assert (problem.seed, problem.budget, problem.duration) == (1, 2000, 300.0)
    # The paper's design is the base, inside the bounds: it starts in the population.
    assert problem.base_design() == (0.75, 0.04) and problem.in_bounds((0.75, 0.04))
    assert problem.base == STUDY.parent / '../paper_single.yaml'


def test_runs_of_a_design_are_the_load_cases_with_its_values(tmp_path: Path) -> None:
    problem = parse_problem(document(), path=tmp_path / 'design.yaml')
    runs = problem.run_values((0.9,))
    assert [r['excitation.frequency'] for r in runs] == [1.4, 1.6]
    assert all(r['absorber.pendulum_frequency'] == 0.9 for r in runs)
    base = Params.from_yaml(SINGLE)
    assert Params(runs[0]) == base.with_overrides({'excitation.frequency': 1.4,
                                                   'absorber.pendulum_frequency': 0.9})


def test_detuning_multiplies_the_runs(tmp_path: Path) -> None:
    problem = parse_problem(document(detuning={'structure.natural_frequency': 0.05}),
                            path=tmp_path / 'design.yaml')
    assert problem.runs_per_design == 6
    lam = [r['structure.natural_frequency'] for r in problem.run_values((0.9,))]
    assert lam == [1.5 * 0.95, 1.5, 1.5 * 1.05] * 2
    # A detuned design variable is detuned around the design's value.
    problem = parse_problem(document(detuning={'absorber.pendulum_frequency': 0.1}),
                            path=tmp_path / 'design.yaml')
    assert [r['absorber.pendulum_frequency'] for r in problem.run_values((0.9,))][:3] == [
        0.9 * 0.9, 0.9, 0.9 * 1.1]


def test_attractors_start_every_run_from_the_scan_grid(tmp_path: Path) -> None:
    problem = parse_problem(document(attractors=9), path=tmp_path / 'design.yaml')
    assert problem.runs_per_design == 2 * 9
    runs = problem.run_values((0.9,))
    labels = problem.run_labels()
    assert [label['start'] for label in labels] == list(range(9)) * 2
    for k in range(0, len(runs), 9):
        # The grid of `analyze attractors`, over the run's own parameters (its
        # pendulum frequency sets the range of the angular speed).
        grid = default_grid(Params(runs[k]), 3).states().reshape(-1, 4)
        assert [r['initial.state'] for r in runs[k:k + 9]] == grid.tolist()
        assert {r['excitation.frequency'] for r in runs[k:k + 9]} == {labels[k][
            'excitation.frequency']}
    assert max(abs(r['initial.state'][3]) for r in runs) == pytest.approx(2 * 0.9)
    # It is part of what the history is valid for, and only when given.
    plain = parse_problem(document(), path=tmp_path / 'design.yaml')
    assert 'attractors' not in plain.describe()
    assert problem.fingerprint() != plain.fingerprint()


def test_attractors_judge_a_design_by_its_worst_motion(tmp_path: Path) -> None:
    # The classical absorber at c = 1, Omega = 1.1: from rest the impactor floats in
    # its cavity (the structure moves as the bare one); from other states it settles on
    # an impacting motion with a larger amplitude (test_continuation has both).
    frequency = 1.1
    period = 2 * math.pi / frequency
    changes = {'base': str(CONFIG / 'paper_classical.yaml'), 'duration': 200 * period,
               'steady_periods': 20, 'vary': {'absorber.mass_ratio': [0.02, 0.2]},
               'over': {'excitation.frequency': [frequency]}, 'constraints': None}
    from_rest = parse_problem(document(**changes), path=tmp_path / 'design.yaml')
    scanned = parse_problem(document(**changes, attractors=16), path=tmp_path / 'd.yaml')
    design = from_rest.base_design()
    rest = judged(from_rest, design)
    worst = judged(scanned, design)
    params = load(CONFIG / 'paper_classical.yaml', [f'excitation.frequency={frequency}'])
    assert rest['max(impacts_per_period)'] == 0.0
    assert rest['max(a_ss)'] == pytest.approx(bare_amplitude(params), rel=1e-6)
    # The worst over the grid is the largest attractor `analyze attractors` finds on it
    # (rest is not a grid state: there every run ends on an impacting motion).
    basins = find_attractors(params, default_grid(params, 4), settle_periods=200)
    assert basins.attractors and all(a.impacts_per_period > 0 for a in basins.attractors)
    largest = max(a.a_ss for a in basins.attractors)
    assert largest > 1.05 * rest['max(a_ss)']
    assert worst['max(a_ss)'] == pytest.approx(largest, rel=1e-3)
    assert worst['min(a_ss)'] == pytest.approx(min(a.a_ss for a in basins.attractors),
                                               rel=1e-3)


def judged(problem: Problem, design: tuple[float, ...]) -> Mapping[str, float]:
    """Return the reduced metrics of ``design``, its runs computed here."""
    (outcomes,) = evaluate_many([problem.tasks(design)], None)
    result = reduce_outcomes(outcomes)
    assert result.ok, result.status
    return result.values


def test_defaults_are_the_worst_case(tmp_path: Path) -> None:
    problem = parse_problem(document(minimize=None, maximize='impact_loss_per_period',
                                     constraints={'a_ss': {'min': 0.1}}),
                            path=tmp_path / 'design.yaml')
    assert problem.objective.column == 'min(impact_loss_per_period)'
    assert problem.constraints[0].column == 'min(a_ss)'
    without = dict(document())
    del without['over']
    assert len(parse_problem(without, path=tmp_path / 'd.yaml').load_cases) == 1


def test_the_fingerprint_ignores_what_only_chooses_designs(tmp_path: Path) -> None:
    path = tmp_path / 'design.yaml'
    first = parse_problem(document(), path=path)
    # Goals, bounds, seed and budget choose designs; a design's metrics stay valid.
    same = parse_problem(document(seed=9, budget=80, constraints=None,
                                  vary={'absorber.pendulum_frequency': [0.6, 1.0]},
                                  minimize={'metric': 'a_max', 'reduce': 'mean'}), path=path)
    assert same.fingerprint() == first.fingerprint()
    for changed in (document(duration=60), document(over={'excitation.frequency': [1.4]}),
                    document(detuning={'structure.damping': 0.1}),
                    document(set={'absorber.restitution': 0.5})):
        assert parse_problem(changed, path=path).fingerprint() != first.fingerprint()


@pytest.mark.parametrize('changes, words', [
    ({'budgte': 3}, "budgte: unknown key (did you mean 'budget'?)"),
    ({'vary': None}, 'vary: expected a mapping of design variables to bounds'),
    ({'vary': {'absorber.pendulum_frequncy': [0.5, 1]}},
     "vary.absorber.pendulum_frequncy: unknown parameter 'absorber.pendulum_frequncy'; did "
     "you mean 'absorber.pendulum_frequency'?"),
    ({'vary': {'absorber.type': [0, 1]}}, 'a design variable is a number'),
    ({'vary': {'absorber.mass_ratio': [0.1, 0.05]}}, 'allowed is low < high'),
    ({'vary': {'absorber.mass_ratio': [0.1]}}, 'expected bounds [low, high]'),
    ({'vary': {'absorber.mass_ratio': [-1, 0.1]}}, 'vary.absorber.mass_ratio: low: '),
    ({'vary': {'sim.publish_rate': [1, 2]}}, 'belongs to the node'),
    ({'vary': {'excitation.frequency': [1, 2]}}, 'both a design variable and a load case'),
    ({'set': {'absorber.pendulum_frequency': 0.7}}, 'both in `set` and in `vary`'),
    ({'over': {'excitation.frequncy': [1.4]}},
     "over.excitation.frequncy: unknown parameter 'excitation.frequncy'"),
    ({'over': {'excitation.frequency': {'start': 1, 'stop': 2}}},
     'over.excitation.frequency: the range lacks num'),
    ({'over': []}, 'over: expected a mapping'),
    ({'minimize': None}, 'give exactly one of minimize and maximize'),
    ({'maximize': 'a_ss'}, 'give exactly one of minimize and maximize'),
    ({'minimize': {'metric': 'a_sss'}}, "unknown metric 'a_sss' (did you mean 'a_ss'?)"),
    ({'minimize': {'metric': 'a_ss', 'reduce': 'median'}}, 'reduce: '),
    ({'constraints': {'impact_speed': {'max': 6}}}, "unknown metric 'impact_speed'"),
    ({'constraints': {'impact_speed_max': {}}}, 'give a limit: max, min or both'),
    ({'constraints': {'impact_speed_max': {'max': 1, 'min': 2}}}, 'no value satisfies both'),
    ({'constraints': {'impact_speed_max': {'limit': 1}}}, "unknown key 'limit'"),
    ({'detuning': {'structure.damping': 1.5}}, 'allowed is a fraction 0 < d < 1'),
    ({'detuning': {'absorber.restitution': 0.8}},
     'gives an invalid run: absorber.restitution = 1.08 is invalid'),
    ({'duration': -1}, 'duration: -1 is invalid'),
    ({'budget': 4}, 'budget: 4 is less than one generation'),
    ({'seed': 'x'}, "seed: 'x' is invalid: allowed is an integer >= 0"),
    ({'tol': -1}, 'tol: -1 is invalid'),
    ({'attractors': 8}, 'attractors: 8 is invalid: allowed is a square k x k'),
    ({'attractors': 1}, 'attractors: 1 is invalid: allowed is a square k x k'),
    ({'attractors': 4096}, 'attractors: 4096 is invalid'),
    ({'attractors': True}, 'attractors: True is invalid'),
    ({'attractors': 4, 'over': {'initial.state': [[0, 0, 1, 0], [0, 0, 2, 0]]}},
     '`over` cannot give initial.state too'),
])
def test_bad_entries_are_refused_in_one_line(tmp_path: Path, changes: dict[str, object],
                                             words: str) -> None:
    assert words in refusal(tmp_path, **changes)


def test_a_missing_base_and_bad_yaml(tmp_path: Path) -> None:
    assert 'base: no parameter file' in refusal(tmp_path, base=str(tmp_path / 'none.yaml'))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('vary: [1, 2\n')
    with pytest.raises(ConfigError) as caught:
        load_problem(bad)
    assert str(bad) in str(caught.value)


def test_every_shipped_design_file_loads() -> None:
    files = sorted((REPO / 'config' / 'designs').glob('*.yaml'))
    assert files
    for path in files:
        assert yaml.safe_load(path.read_text())['budget'] >= 1
        load_problem(path)


def test_the_program_loads_without_the_engine_scipy_or_plots() -> None:
    # Checking a file (--check, a refusal) needs none of them: they load when used.
    script = ('import sys, pendimpact_ros.cli.optimize; print(sorted({n.split(".")[0] for n '
              'in sys.modules} & {"scipy", "matplotlib", "numba", "rclpy", "distributed"}))')
    done = subprocess.run([sys.executable, '-P', '-c', script], capture_output=True,
                          text=True, check=True)
    assert done.stdout.strip() == '[]'
