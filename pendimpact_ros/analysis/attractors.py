"""
Attractors and their basins: where the motion ends from a grid of initial states.

Each run starts at excitation phase 0 from a grid point over two state coordinates (by
default the absorber's coordinate against its rate, over the admissible range, the
structure at ``initial.state``), settles, and goes on while its stroboscopic samples do
not repeat (up to a limit), so that a slow transient is not taken for an attractor.
The endings are grouped:

* periodic ones by the set of their stroboscopic states (the same p states, whichever
  the run ended on), to a tolerance of :data:`SAME_RTOL` of each coordinate's size; near
  a period doubling, where the two states of the period-2 motion are still closer than
  the tolerance of the period test, some runs are found period 1 and some period 2:
  they are one attractor, of the period most of its runs have;
* impact-free ones without the absorber's position: the classical impactor floating in
  its cavity without touching the walls is one neutral family, whatever its offset;
* the rest (quasi-periodic or chaotic) by where their stroboscopic samples lie: two
  such endings are on one attractor when the boxes around their samples in (x, dx/dt)
  overlap, directly or through others.
"""

from __future__ import annotations

from concurrent import futures
import csv
import dataclasses
import functools
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import numpy.typing as npt
from pendimpact_ros.analysis import stroboscopic as strobo
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.metrics import bare_amplitude
from pendimpact_ros.core.params import Params
from pendimpact_ros.sweep import backends

FloatArray = npt.NDArray[np.float64]

#: The state coordinates a grid can span, in state order.
COORDINATES = ('x', 'xd', 's', 'sd')

#: Two periodic endings are one attractor when their cycles agree to this fraction of
#: each coordinate's largest size over all endings.
SAME_RTOL = 1e-3
#: The boxes around non-periodic endings' samples in (x, dx/dt) grow by this fraction of
#: the largest |x| and |dx/dt| over all endings on each side.
CHAOS_MARGIN = 0.02


@dataclasses.dataclass(frozen=True)
class Grid:
    """An n x n grid over two state coordinates; the other two from ``base``."""

    axes: tuple[str, str]
    ranges: tuple[tuple[float, float], tuple[float, float]]
    size: int
    base: FloatArray

    def values(self, axis: int) -> FloatArray:
        """Return the grid values along axis 0 or 1."""
        low, high = self.ranges[axis]
        return np.linspace(low, high, self.size)

    def states(self) -> FloatArray:
        """Return the initial states, shape (n, n, 4): [j, i] is value i of axis 0, j of 1."""
        states = np.tile(self.base, (self.size, self.size, 1))
        first, second = (COORDINATES.index(a) for a in self.axes)
        states[:, :, first] = self.values(0)[None, :]
        states[:, :, second] = self.values(1)[:, None]
        return states


def default_grid(params: Params, size: int) -> Grid:
    """
    Return the default grid: the absorber's coordinate against its rate.

    Single stop: 0 <= phi <= 2 pi (both faces of the bar), |dphi/dt| <= 2 omega (enough
    to swing over the top from the bottom). Double stop: |phi| <= alpha, |dphi/dt| <=
    2 omega alpha. Classical: |y| <= c, |dy/dt| <= 2 Omega c. Bare structure: x and
    dx/dt within twice its steady amplitude.
    """
    kind = params.absorber_type
    base = np.array(params['initial.state'], dtype=float)
    omega = float(params['absorber.pendulum_frequency'])
    if kind == 'single':
        return Grid(('s', 'sd'), ((0.0, 2.0 * math.pi), (-2.0 * omega, 2.0 * omega)), size,
                    base)
    if kind == 'double':
        alpha = float(params['absorber.clearance_angle'])
        return Grid(('s', 'sd'), ((-alpha, alpha), (-2.0 * omega * alpha,
                                                    2.0 * omega * alpha)), size, base)
    if kind == 'classical':
        c = float(params['absorber.gap'])
        v = 2.0 * float(params['excitation.frequency']) * c
        return Grid(('s', 'sd'), ((-c, c), (-v, v)), size, base)
    a = 2.0 * bare_amplitude(params)
    v = a * float(params['excitation.frequency'])
    return Grid(('x', 'xd'), ((-a, a), (-v, v)), size, base)


