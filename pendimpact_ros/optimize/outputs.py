"""
What an optimization leaves in its folder besides the history.

``best.yaml`` (a parameter file: the base with the best design), ``result.json``
(docs/optimize.md: ``best``, ``objective``, ``constraints``, ``feasible``,
``evaluations``, ``seed``, and what they are measured against), ``response.csv`` (every
run of the best design, the base design and the bare structure, for the response plot)
and, with a front, ``front.csv``. Nothing here depends on how many workers ran or on
whether the run was resumed: the same problem gives the same files.
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path
from typing import Any, Sequence

from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.metrics import METRIC_NAMES
from pendimpact_ros.core.params import Params
from pendimpact_ros.optimize.history import write_json
from pendimpact_ros.optimize.problem import Problem
from pendimpact_ros.optimize.search import Judged, Optimum
from pendimpact_ros.sweep.bare import bare_params
from pendimpact_ros.sweep.results import STATUS
from pendimpact_ros.sweep.tasks import format_value, Outcome, Task

BEST_FILE = 'best.yaml'
RESULT_FILE = 'result.json'
RESPONSE_FILE = 'response.csv'
FRONT_FILE = 'front.csv'

#: The designs of the response table, in its order.
RESPONSE_DESIGNS = ('best', 'base', 'bare')


def best_params(problem: Problem, judged: Judged) -> Params:
    """Return the complete parameter set of a design: the base with the design's values."""
    values = dict(problem.common)
    values.update(zip(problem.names, judged.design))
    return Params(values)


def write_best(out: Path, optimum: Optimum) -> Path:
    """Write ``best.yaml``: a parameter file that sim, simulate and sweep load as is."""
    problem = optimum.problem
    best = optimum.best
    verdict = ('feasible' if best.feasible else
               'NOT feasible: no design met the constraints; this one violates them least')
    lines = [f'# The best design optimize found for {problem.path} ({verdict}).',
             f'# {problem.objective.sense} {problem.objective.column} = {best.objective:.6g}'
             f' over {len(problem.load_cases)} load cases'
             + (f' and {len(problem.detuned)} detunings' if problem.detuning else '')]
    for constraint in problem.constraints:
        lines.append(f'# {constraint.describe()}: {constraint.column} = '
                     f'{best.constraints[constraint.metric]:.6g}')
    lines.append('# ' + ', '.join(f'{name} = {value!r}'
                                  for name, value in zip(problem.names, best.design)))
    path = out / BEST_FILE
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text('\n'.join(lines) + '\n' + best_params(problem, best).to_yaml(),
                   encoding='utf-8')
    tmp.replace(path)
    return path


def _judged(problem: Problem, judged: Judged) -> dict[str, Any]:
    return {'design': dict(zip(problem.names, judged.design)),
            'objective': judged.objective, 'constraints': judged.constraints,
            'feasible': judged.feasible, 'violation': judged.violation,
            'status': judged.result.status}


def result_document(optimum: Optimum, base: Judged) -> dict[str, Any]:
    """Return the contents of ``result.json``."""
    problem = optimum.problem
    best = optimum.best
    goal = problem.objective
    return {
        'best': dict(zip(problem.names, best.design)),
        'objective': best.objective,
        'constraints': best.constraints,
        'feasible': best.feasible,
        'evaluations': optimum.evaluations,
        'seed': problem.seed,
        'violation': best.violation,
        'status': best.result.status,
        goal.sense: {'metric': goal.metric, 'reduce': goal.reduce, 'column': goal.column},
        'limits': {c.metric: {'min': c.low, 'max': c.high, 'reduce': c.reduce,
                              'column': c.column} for c in problem.constraints},
        'bounds': {v.name: [v.low, v.high] for v in problem.variables},
        'budget': problem.budget,
        'generations': optimum.generations,
        'message': optimum.message,
        'load_cases': len(problem.load_cases),
        'runs_per_design': problem.runs_per_design,
        'duration': problem.duration,
        'steady_periods': problem.steady_periods,
        'base': _judged(problem, base),
    }


