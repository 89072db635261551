"""
Plots of a sweep's results: one PNG per metric, beside ``results.csv``.

Each metric is drawn against the sweep's first varied parameter, one curve per value
of the others, with the bare structure (no absorber, from ``bare.csv``) dashed where
the metric means something without an absorber. The legend stands beside the axes, so
that it covers no curve; its entries use the paper's symbols (``ω = 0.75 rad/s``) or
words (``double stop``), never a raw parameter name. The contact metrics are drawn only
when a run has compliant contacts (a rigid run has none: NaN). matplotlib draws
off-screen (Agg) and is imported only by this module, which the sweep imports only when
it plots.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from pendimpact_ros.core.errors import PendimpactError
from pendimpact_ros.core.metrics import (
    CONTACT_METRIC_NAMES, METRIC_DESCRIPTIONS, METRIC_NAMES, METRIC_UNITS)
from pendimpact_ros.core.param_specs import spec
from pendimpact_ros.sweep.backends import map_tasks, open_executor
from pendimpact_ros.sweep.bare import bare_key
from pendimpact_ros.sweep.results import BARE_FILE, read_results, RESULTS_FILE, STATUS
from pendimpact_ros.sweep.schema import Sweep
from pendimpact_ros.sweep.tasks import OK, Run

#: Metrics that have a value for the structure alone.
BARE_METRICS = ('a_max', 'a_ss', 'suppression', 'damping_loss_per_period')

#: The paper's symbols for the parameters one usually varies.
SYMBOLS = {
    'structure.mass': 'm₁', 'structure.natural_frequency': 'λ',
    'structure.damping': 'b', 'excitation.amplitude': 'P₀', 'excitation.frequency': 'Ω',
    'absorber.mass_ratio': 'μ', 'absorber.restitution': 'r',
    'absorber.pendulum_frequency': 'ω', 'absorber.clearance_angle': 'α',
    'absorber.gap': 'c', 'model.gravity': 'g',
}

#: Words for the parameters without a symbol, and for their values where a word is clearer.
WORDS = {'absorber.type': 'absorber', 'model.contact': 'contact',
         'model.formulation': 'equations', 'model.integrator': 'integrator',
         'contact.damping_model': 'damping', 'contact.stiffness': 'k',
         'contact.exponent': 'n'}
VALUE_WORDS = {
    'absorber.type': {'single': 'single stop', 'double': 'double stop',
                      'classical': 'classical absorber', 'none': 'no absorber'},
    'model.contact': {'rigid': 'rigid impacts', 'hunt_crossley': 'Hunt–Crossley contact',
                      'kelvin_voigt': 'Kelvin–Voigt contact'},
    'model.formulation': {'exact': 'exact equations', 'paper': "paper's equations"},
    'model.integrator': {'event': 'located impacts', 'euler': 'Euler scheme'},
}
#: Longest legend line [characters] in the room beside the axes; longer entries wrap.
LEGEND_WIDTH = 30

# Lines thin enough for 200-point curves, markers only on coarse ones.
_MARKER_LIMIT = 30


def axis_label(name: str) -> str:
    """Return an axis label: the parameter's name, symbol and unit."""
    symbol = SYMBOLS.get(name)
    unit = spec(name).unit
    words = name.replace('.', ' ').replace('_', ' ')
    text = f'{words} {symbol}' if symbol else words
    return f'{text} [{unit}]' if unit and unit != '-' else f'{text} [-]'


def value_label(name: str, value: Any) -> str:
    """Return a legend entry: ``symbol = value unit``, or a word for a named value."""
    word = VALUE_WORDS.get(name, {}).get(str(value))
    if word is not None:
        return word
    symbol = SYMBOLS.get(name) or WORDS.get(name) or name.rsplit('.', 1)[-1].replace('_', ' ')
    unit = spec(name).unit
    shown = f'{value:g}' if isinstance(value, float) else str(value).replace('_', ' ')
    return f'{symbol} = {shown}' + (f' {unit}' if unit and unit != '-' else '')


def drawn_metrics(sweep: Sweep, metrics: Sequence[str] = METRIC_NAMES) -> list[str]:
    """Return the metrics worth a plot: the contact ones only if a run has compliant contacts."""
    compliant = any(str(run.params['model.contact']) != 'rigid' for run in sweep.runs)
    return [m for m in metrics if compliant or m not in CONTACT_METRIC_NAMES]


