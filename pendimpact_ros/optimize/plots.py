"""
Plots of an optimization: convergence, the response over the load cases, the front.

matplotlib draws off-screen (Agg) and is imported only by this module, which
``optimize`` imports only when it plots. Figures carry no creation time: the same data
give the same bytes.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np
from pendimpact_ros.core.metrics import METRIC_UNITS
from pendimpact_ros.core.param_specs import spec
from pendimpact_ros.optimize.evaluate import reduce_values
from pendimpact_ros.optimize.history import History
from pendimpact_ros.optimize.outputs import read_response, RESPONSE_DESIGNS, RESPONSE_FILE
from pendimpact_ros.optimize.problem import Constraint, Problem
from pendimpact_ros.optimize.search import judge, Judged, Optimum
from pendimpact_ros.sweep.plots import axis_label, BARE_METRICS, SYMBOLS

CONVERGENCE_FILE = 'convergence.png'
RESPONSE_PLOT = 'response.png'
FRONT_PLOT = 'front.png'

_STYLE = {'best': ('C0', '-', 'best design'), 'base': ('C1', '-', 'base design'),
          'bare': ('black', '--', 'bare structure')}


def _figure(height: float, dpi: int) -> Figure:
    figure = Figure(figsize=(7.0, height), dpi=dpi)
    FigureCanvasAgg(figure)
    return figure


def _save(figure: Figure, path: Path) -> Path:
    figure.savefig(path, metadata={'Software': None})
    return path


def _design_label(problem: Problem, judged: Judged) -> str:
    return ', '.join(f'{SYMBOLS.get(name, name)} = {value:.4g}'
                     for name, value in zip(problem.names, judged.design))


def _title(problem: Problem) -> str:
    return problem.title or problem.path.stem


def plot_convergence(out: Path, optimum: Optimum, base: Judged, *, dpi: int = 100) -> Path:
    """Draw every design the search judged and the best so far, against evaluations."""
    matplotlib.use('Agg')
    problem = optimum.problem
    goal = problem.objective
    trace = optimum.trace
    n = np.arange(1, len(trace) + 1)
    objective = np.array([j.objective if j.feasible else math.nan for j in trace])
    violation = np.array([j.violation if not j.feasible and math.isfinite(j.violation)
                          else math.nan for j in trace])
    best_objective = []
    best_violation = []
    best: Judged | None = None
    for j in trace:
        if best is None or j.energy < best.energy:
            best = j
        best_objective.append(best.objective if best.feasible else math.nan)
        best_violation.append(best.violation if not best.feasible else math.nan)
    figure = _figure(5.6 if problem.constraints else 4.2, dpi)
    rows = 2 if problem.constraints else 1
    ax = figure.add_subplot(rows, 1, 1)
    ax.plot(n, objective, '.', ms=2.5, color='C0', alpha=0.35, label='feasible designs')
    ax.plot(n, best_objective, '-', color='C0', lw=1.5, label='best so far')
    if base.feasible or not problem.constraints:
        ax.axhline(base.objective, color='C1', ls=':', lw=1.2,
                   label=f'base design ({_design_label(problem, base)})')
    ax.set_ylabel(f'{goal.column} [{METRIC_UNITS[goal.metric]}]')
    ax.set_title(f'{_title(problem)}: {goal.sense} {goal.column}, seed {problem.seed}',
                 fontsize=9)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.legend(fontsize=7, loc='upper right', framealpha=0.85)
    if rows == 2:
        ax2 = figure.add_subplot(rows, 1, 2, sharex=ax)
        ax2.plot(n, violation, '.', ms=2.5, color='grey', alpha=0.4,
                 label='infeasible designs')
        ax2.plot(n, best_violation, '-', color='firebrick', lw=1.5,
                 label='best so far, while none is feasible')
        if np.any(np.isfinite(violation)):
            ax2.set_yscale('log')
        ax2.set_ylabel('total relative violation [-]')
        ax2.grid(True, lw=0.4, alpha=0.5)
        ax2.legend(fontsize=7, loc='upper right', framealpha=0.85)
        ax2.set_xlabel('evaluations (designs)')
    else:
        ax.set_xlabel('evaluations (designs)')
    figure.subplots_adjust(left=0.12, right=0.97, bottom=0.09, top=0.93, hspace=0.18)
    return _save(figure, out / CONVERGENCE_FILE)


def plot_response(out: Path, optimum: Optimum, base: Judged, *, dpi: int = 100) -> Path:
    """
    Draw the objective's and each constraint's metric over the load cases.

    Against the first ``over`` parameter; where several runs share a value (other load
    case parameters, detuning) they are reduced as the goal or the constraint reduces.
    """
    matplotlib.use('Agg')
    problem = optimum.problem
    rows = read_response(out / RESPONSE_FILE)
    x_name = problem.case_columns[0] if problem.case_columns else None
    numeric = x_name is not None and spec(x_name).kind in ('float', 'int')
    panels: list[tuple[str, str, Constraint | None]] = [
        (problem.objective.metric, problem.objective.reduce, None)]
    panels += [(c.metric, c.reduce, c) for c in problem.constraints]
    figure = _figure(2.0 + 2.2 * len(panels), dpi)
    categories = list(dict.fromkeys(row[x_name] for row in rows)) if x_name else ['']
    # Several runs at one x (other load case parameters, detuning): say how they reduce.
    shared = len(problem.run_labels()) > len(categories)
    labels = {'best': f'best design ({_design_label(problem, optimum.best)})',
              'base': f'base design ({_design_label(problem, base)})',
              'bare': 'bare structure (no absorber)'}
    for k, (metric, how, constraint) in enumerate(panels):
        ax = figure.add_subplot(len(panels), 1, k + 1)
        for design in RESPONSE_DESIGNS:
            if design == 'bare' and metric not in BARE_METRICS:
                continue
            color, style, _ = _STYLE[design]
            xs, ys = [], []
            for category in categories:
                values = [row[metric] for row in rows if row['design'] == design
                          and (x_name is None or row[x_name] == category)]
                if not values:
                    continue
                xs.append(float(category) if numeric else float(categories.index(category)))
                ys.append(reduce_values(values, how))
            ax.plot(xs, ys, color=color, ls=style, lw=1.3, label=labels[design],
                    marker='o' if len(xs) <= 30 else None, ms=3)
        if constraint is not None:
            for bound in (constraint.low, constraint.high):
                if bound is not None:
                    ax.axhline(bound, color='firebrick', ls=':', lw=1.2,
                               label=f'limit {constraint.describe()}')
        ax.set_ylabel(f'{metric} [{METRIC_UNITS[metric]}]')
        extra = f', {how} over the runs at each value' if shared else ''
        ax.set_title(f'{metric}{extra}', fontsize=8)
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.legend(fontsize=7, loc='best', framealpha=0.85)
        if not numeric:
            ax.set_xticks(range(len(categories)), [str(c) for c in categories])
    if x_name is not None:
        figure.axes[-1].set_xlabel(axis_label(x_name))
    figure.suptitle(f'{_title(problem)}: response over the load cases', fontsize=9)
    figure.subplots_adjust(left=0.11, right=0.97, bottom=0.08, top=0.92, hspace=0.35)
    return _save(figure, out / RESPONSE_PLOT)


def plot_front(out: Path, problem: Problem, bounds: Sequence[float],
               points: Sequence[Optimum], history: History, base: Judged, *,
               dpi: int = 100) -> Path:
    """
    Draw the trade-off front: the best objective for each bound of the first constraint.

    Behind it, every design of the history at its (first constraint, objective) and the
    envelope of those that meet the other constraints: a check on the searches, which
    can only be as good as the best design any of them saw.
    """
    matplotlib.use('Agg')
    first = problem.constraints[0]
    goal = problem.objective
    others = problem.constraints[1:]
    cloud_x, cloud_y = [], []
    for design, result in history.results.items():
        judged = judge(problem, design, result)
        if not result.ok:
            continue
        if all(c.violation(judged.constraints[c.metric]) == 0.0 for c in others):
            cloud_x.append(judged.constraints[first.metric])
            cloud_y.append(judged.objective)
    figure = _figure(4.6, dpi)
    ax = figure.add_subplot()
    ax.plot(cloud_x, cloud_y, '.', ms=2, color='grey', alpha=0.3,
            label='designs evaluated')
    if cloud_x:
        order = np.argsort(cloud_x, kind='stable')
        xs = np.asarray(cloud_x)[order]
        ys = np.asarray(cloud_y)[order]
        envelope = (np.minimum.accumulate(ys) if goal.sense == 'minimize'
                    else np.maximum.accumulate(ys))
        if first.high is None:
            envelope = (np.minimum.accumulate(ys[::-1]) if goal.sense == 'minimize'
                        else np.maximum.accumulate(ys[::-1]))[::-1]
        ax.step(xs, envelope, where='post', color='grey', lw=0.9,
                label='best of the evaluated designs')
    feasible = [(b, o.best.objective) for b, o in zip(bounds, points) if o.best.feasible]
    infeasible = [b for b, o in zip(bounds, points) if not o.best.feasible]
    if feasible:
        # A looser limit can only do better: between two limits the front is at most
        # the value at the tighter one (a step, not a straight line).
        ax.step(*zip(*feasible), where='post' if first.high is not None else 'pre',
                color='C0', lw=1.0, alpha=0.6)
        ax.plot(*zip(*feasible), 'o', color='C0', ms=5,
                label='optimum for the limit (differential evolution)')
    for b in infeasible:
        ax.axvline(b, color='firebrick', ls=':', lw=0.8)
    if infeasible:
        ax.plot([], [], color='firebrick', ls=':', lw=0.8, label='limit no design met')
    if base.result.ok:
        ax.plot([base.constraints[first.metric]], [base.objective], 's', color='C1', ms=6,
                label=f'base design ({_design_label(problem, base)})')
    ax.set_xlabel(f'limit on {first.column} [{METRIC_UNITS[first.metric]}]')
    ax.set_ylabel(f'{goal.column} [{METRIC_UNITS[goal.metric]}]')
    relation = '<=' if first.high is not None else '>='
    ax.set_title(f'{_title(problem)}\ntrade-off front: {goal.sense} {goal.column} under '
                 f'{first.column} {relation} limit', fontsize=9)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.legend(fontsize=7, loc='best', framealpha=0.85)
    lo, hi = min(bounds), max(bounds)
    margin = 0.1 * (hi - lo) if hi > lo else 1.0
    ax.set_xlim(lo - margin, hi + margin)
    figure.subplots_adjust(left=0.11, right=0.97, bottom=0.11, top=0.89)
    return _save(figure, out / FRONT_PLOT)