def write_result(out: Path, optimum: Optimum, base: Judged) -> Path:
    """Write ``result.json``."""
    path = out / RESULT_FILE
    write_json(path, result_document(optimum, base))
    return path


def response_tasks(problem: Problem, best: Judged, base: Judged) -> list[list[Task]]:
    """Return the runs of the response table: best design, base design, bare structure."""
    bare = []
    for task in problem.tasks(base.design, 'bare'):
        try:
            values = bare_params(Params(task.params)).to_flat()
        except ConfigError:
            continue        # the base design's run is invalid: a failed run in its row
        bare.append(dataclasses.replace(task, params=values))
    return [problem.tasks(best.design, 'best'), problem.tasks(base.design, 'base'), bare]


def write_response(out: Path, problem: Problem,
                   outcomes: Sequence[Sequence[Outcome]]) -> Path:
    """Write ``response.csv``: one row per run of each design of :data:`RESPONSE_DESIGNS`."""
    labels = problem.run_labels()
    columns = list(labels[0]) if labels else []
    path = out / RESPONSE_FILE
    tmp = path.with_name(path.name + '.tmp')
    with open(tmp, 'w', encoding='utf-8', newline='') as f:
        writer = csv.writer(f, lineterminator='\n')
        writer.writerow(['design', *columns, *METRIC_NAMES, STATUS])
        for design, runs in zip(RESPONSE_DESIGNS, outcomes):
            for outcome in runs:
                label = labels[outcome.index]
                metrics = ([format_value(m) for m in outcome.metrics]
                           if outcome.metrics is not None else [''] * len(METRIC_NAMES))
                writer.writerow([design, *(format_value(label[c]) for c in columns),
                                 *metrics, outcome.status])
    tmp.replace(path)
    return path


def read_response(path: Path) -> list[dict[str, Any]]:
    """Read ``response.csv`` back: label values as written, metrics as floats."""
    with open(path, encoding='utf-8', newline='') as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        for metric in METRIC_NAMES:
            row[metric] = float(row[metric]) if row[metric] else float('nan')
    return rows


def front_header(problem: Problem) -> list[str]:
    """Return the columns of ``front.csv``."""
    return ['bound', 'feasible', problem.objective.column,
            *(c.column for c in problem.constraints), *problem.names, 'evaluations',
            STATUS]


def write_front(out: Path, problem: Problem, bounds: Sequence[float],
                points: Sequence[Optimum]) -> Path:
    """Write ``front.csv``: per bound of the first constraint, the optimum found."""
    path = out / FRONT_FILE
    tmp = path.with_name(path.name + '.tmp')
    with open(tmp, 'w', encoding='utf-8', newline='') as f:
        writer = csv.writer(f, lineterminator='\n')
        writer.writerow(front_header(problem))
        for bound, optimum in zip(bounds, points):
            best = optimum.best
            writer.writerow([format_value(bound), format_value(best.feasible),
                             format_value(best.objective),
                             *(format_value(best.constraints[c.metric])
                               for c in problem.constraints),
                             *map(format_value, best.design), optimum.evaluations,
                             best.result.status])
    tmp.replace(path)
    return path


def summary(optimum: Optimum) -> str:
    """Say the answer in one line: the design, its objective and constraints."""
    problem = optimum.problem
    best = optimum.best
    design = ', '.join(f'{name} = {value:.6g}'
                       for name, value in zip(problem.names, best.design))
    values = [f'{problem.objective.column} = {best.objective:.6g}']
    values += [f'{c.column} = {best.constraints[c.metric]:.6g}' for c in problem.constraints]
    verdict = 'feasible' if best.feasible else (
        f'INFEASIBLE: no design met {" and ".join(c.describe() for c in problem.constraints)}'
        f'; least violating (total violation {best.violation:.3g})')
    return f'{design}: {", ".join(values)} ({verdict})'