def plot_sweep(sweep: Sweep, out: Path, *, dpi: int = 100, jobs: int = 1,
               metrics: Sequence[str] = METRIC_NAMES) -> list[Path]:
    """
    Draw one PNG per metric from ``out/results.csv`` (and ``out/bare.csv``).

    Parameters
    ----------
    sweep
        The sweep the table belongs to; it gives the axes, the curves and their order.
    out
        The output folder of :func:`pendimpact_ros.sweep.execution.execute`.
    dpi
        Resolution [dots per inch] of the 7 x 4.2 inch figures.
    jobs
        Processes to draw in: more than 1 forks up to that many worker processes
        (:func:`~pendimpact_ros.sweep.backends.open_executor`), each drawing some of the
        metrics (a figure takes about 0.1 s).
    metrics
        The metrics to draw, by name.

    Returns
    -------
    list of Path
        The files written, ``out/<metric>.png``; none if nothing is varied, and none
        of the contact metrics if no run has compliant contacts.

    """
    matplotlib.use('Agg')
    if not sweep.columns:
        return []
    metrics = drawn_metrics(sweep, metrics)
    plotter = _Plotter(sweep, out, dpi)
    if jobs > 1 and len(metrics) > 1:
        _draw_in_workers(jobs, metrics, plotter)
    else:
        plotter.draw(metrics)
    return [out / f'{metric}.png' for metric in metrics]


def _draw_in_workers(jobs: int, metrics: Sequence[str], plotter: _Plotter) -> None:
    """Draw the metrics in forked worker processes, which inherit the data read here."""
    try:
        with open_executor(jobs=min(jobs, len(metrics)), initializer=_keep,
                           initargs=(plotter,)) as pool:
            map_tasks(pool, _draw, metrics, chunk=1)
    except PendimpactError:
        raise
    except Exception as exc:  # noqa: B902 - an error of matplotlib in a worker
        raise PendimpactError(f'drawing the plots failed: {type(exc).__name__}: '
                              f'{" ".join(str(exc).split())}') from None


# The plotter of this worker process, inherited from the parent that forked it.
_worker_plotter: list[_Plotter] = []


def _keep(plotter: _Plotter) -> None:
    _worker_plotter.append(plotter)


def _draw(metric: str) -> None:
    _worker_plotter[0].draw([metric])


