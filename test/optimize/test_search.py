"""The search finds known optima; the feasibility rules and the detuning mean what they say."""

from __future__ import annotations

import math
from pathlib import Path

from helpers.files import SINGLE, write
import numpy as np
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import run
from pendimpact_ros.optimize.evaluate import DesignResult
from pendimpact_ros.optimize.history import History, HISTORY_FILE, prepare_output
from pendimpact_ros.optimize.problem import load_problem, METRIC_COLUMNS, Problem
from pendimpact_ros.optimize.search import Evaluator, FAILED_ENERGY, judge, optimize, Optimum


def solve(tmp_path: Path, text: str) -> tuple[Problem, Optimum]:
    """Optimize the file ``text`` in this process, its history in ``tmp_path``/out."""
    problem = load_problem(write(tmp_path, text, 'design.yaml'))
    out = tmp_path / 'out'
    prepare_output(out, problem)
    history = History(out / HISTORY_FILE, problem.names)
    try:
        return problem, optimize(problem, Evaluator(problem, history, None))
    finally:
        history.close()


def test_the_feasibility_rules_order_designs(tmp_path: Path) -> None:
    problem = load_problem(write(tmp_path, f"""\
        base: {SINGLE}
        vary: {{absorber.mass_ratio: [0.01, 0.1]}}
        minimize: a_ss
        constraints: {{impact_speed_max: {{max: 6.0}}, a_max: {{max: 2.0}}}}
        budget: 15
        """, 'design.yaml'))

    def energy(a_ss: float, speed: float, a_max: float = 1.0) -> float:
        values = dict.fromkeys(METRIC_COLUMNS, 0.0)
        values.update({'max(a_ss)': a_ss, 'max(impact_speed_max)': speed,
                       'max(a_max)': a_max})
        return judge(problem, (0.05,), DesignResult(values)).energy

    # Feasible designs by their objective, however large; all before any infeasible one.
    feasible = [energy(a, 5.0) for a in (0.0, 0.5, 3.0, 1e3, 1e6)]
    assert feasible == sorted(feasible) and len(set(feasible)) == 5 and feasible[-1] < 1.0
    # Infeasible ones by their total relative violation, whatever their objective:
    # 6.6 m/s is 10 % over its limit, 6.3 m/s and a_max = 2.1 m each 5 % over theirs.
    assert energy(0.1, 6.6) == energy(9.0, 6.6) and math.isclose(energy(0.1, 6.6), 1.1)
    assert feasible[-1] < energy(9.0, 6.3) < energy(0.1, 6.6)
    assert math.isclose(energy(0.1, 6.0, 2.1), energy(0.1, 6.3))
    assert math.isclose(energy(0.1, 6.3, 2.1), energy(0.1, 6.6))
    # A failed design is worse than all; so is a nan metric.
    failed = judge(problem, (0.05,), DesignResult({}, 'run 0: integration failed'))
    assert failed.energy == FAILED_ENERGY > energy(0.1, 1e9) and not failed.feasible
    assert energy(math.nan, 5.0) == FAILED_ENERGY


def test_maximize_prefers_the_larger_value(tmp_path: Path) -> None:
    problem = load_problem(write(tmp_path, f"""\
        base: {SINGLE}
        vary: {{absorber.mass_ratio: [0.01, 0.1]}}
        maximize: impact_loss_per_period
        budget: 15
        """, 'design.yaml'))
    values = dict.fromkeys(METRIC_COLUMNS, 0.0)
    energies = []
    for loss in (0.1, 0.2, 5.0):
        values['min(impact_loss_per_period)'] = loss
        energies.append(judge(problem, (0.05,), DesignResult(dict(values))).energy)
    assert energies == sorted(energies, reverse=True)


