"""
Parameter continuation: step one parameter, each point starting where the last ended.

Each point runs ``settle_periods`` excitation periods from the previous point's final
state; the previous point ends after whole periods, at phase 0, so the new point starts
with the excitation phase where it was (the force is continuous, as in an experiment
where a knob is turned). The last ``steady_periods`` stroboscopic samples give the
attractor's period. Sweeping up and then back down from where the sweep up ended shows
the coexisting motions: the two branches differ over a range and each jumps at its own
end of it (hysteresis).
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import numpy.typing as npt
from pendimpact_ros.analysis import stroboscopic as strobo
from pendimpact_ros.analysis.monodromy import admissible
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.param_specs import spec
from pendimpact_ros.core.params import Params
from pendimpact_ros.sweep.continuation import check_continuable, CONTINUATION_DIRECTIONS

FloatArray = npt.NDArray[np.float64]

DIRECTIONS = CONTINUATION_DIRECTIONS

#: A point is reached by a jump when a_ss changes from the previous point by more than
#: JUMP_FRACTION of the larger value, and either the number of impacts per period
#: changes by JUMP_IMPACTS or more (another kind of motion), or the change is more than
#: JUMP_RATIO times the changes on both sides (a step in an otherwise smooth branch).
#: A steep resonance peak, where every step is large, is no jump.
JUMP_FRACTION = 0.1
JUMP_IMPACTS = 0.5
JUMP_RATIO = 3.0

#: Columns of continuation.csv after the varied parameter; the stroboscopic x samples
#: follow as strobe_x_1 .. strobe_x_N.
COLUMNS = ('direction', 'a_ss', 'a_max', 'impacts_per_period', 'impact_speed_max',
           'period', 'jump', 'status')


@dataclasses.dataclass(frozen=True)
class Point:
    """
    One point of a continuation.

    Attributes
    ----------
    value
        The varied parameter.
    direction
        'up' or 'down'.
    a_ss, a_max, impacts_per_period
        The metrics of the point's run (docs/physics.md, Metrics), a_ss and impacts over the
        steady window (impacts counted there, divided by its whole periods).
    impact_speed_max
        Largest contact-point speed before an impact in the steady window [m/s].
    period
        Period of the stroboscopic samples (0: none up to 16).
    strobe : shape (steady_periods, 4)
        The states at phase 0 in the steady window, the last one the final state.
    impact_phases, impact_speeds
        Excitation phase [rad, 0..2 pi) and contact-point speed [m/s] of every impact in
        the steady window, for the impact map.
    jump
        True when the point is reached from the previous one by a jump in a_ss.
    status
        'ok', or why the point's run failed (its metrics are then NaN).

    """

    value: float
    direction: str
    a_ss: float
    a_max: float
    impacts_per_period: float
    impact_speed_max: float
    period: int
    strobe: FloatArray
    impact_phases: FloatArray
    impact_speeds: FloatArray
    jump: bool = False
    status: str = 'ok'

    def to_dict(self, name: str) -> dict[str, Any]:
        """Return the row as ``--json`` prints it, the varied parameter under ``name``."""
        return {
            name: self.value, 'direction': self.direction, 'a_ss': self.a_ss,
            'a_max': self.a_max, 'impacts_per_period': self.impacts_per_period,
            'impact_speed_max': self.impact_speed_max, 'period': self.period,
            'jump': self.jump, 'status': self.status,
            'strobe_x': [float(v) for v in self.strobe[:, 0]],
            'state': [float(v) for v in self.strobe[-1]] if len(self.strobe) else None,
        }


def check_variable(name: str) -> None:
    """Raise ConfigError unless parameter ``name`` may vary along a continuation."""
    check_continuable(name)


def parse_range(text: str) -> tuple[str, FloatArray]:
    """Parse ``NAME=FROM:TO:STEPS`` into the name and STEPS values from FROM to TO."""
    name, sep, rest = text.partition('=')
    parts = rest.split(':')
    if not sep or len(parts) != 3:
        raise ConfigError(f'--vary {text!r}: expected NAME=FROM:TO:STEPS, e.g. '
                          'excitation.frequency=1.0:2.0:101')
    name = name.strip()
    check_variable(name)
    try:
        low, high = float(parts[0]), float(parts[1])
        steps = int(parts[2])
    except ValueError:
        raise ConfigError(f'--vary {text!r}: FROM and TO must be numbers and STEPS an '
                          'integer') from None
    if not (math.isfinite(low) and math.isfinite(high)) or low == high or steps < 2:
        raise ConfigError(f'--vary {text!r}: needs finite FROM != TO and STEPS >= 2')
    lo, hi = min(low, high), max(low, high)
    for end in (lo, hi):
        spec(name).check(end)       # says what the allowed range is
    return name, np.linspace(lo, hi, steps)


def continuation(params: Params, name: str, values: npt.ArrayLike, *,
                 direction: str = 'up', settle_periods: int = 200,
                 steady_periods: int = 20) -> list[Point]:
    """
    Step ``name`` through ``values`` (increasing) up, down, or up and then back down.

    The first branch starts from ``initial.state``; with ``both`` the way down starts
    from the final state of the way up.

    Raises
    ------
    ConfigError
        For a parameter that cannot vary, or bad counts.

    """
    check_variable(name)
    if direction not in DIRECTIONS:
        raise ConfigError(f'direction {direction!r} is invalid: allowed is one of '
                          + ', '.join(DIRECTIONS))
    if not 1 <= steady_periods <= settle_periods:
        raise ConfigError(f'steady periods {steady_periods!r} is invalid: allowed is an '
                          f'integer in [1, settle periods = {settle_periods}]')
    grid = np.sort(np.asarray(values, dtype=float))
    state = np.array(params['initial.state'], dtype=float)
    points: list[Point] = []
    if direction in ('up', 'both'):
        up = branch(params, name, grid, state, 'up', settle_periods, steady_periods)
        points += up
        state = _last_state(up, state)
    if direction in ('down', 'both'):
        points += branch(params, name, grid[::-1], state, 'down', settle_periods,
                         steady_periods)
    return points


def _last_state(points: Sequence[Point], default: FloatArray) -> FloatArray:
    for point in reversed(points):
        if point.status == 'ok':
            return np.asarray(point.strobe[-1], dtype=float)
    return default


def branch(params: Params, name: str, values: FloatArray, state: FloatArray,
           direction: str, settle_periods: int, steady_periods: int) -> list[Point]:
    """Run one branch from ``state``; a failed point leaves the state where it was."""
    points: list[Point] = []
    for value in values:
        point = run_point(params.with_overrides({name: float(value)}), state, float(value),
                          direction, settle_periods, steady_periods)
        if point.status == 'ok':
            state = point.strobe[-1]
        points.append(point)
    return mark_jumps(points)


def run_point(params: Params, state: FloatArray, value: float, direction: str,
              settle_periods: int, steady_periods: int) -> Point:
    """Settle from ``state`` at phase 0 and take the point's metrics and samples."""
    ending = strobo.settle(params, admissible(params, state), settle_periods, steady_periods)
    return Point(value=value, direction=direction, a_ss=ending.a_ss, a_max=ending.a_max,
                 impacts_per_period=ending.impacts_per_period,
                 impact_speed_max=ending.impact_speed_max, period=ending.period,
                 strobe=ending.strobe, impact_phases=ending.impact_phases,
                 impact_speeds=ending.impact_speeds, status=ending.status)