class _Plotter:
    """The data of a sweep's plots, read once, and the drawing of one metric."""

    def __init__(self, sweep: Sweep, out: Path, dpi: int) -> None:
        self.sweep = sweep
        self.out = out
        self.dpi = dpi
        self.rows = read_results(out / RESULTS_FILE).by_key()
        bare_file = out / BARE_FILE
        self.bare = read_results(bare_file).by_key() if bare_file.exists() else {}
        self.x_name = sweep.columns[0]
        self.numeric = spec(self.x_name).kind in ('float', 'int')
        self.categories = list(dict.fromkeys(run.values[0] for run in sweep.runs))
        # Curves: the runs grouped by the values of every varied parameter but the first.
        self.curves: dict[tuple[Any, ...], list[Run]] = {}
        for run in sweep.runs:
            self.curves.setdefault(run.values[1:], []).append(run)
        if self.numeric:
            for runs in self.curves.values():
                runs.sort(key=lambda run: float(run.values[0]))
        # Computed once: each key costs a validated parameter set.
        self.bare_keys = ({run.index: bare_key(sweep, run) for run in sweep.runs}
                          if self.bare else {})

    def x_of(self, run: Run) -> float:
        """Return the x coordinate of a run: its value, or its category's position."""
        if self.numeric:
            return float(run.values[0])
        return float(self.categories.index(run.values[0]))

    def draw(self, metrics: Sequence[str]) -> None:
        """Draw and save the figures of ``metrics``."""
        for metric in metrics:
            self._draw_one(metric)

    def _draw_one(self, metric: str) -> None:
        sweep = self.sweep
        legend = len(self.curves) > 1 or (bool(self.bare) and metric in BARE_METRICS)
        # The legend beside the axes, where it covers nothing: the figure grows for it.
        width = 8.6 if legend else 7.0
        figure = Figure(figsize=(width, 4.2), dpi=self.dpi)
        FigureCanvasAgg(figure)
        # Fixed margins: an automatic layout would draw every figure twice. The legend
        # gets 2.1 inches, about 30 characters.
        figure.subplots_adjust(left=0.9 / width, right=(width - (2.1 if legend else 0.2)) / width,
                               bottom=0.12, top=0.88)
        ax = figure.add_subplot()
        colors = _colors(len(self.curves))
        failed = 0
        bare_lines: list[tuple[list[float], list[float]]] = []
        for (group, runs), color in zip(self.curves.items(), colors):
            xs = [self.x_of(run) for run in runs]
            ys = [_metric(self.rows.get(run.key), metric) for run in runs]
            failed += sum(1 for run in runs if _failed(self.rows.get(run.key)))
            label = _wrap(', '.join(value_label(name, value)
                                    for name, value in zip(sweep.columns[1:], group))) or None
            ax.plot(xs, ys, color=color, lw=1.2, label=label,
                    marker='o' if len(xs) <= _MARKER_LIMIT else None, ms=3)
            if self.bare and metric in BARE_METRICS:
                bare_lines.append((xs, [_metric(self.bare.get(self.bare_keys[run.index]),
                                                metric) for run in runs]))
        _draw_bare(ax, bare_lines, colors)
        if not self.numeric:
            ax.set_xticks(range(len(self.categories)), [str(c) for c in self.categories])
        elif self.x_name in sweep.log_columns:
            ax.set_xscale('log')
        ax.set_xlabel(axis_label(self.x_name))
        ax.set_ylabel(f'{metric} [{METRIC_UNITS[metric]}]')
        title = sweep.title or sweep.path.stem
        ax.set_title(f'{title}\n{metric}: {METRIC_DESCRIPTIONS[metric]}', fontsize=9)
        ax.grid(True, lw=0.4, alpha=0.5)
        if failed:
            ax.text(0.99, 0.01, f'{failed} failed runs not shown', transform=ax.transAxes,
                    ha='right', va='bottom', fontsize=8, color='firebrick')
        if len(self.curves) > 1 or bare_lines:
            ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.02, 1.0),
                      borderaxespad=0.0, frameon=False,
                      ncols=2 if len(self.curves) > 12 else 1)
        # No creation time or version in the file: the same data give the same bytes.
        figure.savefig(self.out / f'{metric}.png', metadata={'Software': None})


def _wrap(label: str) -> str:
    """Break a legend entry after its commas to fit :data:`LEGEND_WIDTH`."""
    lines: list[str] = []
    for part in label.split(', '):
        if lines and len(lines[-1]) + 2 + len(part) <= LEGEND_WIDTH:
            lines[-1] += ', ' + part
        else:
            lines.append(part)
    return ',\n'.join(lines)


def _metric(row: Mapping[str, Any] | None, metric: str) -> float:
    # A run that did not end ok is no result, whatever it left in the table (a live run
    # that lost samples keeps the metrics of those it got): it is counted, not drawn.
    if row is None or _failed(row):
        return math.nan
    value = row.get(metric, math.nan)
    return float(value) if isinstance(value, (int, float)) else math.nan


def _failed(row: Mapping[str, Any] | None) -> bool:
    return row is not None and row.get(STATUS) != OK


def _colors(n: int) -> list[Any]:
    if n <= 10:
        return [f'C{i}' for i in range(n)]
    cmap = matplotlib.colormaps['viridis']
    return [cmap(i / (n - 1)) for i in range(n)]


def _draw_bare(ax: Any, lines: Sequence[tuple[list[float], list[float]]],
               colors: Sequence[Any]) -> None:
    """Draw the bare structure: one black curve if all curves share it, else one each."""
    if not lines:
        return
    shared = all(_same(line, lines[0]) for line in lines)
    if shared:
        xs, ys = max(lines, key=lambda line: len(line[0]))
        ax.plot(xs, ys, color='black', ls='--', lw=1.0, label='bare structure')
        return
    for (xs, ys), color in zip(lines, colors):
        ax.plot(xs, ys, color=color, ls='--', lw=0.8)
    ax.plot([], [], color='grey', ls='--', lw=0.8, label='bare structure (dashed)')


def _same(a: tuple[list[float], list[float]], b: tuple[list[float], list[float]]) -> bool:
    # Curves of different x sets (an irregular sweep from `sets`) are not compared.
    points_a = dict(zip(*a))
    points_b = dict(zip(*b))
    common = points_a.keys() & points_b.keys()
    return all(points_a[x] == points_b[x] or (math.isnan(points_a[x]) and math.isnan(
        points_b[x])) for x in common)