def test_the_optimum_of_a_scanned_problem(tmp_path: Path) -> None:
    # One design variable, one load case: a dense scan with the engine alone finds the
    # optimum; the optimizer's answer is within the scan's spacing of it.
    problem, optimum = solve(tmp_path, f"""\
        base: {SINGLE}
        duration: 100
        steady_periods: 10
        vary: {{absorber.pendulum_frequency: [0.5, 1.2]}}
        over: {{excitation.frequency: [1.5]}}
        minimize: a_ss
        seed: 2
        popsize: 10
        budget: 200
        """)
    grid = np.linspace(0.5, 1.2, 141)
    spacing = float(grid[1] - grid[0])
    base = Params.from_yaml(SINGLE).with_overrides({'excitation.frequency': 1.5})
    scan = np.array([run(base.with_overrides({'absorber.pendulum_frequency': float(w)}),
                         100.0, steady_periods=10).metrics.a_ss for w in grid])
    i = int(np.argmin(scan))
    assert 0 < i < len(grid) - 1, 'the scanned optimum is inside the bounds'
    (found,) = optimum.best.design
    assert abs(found - grid[i]) <= spacing, (found, grid[i])
    assert optimum.best.objective <= max(scan[i - 1], scan[i + 1])
    assert optimum.best.feasible and optimum.evaluations == 200 == problem.budget


def test_the_minimax_of_the_bare_structure_has_a_closed_form(tmp_path: Path) -> None:
    # The bare structure's steady amplitude p0 / sqrt((lambda^2 - Omega^2)^2 + (b Omega)^2)
    # at two load cases Omega = a, c: the worse of the two is least where they are
    # equal, at lambda^2 = (a^2 + c^2 + b^2) / 2, for lambda between the two resonances.
    _, optimum = solve(tmp_path, f"""\
        base: {SINGLE}
        set: {{absorber.type: none}}
        vary: {{structure.natural_frequency: [1.35, 1.65]}}
        over: {{excitation.frequency: [1.3, 1.7]}}
        minimize: {{metric: a_ss, reduce: max}}
        seed: 4
        popsize: 10
        budget: 200
        """)
    a, c, b, p0 = 1.3, 1.7, 0.1, 0.5
    best = math.sqrt((a * a + c * c + b * b) / 2)
    (found,) = optimum.best.design
    assert abs(found - best) < 0.005, (found, best)
    amplitude = p0 / math.hypot(best ** 2 - a * a, b * a)
    assert amplitude <= optimum.best.objective < amplitude * 1.01


def test_detuning_judges_the_worst_of_the_detuned_runs(tmp_path: Path) -> None:
    problem, optimum = solve(tmp_path, f"""\
        base: {SINGLE}
        duration: 60
        steady_periods: 5
        vary: {{absorber.pendulum_frequency: [0.6, 1.0]}}
        over: {{excitation.frequency: [1.4, 1.6]}}
        minimize: a_ss
        detuning: {{structure.natural_frequency: 0.05}}
        popsize: 5
        budget: 10
        """)
    (omega,) = optimum.best.design
    base = Params.from_yaml(SINGLE)
    amplitudes = {(om, lam): run(base.with_overrides({
        'excitation.frequency': om, 'structure.natural_frequency': lam,
        'absorber.pendulum_frequency': omega}), 60.0, steady_periods=5).metrics.a_ss
        for om in (1.4, 1.6) for lam in (1.5 * 0.95, 1.5, 1.5 * 1.05)}
    assert problem.runs_per_design == 6
    assert optimum.best.objective == max(amplitudes.values())
    nominal = max(v for (om, lam), v in amplitudes.items() if lam == 1.5)
    assert optimum.best.objective > nominal


def test_a_design_whose_run_fails_is_kept_and_never_the_answer(tmp_path: Path) -> None:
    # Explicit Euler with a 0.1 s step is unstable for a stiff structure: the upper part
    # of the box fails with a non-finite state.
    problem, optimum = solve(tmp_path, f"""\
        base: {SINGLE}
        set: {{model.integrator: euler, model.euler_step: 0.1}}
        duration: 20
        steady_periods: 2
        vary: {{structure.natural_frequency: [1.0, 100.0]}}
        over: {{excitation.frequency: [1.5]}}
        minimize: a_max
        popsize: 5
        budget: 20
        """)
    history = History(tmp_path / 'out' / HISTORY_FILE, problem.names)
    failed = [r for r in history.results.values() if not r.ok]
    assert failed and len(failed) < len(history)
    assert failed[0].status.startswith('run 0 (excitation.frequency = 1.5): ')
    assert 'non-finite' in failed[0].status
    assert optimum.best.result.ok and optimum.best.feasible
    assert all(j.energy == FAILED_ENERGY for j in optimum.trace if not j.result.ok)
