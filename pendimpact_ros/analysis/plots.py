"""
The analysis' pictures: frequency response, bifurcation diagram, sections, basin map.

matplotlib draws off-screen (Agg, no pyplot state) and is imported only here; the
commands import this module only when they write plots.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence, TYPE_CHECKING

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch
import numpy as np
import numpy.typing as npt
from pendimpact_ros.core.param_specs import spec

if TYPE_CHECKING:
    from pendimpact_ros.analysis.attractors import Attractor
    from pendimpact_ros.analysis.continuation import Point
    from pendimpact_ros.analysis.sections import Sections

# The analysis' types are for the checker only: `simulate --sections` draws without
# loading the analysis (and scipy).

FloatArray = npt.NDArray[np.float64]

#: Branch colours and markers.
STYLE = {'up': ('tab:blue', '^', '-'), 'down': ('tab:red', 'v', '--')}

#: One colour per attractor, the same in the basin map and the sections.
BASIN_COLOURS = ('tab:blue', 'tab:orange', 'tab:green', 'tab:red', 'tab:purple',
                 'tab:brown', 'tab:pink', 'tab:olive', 'tab:cyan', 'tab:gray')


def coordinate_label(axis: str, absorber: str) -> str:
    """Return the label of state coordinate ``axis`` (x, xd, s, sd) for an absorber type."""
    if axis in ('x', 'xd'):
        return 'x [m]' if axis == 'x' else 'dx/dt [m/s]'
    symbol, unit = ('y', 'm') if absorber == 'classical' else ('φ', 'rad')
    return f'{symbol} [{unit}]' if axis == 's' else f'd{symbol}/dt [{unit}/s]'


def parameter_label(name: str) -> str:
    """Return ``name [unit]`` for an axis."""
    unit = spec(name).unit
    return f'{name} [{unit}]'


def _save(figure: Figure, path: Path, dpi: int) -> Path:
    FigureCanvasAgg(figure)
    figure.savefig(path, dpi=dpi)
    return path


def _branches(points: Sequence[Point]) -> dict[str, list[Point]]:
    found: dict[str, list[Point]] = {}
    for p in points:
        found.setdefault(p.direction, []).append(p)
    return found


def plot_response(path: Path, name: str, points: Sequence[Point], *,
                  bare: tuple[FloatArray, FloatArray] | None = None, title: str = '',
                  dpi: int = 110) -> Path:
    """
    Draw a_ss against the parameter, a line per branch, each jump as an arrow.

    ``bare`` is (values, amplitudes) of the structure without absorber, drawn dotted.
    """
    figure = Figure(figsize=(8.0, 4.8))
    ax = figure.add_subplot()
    if bare is not None:
        ax.plot(bare[0], bare[1], ':', color='0.45', linewidth=1.2,
                label='bare structure (no absorber)')
    for direction, branch in _branches(points).items():
        colour, marker, line = STYLE[direction]
        # The line breaks at each jump, which an arrow shows instead.
        start = 0
        for k in range(1, len(branch) + 1):
            if k < len(branch) and not branch[k].jump:
                continue
            piece = branch[start:k]
            ax.plot([p.value for p in piece], [p.a_ss for p in piece], line, color=colour,
                    marker=marker, markersize=3, linewidth=1.2,
                    label=f'sweep {direction}' if start == 0 else None)
            if k < len(branch):
                ax.annotate('', xy=(branch[k].value, branch[k].a_ss),
                            xytext=(branch[k - 1].value, branch[k - 1].a_ss),
                            arrowprops={'arrowstyle': '-|>', 'color': colour, 'lw': 2.0,
                                        'mutation_scale': 18, 'shrinkA': 0,
                                        'shrinkB': 0}, zorder=5)
            start = k
    ax.set_xlabel(parameter_label(name))
    ax.set_ylabel('a_ss [m]')
    ax.set_title(title or f'Steady amplitude along {name} (arrows: jumps)')
    ax.grid(True, alpha=0.3)
    ax.legend()
    figure.tight_layout()
    return _save(figure, path, dpi)


def plot_bifurcation(path: Path, name: str, points: Sequence[Point], *,
                     title: str = '', dpi: int = 110) -> Path:
    """Draw the stroboscopic x of every point against the parameter, per branch."""
    branches = _branches(points)
    figure = Figure(figsize=(8.0, 2.6 + 2.4 * len(branches)))
    axes = figure.subplots(len(branches), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (direction, branch) in zip(axes, branches.items()):
        colour = STYLE[direction][0]
        v = np.concatenate([np.full(len(p.strobe), p.value) for p in branch])
        x = np.concatenate([p.strobe[:, 0] for p in branch])
        ax.plot(v, x, color=colour, marker='.', markersize=1.5, linestyle='none')
        ax.set_ylabel('x at phase 0 [m]')
        ax.set_title(f'sweep {direction}', fontsize='medium', loc='left')
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel(parameter_label(name))
    figure.suptitle(title or f'Bifurcation diagram: stroboscopic samples along {name}')
    figure.tight_layout()
    return _save(figure, path, dpi)


def _label_sections(left: Any, right: Any) -> None:
    left.set_xlim(0.0, 2.0 * math.pi)
    # Speeds from 0: a single orbit's few impacts would otherwise fill the axis.
    left.set_ylim(0.0, max(left.get_ylim()[1] * 1.05, 1e-3))
    for ax in (left, right):
        ax.ticklabel_format(useOffset=False)
    left.set_xlabel('excitation phase at impact θ [rad]')
    left.set_ylabel('impact speed [m/s]')
    left.set_title('impact map', fontsize='medium')
    right.set_xlabel('x [m]')
    right.set_ylabel('dx/dt [m/s]')
    right.set_title('stroboscopic section (phase 0)', fontsize='medium')
    for ax in (left, right):
        ax.grid(True, alpha=0.3)


def plot_sections(path: Path, impact_phase: FloatArray, impact_speed: FloatArray,
                  strobe: FloatArray, *, colour_by: FloatArray | None = None,
                  colour_label: str = '', title: str = '', dpi: int = 110) -> Path:
    """
    Draw the two Poincare sections: the impact map and the stroboscopic section.

    Parameters
    ----------
    path
        The PNG to write.
    impact_phase, impact_speed
        Excitation phase [rad] and contact-point speed [m/s] of each impact.
    strobe : shape (n, 4)
        States at excitation phase 0.
    colour_by
        Optional value per impact and per stroboscopic sample (impacts first), e.g. the
        varied parameter, shown as a colour bar.
    colour_label
        The colour bar's label.
    title, dpi
        Of the figure.

    """
    figure = Figure(figsize=(11.0, 4.6))
    left, right = figure.subplots(1, 2)
    n = len(impact_phase)
    kwargs: dict[str, object] = {'s': 3, 'linewidths': 0}
    first = last = None
    if colour_by is not None:
        first = left.scatter(impact_phase, impact_speed, c=colour_by[:n], cmap='viridis',
                             **kwargs)
        last = right.scatter(strobe[:, 0], strobe[:, 1], c=colour_by[n:], cmap='viridis',
                             **kwargs)
    else:
        left.scatter(impact_phase, impact_speed, color='tab:purple', **kwargs)
        right.scatter(strobe[:, 0], strobe[:, 1], color='tab:green', **kwargs)
    _label_sections(left, right)
    if first is not None and last is not None:
        figure.colorbar(last, ax=right, label=colour_label)
    figure.suptitle(title or 'Poincaré sections')
    figure.tight_layout()
    return _save(figure, path, dpi)


def plot_run_sections(path: Path, sections: Sections, *, title: str = '',
                      dpi: int = 110) -> Path:
    """Draw the sections of one run, each point coloured by its time."""
    colour = np.concatenate([sections.impact_times, sections.strobe_times])
    return plot_sections(path, sections.impact_phases, sections.impact_speeds,
                         sections.strobe, colour_by=colour, colour_label='time [s]',
                         title=title or 'Poincaré sections of the run (colour: time)',
                         dpi=dpi)


def plot_continuation_sections(path: Path, name: str, points: Sequence[Point], *,
                               dpi: int = 110) -> Path:
    """Draw the sections of every point of a continuation, coloured by the parameter."""
    ok = [p for p in points if p.status == 'ok']
    phases = np.concatenate([p.impact_phases for p in ok]) if ok else np.empty(0)
    speeds = np.concatenate([p.impact_speeds for p in ok]) if ok else np.empty(0)
    strobe = np.concatenate([p.strobe for p in ok]) if ok else np.empty((0, 4))
    colour = np.concatenate([np.full(len(p.impact_phases), p.value) for p in ok]
                            + [np.full(len(p.strobe), p.value) for p in ok]) if ok else None
    return plot_sections(path, phases, speeds, strobe, colour_by=colour,
                         colour_label=parameter_label(name),
                         title=f'Poincaré sections of the steady windows along {name}',
                         dpi=dpi)


def plot_attractor_sections(path: Path, attractors: Sequence[Attractor], *,
                            dpi: int = 110) -> Path:
    """Draw the sections of each attractor's steady window, one colour each."""
    figure = Figure(figsize=(11.0, 4.6))
    left, right = figure.subplots(1, 2)
    for k, attractor in enumerate(attractors):
        ending = attractor.ending
        colour = BASIN_COLOURS[k % len(BASIN_COLOURS)]
        left.scatter(ending.impact_phases, ending.impact_speeds, color=colour, s=9,
                     linewidths=0, label=f'#{k}')
        right.scatter(ending.strobe[:, 0], ending.strobe[:, 1], color=colour, s=9,
                      linewidths=0, label=f'#{k}')
    _label_sections(left, right)
    if attractors:
        right.legend(fontsize='small', loc='best')
    figure.suptitle('Poincaré sections of the attractors (colours as in basins.png)')
    figure.tight_layout()
    return _save(figure, path, dpi)