def mark_jumps(points: list[Point]) -> list[Point]:
    """Return the branch with ``jump`` set where a_ss jumps (see :data:`JUMP_FRACTION`)."""
    a = np.array([p.a_ss for p in points])
    impacts = np.array([p.impacts_per_period for p in points])
    change = np.abs(np.diff(a))
    marked = [points[0]] if points else []
    for k in range(1, len(points)):
        step = change[k - 1]
        sides = [change[i] for i in (k - 2, k) if 0 <= i < len(change)]
        isolated = len(sides) == 2 and all(step > JUMP_RATIO * side for side in sides)
        other_motion = abs(impacts[k] - impacts[k - 1]) >= JUMP_IMPACTS
        jump = bool(step > JUMP_FRACTION * max(a[k], a[k - 1]) and (other_motion or isolated))
        marked.append(dataclasses.replace(points[k], jump=jump))
    return marked


def write_csv(path: Path, name: str, points: Sequence[Point]) -> None:
    """Write continuation.csv: the varied parameter, :data:`COLUMNS`, strobe_x_1..N."""
    count = max((len(p.strobe) for p in points), default=0)
    with open(path, 'w', newline='', encoding='utf-8') as f:
        writer = csv.writer(f)
        writer.writerow([name, *COLUMNS, *(f'strobe_x_{k + 1}' for k in range(count))])
        for p in points:
            strobe = [repr(float(v)) for v in p.strobe[:, 0]]
            writer.writerow([repr(p.value), p.direction, repr(p.a_ss), repr(p.a_max),
                             repr(p.impacts_per_period), repr(p.impact_speed_max), p.period,
                             int(p.jump), p.status, *strobe, *[''] * (count - len(strobe))])


def write_files(out: Path, params: Params, name: str, points: Sequence[Point], *,
                plots: bool = True) -> None:
    """
    Write continuation.csv into ``out`` and, with ``plots``, the three figures.

    response.png (a_ss per branch, jumps as arrows, the bare structure's closed form),
    bifurcation.png (stroboscopic x against the parameter) and sections.png (impact map
    and stroboscopic section of every point); ``params`` are the continuation's own.
    """
    write_csv(out / 'continuation.csv', name, points)
    if not plots:
        return
    # matplotlib loads only for the plots.
    from pendimpact_ros.analysis import plots as figures
    from pendimpact_ros.core.metrics import bare_amplitude

    values = np.array(sorted({p.value for p in points}))
    bare = np.array([bare_amplitude(params.with_overrides({name: float(v)}))
                     for v in values])
    figures.plot_response(out / 'response.png', name, points, bare=(values, bare))
    figures.plot_bifurcation(out / 'bifurcation.png', name, points)
    figures.plot_continuation_sections(out / 'sections.png', name, points)