def parse_grid(params: Params, size: int, over: Sequence[str]) -> Grid:
    """Return the grid of ``--over NAME=LO:HI`` (none: :func:`default_grid`, or two)."""
    if isinstance(size, bool) or not 2 <= size <= 1024:
        raise ConfigError(f'grid {size!r} is invalid: allowed is an integer in [2, 1024]')
    grid = default_grid(params, size)
    if not over:
        return grid
    if len(over) != 2:
        raise ConfigError(f'--over is given {len(over)} time(s): give it twice (two state '
                          'coordinates) or not at all (the default grid)')
    axes: list[str] = []
    ranges: list[tuple[float, float]] = []
    for text in over:
        name, sep, rest = text.partition('=')
        parts = rest.split(':')
        name = name.strip()
        if not sep or len(parts) != 2 or name not in COORDINATES:
            raise ConfigError(f'--over {text!r}: expected NAME=LO:HI with NAME one of '
                              + ', '.join(COORDINATES))
        try:
            low, high = float(parts[0]), float(parts[1])
        except ValueError:
            low = high = math.nan
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ConfigError(f'--over {text!r}: needs finite LO < HI')
        if name in axes:
            raise ConfigError(f'--over {name} is given twice')
        axes.append(name)
        ranges.append((low, high))
    grid = Grid((axes[0], axes[1]), (ranges[0], ranges[1]), size, grid.base)
    corners = grid.states()[[0, 0, -1, -1], [0, -1, 0, -1]]
    for corner in corners:
        try:
            params.with_overrides({'initial.state': [float(v) for v in corner]})
        except ConfigError as exc:
            reason = str(exc).split('is invalid: ', 1)[-1]
            raise ConfigError(f'--over: the grid leaves the admissible states: '
                              f'{reason}') from None
    return grid


@dataclasses.dataclass(frozen=True)
class Attractor:
    """
    One attractor and its basin on the grid.

    Attributes
    ----------
    a_ss, period, impacts_per_period, impact_speed_max
        Of the motion (period 0: quasi-periodic or chaotic), as :class:`Ending` has them.
    share
        Fraction of the grid's runs that end on it.
    initial_state
        One grid state of its basin, at phase 0.
    state
        Where the run from ``initial_state`` is at phase 0 when it has settled.
    neutral
        True for a family of impact-free motions that differ only by where the absorber
        floats (the classical impactor without impacts).
    ending
        That run's ending (for the sections).

    """

    a_ss: float
    period: int
    impacts_per_period: float
    impact_speed_max: float
    share: float
    initial_state: FloatArray
    state: FloatArray
    neutral: bool
    ending: strobo.Ending

    def to_dict(self) -> dict[str, Any]:
        """Return the entry of attractors.json."""
        return {
            'a_ss': self.a_ss, 'period': self.period,
            'impacts_per_period': self.impacts_per_period,
            'impact_speed_max': self.impact_speed_max, 'share': self.share,
            'initial_state': [float(v) for v in self.initial_state],
            'state': [float(v) for v in self.state], 'neutral': self.neutral,
        }

    def label(self) -> str:
        """Describe it in a few words, for a legend."""
        kind = f'period {self.period}' if self.period else 'no period'
        # Mirror images (the stops are symmetric) share a_ss: the state tells them apart.
        where = ('neutral family' if self.neutral else
                 f'x₀ {self.state[0]:.3g}, s₀ {self.state[2]:.3g}')
        return (f'{self.share:.1%}: {kind}, {self.impacts_per_period:g} impacts/T, '
                f'a_ss {self.a_ss:.3g} m ({where})')


@dataclasses.dataclass(frozen=True)
class Basins:
    """The result of :func:`find_attractors`."""

    grid: Grid
    labels: npt.NDArray[np.int64]
    attractors: list[Attractor]
    endings: list[strobo.Ending]


def find_attractors(params: Params, grid: Grid, *, settle_periods: int = 200,
                    steady_periods: int = 20, max_periods: int | None = None,
                    executor: futures.Executor | None = None) -> Basins:
    """
    Run from every grid state and group the endings into attractors.

    ``max_periods`` (default 4 x ``settle_periods``) bounds how long a run that does
    not repeat goes on (see :func:`stroboscopic.settle`). The runs go to ``executor``,
    a pool of the sweep's backends (:func:`pendimpact_ros.sweep.backends.open_executor`:
    local processes or a Dask cluster), or run here, in order, without one. A run that
    kills its worker process is a failed ending, with the reason; the others go on.
    """
    if not 1 <= steady_periods <= settle_periods:
        raise ConfigError(f'steady periods {steady_periods!r} is invalid: allowed is an '
                          f'integer in [1, settle periods = {settle_periods}]')
    limit = 4 * settle_periods if max_periods is None else max_periods
    if limit < settle_periods:
        raise ConfigError(f'max periods {limit!r} is invalid: allowed is an integer >= '
                          f'settle periods = {settle_periods}')
    states = grid.states().reshape(-1, 4)
    run = functools.partial(_run_from, params.to_flat(), settle_periods, steady_periods,
                            limit)
    if executor is None:
        endings = [run(state) for state in states]
    else:
        endings = backends.map_tasks(
            executor, run, list(states),
            on_crash=functools.partial(_worker_died, settle_periods))
    labels, attractors = group(endings, states, float(params['excitation.frequency']))
    return Basins(grid=grid, labels=labels.reshape(grid.size, grid.size),
                  attractors=attractors, endings=endings)


def warm_up(params: Params) -> None:
    """Load the compiled engine here (one period), so that forked workers inherit it."""
    strobo.settle(params, np.array(params['initial.state'], dtype=float), 1, 1)


def _run_from(flat: dict[str, Any], settle_periods: int, steady_periods: int,
              max_periods: int, state: FloatArray) -> strobo.Ending:
    return strobo.settle(Params(flat), state, settle_periods, steady_periods,
                         max_periods=max_periods)