def plot_basins(path: Path, labels: npt.NDArray[np.int64], axes: Sequence[str],
                ranges: Sequence[tuple[float, float]], legend: Sequence[str], *,
                absorber: str = 'single', title: str = '', dpi: int = 110) -> Path:
    """
    Draw the basin map: each grid cell in the colour of the attractor its run ended on.

    Parameters
    ----------
    path
        The PNG to write.
    labels : shape (n, n)
        Attractor index per cell, rows along the second axis (``labels[j, i]`` for the
        i-th value of the first axis and the j-th of the second); -1 for a failed run.
    axes
        The two state coordinates: x, xd, s or sd.
    ranges
        Their (low, high).
    legend
        One entry per attractor.
    absorber
        ``absorber.type``, for the names of the coordinates.
    title, dpi
        Of the figure.

    """
    count = len(legend)
    palette = ['black'] + [BASIN_COLOURS[k % len(BASIN_COLOURS)] for k in range(count)]
    figure = Figure(figsize=(7.6, 6.4 + 0.22 * min(count, 12)))
    ax = figure.add_subplot()
    (x0, x1), (y0, y1) = ranges
    ax.imshow(labels + 1, origin='lower', extent=(x0, x1, y0, y1), aspect='auto',
              cmap=ListedColormap(palette), vmin=-0.5, vmax=count + 0.5,
              interpolation='nearest')
    handles = [Patch(color=palette[k + 1], label=f'#{k} {text}')
               for k, text in enumerate(legend)]
    if np.any(labels < 0):
        handles.append(Patch(color='black', label='run failed'))
    ax.legend(handles=handles, loc='upper center', bbox_to_anchor=(0.5, -0.12),
              fontsize='small', ncols=1 if count < 5 else 2, frameon=False)
    ax.set_xlabel('initial ' + coordinate_label(axes[0], absorber))
    ax.set_ylabel('initial ' + coordinate_label(axes[1], absorber))
    ax.set_title(title or 'Basins of attraction')
    figure.tight_layout()
    return _save(figure, path, dpi)