def _worker_died(settle_periods: int, state: FloatArray, reason: str) -> strobo.Ending:
    # Called here by the sweep's crash isolation for the one run that took its worker
    # down: a failed ending (attractor -1 in the map), as an integration failure is.
    return strobo.failed(settle_periods, f'the worker process died during this run '
                                         f'({reason})')


def _signature(ending: strobo.Ending) -> FloatArray:
    """Return the states the ending repeats, impact-free ones without s (NaN there)."""
    cycle = np.array(ending.strobe[-ending.period:], dtype=float)
    if ending.impacts_per_period == 0.0:
        cycle[:, 2] = np.nan
    return cycle


def _same(a: strobo.Ending, b: strobo.Ending, tol: FloatArray) -> bool:
    if (a.period == 0) != (b.period == 0) or (
            (a.impacts_per_period == 0.0) != (b.impacts_per_period == 0.0)):
        return False
    if a.period == 0:
        return _boxes_overlap(a, b, tol / SAME_RTOL * CHAOS_MARGIN)
    # Every state of each within tolerance of a state of the other (a Hausdorff
    # distance), coordinates that an impact-free motion leaves open not counted.
    sa, sb = _signature(a), _signature(b)
    diff = np.abs(sa[:, None, :] - sb[None, :, :]) / tol
    near = np.all(np.isnan(diff) | (diff <= 1.0), axis=2)
    return bool(np.all(np.any(near, axis=1)) and np.all(np.any(near, axis=0)))


def _boxes_overlap(a: strobo.Ending, b: strobo.Ending, margin: FloatArray) -> bool:
    low_a, high_a = np.min(a.strobe, axis=0), np.max(a.strobe, axis=0)
    low_b, high_b = np.min(b.strobe, axis=0), np.max(b.strobe, axis=0)
    apart = (low_a > high_b + 2.0 * margin) | (low_b > high_a + 2.0 * margin)
    return not bool(np.any(apart[:2]))


def group(endings: Sequence[strobo.Ending], starts: FloatArray,
          omega: float) -> tuple[npt.NDArray[np.int64], list[Attractor]]:
    """
    Group endings into attractors, the largest basin first.

    ``starts`` are the runs' initial states, ``omega`` the excitation frequency [rad/s]
    (for the scale of the coordinates, :func:`stroboscopic.tolerance`). Returns the
    attractor index of each ending (-1 for a failed run) and the attractors.
    """
    ok = [e for e in endings if e.status == 'ok']
    everything = np.concatenate([e.strobe for e in ok]) if ok else np.empty((0, 4))
    tol = strobo.tolerance(everything, omega, SAME_RTOL)
    members: list[list[int]] = []
    for k, ending in enumerate(endings):
        if ending.status != 'ok':
            continue
        if ending.period:
            # A periodic attractor: its first ending stands for it while grouping.
            home = next((m for m in members if _same(endings[m[0]], ending, tol)), None)
            if home is None:
                members.append([k])
            else:
                home.append(k)
            continue
        # A non-periodic one joins every group it touches (they become one).
        touched = [m for m in members if endings[m[0]].period == 0
                   and any(_same(endings[i], ending, tol) for i in m)]
        merged = [i for m in touched for i in m] + [k]
        members = [m for m in members if not any(m is t for t in touched)]
        members.append(sorted(merged))
    order = sorted(range(len(members)), key=lambda i: -len(members[i]))
    labels = np.full(len(endings), -1, dtype=np.int64)
    attractors = []
    for new, old in enumerate(order):
        group_members = members[old]
        labels[group_members] = new
        # It stands for the group: the first run with the period most runs have.
        periods = [endings[i].period for i in group_members]
        usual = max(sorted(set(periods)), key=periods.count)
        chosen = next(i for i in group_members if endings[i].period == usual)
        first = endings[chosen]
        floats = np.array([endings[i].state[2] for i in group_members])
        neutral = bool(first.impacts_per_period == 0.0
                       and np.ptp(floats) > tol[2] and first.period > 0)
        attractors.append(Attractor(
            a_ss=first.a_ss, period=first.period,
            impacts_per_period=first.impacts_per_period,
            impact_speed_max=first.impact_speed_max, share=len(group_members) / len(endings),
            initial_state=np.array(starts[chosen]), state=first.state,
            neutral=neutral, ending=first))
    return labels, attractors


def write_csv(path: Path, basins: Basins) -> None:
    """Write basins.csv: both grid coordinates, the attractor index and the ending."""
    grid = basins.grid
    states = grid.states().reshape(-1, 4)
    first, second = (COORDINATES.index(a) for a in grid.axes)
    with open(path, 'w', newline='', encoding='utf-8') as f:
        writer = csv.writer(f)
        writer.writerow([*grid.axes, 'attractor', 'a_ss', 'period', 'impacts_per_period',
                         'periods', 'status'])
        for state, label, ending in zip(states, basins.labels.ravel(), basins.endings):
            writer.writerow([repr(float(state[first])), repr(float(state[second])),
                             int(label), repr(ending.a_ss), ending.period,
                             repr(ending.impacts_per_period), ending.periods, ending.status])
